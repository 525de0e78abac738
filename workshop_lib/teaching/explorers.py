r"""Two slider explorers (ipywidgets) that rerun part of the model live.

* :class:`ActivationExplorer`: τ_act, τ_deact and the shape 0.5 + c·a of the activation time
  constant; shows the EMG envelope, the activation and the flexion torque.
* :class:`ForceLengthExplorer`: the width (0.45) and the activation shift (0.15) of the
  force-length curve, and a; shows the F_FL curve, where the muscles' l̄ of the task fall on
  it, and the flexion torque.

Both run **the model's own exercise functions** (the student's, in student mode): there is no
parameterised copy of the reference in this module, which would hand students the answer.
The sliders act as transformations of the inputs of those functions, exact for the handout's
equations:

* activation: ``da = increment(e, a, dt · r)``, with r the ratio of the handout's τ to the
  slider's τ on the branch that applies (e > a or not). Since Δa = (e − a)·Δt/τ, scaling Δt by
  τ_handout/τ_new is the same as using τ_new. At the handout's values r = 1 and the
  explorer reproduces the notebook's activation exactly.
* force-length: ``F_FL = force_length_factor(l̄', a)`` with l̄ mapped so that the handout's
  Gaussian (width 0.45, optimum 1 + 0.15(1 − a)) becomes the slider's:
  l̄' = l0_handout(a) + (0.45 / width)·(l̄ − l0_slider(a)).

So with untouched stubs an explorer stops with the same one-line "not implemented yet"
message as the rest of the notebook, and with a buggy function it explores that function,
bug included. The torque panel needs exercises 2, 3 and 5 as well; until they work it shows
which one is missing instead of the torque.

Speed: everything that does not depend on a slider (the EMG envelopes and geometry, cached on
the dataset by the chain; the activation where only the force-length curve moves) is computed
once; a slider move reruns the chain (:func:`workshop_lib.model.simulate`) from the first stage
it changes, updates the artists in place (``set_data``) and renders the one figure to PNG for
an ``ipywidgets.Image``.
Headless (nbval, Agg) the same code runs; ``benchmarks/sliders.py`` times :meth:`update`.
"""

from __future__ import annotations

import html
import io
import textwrap
from typing import Callable, ClassVar, cast

import ipywidgets
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from PIL import Image as _PILImage

from ..data.formats import EXTENSOR_GROUP, FLEXOR_GROUP, muscle_group
from ..errors import WorkshopError
from ..model.chain import dataset_geometry, simulate
from ..model.functions import call_exercise
from ..model.handout import (
    FL_OPTIMUM_SHIFT,
    FL_WIDTH,
    TAU_ACTIVATION_S,
    TAU_DEACTIVATION_S,
    TAU_SHAPE_OFFSET,
)
from ..model.handout import TAU_SHAPE_SLOPE as TAU_SHAPE_GAIN  # c in 0.5 + c·a
from .notebook import ExerciseNotReady, guard
from .plots import GROUP_COLOURS, new_figure

# The handout's values (section 1.2 and 3), which the reset buttons restore, are
# workshop_lib.model.handout's.
#: Resolution of the rendered PNG (dots per inch): sharp enough, cheap to draw and encode.
RENDER_DPI = 80
#: zlib level of the PNG: 1 encodes several times faster than the default for ~10 % more bytes.
PNG_COMPRESS_LEVEL = 1
#: Head-room added around the torque when its axis has to grow (fraction of the span).
TORQUE_MARGIN = 0.1
#: Room added above the activation panel's curves for its legend (fraction of the span).
LEGEND_HEADROOM = 0.45
#: Every how many samples a muscle's l̄ is drawn on the force-length curve.
SCATTER_STEP = 80


def _read_only(array):
    """A read-only view of an array an explorer keeps between slider moves (the student's
    functions receive copies anyway: ``workshop_lib.model.student_code.call_on_copies``)."""
    view = np.asarray(array).view()
    view.flags.writeable = False
    return view


class _ModelRuns:
    """The chain (:func:`workshop_lib.model.simulate`) as the explorers run it: what does
    not depend on a slider (the EMG, l̄) is computed once; a slider move reruns only the
    stages after it."""

    def __init__(self, dataset, model):
        self.dataset, self.model = dataset, model
        self.time = dataset.time
        self.emg = _read_only(dataset_geometry(dataset)["emg"])
        # The EMG-driven muscles, for the dots of the force-length figure.
        self.driven = [i for i, name in enumerate(dataset.muscles)
                       if muscle_group(name) != "intrinsic"]
        self.driven_is_flexor = np.array([muscle_group(dataset.muscles[i]) == "flexor"
                                          for i in self.driven])
        self._l_norm = None

    def activation(self, increment):
        """(N, 2) group activation with this activation increment."""
        return simulate(self.dataset, self.model.replaced(activation_increment=increment),
                        "activation").activation

    def l_norm(self):
        """(N, 43) l̄ from the model's normalized_fibre_length (computed once)."""
        if self._l_norm is None:
            self._l_norm = _read_only(simulate(self.dataset, self.model,
                                               "fibre_length").l_norm)
        return self._l_norm

    def flexion_torque(self, group_activation, force_length=None):
        """Σ L·F^M about flexion (N·m) for an (N, 2) group activation, through the chain.

        ``force_length(l̄, a)`` defaults to the model's force_length_factor.
        """
        functions = self.model if force_length is None else \
            self.model.replaced(force_length_factor=force_length)
        return simulate(self.dataset, functions, "torque",
                        activation=group_activation).torque_flexion

    def try_flexion_torque(self, group_activation, force_length=None):
        """(torque, None), or (None, the one-line reason) when an exercise is not ready."""
        try:
            return self.flexion_torque(group_activation, force_length), None
        except WorkshopError as error:
            return None, str(error)


class _Explorer:
    """Sliders + reset button + one figure rendered to an Image widget.

    A subclass sets ``muscles`` (or its own runs), ``figure`` and ``torque_note`` before
    calling ``__init__`` and provides :meth:`_make_sliders` and :meth:`update`.
    """

    #: Each slider's handout value, which the reset button restores.
    defaults: ClassVar[dict[str, float]] = {}
    figure: Figure
    muscles: _ModelRuns
    #: Why the torque panel is empty (an exercise not ready), or None.
    torque_note: str | None = None
    #: The moving torque line, or None while the torque could not be computed.
    torque_line: Line2D | None = None

    #: The sliders by name (a subclass's method).
    _make_sliders: Callable[[], dict[str, ipywidgets.FloatSlider]]
    #: Recompute and redraw for slider values given by name (a subclass's method).
    update: Callable[..., object]

    def __init__(self):
        self.sliders = self._make_sliders()
        self.reset_button = ipywidgets.Button(description="reset to handout values",
                                              icon="undo", layout={"width": "220px"})
        self.reset_button.on_click(lambda _: self.reset())
        self.image = ipywidgets.Image(format="png")
        # One line under the sliders when a move cannot be drawn (e.g. exercises.py was saved
        # with a mistake): a callback's exception would otherwise go to the log, unseen.
        self.status = ipywidgets.HTML("")
        self._holding = False
        for slider in self.sliders.values():
            slider.observe(self._on_change, names="value")
        self.widget = ipywidgets.VBox([
            ipywidgets.HBox(list(self.sliders.values())[:2]),
            ipywidgets.HBox(list(self.sliders.values())[2:] + [self.reset_button]),
            self.status,
            self.image,
        ])

    def _ipython_display_(self):
        from IPython.display import display

        display(self.widget)

    def values(self):
        return {name: slider.value for name, slider in self.sliders.items()}

    def _on_change(self, _change):
        if not self._holding:
            self._update_or_say_why()

    def _update_or_say_why(self):
        """Redraw for the sliders; a mistake in exercises.py shows as one line instead."""
        try:
            self.update(**self.values())
        except (ExerciseNotReady, WorkshopError) as error:
            self.status.value = (f"<span style='color:#cf222e'>✗ {html.escape(str(error))} "
                                 f"(fix it, save, and move the slider again)</span>")
        else:
            self.status.value = ""

    def reset(self):
        """Put every slider back to the handout's value, redrawing once."""
        self._holding = True
        try:
            for name, value in self.defaults.items():
                self.sliders[name].value = value
        finally:
            self._holding = False
        for axis, limits in self._initial_limits:     # undo any axis growth
            axis.set_ylim(limits)
        self._background = None
        self._update_or_say_why()

    def _torque_panel(self, axis, reference_torque, reference_label, title, **title_kw):
        """Flexion torque at the handout's values (grey) and the slider's (black, moves).

        Without a reference torque (an exercise not ready) the panel says why instead.
        """
        self.torque_line = None
        if reference_torque is None:
            # No axes to read, so no axis labels or ticks for the text to run over; wrapped
            # here to the panel's width (matplotlib's wrap=True wraps to the figure's).
            axis.set_xticks([])
            axis.set_yticks([])
            lines = textwrap.fill(f"torque not available yet: {self.torque_note}", 55)
            axis.text(0.5, 0.5, lines, ha="center", va="center", fontsize=8,
                      transform=axis.transAxes)
            return
        axis.set_xlabel("time (s)")
        axis.set_ylabel("flexion torque (N·m)")
        axis.margins(x=0)
        time = self.muscles.time
        axis.plot(time, reference_torque, color="0.6", ls="--", lw=1, label=reference_label)
        self.torque_line, = axis.plot(time, reference_torque, color="k", lw=1.2,
                                      label="slider values")
        _legend_above_the_data(axis)
        axis.set_title(title, **title_kw)

    def _show_torque(self, torque):
        """Move the torque line to ``torque`` (N·m); None (no torque panel: an exercise was
        not ready when the explorer was drawn) leaves the panel's note as it is."""
        if torque is None or self.torque_line is None:
            return
        self.torque_line.set_ydata(torque)
        self._fit_y(self.torque_line, torque)

    def _prepare_canvas(self, dynamic_artists):
        """Draw with Agg; only ``dynamic_artists`` are redrawn on a slider move (blitting)."""
        FigureCanvasAgg(self.figure)
        self.figure.set_dpi(RENDER_DPI)
        self.dynamic_artists = list(dynamic_artists)
        for artist in self.dynamic_artists:
            artist.set_animated(True)
        self._initial_limits = [(axis, axis.get_ylim()) for axis in self.figure.axes]
        self._background = None

    def _fit_y(self, line, values):
        """Grow the axis of ``line`` to hold ``values``; a change forces a full redraw."""
        axis = line.axes
        low, high = axis.get_ylim()
        v_low, v_high = float(np.nanmin(values)), float(np.nanmax(values))
        if v_low < low or v_high > high:
            margin = TORQUE_MARGIN * (max(high, v_high) - min(low, v_low))
            axis.set_ylim(min(low, v_low - margin), max(high, v_high + margin))
            self._background = None

    def render(self):
        """Redraw the moving artists over the cached background; PNG to the Image widget.

        The first call (and any call after an axis grew) draws the whole figure, fixes the
        layout and caches everything that does not move.
        """
        canvas = cast(FigureCanvasAgg, self.figure.canvas)    # _prepare_canvas made it Agg
        if self._background is None:
            canvas.draw()
            self.figure.set_layout_engine("none")
            self._background = canvas.copy_from_bbox(self.figure.bbox)
        else:
            canvas.restore_region(self._background)
        for artist in self.dynamic_artists:
            self.figure.draw_artist(artist)
        width, height = canvas.get_width_height()
        buffer = io.BytesIO()
        _PILImage.frombuffer("RGBA", (width, height), canvas.buffer_rgba()).save(
            buffer, format="png", compress_level=PNG_COMPRESS_LEVEL)
        self.image.value = buffer.getvalue()


def _legend_above_the_data(axis, **legend_kw):
    """The axis's legend in its upper right corner, with head-room added above the highest
    curve (:data:`LEGEND_HEADROOM`) so that it covers no peak."""
    low, high = axis.get_ylim()
    axis.set_ylim(low, high + LEGEND_HEADROOM * (high - low))
    axis.legend(fontsize=7, loc="upper right", **legend_kw)


def _slider(description, value, low, high, step, readout_format, tooltip=None):
    """A slider whose description fits its 120 px (longer words go in ``tooltip``)."""
    return ipywidgets.FloatSlider(value=value, min=low, max=high, step=step,
                                  description=description, readout_format=readout_format,
                                  continuous_update=True, style={"description_width": "120px"},
                                  layout={"width": "380px"}, tooltip=tooltip or description)


def scaled_time_step_increment(increment, tau_act, tau_deact, shape_gain):
    """The model's ``increment`` with the slider's τ_act, τ_deact and shape 0.5 + c·a.

    Returns ``increment`` itself at the handout's values. Works on floats and on arrays.
    """
    if (tau_act, tau_deact, shape_gain) == (TAU_ACTIVATION_S, TAU_DEACTIVATION_S,
                                            TAU_SHAPE_GAIN):
        return increment
    act_ratio = TAU_ACTIVATION_S / tau_act
    deact_ratio = TAU_DEACTIVATION_S / tau_deact

    def scaled(emg, a, dt):
        handout_shape = TAU_SHAPE_OFFSET + TAU_SHAPE_GAIN * a
        slider_shape = TAU_SHAPE_OFFSET + shape_gain * a
        rising = emg > a
        # τ = τ_act·shape when rising, τ_deact/shape when falling: Δt·τ_handout/τ_slider.
        ratio = (rising * (act_ratio * handout_shape / slider_shape)
                 + (1 - rising) * (deact_ratio * slider_shape / handout_shape))
        return increment(emg, a, dt * ratio)

    return scaled


class ActivationExplorer(_Explorer):
    """Sliders for τ_act, τ_deact and the shape gain c; shows e, a and the flexion torque."""

    defaults = {"tau_act": TAU_ACTIVATION_S, "tau_deact": TAU_DEACTIVATION_S,
                "shape_gain": TAU_SHAPE_GAIN}

    def __init__(self, dataset, model):
        self.muscles = _ModelRuns(dataset, model)
        with guard():
            reference = self.muscles.activation(model.activation_increment)
        reference_torque, self.torque_note = self.muscles.try_flexion_torque(reference)
        super().__init__()
        self._build_figure(reference, reference_torque)
        self._prepare_canvas(self.activation_lines
                             + ([self.torque_line] if self.torque_line is not None else []))
        self.update(**self.values())

    def _make_sliders(self):
        return {
            "tau_act": _slider("τ_act (s)", TAU_ACTIVATION_S, 0.002, 0.05, 0.001, ".3f"),
            "tau_deact": _slider("τ_deact (s)", TAU_DEACTIVATION_S, 0.01, 0.2, 0.002, ".3f"),
            "shape_gain": _slider("c in 0.5 + c·a", TAU_SHAPE_GAIN, 0.0, 3.0, 0.1, ".1f",
                                  "c, the slope of the time constants' shape 0.5 + c·a"),
        }

    def _build_figure(self, reference, reference_torque):
        time = self.muscles.time
        self.figure, axes = new_figure(2, 1, sharex=True, height=2.6)
        top, bottom = axes[:, 0]
        self.activation_lines = []
        for group, column in (("flexor", FLEXOR_GROUP), ("extensor", EXTENSOR_GROUP)):
            colour = GROUP_COLOURS[group]
            top.plot(time, self.muscles.emg[:, column], color=colour, lw=0.7, alpha=0.45,
                     label=f"{group} EMG e")
            line, = top.plot(time, reference[:, column], color=colour, lw=2,
                             label=f"{group} activation a")
            self.activation_lines.append(line)
        top.set_ylabel("e (fraction of MVC), a (–)")
        top.set_title("Activation: a smaller τ follows the EMG more closely")
        _legend_above_the_data(top, ncol=2)
        self._torque_panel(bottom, reference_torque, "handout values",
                           "Flexion torque: the activation's lag and decay shape its rise "
                           "and fall")

    def compute(self, tau_act, tau_deact, shape_gain):
        """(activation (N, 2), flexion torque (N,) or None) for the slider values."""
        increment = scaled_time_step_increment(self.muscles.model.activation_increment,
                                               tau_act, tau_deact, shape_gain)
        with guard():
            activation = self.muscles.activation(increment)
        torque = None
        if self.torque_line is not None:
            with guard():
                torque = self.muscles.flexion_torque(activation)
        return activation, torque

    def update(self, tau_act, tau_deact, shape_gain):
        """Recompute for the slider values, update the lines in place and re-render."""
        activation, torque = self.compute(tau_act, tau_deact, shape_gain)
        for column, line in enumerate(self.activation_lines):
            line.set_ydata(activation[:, column])
        self._fit_y(self.activation_lines[0], activation)
        self._show_torque(torque)
        self.render()
        return activation, torque


def shifted_force_length(force_length_factor, width, shift):
    """The model's ``force_length_factor`` reshaped to the slider's width and shift.

    Maps l̄ so the handout's Gaussian exp(−((l̄ − l0(a))/0.45)²), l0(a) = 1 + 0.15(1 − a),
    becomes the one with the slider's width and shift; the identity at the handout's values.
    """
    if (width, shift) == (FL_WIDTH, FL_OPTIMUM_SHIFT):
        return force_length_factor

    def reshaped(l_norm, a):
        slider_optimum = 1.0 + shift * (1.0 - a)
        handout_optimum = 1.0 + FL_OPTIMUM_SHIFT * (1.0 - a)
        return force_length_factor(handout_optimum + (FL_WIDTH / width)
                                   * (l_norm - slider_optimum), a)

    return reshaped


class ForceLengthExplorer(_Explorer):
    """Sliders for the FL width, the activation shift and a; shows F_FL, the l̄ and the torque."""

    defaults = {"width": FL_WIDTH, "shift": FL_OPTIMUM_SHIFT, "activation": 0.5}
    curve_l_norm = _read_only(np.linspace(0.3, 1.8, 241))

    def __init__(self, dataset, model):
        self.muscles = _ModelRuns(dataset, model)
        with guard():
            # The curve and the muscles' l̄ need exercises 2 and 3 only: stop here if not ready.
            self.muscles.l_norm()
            call_exercise("force_length_factor", model.force_length_factor,
                          self.curve_l_norm, np.full_like(self.curve_l_norm, 0.5),
                          expected_shape=self.curve_l_norm.shape)
        try:
            self.group_activation = _read_only(
                self.muscles.activation(model.activation_increment))
        except WorkshopError as error:
            self.group_activation, self.torque_note = None, str(error)
            reference_torque = None
        else:
            reference_torque, self.torque_note = self.muscles.try_flexion_torque(
                self.group_activation)
        l_bar = self.muscles.l_norm()[::SCATTER_STEP, self.muscles.driven]
        self.scatter_l_norm = _read_only(l_bar.reshape(-1))
        self.scatter_is_flexor = np.tile(self.muscles.driven_is_flexor, l_bar.shape[0])
        super().__init__()
        self._build_figure(reference_torque)
        self._prepare_canvas([self.handout_curve, self.curve, *self.points, self.optimum_line]
                             + ([self.torque_line] if self.torque_line is not None else []))
        self.update(**self.values())

    def _make_sliders(self):
        return {
            "width": _slider("width (0.45)", FL_WIDTH, 0.2, 0.8, 0.01, ".2f"),
            "shift": _slider("shift (0.15)", FL_OPTIMUM_SHIFT, 0.0, 0.4, 0.01, ".2f"),
            "activation": _slider("a (curve)", 0.5, 0.0, 1.0, 0.05, ".2f"),
        }

    def _build_figure(self, reference_torque):
        self.figure, axes = new_figure(1, 2, width=11, height=3.9)
        left, right = axes[0]
        l_bar = self.curve_l_norm
        self.handout_curve, = left.plot(l_bar, np.zeros_like(l_bar), color="0.6", ls="--",
                                        label="handout (0.45, 0.15)")
        self.curve, = left.plot(l_bar, np.zeros_like(l_bar), color="k", lw=2,
                                label="slider values")
        # One marker line per group: Agg draws markers of a Line2D much faster than a
        # scatter's collection, which matters on every slider move.
        self.points = [
            left.plot(self.scatter_l_norm[mask], np.zeros(mask.sum()), "o", ms=4.5, alpha=0.8,
                      color=GROUP_COLOURS[group], markeredgecolor="white",
                      markeredgewidth=0.4)[0]
            for group, mask in (("flexor", self.scatter_is_flexor),
                                ("extensor", ~self.scatter_is_flexor))]
        self.optimum_line = left.axvline(1.0, color="k", ls=":", lw=0.8)
        left.set_xlim(l_bar[0], l_bar[-1])
        left.set_ylim(-0.03, 1.05)
        left.set_xlabel(r"normalised fibre length $\bar l$")
        left.set_ylabel("force-length factor F_FL")
        left.set_title(r"F_FL at the slider's a; dots: the muscles' $\bar l$ in the task "
                       "(blue flexors, red extensors)", fontsize=9)
        left.legend(fontsize=7, loc="upper left")
        self._torque_panel(right, reference_torque, "handout (0.45, 0.15)",
                           "Torque with the task's activations: a wider curve loses less "
                           "force off-optimum", fontsize=9)

    def compute(self, width, shift, activation):
        """(curve, handout curve, F_FL at the muscles' l̄, torque or None) for the sliders."""
        model_fl = self.muscles.model.force_length_factor
        reshaped = shifted_force_length(model_fl, width, shift)
        grid = self.curve_l_norm
        with guard():
            curve = call_exercise("force_length_factor", reshaped, grid,
                                  np.full_like(grid, activation), expected_shape=grid.shape)
            handout = call_exercise("force_length_factor", model_fl, grid,
                                    np.full_like(grid, activation), expected_shape=grid.shape)
            points = call_exercise("force_length_factor", reshaped, self.scatter_l_norm,
                                   np.full_like(self.scatter_l_norm, activation),
                                   expected_shape=self.scatter_l_norm.shape)
            torque = (None if self.torque_line is None else
                      self.muscles.flexion_torque(self.group_activation, reshaped))
        return curve, handout, points, torque

    def update(self, width, shift, activation):
        """Recompute for the slider values, update the artists in place and re-render."""
        curve, handout, points, torque = self.compute(width, shift, activation)
        self.curve.set_ydata(curve)
        self.handout_curve.set_ydata(handout)
        self.points[0].set_ydata(points[self.scatter_is_flexor])
        self.points[1].set_ydata(points[~self.scatter_is_flexor])
        optimum = 1.0 + shift * (1.0 - activation)
        self.optimum_line.set_xdata([optimum, optimum])
        self._show_torque(torque)
        self.render()
        return curve, torque


def activation_explorer(dataset, model):
    """Build and return the activation explorer (display it as a cell's last line)."""
    return ActivationExplorer(dataset, model)


def force_length_explorer(dataset, model):
    """Build and return the force-length explorer (display it as a cell's last line)."""
    return ForceLengthExplorer(dataset, model)
