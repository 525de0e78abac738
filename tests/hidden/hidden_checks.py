"""Hidden checks of the four exercise functions (instructor only: left out of the release).

Loaded by workshop_lib.grading.hidden from this file's path; the name does not start with
``test_``, so pytest never collects or imports it. Each check is a list of input cases drawn
*for one submission in one grading run*: the grader gives :func:`build_hidden_checks` a
random generator seeded from the run's secret seed and the submission's identity, computes
the expected outputs on the same draws with solutions/, and compares the submission's
outputs in the grader process. So no input is the same for two students or two runs: one
that leaks (printed, timed, read from the page cache) tells nobody anything. The feedback
shows only each check's name, pass/fail and points.

What is drawn: every array, every scalar case and every number of rows, in the
physiological ranges of the workshop's subject: e, a in [0, 1]; dt 0.5-2 ms;
lMT = lsT + l0M * (0.5-1.6); lsT 2-25 cm; l0M 2-12 cm; l̄ 0.5-1.6 (and far from 1);
moment arms +/- 3 cm; forces 0-1500 N. Arrays are stratified (:meth:`Draw.uniform`). A
scalar case tests one regime (activation rising or falling, a fibre near its optimum, a long
fibre at rest...) and is drawn inside it, away from the thresholds a typical mistake has
(l̄ = 1.4, 1.5; a = 0.5): so a submission passes or fails it whatever the draw
(``tests/test_hidden_draws.py`` tries the planted mistakes of tests/mistakes on many
seeds). What is fixed (and public: the notebooks' hints name these edge cases): a = 0,
a = 1, e = 0, e = 1, e == a, broadcasting of a row against a matrix, and the full dataset.

Every exercise's builder is registered in :data:`BUILDERS` with :func:`builds`, under the
exercise's name: the grader takes them from there, never by looking a name up.
"""

import numpy as np

from workshop_lib.model.exercise_spec import SPECS

#: Muscles per row, as in the workshop's N x 43 arrays.
N_MUSCLES = 43
#: A last axis this long is stratified row by row (see :meth:`Draw.uniform`).
STRATIFIED_ROW = 8
#: Every exercise's hidden-check builder, by the exercise's name (see :func:`builds`).
BUILDERS = {}


def builds(exercise):
    """Register the decorated function as ``exercise``'s hidden-check builder."""
    def register(builder):
        if exercise in BUILDERS:
            raise ValueError(f"two hidden-check builders for {exercise}")
        BUILDERS[exercise] = builder
        return builder
    return register


def check(check_id, function, points, kind, cases, fixed=False):
    """One hidden check: ``kind`` is 'values', 'no-mutation' or 'trajectory'; ``fixed``: its
    cases are the same in every draw (the public dataset), so the grader computes their
    expected values once per run."""
    return {"check_id": check_id, "function": function, "points": points, "kind": kind,
            "cases": cases, "fixed": fixed}


class Draw:
    """The random inputs of one submission's hidden checks, from one generator."""

    def __init__(self, rng):
        self.rng = rng

    def uniform(self, low, high, shape=None):
        """Floats in [low, high) of ``shape`` (a float when None), stratified: each row of
        muscles (a last axis of at least :data:`STRATIFIED_ROW` elements), else the whole
        array, has one element in each n-th of the range (in random places), so every part
        of the range wider than that is tested by every draw, and a mistake made only there
        fails the same cases whatever the seed."""
        if shape is None:
            return float(self.rng.uniform(low, high))
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        row = shape[-1] if shape and shape[-1] >= STRATIFIED_ROW else int(np.prod(shape))
        rows = int(np.prod(shape)) // row if row else 0
        order = self.rng.permuted(np.tile(np.arange(row), (rows, 1)), axis=1)
        strata = (order + self.rng.random((rows, row))) / row
        return (low + (high - low) * strata).reshape(shape)

    def rows(self, low, high):
        """A number of rows in [low, high]."""
        return int(self.rng.integers(low, high + 1))


def build_hidden_checks(dataset, reference, rng):
    """Every hidden check of the graded exercises, in gradebook order, drawn with ``rng``.

    Parameters
    ----------
    dataset : Dataset
        The full dataset the grader uses.
    reference : dict
        Reference intermediates of the solution on that dataset: ``emg`` (N x 2),
        ``muscle_activation``, ``l_norm``, ``muscle_force``, ``L_flex``, ``L_dev`` (N x 43).
    rng : numpy.random.Generator
        This submission's generator in this run (the grader seeds it).

    Returns
    -------
    list of dict
        As made by :func:`check`; ``cases`` are tuples of positional arguments. The check ids,
        functions, points and numbers of cases never depend on the draws.
    """
    draw = Draw(rng)
    checks = []
    for spec in SPECS:
        if not spec.optional:
            checks += BUILDERS[spec.name](draw, dataset, reference)
    return checks


@builds("activation_increment")
def activation_increment_checks(draw, dataset, reference):
    """activation_increment(emg, a, dt)."""
    name = "activation_increment"
    u = draw.uniform
    checks = []
    dt = np.diff(dataset.time)
    checks.append(check(f"hidden.{name}.full_dataset", name, 2, "values",
                        [(reference["emg"][:-1], reference["activation"][:-1], dt[:, None])],
                        fixed=True))
    checks.append(check(f"hidden.{name}.trajectory", name, 2, "trajectory",
                        [(reference["emg"], dt)], fixed=True))
    n, m, k = draw.rows(40, 90), draw.rows(300, 700), draw.rows(20, 45)
    checks.append(check(f"hidden.{name}.random", name, 2, "values", [
        (u(0, 1, (n, 2)), u(0, 1, (n, 2)), u(0.0005, 0.002)),
        (u(0, 1, m), u(0, 1, m), u(0.0005, 0.002)),
        (u(0, 1, (k, 2)), u(0, 1, (k, 2)), u(0.0005, 0.002, (k, 1))),
    ]))
    n = draw.rows(15, 30)
    equal = u(0, 1, (n, 2))
    checks.append(check(f"hidden.{name}.boundaries", name, 1, "values", [
        (equal, equal.copy(), u(0.0005, 0.002)),                    # e == a: no change
        (u(0, 1, (n, 2)), np.zeros((n, 2)), u(0.0005, 0.002)),      # a = 0
        (u(0, 1, (n, 2)), np.ones((n, 2)), u(0.0005, 0.002)),       # a = 1
        (np.zeros((n, 2)), u(0, 1, (n, 2)), u(0.0005, 0.002)),      # e = 0
        (np.ones((n, 2)), u(0, 1, (n, 2)), u(0.0005, 0.002)),       # e = 1
    ]))
    n = draw.rows(20, 40)
    checks.append(check(f"hidden.{name}.broadcasting", name, 1, "values", [
        (u(0, 1, (n, N_MUSCLES)), u(0, 1, (1, N_MUSCLES)), u(0.0005, 0.002)),
        (u(0, 1, (1, N_MUSCLES)), u(0, 1, (n, N_MUSCLES)), u(0.0005, 0.002)),
        (u(0, 1, (n, 2)), u(0, 1, 2), u(0.0005, 0.002, (n, 1))),
    ]))
    rising_a, falling_e, same = u(0.05, 0.45), u(0.05, 0.45), u(0.1, 0.9)
    checks.append(check(f"hidden.{name}.scalars", name, 1, "values", [
        (u(0.55, 0.95), rising_a, u(0.0005, 0.002)),                # e > a: activation
        (falling_e, u(0.55, 0.95), u(0.0005, 0.002)),               # e < a: deactivation
        (same, same, u(0.0005, 0.002)),                             # e == a
        (1.0, 0.0, u(0.0005, 0.002)),                               # full excitation from rest
    ]))
    n = draw.rows(30, 50)
    checks.append(check(f"hidden.{name}.no_mutation", name, 1, "no-mutation", [
        (u(0, 1, (n, 2)), u(0, 1, (n, 2)), u(0.0005, 0.002, (n, 1))),
    ]))
    return checks


@builds("normalized_fibre_length")
def normalized_fibre_length_checks(draw, dataset, reference):
    """normalized_fibre_length(lMT, lsT, l0M)."""
    name = "normalized_fibre_length"
    u = draw.uniform
    checks = []

    def muscle_geometry(rows, muscles=N_MUSCLES):
        lsT = u(0.02, 0.25, muscles)
        l0M = u(0.02, 0.12, muscles)
        lMT = lsT + l0M * u(0.5, 1.6, (rows, muscles))
        return lMT, lsT, l0M

    def one_muscle(low, high):
        lsT, l0M = u(0.02, 0.25), u(0.02, 0.12)
        return lsT + l0M * u(low, high), lsT, l0M

    checks.append(check(f"hidden.{name}.full_dataset", name, 4, "values",
                        [(dataset.lMT, dataset.lsT, dataset.l0M)], fixed=True))
    checks.append(check(f"hidden.{name}.random", name, 2, "values",
                        [muscle_geometry(draw.rows(60, 140)), muscle_geometry(draw.rows(3, 10))]))
    rows = draw.rows(15, 35)
    lMT, lsT, l0M = muscle_geometry(rows)
    checks.append(check(f"hidden.{name}.broadcasting", name, 2, "values", [
        (lMT, lsT[None, :], l0M[None, :]),
        (lMT[:, :1], lsT[None, :], l0M[None, :]),
        (lMT[:1, :], np.tile(lsT, (rows, 1)), l0M),
    ]))
    checks.append(check(f"hidden.{name}.scalars", name, 1, "values",
                        [one_muscle(0.95, 1.1), one_muscle(1.4, 1.48)]))
    checks.append(check(f"hidden.{name}.no_mutation", name, 1, "no-mutation",
                        [muscle_geometry(draw.rows(20, 40))]))
    return checks


@builds("force_length_factor")
def force_length_factor_checks(draw, dataset, reference):
    """force_length_factor(l_norm, a)."""
    name = "force_length_factor"
    u = draw.uniform
    checks = []
    checks.append(check(f"hidden.{name}.full_dataset", name, 4, "values",
                        [(reference["l_norm"], reference["muscle_activation"])], fixed=True))
    n, m = draw.rows(60, 140), draw.rows(10, 20)
    checks.append(check(f"hidden.{name}.random", name, 2, "values", [
        (u(0.5, 1.6, (n, N_MUSCLES)), u(0, 1, (n, N_MUSCLES))),
        (u(0.5, 1.6, m), u(0, 1, m)),
    ]))
    n = draw.rows(8, 15)
    # l̄ far from 1: as many short as long fibres, each well outside the plateau.
    far = np.concatenate([u(0.2, 0.55, 3), u(1.65, 2.3, 3)])
    checks.append(check(f"hidden.{name}.boundaries", name, 1, "values", [
        (u(0.5, 1.6, (n, N_MUSCLES)), np.zeros((n, N_MUSCLES))),   # a = 0
        (u(0.5, 1.6, (n, N_MUSCLES)), np.ones((n, N_MUSCLES))),    # a = 1
        (far, u(0, 1, far.shape)),                                 # l̄ far from 1
    ]))
    n = draw.rows(20, 40)
    checks.append(check(f"hidden.{name}.broadcasting", name, 1, "values", [
        (u(0.5, 1.6, (n, N_MUSCLES)), u(0, 1, (1, N_MUSCLES))),
        (u(0.5, 1.6, (1, N_MUSCLES)), u(0, 1, (n, N_MUSCLES))),
    ]))
    # Near the optimum l0(a) = 1 + 0.15 (1 - a), but never at it: at the optimum every width
    # gives F_FL = 1, so a wrong width passed or failed with the draw.
    a_near = u(0.25, 0.45)
    checks.append(check(f"hidden.{name}.scalars", name, 1, "values", [
        (1.0 + 0.15 * (1.0 - a_near) + u(0.02, 0.06), a_near), (u(1.25, 1.38), 0.0),
        (u(0.75, 0.9), 1.0),
    ]))
    n = draw.rows(20, 40)
    checks.append(check(f"hidden.{name}.no_mutation", name, 1, "no-mutation", [
        (u(0.5, 1.6, (n, N_MUSCLES)), u(0, 1, (n, N_MUSCLES))),
    ]))
    return checks


@builds("muscle_torques")
def muscle_torques_checks(draw, dataset, reference):
    """muscle_torques(L, F_M)."""
    name = "muscle_torques"
    u = draw.uniform
    checks = []
    checks.append(check(f"hidden.{name}.full_dataset", name, 4, "values", [
        (reference["L_flex"], reference["muscle_force"]),
        (reference["L_dev"], reference["muscle_force"]),
    ], fixed=True))
    n, m = draw.rows(60, 140), draw.rows(10, 20)
    checks.append(check(f"hidden.{name}.random", name, 2, "values", [
        (u(-0.03, 0.03, (n, N_MUSCLES)), u(0, 1500, (n, N_MUSCLES))),
        (u(-0.03, 0.03, m), u(0, 1500, m)),
    ]))
    n = draw.rows(20, 40)
    checks.append(check(f"hidden.{name}.broadcasting", name, 2, "values", [
        (u(-0.03, 0.03, (n, N_MUSCLES)), u(0, 1500, (1, N_MUSCLES))),
        (u(-0.03, 0.03, (1, N_MUSCLES)), u(0, 1500, (n, N_MUSCLES))),
    ]))
    checks.append(check(f"hidden.{name}.scalars", name, 1, "values", [
        (u(-0.03, -0.002), u(50, 1500)), (u(0.002, 0.03), u(50, 1500)),
    ]))
    n = draw.rows(20, 40)
    checks.append(check(f"hidden.{name}.no_mutation", name, 1, "no-mutation", [
        (u(-0.03, 0.03, (n, N_MUSCLES)), u(0, 1500, (n, N_MUSCLES))),
    ]))
    return checks


def build_optional_hidden_checks(rng, dataset=None, reference=None):
    """Hidden checks of the optional exercises (``excitation_from_emg``, notebook 08).

    Not part of :func:`build_hidden_checks`: an optional exercise is not graded and has no
    gradebook column. Same format, drawn with ``rng``; the expected outputs come from
    solutions/.
    """
    draw = Draw(rng)
    checks = []
    for spec in SPECS:
        if spec.optional:
            checks += BUILDERS[spec.name](draw, dataset, reference)
    return checks


@builds("excitation_from_emg")
def excitation_from_emg_checks(draw, dataset, reference):
    """excitation_from_emg(emg, A): its own inputs only (no dataset)."""
    name = "excitation_from_emg"
    u = draw.uniform
    cases = [(u(0, 1, (draw.rows(150, 250), 2)), u(low, high))
             for low, high in ((-0.5, -0.1), (-1.6, -1.0), (-2.9, -2.3), (-3.0, -2.95))]
    cases += [(u(0, 1, draw.rows(30, 70)), 0.0), (np.array([0.0, 1.0]), u(-2.5, -1.2))]
    return [check(f"hidden.{name}.random", name, 0, "values", cases)]
