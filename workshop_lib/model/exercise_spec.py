"""One declaration per exercise: :class:`ExerciseSpec`, and :data:`SPECS`, the workshop's
exercises in the order of its sections.

Everything else that names an exercise is derived from a spec: the model's
:data:`~workshop_lib.model.functions.EXERCISE_NAMES`, ``EXERCISE_SECTIONS`` and
``OPTIONAL_EXERCISES``; the checks' parameter names, symbols, units, hints and hand-made
cases (:mod:`workshop_lib.checks.cases`); which full-dataset check and which diagnosis run
(:mod:`workshop_lib.checks.exercise_checks`); the points and the gradebook's columns
(:func:`workshop_lib.checks.outcome.visible_checks`); the hidden checks
(``tests/hidden/hidden_checks.py`` registers one builder per spec's name) and the
release's stub and leak checks; the message each student stub raises
(:mod:`workshop_lib.delivery.stubs` writes the stubs from the solutions' source); and
the expected-output figure after each graded check (:mod:`workshop_lib.teaching.expected`).

The spec lives here, below the checks, because the model needs the names and sections; the
checks' functions it names (full-dataset check, diagnosis) are named by their function's
name in their module, and ``tests/test_exercise_spec.py`` resolves every one of them; the
instructor-only hidden checks register their builders under the exercise's name.

The hand-made cases are visible: students may read them; unseen inputs live in the hidden
checks (``tests/hidden/``, instructors only).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from .handout import (
    FL_OPTIMUM_SHIFT,
    FL_WIDTH,
    TAU_ACTIVATION_S,
    TAU_DEACTIVATION_S,
    TAU_SHAPE_OFFSET,
    TAU_SHAPE_SLOPE,
    g,
)


class Quantity(NamedTuple):
    """A quantity as messages write it: its symbol and unit (``""`` when dimensionless)."""

    symbol: str
    unit: str = ""

    @property
    def unit_suffix(self) -> str:
        """The unit as it follows a number in a message: ``" s"``, or ``""``."""
        return f" {self.unit}" if self.unit else ""


class Parameter(NamedTuple):
    """A parameter of an exercise function: its Python name, its symbol and its unit."""

    name: str
    symbol: str
    unit: str = ""

    @property
    def quantity(self) -> Quantity:
        return Quantity(self.symbol, self.unit)


@dataclass(frozen=True)
class HandCase:
    """A hand-made case: its id, its arguments and what it shows (for the report).

    ``expected`` is given only for an optional exercise, which is not graded and whose
    reference the student release does not carry (the graded ones take theirs from the
    solution, :mod:`workshop_lib.checks.reference`).
    """

    case_id: str
    args: tuple
    description: str
    expected: Any = None


#: How an expected-output figure reduces the reference's arrays to its curves: one curve per
#: EMG group (N x 2 arrays), the column of the muscle the notebooks follow (N x 43), or each
#: array summed over the 43 muscles (a net torque).
FIGURE_CURVES = ("groups", "muscle", "sum")


class ExpectedFigure(NamedTuple):
    """What a graded exercise's expected-output figure shows after its check
    (:mod:`workshop_lib.teaching.expected` draws it from the checks' reference).

    ``title`` follows "Expected (NAME right): " and ``ylabel`` is the y axis' label; in both,
    ``{muscle}`` stands for the muscle the notebooks follow (teaching's choice). ``arrays``
    are the reference intermediates drawn (names of
    :mod:`workshop_lib.checks.reference`: ``activation``, ``l_norm``, ...), ``curves`` one of
    :data:`FIGURE_CURVES`, and ``labels`` the legend's entry of each array (``"sum"`` only:
    the groups' legend and the one muscle's curve need none).
    """

    title: str
    ylabel: str
    arrays: tuple[str, ...]
    curves: str
    labels: tuple[str, ...] = ()


#: Points of each visible check of a graded exercise, by kind (the gradebook's columns).
VISIBLE_POINTS = {"hand_cases": 2.0, "full_dataset": 2.0, "inputs_unchanged": 1.0}
#: An optional exercise's checks: hand-made cases only, and 0 points (not graded).
OPTIONAL_POINTS = {"hand_cases": 0.0, "full_dataset": 0.0}


@dataclass(frozen=True)
class ExerciseSpec:
    """Everything the workbook knows about one exercise function.

    Attributes
    ----------
    name : str
        The function's name in ``workshop_lib/exercises.py`` and ``solutions/exercises.py``.
    section : str
        The handout's section (``"1.2"``; ``"8, optional"``).
    topic : str
        What the section is about, as the stub's message names it after the section
        (``"activation dynamics"``); for an optional exercise, where it is done
        (``"notebook 08"``). See :attr:`where`.
    parameters : tuple of Parameter
        The function's parameters in order: Python name, symbol and unit in messages.
    output : Quantity
        The returned value's symbol and unit.
    hint : str
        The general hint that follows from the equation (a failed comparison's hint).
    hand_cases : tuple of HandCase
        The visible hand-made cases.
    diagnosis : str
        Name of the function of :mod:`workshop_lib.checks.diagnoses` that names typical
        mistakes from the outputs on the hand-made cases.
    full_dataset_check : str or None
        Name of the function of :mod:`workshop_lib.checks.full_dataset` that checks it on
        every sample of the dataset; None for an optional exercise (hand-made cases only).
    expected_figure : ExpectedFigure or None
        What the figure after its check shows (graded exercises); None for an optional one.
    points : dict
        Points of each visible check, by kind (:data:`VISIBLE_POINTS`).
    optional : bool
        Not graded: no gradebook column, no hidden check, hand-made cases only.
    """

    name: str
    section: str
    topic: str
    parameters: tuple[Parameter, ...]
    output: Quantity
    hint: str
    hand_cases: tuple[HandCase, ...]
    diagnosis: str
    full_dataset_check: str | None
    expected_figure: ExpectedFigure | None
    points: dict[str, float] = field(default_factory=lambda: dict(VISIBLE_POINTS))
    optional: bool = False

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(parameter.name for parameter in self.parameters)

    @property
    def where(self) -> str:
        """Where the exercise is, as its stub's message says: ``"section 1.2, activation
        dynamics"``, or ``"optional, notebook 08"``."""
        return f"optional, {self.topic}" if self.optional else \
            f"section {self.section}, {self.topic}"

    @property
    def kinds(self) -> tuple[str, ...]:
        """The kinds of its visible checks, in the gradebook's order."""
        return tuple(self.points)


def _cases(*rows: tuple) -> tuple[HandCase, ...]:
    """Hand cases from rows of (case id, description, arguments[, expected])."""
    return tuple(HandCase(case_id, tuple(args), description, *expected)
                 for case_id, description, args, *expected in rows)


#: The force-length curve's lengths and a grid of lengths x activations (hand-made cases).
L_CURVE = np.round(np.linspace(0.4, 1.9, 301), 6)
L_GRID, A_GRID = np.meshgrid([0.5, 0.8, 1.0, 1.2, 1.5, 2.0], [0.0, 0.5, 1.0], indexing="ij")
#: The optional exercise's EMG from 0 to 1.
E_CURVE = np.round(np.linspace(0.0, 1.0, 11), 12)

_SHAPE = f"({g(TAU_SHAPE_OFFSET)} + {g(TAU_SHAPE_SLOPE)}a)"

ACTIVATION_INCREMENT = ExerciseSpec(
    name="activation_increment",
    section="1.2",
    topic="activation dynamics",
    parameters=(Parameter("emg", "emg"), Parameter("a", "a"), Parameter("dt", "dt", "s")),
    output=Quantity("da"),
    hint=(f"Δa = (e − a)/τ·Δt with τ = {g(TAU_ACTIVATION_S)}·{_SHAPE} s when e > a, "
          f"else τ = {g(TAU_DEACTIVATION_S)}/{_SHAPE} s; choose per element with np.where"),
    hand_cases=_cases(
        ("rising", "EMG above the active state", (0.8, 0.2, 0.001)),
        ("falling", "EMG below the active state", (0.1, 0.6, 0.001)),
        ("equal", "EMG equal to the active state", (0.3, 0.3, 0.001)),
        ("rising_dt2", "EMG above, twice the time step", (0.8, 0.2, 0.002)),
        ("groups", "the two groups, one rising and one falling",
         (np.array([0.5, 0.05]), np.array([0.2, 0.3]), 0.001)),
        ("rising_grid", "EMG 1, several active states",
         (np.ones(4), np.array([0.2, 0.0, 0.5, 0.9]), 0.001)),
        ("falling_grid", "EMG 0, several active states",
         (np.zeros(4), np.array([0.2, 0.5, 0.9, 1.0]), 0.001)),
        ("samples", "3 samples x 2 groups with a column of time steps, as the pipeline calls it",
         (np.array([[0.5, 0.1], [0.2, 0.4], [0.9, 0.9]]),
          np.array([[0.1, 0.3], [0.3, 0.2], [0.5, 0.95]]),
          np.array([[0.001], [0.001], [0.002]]))),
    ),
    diagnosis="_diagnose_activation",
    full_dataset_check="activation_on_dataset",
    expected_figure=ExpectedFigure("activation a of the two EMG groups", "active state a (–)",
                                   ("activation",), "groups"),
)

NORMALIZED_FIBRE_LENGTH = ExerciseSpec(
    name="normalized_fibre_length",
    section="2",
    topic="normalised fibre length",
    parameters=(Parameter("lMT", "lMT", "m"), Parameter("lsT", "lsT", "m"),
                Parameter("l0M", "l0M", "m")),
    output=Quantity("l̄"),
    hint=("rigid tendon: the fibre takes lMT minus the tendon slack length, divided by the "
          "optimal fibre length l0M"),
    hand_cases=_cases(
        ("optimal", "a muscle at its optimal length", (0.31, 0.23, 0.08)),
        ("long", "a stretched muscle", (0.35, 0.23, 0.08)),
        ("lMT_up", "lMT 2 cm longer", (0.33, 0.23, 0.08)),
        ("lsT_up", "a tendon 2 cm longer", (0.31, 0.25, 0.08)),
        ("l0M_up", "fibres twice as long", (0.31, 0.23, 0.16)),
        ("muscles", "three muscles", (np.array([0.31, 0.20, 0.28]),
                                      np.array([0.23, 0.12, 0.25]),
                                      np.array([0.08, 0.06, 0.03]))),
        ("samples", "4 samples x 3 muscles, per-muscle lsT and l0M (as N x 43 with 43)",
         (np.array([[0.31, 0.20, 0.28], [0.32, 0.19, 0.279], [0.30, 0.21, 0.281],
                    [0.305, 0.205, 0.282]]),
          np.array([0.23, 0.12, 0.25]), np.array([0.08, 0.06, 0.03]))),
    ),
    diagnosis="_diagnose_fibre_length",
    full_dataset_check="fibre_length_on_dataset",
    expected_figure=ExpectedFigure("normalised fibre length of {muscle}",
                                   r"$\bar l$ of {muscle} (–)", ("l_norm",), "muscle"),
)

FORCE_LENGTH_FACTOR = ExerciseSpec(
    name="force_length_factor",
    section="3",
    topic="force-length factor",
    parameters=(Parameter("l_norm", "l̄"), Parameter("a", "a")),
    output=Quantity("F_FL"),
    hint=(f"F_FL = exp(−((l̄ − l0(a))/{g(FL_WIDTH)})²) with l0(a) = 1 + "
          f"{g(FL_OPTIMUM_SHIFT)}·(1 − a)"),
    hand_cases=_cases(
        ("peak_a1", "optimum at full activation", (1.0, 1.0)),
        ("peak_a0", "optimum at zero activation", (1.15, 0.0)),
        ("long_a0", "a long muscle at zero activation", (1.5, 0.0)),
        ("grid", "l̄ from 0.5 to 2 x a in {0, 0.5, 1}", (L_GRID, A_GRID)),
        ("curve_a0", "the curve at a = 0", (L_CURVE, np.zeros_like(L_CURVE))),
        ("curve_a1", "the curve at a = 1", (L_CURVE, np.ones_like(L_CURVE))),
    ),
    diagnosis="_diagnose_force_length",
    full_dataset_check="force_length_on_dataset",
    expected_figure=ExpectedFigure("force-length factor of {muscle} over the task",
                                   r"$F_{FL}$ of {muscle} (–)", ("force_length",), "muscle"),
)

MUSCLE_TORQUES = ExerciseSpec(
    name="muscle_torques",
    section="5",
    topic="joint torque",
    parameters=(Parameter("L", "L", "m"), Parameter("F_M", "F^M", "N")),
    output=Quantity("T", "N·m"),
    hint="one torque per muscle, T = L·F^M elementwise (N·m); the pipeline sums them",
    hand_cases=_cases(
        ("flexor", "a flexion moment arm", (0.02, 75.0)),
        ("extensor", "an extension (negative) moment arm", (-0.025, 40.0)),
        ("zero_arm", "a muscle that does not cross the axis", (0.0, 80.0)),
        ("muscles", "three muscles", (np.array([0.012, -0.008, 0.0]),
                                      np.array([120.0, 60.0, 30.0]))),
        ("samples", "4 samples x 3 muscles",
         (np.array([[0.012, -0.008, 0.0], [0.011, -0.009, 0.001], [0.010, -0.010, 0.002],
                    [0.009, -0.011, 0.003]]),
          np.array([[120.0, 60.0, 30.0], [110.0, 70.0, 30.0], [100.0, 80.0, 35.0],
                    [90.0, 85.0, 40.0]]))),
    ),
    diagnosis="_diagnose_torques",
    full_dataset_check="torques_on_dataset",
    expected_figure=ExpectedFigure("net wrist torques (sum over the 43 muscles)",
                                   "torque (N·m)", ("torque_flexion", "torque_deviation"),
                                   "sum", ("flexion (+)\n/ extension (−)",
                                           "ulnar (+)\n/ radial (−)")),
)

#: The optional exercise (notebook 08): not graded, so its cases carry their expected values
#: (the student release has no solutions/ and its baked reference holds the graded ones only).
EXCITATION_FROM_EMG = ExerciseSpec(
    name="excitation_from_emg",
    section="8, optional",
    topic="notebook 08",
    parameters=(Parameter("emg", "e"), Parameter("A", "A")),
    output=Quantity("u"),
    hint=("u = (e^(A·e) − 1)/(e^A − 1) with np.exp (or np.expm1), and u = e at A = 0, where "
          "the formula is 0/0"),
    hand_cases=_cases(
        ("linear", "A = 0: the workshop's linear map", (0.3, 0.0), 0.3),
        ("half", "half the EMG, A = −1", (0.5, -1.0), 0.6224593312018546),
        ("strong", "low EMG, the strongest curvature A = −3", (0.2, -3.0),
         0.47482869248157733),
        ("mild", "high EMG, A = −0.5", (0.8, -0.5), 0.8378796521314269),
        ("groups", "2 samples x 2 groups, A = −1.5",
         (np.array([[0.1, 0.4], [0.7, 0.05]]), -1.5),
         np.array([[0.17929904911941946, 0.5807772946780612],
                   [0.8367711263099703, 0.09300980674607286]])),
        ("curve", "e from 0 to 1, A = −2", (E_CURVE, -2.0),
         np.array([0.0, 0.20964108215325952, 0.38128068322068076, 0.521807303060615,
                   0.6368607683496674, 0.7310585786300049, 0.8081812227791225,
                   0.8713239033026946, 0.9230207576791214, 0.9653465621944959, 1.0])),
        ("curve_linear", "e from 0 to 1, A = 0", (E_CURVE, 0.0), E_CURVE),
    ),
    diagnosis="_diagnose_excitation",
    full_dataset_check=None,
    expected_figure=None,
    points=dict(OPTIONAL_POINTS),
    optional=True,
)

#: Every exercise, in the order of the workshop's sections (the graded ones first).
SPECS: tuple[ExerciseSpec, ...] = (ACTIVATION_INCREMENT, NORMALIZED_FIBRE_LENGTH,
                                   FORCE_LENGTH_FACTOR, MUSCLE_TORQUES, EXCITATION_FROM_EMG)
#: The graded exercises (gradebook columns, hidden checks, ``check("all")``).
GRADED_SPECS: tuple[ExerciseSpec, ...] = tuple(spec for spec in SPECS if not spec.optional)
#: Each spec by its function's name.
SPEC: dict[str, ExerciseSpec] = {spec.name: spec for spec in SPECS}
