"""Hidden checks of the four exercise functions (instructor only: left out of the release).

Loaded by workshop_lib.grading.hidden from this file's path; the name does not start with
``test_``, so pytest never collects or imports it. Each check is a list of input cases that
no student has seen; the grader computes the expected outputs once, with solutions/, and
compares the submission's outputs in the grader process. The feedback shows only each
check's name, pass/fail and points.

Inputs are drawn with a fixed seed in the physiological ranges of the workshop's subject:
e, a in [0, 1]; dt 0.5-2 ms; lMT = lsT + l0M * (0.5-1.6); lsT 2-25 cm; l0M 2-12 cm;
l̄ 0.5-1.6 (and far from 1); moment arms +/- 3 cm; forces 0-1500 N.
"""

import numpy as np

from workshop_lib.model.exercise_spec import SPECS

#: Seed of every random hidden input (fixed: the same inputs for every student and run).
HIDDEN_SEED = 5_2023
#: Muscles per row, as in the workshop's N x 43 arrays.
N_MUSCLES = 43


def check(check_id, function, points, kind, cases):
    """One hidden check: ``kind`` is 'values', 'no-mutation' or 'trajectory'."""
    return {"check_id": check_id, "function": function, "points": points, "kind": kind,
            "cases": cases}


def build_hidden_checks(dataset, reference):
    """Every hidden check, in gradebook order.

    Parameters
    ----------
    dataset : Dataset
        The full dataset the grader uses.
    reference : dict
        Reference intermediates of the solution on that dataset: ``emg`` (N x 2),
        ``muscle_activation``, ``l_norm``, ``muscle_force``, ``L_flex``, ``L_dev`` (N x 43).

    Returns
    -------
    list of dict
        As made by :func:`check`; ``cases`` are tuples of positional arguments. Each graded
        exercise's builder is the function its spec names (``hidden_checks``), called in the
        spec's order with one random generator (so each draws the inputs it always drew).
    """
    rng = np.random.default_rng(HIDDEN_SEED)

    def uniform(low, high, shape):
        return rng.uniform(low, high, shape)

    checks = []
    for spec in SPECS:
        if not spec.optional:
            checks += globals()[spec.hidden_checks](uniform, dataset, reference)
    return checks


def activation_increment_checks(uniform, dataset, reference):
    """activation_increment(emg, a, dt)."""
    name = "activation_increment"
    checks = []
    dt = np.diff(dataset.time)
    checks.append(check(f"hidden.{name}.full_dataset", name, 2, "values",
                        [(reference["emg"][:-1], reference["activation"][:-1], dt[:, None])]))
    checks.append(check(f"hidden.{name}.trajectory", name, 2, "trajectory",
                        [(reference["emg"], dt)]))
    checks.append(check(f"hidden.{name}.random", name, 2, "values", [
        (uniform(0, 1, (64, 2)), uniform(0, 1, (64, 2)), 0.001),
        (uniform(0, 1, 500), uniform(0, 1, 500), 0.0005),
        (uniform(0, 1, (32, 2)), uniform(0, 1, (32, 2)), uniform(0.0005, 0.002, (32, 1))),
    ]))
    equal = uniform(0, 1, (20, 2))
    checks.append(check(f"hidden.{name}.boundaries", name, 1, "values", [
        (equal, equal.copy(), 0.001),                                 # e == a: no change
        (uniform(0, 1, (20, 2)), np.zeros((20, 2)), 0.001),           # a = 0
        (uniform(0, 1, (20, 2)), np.ones((20, 2)), 0.001),            # a = 1
        (np.zeros((20, 2)), uniform(0, 1, (20, 2)), 0.001),           # e = 0
        (np.ones((20, 2)), uniform(0, 1, (20, 2)), 0.001),            # e = 1
    ]))
    checks.append(check(f"hidden.{name}.broadcasting", name, 1, "values", [
        (uniform(0, 1, (30, N_MUSCLES)), uniform(0, 1, (1, N_MUSCLES)), 0.001),
        (uniform(0, 1, (1, N_MUSCLES)), uniform(0, 1, (30, N_MUSCLES)), 0.001),
        (uniform(0, 1, (30, 2)), uniform(0, 1, 2), uniform(0.0005, 0.002, (30, 1))),
    ]))
    checks.append(check(f"hidden.{name}.scalars", name, 1, "values", [
        (0.62, 0.17, 0.001), (0.08, 0.55, 0.001), (0.4, 0.4, 0.002), (1.0, 0.0, 0.0005),
    ]))
    checks.append(check(f"hidden.{name}.no_mutation", name, 1, "no-mutation", [
        (uniform(0, 1, (40, 2)), uniform(0, 1, (40, 2)), uniform(0.0005, 0.002, (40, 1))),
    ]))
    return checks


def normalized_fibre_length_checks(uniform, dataset, reference):
    """normalized_fibre_length(lMT, lsT, l0M)."""
    name = "normalized_fibre_length"
    checks = []

    def muscle_geometry(rows):
        lsT = uniform(0.02, 0.25, N_MUSCLES)
        l0M = uniform(0.02, 0.12, N_MUSCLES)
        lMT = lsT + l0M * uniform(0.5, 1.6, (rows, N_MUSCLES))
        return lMT, lsT, l0M

    checks.append(check(f"hidden.{name}.full_dataset", name, 4, "values",
                        [(dataset.lMT, dataset.lsT, dataset.l0M)]))
    checks.append(check(f"hidden.{name}.random", name, 2, "values",
                        [muscle_geometry(100), muscle_geometry(7)]))
    lMT, lsT, l0M = muscle_geometry(25)
    checks.append(check(f"hidden.{name}.broadcasting", name, 2, "values", [
        (lMT, lsT[None, :], l0M[None, :]),
        (lMT[:, :1], lsT[None, :], l0M[None, :]),
        (lMT[:1, :], np.tile(lsT, (25, 1)), l0M),
    ]))
    checks.append(check(f"hidden.{name}.scalars", name, 1, "values", [
        (0.254, 0.191, 0.061), (0.101, 0.032, 0.047),
    ]))
    checks.append(check(f"hidden.{name}.no_mutation", name, 1, "no-mutation",
                        [muscle_geometry(30)]))
    return checks


def force_length_factor_checks(uniform, dataset, reference):
    """force_length_factor(l_norm, a)."""
    name = "force_length_factor"
    checks = []
    checks.append(check(f"hidden.{name}.full_dataset", name, 4, "values",
                        [(reference["l_norm"], reference["muscle_activation"])]))
    checks.append(check(f"hidden.{name}.random", name, 2, "values", [
        (uniform(0.5, 1.6, (100, N_MUSCLES)), uniform(0, 1, (100, N_MUSCLES))),
        (uniform(0.5, 1.6, 9), uniform(0, 1, 9)),
    ]))
    far = np.array([0.2, 0.35, 0.5, 1.7, 1.9, 2.3])
    checks.append(check(f"hidden.{name}.boundaries", name, 1, "values", [
        (uniform(0.5, 1.6, (10, N_MUSCLES)), np.zeros((10, N_MUSCLES))),   # a = 0
        (uniform(0.5, 1.6, (10, N_MUSCLES)), np.ones((10, N_MUSCLES))),    # a = 1
        (far, uniform(0, 1, far.shape)),                                   # l̄ far from 1
    ]))
    checks.append(check(f"hidden.{name}.broadcasting", name, 1, "values", [
        (uniform(0.5, 1.6, (30, N_MUSCLES)), uniform(0, 1, (1, N_MUSCLES))),
        (uniform(0.5, 1.6, (1, N_MUSCLES)), uniform(0, 1, (30, N_MUSCLES))),
    ]))
    checks.append(check(f"hidden.{name}.scalars", name, 1, "values", [
        (1.07, 0.33), (1.31, 0.0), (0.82, 1.0),
    ]))
    checks.append(check(f"hidden.{name}.no_mutation", name, 1, "no-mutation", [
        (uniform(0.5, 1.6, (30, N_MUSCLES)), uniform(0, 1, (30, N_MUSCLES))),
    ]))
    return checks


def muscle_torques_checks(uniform, dataset, reference):
    """muscle_torques(L, F_M)."""
    name = "muscle_torques"
    checks = []
    checks.append(check(f"hidden.{name}.full_dataset", name, 4, "values", [
        (reference["L_flex"], reference["muscle_force"]),
        (reference["L_dev"], reference["muscle_force"]),
    ]))
    checks.append(check(f"hidden.{name}.random", name, 2, "values", [
        (uniform(-0.03, 0.03, (100, N_MUSCLES)), uniform(0, 1500, (100, N_MUSCLES))),
        (uniform(-0.03, 0.03, 11), uniform(0, 1500, 11)),
    ]))
    checks.append(check(f"hidden.{name}.broadcasting", name, 2, "values", [
        (uniform(-0.03, 0.03, (30, N_MUSCLES)), uniform(0, 1500, (1, N_MUSCLES))),
        (uniform(-0.03, 0.03, (1, N_MUSCLES)), uniform(0, 1500, (30, N_MUSCLES))),
    ]))
    checks.append(check(f"hidden.{name}.scalars", name, 1, "values", [
        (-0.0123, 310.0), (0.021, 57.5),
    ]))
    checks.append(check(f"hidden.{name}.no_mutation", name, 1, "no-mutation", [
        (uniform(-0.03, 0.03, (30, N_MUSCLES)), uniform(0, 1500, (30, N_MUSCLES))),
    ]))
    return checks


def build_optional_hidden_checks(dataset=None, reference=None):
    """Hidden checks of the optional exercises (``excitation_from_emg``, notebook 08).

    Not part of :func:`build_hidden_checks`: an optional exercise is not graded and has no
    gradebook column. Same format; the expected outputs come from solutions/.
    """
    rng = np.random.default_rng(HIDDEN_SEED + 8)
    checks = []
    for spec in SPECS:
        if spec.optional:
            checks += globals()[spec.hidden_checks](rng.uniform, dataset, reference)
    return checks


def excitation_from_emg_checks(uniform, dataset, reference):
    """excitation_from_emg(emg, A): its own inputs only (no dataset)."""
    name = "excitation_from_emg"
    cases = [(uniform(0, 1, (200, 2)), float(A)) for A in (-0.25, -1.3, -2.7, -3.0)]
    cases += [(uniform(0, 1, 50), 0.0), (np.array([0.0, 1.0]), -1.9)]
    return [check(f"hidden.{name}.random", name, 0, "values", cases)]
