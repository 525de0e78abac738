r"""What the torque is sensitive to: one parameter at a time, with the student's functions.

Six parameters, each moved over a stated range while the others keep the handout's values
(:data:`PARAMETERS`); for each end of its range, the change in the peak flexion torque and
the pointwise RMS change of the whole flexion torque, in N·m, against the handout's run:

* τ_act, τ_deact (activation dynamics), the force-length width (0.45) and the optimum's shift
  with activation (0.15): the transformations of :mod:`.explorers`
  (:func:`~.explorers.scaled_time_step_increment`, :func:`~.explorers.shifted_force_length`),
  exact for the handout's equations, applied to **the model's own exercise functions**;
* an electromechanical delay d (0-100 ms, this study's range: a few times the "tens of ms"
  that EMG-driven models use, Lloyd & Besier 2003): the EMG envelopes shifted d later (the
  first value held), u(t) = e(t − d);
* the EMG-to-excitation shape factor A of Lloyd & Besier (2003), from 0 (linear, the
  workshop's) to −3: u = (e^{A·e} − 1)/(e^{A} − 1), computed by the student's optional
  exercise ``excitation_from_emg``; while it is not implemented this row is skipped, saying so.
  Lloyd & Besier apply A after their activation dynamics (to the neural activation their
  recursive filter makes of the EMG); here it shapes the excitation before the handout's
  activation dynamics, so that section 1.2's exercise stays the handout's. The orders differ:
  that activation dynamics is non-linear (τ depends on a).

Everything runs through the chain, :func:`workshop_lib.model.simulate` (``emg=`` for the
delayed or curved excitation). :class:`DelayShapeExplorer` puts the delay and A on sliders.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import WorkshopError
from ..model.chain import dataset_geometry, simulate
from ..model.functions import call_exercise
from .explorers import (
    FL_OPTIMUM_SHIFT,
    FL_WIDTH,
    TAU_ACTIVATION_S,
    TAU_DEACTIVATION_S,
    TAU_SHAPE_GAIN,
    _Explorer,
    _ModelRuns,
    _slider,
    scaled_time_step_increment,
    shifted_force_length,
)
from .notebook import guard
from .plots import GROUP_COLOURS, new_figure


@dataclass(frozen=True)
class Parameter:
    name: str
    label: str
    unit: str
    handout: float
    low: float
    high: float


#: The study's parameters: handout value and the range each is varied over (stated ranges:
#: τ's halved and doubled, the width ±0.1, the shift 0 to twice its value, a delay of 0 to
#: 100 ms (this study's choice, not a measured range), A over Lloyd & Besier's −3 to 0).
PARAMETERS = (
    Parameter("tau_act", "τ_act", "s", TAU_ACTIVATION_S, 0.005, 0.020),
    Parameter("tau_deact", "τ_deact", "s", TAU_DEACTIVATION_S, 0.020, 0.080),
    Parameter("width", "force-length width", "", FL_WIDTH, 0.35, 0.55),
    Parameter("shift", "optimum shift with a", "", FL_OPTIMUM_SHIFT, 0.0, 0.30),
    Parameter("delay", "electromechanical delay", "s", 0.0, 0.0, 0.100),
    Parameter("A", "EMG shape factor A", "", 0.0, 0.0, -3.0),
)
HANDOUT = {parameter.name: parameter.handout for parameter in PARAMETERS}


def delayed(emg, delay_s, time):
    """The envelopes ``delay_s`` later, u(t) = e(t − d), the first value held; (N, 2)."""
    steps = int(round(delay_s / float(np.median(np.diff(time)))))
    if steps <= 0:
        return emg
    return np.concatenate([np.repeat(emg[:1], steps, axis=0), emg[:-steps]])[: emg.shape[0]]


def excitation(model, emg, A):
    """u from the student's ``excitation_from_emg`` (e itself at A = 0, without calling it)."""
    if A == 0:
        return emg
    function = model.excitation_from_emg
    if function is None:
        raise WorkshopError("excitation_from_emg is not in workshop_lib/exercises.py (the "
                            "optional exercise of notebook 08)")
    return call_exercise("excitation_from_emg", function, emg, float(A),
                         expected_shape=emg.shape)


def optional_ready(model):
    """(True, "") when the student's excitation_from_emg runs, else (False, why)."""
    try:
        excitation(model, np.array([[0.2, 0.5]]), -1.0)
    except WorkshopError as error:
        return False, str(error)
    return True, ""


class SensitivityRuns:
    """The chain with the study's parameters; what no parameter changes is computed once."""

    def __init__(self, dataset, model):
        self.dataset, self.model = dataset, model
        self.emg = dataset_geometry(dataset)["emg"]

    def excitation(self, delay=0.0, A=0.0):
        """(N, 2) excitation for a delay (s) and shape factor A."""
        return excitation(self.model, delayed(self.emg, delay, self.dataset.time), A)

    def results(self, **values):
        """The chain up to the torques (Results) with the handout's values but those given."""
        v = dict(HANDOUT, **values)
        functions = self.model.replaced(
            activation_increment=scaled_time_step_increment(
                self.model.activation_increment, v["tau_act"], v["tau_deact"], TAU_SHAPE_GAIN),
            force_length_factor=shifted_force_length(self.model.force_length_factor,
                                                     v["width"], v["shift"]))
        return simulate(self.dataset, functions, "torque",
                        emg=self.excitation(v["delay"], v["A"]))

    def flexion_torque(self, **values):
        """Flexion torque (N·m, (N,)) with the handout's values but those given."""
        return self.results(**values).torque_flexion


@dataclass
class Sensitivity:
    """Per parameter and range end: Δ peak flexion torque and RMS change (N·m)."""

    rows: list            # (Parameter, end value, Δ peak, RMS change)
    baseline_peak: float
    skipped: list         # (Parameter, why)
    #: What :meth:`catch_up` needs to compute a skipped parameter later (None: never).
    runs: SensitivityRuns | None = field(default=None, repr=False, compare=False)
    baseline: np.ndarray | None = field(default=None, repr=False, compare=False)

    def catch_up(self):
        """Compute the rows of the parameters skipped because the optional exercise was not
        ready, if it is now: the notebook says its check is enough, so the text and the
        figure made after it must not keep saying "skipped" from an earlier run."""
        if not self.skipped or self.runs is None or not optional_ready(self.runs.model)[0]:
            return self
        for parameter, _ in self.skipped:
            self.rows.extend(_rows(self.runs, self.baseline, parameter))
        self.skipped = []
        return self


def _rows(runs, baseline, parameter):
    rows = []
    for value in (parameter.low, parameter.high):
        with guard():
            torque = runs.flexion_torque(**{parameter.name: value})
        rows.append((parameter, value, float(torque.max() - baseline.max()),
                     float(np.sqrt(np.mean((torque - baseline) ** 2)))))
    return rows


def sensitivity_study(dataset, model, parameters=PARAMETERS):
    """Run every parameter at both ends of its range, one at a time (see the module)."""
    runs = SensitivityRuns(dataset, model)
    with guard():
        baseline = runs.flexion_torque()
    ready, why = optional_ready(model)
    rows, skipped = [], []
    for parameter in parameters:
        if parameter.name == "A" and not ready:
            skipped.append((parameter, why))
            continue
        rows.extend(_rows(runs, baseline, parameter))
    return Sensitivity(rows, float(baseline.max()), skipped, runs, baseline)


def _value_text(parameter, value):
    if parameter.unit == "s":
        return f"{value * 1000:g} ms"
    return f"{value:g}"


def sensitivity_text(study):
    """The study as aligned plain text (the notebook's checked cell)."""
    study.catch_up()
    lines = [f"peak flexion torque at the handout's values: {study.baseline_peak:.2f} N·m",
             f"{'parameter':26s} {'value':>8s} {'Δ peak':>8s} {'RMS change':>11s}  (N·m)"]
    for parameter, value, peak, rms in study.rows:
        lines.append(f"{parameter.label:26s} {_value_text(parameter, value):>8s} "
                     f"{peak:+8.2f} {rms:11.2f}")
    for parameter, why in study.skipped:
        lines.append(f"{parameter.label}: skipped ({why})")
    return "\n".join(lines)


def tornado_figure(study):
    """Two tornado panels: Δ peak flexion torque and pointwise RMS change, per parameter."""
    study.catch_up()
    names = []
    for parameter, *_ in study.rows:
        if parameter not in names:
            names.append(parameter)
    # Largest effect on top.
    names.sort(key=lambda p: max(abs(r[2]) + r[3] for r in study.rows if r[0] is p))
    figure, axes = new_figure(1, 2, width=11, height=0.45 * len(names) + 1.6)
    for axis, column, title in ((axes[0, 0], 2, "change in peak flexion torque (N·m)"),
                                (axes[0, 1], 3, "pointwise RMS change of the torque (N·m)")):
        for y, parameter in enumerate(names):
            ends = [r for r in study.rows if r[0] is parameter]
            # The two ends side by side (low below, high above), each with its own label:
            # drawn on one row, two ends on the same side hid each other's bar and label.
            for (_, value, *metrics), colour, offset in zip(ends, ("tab:blue", "tab:orange"),
                                                            (-0.19, 0.19)):
                width = metrics[column - 2]
                axis.barh(y + offset, width, color=colour, height=0.36, alpha=0.9)
                text = _value_text(parameter, value)
                axis.text(width, y + offset, f" {text} " if width >= 0 else f"{text} ",
                          va="center", fontsize=8, ha="left" if width >= 0 else "right")
        axis.axvline(0, color="k", lw=0.8)
        axis.set_yticks(range(len(names)), [p.label for p in names])
        axis.set_xlabel(title)
        axis.margins(x=0.25)
    axes[0, 0].set_title("Which assumption moves the peak most? (blue: low end, orange: "
                         "high end)", fontsize=9)
    axes[0, 1].set_title("... and the whole torque curve", fontsize=9)
    skipped = ", ".join(p.label for p, _ in study.skipped)
    if skipped:
        figure.suptitle(f"skipped: {skipped} (the optional exercise is not implemented)",
                        fontsize=8)
    return figure


class DelayShapeExplorer(_Explorer):
    """Sliders for the electromechanical delay and the shape factor A; shows u and the torque."""

    defaults = {"delay_ms": 0.0, "A": 0.0}

    def __init__(self, dataset, model):
        self.muscles = _ModelRuns(dataset, model)
        self.runs = SensitivityRuns(dataset, model)
        with guard():
            reference = self.runs.flexion_torque()
        self.torque_note = ""
        self.shape_ready, self.shape_note = optional_ready(model)
        super().__init__()
        if not self.shape_ready:
            self.sliders["A"].disabled = True
            self.status.value = (f"A is fixed at 0 until the optional exercise works: "
                                 f"{self.shape_note}")
        self._build_figure(reference)
        self._prepare_canvas(self.excitation_lines + [self.torque_line])
        self.update(**self.values())

    def _make_sliders(self):
        return {"delay_ms": _slider("delay (ms)", 0.0, 0.0, 100.0, 5.0, ".0f"),
                "A": _slider("shape factor A", 0.0, -3.0, 0.0, 0.1, ".1f")}

    def _build_figure(self, reference):
        time = self.runs.dataset.time
        self.figure, axes = new_figure(2, 1, sharex=True, height=2.6)
        top, bottom = axes[:, 0]
        self.excitation_lines = []
        for group, column in (("flexor", 0), ("extensor", 1)):
            colour = GROUP_COLOURS[group]
            top.plot(time, self.runs.emg[:, column], color=colour, lw=0.7, alpha=0.45,
                     label=f"{group} EMG e")
            line, = top.plot(time, self.runs.emg[:, column], color=colour, lw=1.6,
                             label=f"{group} excitation u")
            self.excitation_lines.append(line)
        top.set_ylabel("e (fraction of MVC), u (–)")
        top.set_title("Excitation: a delay shifts it later, A < 0 lifts its small values")
        top.legend(fontsize=7, ncol=2, loc="upper right")
        self._torque_panel(bottom, reference, "handout (no delay, A = 0)",
                           "Flexion torque: what a delay and a curved EMG map change")

    def compute(self, delay_ms, A):
        """(excitation (N, 2), flexion torque (N,)) for the slider values."""
        A = A if self.shape_ready else 0.0
        with guard():
            u = self.runs.excitation(delay_ms / 1000.0, A)
            torque = self.runs.flexion_torque(delay=delay_ms / 1000.0, A=A)
        return u, torque

    def update(self, delay_ms, A):
        """Recompute for the slider values, update the lines in place and re-render."""
        u, torque = self.compute(delay_ms, A)
        for column, line in enumerate(self.excitation_lines):
            line.set_ydata(u[:, column])
        self._show_torque(torque)
        self.render()
        return u, torque


def delay_shape_explorer(dataset, model):
    """Build and return the delay and shape-factor explorer (display it as a cell's last line)."""
    return DelayShapeExplorer(dataset, model)
