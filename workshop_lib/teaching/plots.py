"""The workshop's figures: one function per figure, each returning a matplotlib Figure.

Every figure of the original MATLAB parent code is here (muscle maximal forces, EMG
envelopes, activations, EDCL normalised length, EDM force, per-muscle torques coloured
flexor/extensor, total flexion and deviation torques, stiffness), plus the data tour of the
introduction, the pipeline diagram and one summary figure of the whole chain for one muscle.

Figures are built with :class:`matplotlib.figure.Figure`, not pyplot: a notebook shows the
figure a cell returns exactly once (the inline backend's formatter), nothing piles up in
pyplot's figure list across slider moves, and the same code renders headless with Agg.
matplotlib is imported at the first figure, not with this module (it costs 0.3-0.7 s, most of
a notebook's first cell), and the inline display is switched on then (:func:`blank_figure`).
Muscles are addressed by name; colours: flexors blue, extensors red, intrinsic grey.
"""

from __future__ import annotations

import sys

import numpy as np

from ..data.formats import EXTENSOR_GROUP, FLEXOR_GROUP, muscle_group
from ..model.emg import EXTENSOR_CHANNELS, FLEXOR_CHANNELS, envelope

#: Colour of each muscle group in every figure.
GROUP_COLOURS = {"flexor": "tab:blue", "extensor": "tab:red", "intrinsic": "0.6"}
#: Muscles the original code plotted for sections 2 and 4.
LENGTH_MUSCLE = "EDCL"
FORCE_MUSCLE = "EDM"


def _show_figures_inline():
    """In a Jupyter kernel, show the Figures a cell returns inline, as ``%matplotlib inline``
    would: once, and only when nobody chose a backend (a ``%matplotlib`` magic imports
    pyplot, so a student's ``%matplotlib widget`` is kept)."""
    if "matplotlib.pyplot" in sys.modules or "IPython" not in sys.modules:
        return
    from IPython import get_ipython

    shell = get_ipython()
    # Any kernel's shell (ipykernel's, JupyterLite's); not the terminal's, which has no inline.
    if shell is not None and type(shell).__name__ != "TerminalInteractiveShell":
        shell.run_line_magic("matplotlib", "inline")


def blank_figure(size):
    """An empty pyplot-free Figure of ``size`` (inches), constrained layout."""
    from matplotlib.figure import Figure

    _show_figures_inline()
    return Figure(figsize=size, layout="constrained")


def new_figure(rows=1, cols=1, width=9.0, height=3.2, sharex=False, **subplot_kw):
    """A pyplot-free figure with a grid of axes (height in inches per row)."""
    figure = blank_figure((width, height * rows))
    axes = figure.subplots(rows, cols, sharex=sharex, squeeze=False, subplot_kw=subplot_kw)
    return figure, axes


def _group_legend(axis, groups=("flexor", "extensor"), **kwargs):
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=GROUP_COLOURS[g], label=f"{g}s") for g in groups]
    axis.legend(handles=handles, **kwargs)


def _time_axis(axis):
    axis.set_xlabel("time (s)")
    axis.margins(x=0)


# --------------------------------------------------------------------------------------------
# Introduction: the pipeline and the data tour

PIPELINE_STAGES = (
    ("raw EMG\n12 channels", "data"),
    ("EMG envelope\ne (flexors, extensors)", "data"),
    ("activation a\n§1 activation_increment", "exercise"),
    ("force-length $F_{FL}(\\bar l, a)$\n§3 force_length_factor", "exercise"),
    ("muscle force\n$F^M = F_0^M\\,a\\,F_{FL}$  (§4)", "pipeline"),
    ("joint torque $T = \\sum L\\,F^M$\n§5 muscle_torques", "exercise"),
    ("stiffness K\n§6 (three estimates)", "pipeline"),
)
#: Side inputs feeding the chain: (label, index of the stage they feed).
PIPELINE_INPUTS = (
    ("joint angles → OpenSim\nlMT, L (moment arms)", "data"),
    ("fibre length $\\bar l$\n§2 normalized_fibre_length", "exercise"),
)
# Four kinds told apart at a glance (and in the legends): blue, yellow, green, orange.
_BOX_COLOURS = {"data": "#cfe0f5", "exercise": "#fff1cc", "pipeline": "#e6f4e6",
                "model": "#fbdcb8"}


class _Diagram:
    """Boxes and arrows on an empty axis (the two diagrams of the introduction)."""

    width, height = 0.9, 0.62

    def __init__(self, size, xlim, ylim, fontsize=7.5, height=None):
        self.fontsize = fontsize
        if height is not None:
            self.height = height
        self.figure = blank_figure(size)
        self.axis = self.figure.add_subplot()
        self.axis.set_xlim(*xlim)
        self.axis.set_ylim(*ylim)
        self.axis.axis("off")

    def box(self, x, y, text, kind):
        from matplotlib.patches import FancyBboxPatch

        self.axis.add_patch(FancyBboxPatch(
            (x - self.width / 2, y - self.height / 2), self.width, self.height,
            boxstyle="round,pad=0.03", facecolor=_BOX_COLOURS[kind], edgecolor="0.3"))
        self.axis.text(x, y, text, ha="center", va="center", fontsize=self.fontsize)

    def arrow(self, start, end):
        from matplotlib.patches import FancyArrowPatch

        self.axis.add_patch(FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=12,
                                            color="0.25", shrinkA=0, shrinkB=0))

    def row(self, stages, y):
        """Boxes left to right joined by arrows; returns their x positions."""
        xs = np.arange(len(stages)) + 0.5
        for x, (text, kind) in zip(xs, stages):
            self.box(x, y, text, kind)
        for left, right in zip(xs[:-1], xs[1:]):
            self.arrow((left + self.width / 2, y), (right - self.width / 2, y))
        return xs

    def legend(self, entries):
        from matplotlib.patches import FancyBboxPatch

        handles = [FancyBboxPatch((0, 0), 1, 1, facecolor=_BOX_COLOURS[kind], edgecolor="0.3",
                                  label=label) for label, kind in entries]
        self.axis.legend(handles=handles, loc="upper right", fontsize=max(8, self.fontsize),
                         frameon=False, ncols=len(handles))


#: From the nervous system to motion: what is measured, what the model stands in for.
PHYSIOLOGY_CHAIN = (
    ("neural drive\nmotor neurons\nfire", "model"),
    ("excitation e\nsurface EMG:\nrecorded", "data"),
    ("activation a\ncalcium,\ncross-bridges", "model"),
    ("muscle force\n$F^M$: force-length,\n(velocity)", "model"),
    ("tendon\ncarries $F^M$\n(rigid here)", "model"),
    ("joint torque\n$T = \\sum L\\,F^M$", "model"),
    ("motion\nthe wrist\nturns", "model"),
)


def physiology_chain():
    """Neural drive → EMG → activation → force → tendon → torque → motion, as boxes."""
    diagram = _Diagram((11, 2.6), (0, 7), (0, 1.45), fontsize=9.5, height=0.82)
    diagram.row(PHYSIOLOGY_CHAIN, 0.55)
    diagram.legend((("measured in this task", "data"), ("not measurable in vivo: modelled",
                                                        "model")))
    diagram.axis.set_title("Why a model: only the EMG is recorded; the muscles' forces, "
                           "which make the torque, cannot be measured in a living arm")
    return diagram.figure


def pipeline_diagram():
    """The model of the handout's Figure 1 as boxes and arrows, exercises highlighted."""
    diagram = _Diagram((11, 3.6), (0, 7), (0, 2.2))
    box, arrow, axis, width, height = (diagram.box, diagram.arrow, diagram.axis,
                                       diagram.width, diagram.height)
    xs = diagram.row(PIPELINE_STAGES, 0.6)
    # The geometry branch: angles → OpenSim → l̄ → into F_FL, and L into the torque.
    box(xs[2], 1.7, PIPELINE_INPUTS[0][0], PIPELINE_INPUTS[0][1])
    box(xs[3], 1.7, PIPELINE_INPUTS[1][0], PIPELINE_INPUTS[1][1])
    arrow((xs[2] + width / 2, 1.7), (xs[3] - width / 2, 1.7))
    arrow((xs[3], 1.7 - height / 2), (xs[3], 0.6 + height / 2))
    arrow((xs[2] + 0.2, 1.7 - height / 2), (xs[5] - 0.1, 0.6 + height / 2))
    diagram.legend((("data / preprocessing", "data"), ("your exercise", "exercise"),
                    ("done by the pipeline", "pipeline")))
    axis.set_title("The model: from EMG and joint angles to wrist torque and stiffness "
                   "(yellow boxes are the four functions you write)")
    return diagram.figure


def muscle_properties(dataset):
    """Muscle maximal forces (scatter per muscle) and optimal fibre vs tendon slack length."""
    figure, axes = new_figure(1, 2, width=11, height=3.8)
    names = dataset.muscles
    colours = [GROUP_COLOURS[muscle_group(name)] for name in names]
    left, right = axes[0]
    left.scatter(np.arange(len(names)), dataset.F0M, c=colours, s=22)
    left.set_xticks(np.arange(len(names)), names, rotation=90, fontsize=6)
    left.set_ylabel("maximal isometric force F0M (N)")
    left.set_title("Maximal forces: a few large wrist movers (FCU, ECRL...) dominate")
    _group_legend(left, ("flexor", "extensor", "intrinsic"), fontsize=8)
    right.scatter(dataset.l0M * 100, dataset.lsT * 100, s=8 + dataset.F0M / 5, c=colours,
                  alpha=0.8)
    right.set_xlabel("optimal fibre length l0M (cm)")
    right.set_ylabel("tendon slack length lsT (cm)")
    right.set_title("Forearm muscles have long tendons (marker size ∝ F0M)")
    return figure


def raw_and_envelope_emg(dataset, seconds=None):
    """Raw EMG of the flexor and extensor channels with their envelopes, one panel per group."""
    fs_hz = dataset.sampling_rate_hz
    time = dataset.time
    figure, axes = new_figure(2, 1, sharex=True, height=2.8)
    for axis, group, channels in ((axes[0, 0], "flexor", FLEXOR_CHANNELS),
                                  (axes[1, 0], "extensor", EXTENSOR_CHANNELS)):
        raw = dataset.emg_raw[:, channels]
        env = envelope(raw, fs_hz)
        axis.plot(time, raw - raw.mean(axis=0), color="0.75", lw=0.3)
        axis.plot(time, env, color=GROUP_COLOURS[group], lw=1)
        channel_list = ", ".join(str(c + 1) for c in channels)
        axis.set_ylabel("EMG (armband units)")
        axis.set_title(f"{group} channels {channel_list}: raw (grey) and envelope "
                       f"(rectified, 6 Hz low-pass) rise when the {group}s work")
    _time_axis(axes[1, 0])
    if seconds is not None:
        axes[1, 0].set_xlim(*seconds)
    return figure


def emg_envelopes(results):
    """The two normalised EMG envelopes of the task (fraction of MVC)."""
    figure, axes = new_figure()
    axis = axes[0, 0]
    for group, column in (("flexor", FLEXOR_GROUP), ("extensor", EXTENSOR_GROUP)):
        axis.plot(results.time, results.emg[:, column], color=GROUP_COLOURS[group],
                  label=f"{group} EMG")
    axis.set_ylabel("EMG envelope e (fraction of MVC)")
    axis.set_title("Normalised EMG of the two groups: each burst drives one direction of torque")
    axis.legend()
    _time_axis(axis)
    return figure


def activations(results):
    """EMG envelope (thin) and activation (thick) of each group: a lags e, falls slower."""
    figure, axes = new_figure(height=3.6)
    axis = axes[0, 0]
    for group, column in (("flexor", FLEXOR_GROUP), ("extensor", EXTENSOR_GROUP)):
        colour = GROUP_COLOURS[group]
        axis.plot(results.time, results.emg[:, column], color=colour, lw=0.8, alpha=0.5,
                  label=f"{group} EMG e")
        axis.plot(results.time, results.activation[:, column], color=colour, lw=2,
                  label=f"{group} activation a")
    axis.set_ylabel("e (fraction of MVC), a (–)")
    axis.set_title("Activation follows the EMG with a lag: fast to rise (τ_act), slow to "
                   "fall (τ_deact)")
    axis.legend(fontsize=8, ncol=2)
    _time_axis(axis)
    return figure


def _driven_columns(results):
    return [i for i, name in enumerate(results.muscles) if muscle_group(name) != "intrinsic"]


def normalised_length(results, muscle=LENGTH_MUSCLE):
    """l̄ of one muscle over the task (the original's EDCL figure), other muscles in grey."""
    figure, axes = new_figure(height=3.4)
    axis = axes[0, 0]
    column = results.muscle(muscle)
    axis.plot(results.time, results.l_norm[:, _driven_columns(results)], color="0.85", lw=0.6)
    axis.plot(results.time, results.l_norm[:, column],
              color=GROUP_COLOURS[muscle_group(muscle)], lw=2, label=muscle)
    axis.axhline(1.0, color="k", ls=":", lw=0.8)
    axis.set_ylabel(r"normalised fibre length $\bar l = l^M / l_0^M$")
    # The title names what is drawn, not what happens: notebook 02 asks that as a question.
    group = muscle_group(muscle)
    axis.set_title(f"{muscle} (a{'n' if group[0] in 'aeiou' else ''} {group}) over the task; "
                   f"grey: the other forearm muscles; dotted: optimal length")
    axis.legend()
    _time_axis(axis)
    return figure


def force_length_curves(force_length_factor, activations=(0.0, 0.5, 1.0), results=None,
                        muscle=LENGTH_MUSCLE):
    """F_FL(l̄) for a few activations; with results, where one muscle's l̄ sits during the task."""
    figure, axes = new_figure(1, 2 if results is not None else 1, width=11, height=3.6)
    axis = axes[0, 0]
    l_bar = np.linspace(0.3, 1.8, 301)
    for a, shade in zip(activations, np.linspace(0.75, 0.0, len(activations))):
        axis.plot(l_bar, np.asarray(force_length_factor(l_bar, np.full_like(l_bar, a))),
                  color=str(shade), label=f"a = {a:g}")
    axis.set_xlabel(r"normalised fibre length $\bar l$")
    axis.set_ylabel("force-length factor F_FL")
    axis.set_title(r"The optimum moves to longer $\bar l$ at low activation")
    axis.legend(fontsize=8)
    if results is not None:
        column = results.muscle(muscle)
        axis.plot(results.l_norm[:, column], results.force_length[:, column], ".",
                  ms=1, color=GROUP_COLOURS[muscle_group(muscle)], label=f"{muscle} in the task")
        axis.legend(fontsize=8)
        right = axes[0, 1]
        right.plot(results.time, results.force_length[:, column],
                   color=GROUP_COLOURS[muscle_group(muscle)])
        right.set_ylabel(f"F_FL of {muscle}")
        right.set_title(f"{muscle}: F_FL drops when the muscle is stretched past its optimum")
        _time_axis(right)
    return figure


def muscle_force(results, muscle=FORCE_MUSCLE):
    """F^M of one muscle (the original's EDM figure), with its activation and F_FL."""
    figure, axes = new_figure(2, 1, sharex=True, height=2.6)
    column = results.muscle(muscle)
    colour = GROUP_COLOURS[muscle_group(muscle)]
    top, bottom = axes[0, 0], axes[1, 0]
    top.plot(results.time, results.muscle_activation[:, column], color=colour, label="a")
    top.plot(results.time, results.force_length[:, column], color="0.4", label="F_FL")
    top.set_ylabel("a, F_FL (dimensionless)")
    top.set_title(f"{muscle}: the force is activation × force-length factor × F0M")
    top.legend(fontsize=8)
    bottom.plot(results.time, results.muscle_force[:, column], color=colour)
    bottom.set_ylabel(f"$F^M$ of {muscle} (N)")
    bottom.set_title(f"{muscle} pulls when its group is active, less where F_FL is low")
    _time_axis(bottom)
    return figure


def muscle_torques(results):
    """Per-muscle torques about flexion and deviation, coloured flexor/extensor."""
    figure, axes = new_figure(2, 1, sharex=True, height=3.0)
    panels = (
        (axes[0, 0], results.torque_flexion_muscles, "flexion",
         "About flexion (+): flexors push +, most extensors −; "
         "APL and EPB (extensor EMG) flex"),
        (axes[1, 0], results.torque_deviation_muscles, "deviation",
         "About deviation (+ ulnar): ulnar-side ECU, FCU push +, "
         "radial-side ECRL, APL, EPB, FCR −"),
    )
    for axis, torques, what, title in panels:
        for column in _driven_columns(results):
            group = muscle_group(results.muscles[column])
            axis.plot(results.time, torques[:, column], color=GROUP_COLOURS[group], lw=0.7)
        axis.axhline(0, color="k", lw=0.5)
        axis.set_ylabel(f"torque about {what} (N·m)")
        axis.set_title(title)
        _group_legend(axis, fontsize=8)
    _time_axis(axes[1, 0])
    return figure


def total_torques(results):
    """Total wrist torque about flexion and about deviation (sums over the 43 muscles)."""
    figure, axes = new_figure(height=3.6)
    axis = axes[0, 0]
    axis.plot(results.time, results.torque_flexion, color="k", label="flexion (+) / extension")
    axis.plot(results.time, results.torque_deviation, color="tab:green",
              label="ulnar deviation (+) / radial")
    axis.axhline(0, color="k", lw=0.5)
    axis.set_ylabel("wrist torque T (N·m)")
    axis.set_title("Net wrist torque: + where the flexors win, − where the extensors do; "
                   "the deviation torque is a by-product of the same forces")
    axis.legend(fontsize=8)
    _time_axis(axis)
    return figure


def stiffness(results, axis_name="flexion"):
    """The three stiffness estimates about one axis, side by side, each on its own scale."""
    figure, axes = new_figure(3, 1, sharex=True, height=2.3, width=10)
    fd = getattr(results, f"stiffness_{axis_name}_fd")
    analytic = getattr(results, f"stiffness_{axis_name}_analytic")
    short_range = getattr(results, f"stiffness_{axis_name}_short_range")
    top, middle, bottom = axes[:, 0]
    top.plot(results.time[1:], fd, color="0.4", lw=0.5)
    top.set_ylabel(r"N·m² per unit $\bar l$")
    limit = np.nanpercentile(np.abs(fd), 99)
    top.set_ylim(-1.1 * limit, 1.1 * limit)
    top.set_title(r"(a) original finite difference $\Delta F/\Delta\bar l$: spikes where "
                  r"$\bar l$ barely moves "
                  "(clipped at the 99th percentile), wrong units")
    middle.plot(results.time, analytic, color="tab:purple")
    middle.axhline(0, color="k", lw=0.5)
    middle.set_ylabel("N·m/rad")
    middle.set_title("(b) analytic Σ L²k − Σ F·dL/dθ at fixed a: below 0 only where the "
                     "geometric term outweighs the active one")
    bottom.plot(results.time, short_range, color="tab:orange")
    bottom.set_ylabel("N·m/rad")
    bottom.set_title("(c) short-range stiffness 23·F/l0M: follows the force, always ≥ 0")
    _time_axis(bottom)
    figure.suptitle(f"Wrist stiffness about {axis_name}: three estimates")
    return figure


def chain(results, muscle=FORCE_MUSCLE):
    """Summary: the whole chain for one muscle, e → a → l̄ → F_FL → F^M → T, one panel each."""
    column = results.muscle(muscle)
    group = muscle_group(muscle)
    colour = GROUP_COLOURS[group]
    group_column = FLEXOR_GROUP if group == "flexor" else EXTENSOR_GROUP
    rows = (
        (results.emg[:, group_column], f"e ({group} EMG)", "EMG envelope (fraction of MVC)"),
        (results.muscle_activation[:, column], "a", "activation a (–)"),
        (results.l_norm[:, column], r"$\bar l$", "normalised fibre length"),
        (results.force_length[:, column], "F_FL", "force-length factor"),
        (results.muscle_force[:, column], "$F^M$ (N)", r"muscle force $F_0^M\,a\,F_{FL}$"),
        (results.torque_flexion_muscles[:, column], "T (N·m)", r"torque about flexion $L\,F^M$"),
    )
    figure, axes = new_figure(len(rows), 1, sharex=True, height=1.35, width=9)
    for axis, (values, label, title) in zip(axes[:, 0], rows):
        axis.plot(results.time, values, color=colour)
        axis.set_ylabel(label)
        axis.set_title(title, fontsize=9, loc="left")
    _time_axis(axes[-1, 0])
    figure.suptitle(f"The whole chain for {muscle}: each stage shapes the torque it gives")
    return figure


def plot_team_torques(team, results_by_recording):
    """One figure per team: the torque about the cued axis of each recording (N·m vs s).

    ``results_by_recording`` maps a recording name (e.g. 'FlexExt_rec1') to (task, Results).
    """
    figure, axes = new_figure(1, 2, width=10.0, height=3.2)
    for axis, task, label in ((axes[0, 0], "flexion", "flexion (+) torque (N·m)"),
                              (axes[0, 1], "deviation",
                               "ulnar deviation (+) torque (N·m)")):
        shown = False
        for name, (recording_task, results) in results_by_recording.items():
            if recording_task != task:
                continue
            torque = results.torque_flexion if task == "flexion" else results.torque_deviation
            axis.plot(results.time, torque, label=name, linewidth=1)
            shown = True
        axis.set_xlabel("time (s)")
        axis.set_ylabel(label)
        axis.set_title(f"team {team}: {task} trials" if shown else f"team {team}: no {task} trial")
        if shown:
            axis.legend(fontsize=8)
    return figure


def plot_angle_conventions(results_by_convention):
    """The flexion torque of one recording under each angle convention (N·m vs s)."""
    figure, axes = new_figure(height=3.4)
    axis = axes[0, 0]
    for convention, results in results_by_convention.items():
        axis.plot(results.time, results.torque_flexion, label=f"--angle {convention}", lw=1)
    axis.axhline(0, color="k", lw=0.5)
    axis.set_xlabel("time (s)")
    axis.set_ylabel("flexion (+) torque (N·m)")
    axis.set_title("Same EMG, three assumed angles: the torque depends on an angle nobody measured")
    axis.legend(fontsize=8)
    return figure
