"""Reference solutions: the same names and signatures as workshop_lib/exercises.py.

Each works elementwise on scalars, vectors and matrices with broadcasting.
"""

import numpy as np

# The handout's constants, as workshop_lib/model/handout.py defines them. Written here, not
# imported: this file is also what a student's exercises.py looks like (the grading tests
# grade it as a submission, and a submission that reads the workbook's own files is graded
# "forbidden").
# tests/test_exercise_spec.py checks that they are handout.py's.
TAU_ACTIVATION_S = 0.010
TAU_DEACTIVATION_S = 0.040
TAU_SHAPE_OFFSET = 0.5
TAU_SHAPE_SLOPE = 1.5
FL_WIDTH = 0.45
FL_OPTIMUM_SHIFT = 0.15


def activation_increment(emg, a, dt):
    """Euler increment of the active state: da = (e - a) / tau(e, a) * dt (dimensionless)."""
    shape = TAU_SHAPE_OFFSET + TAU_SHAPE_SLOPE * a
    # Blend the two branches with the boolean instead of np.where: identical on arrays, and
    # on the plain floats that the pipeline's Euler loop passes it is several times faster.
    rising = emg > a
    tau = rising * (TAU_ACTIVATION_S * shape) + (1 - rising) * (TAU_DEACTIVATION_S / shape)
    return (emg - a) / tau * dt


def normalized_fibre_length(lMT, lsT, l0M):
    """Rigid tendon: l̄ = (lMT - lsT) / l0M (dimensionless)."""
    return (lMT - lsT) / l0M


def force_length_factor(l_norm, a):
    """Gaussian active force-length factor with optimum l0(a) = 1 + 0.15 (1 - a)."""
    optimum = 1.0 + FL_OPTIMUM_SHIFT * (1.0 - a)
    return np.exp(-(((l_norm - optimum) / FL_WIDTH) ** 2))


def muscle_torques(L, F_M):
    """Per-muscle torque L * F^M (N·m), not summed."""
    return L * F_M


def excitation_from_emg(emg, A):
    """Lloyd & Besier 2003: u = (exp(A e) - 1) / (exp(A) - 1); u = e at A = 0 (its limit)."""
    emg = np.asarray(emg, dtype=np.float64)
    if A == 0:
        return emg.copy()
    return np.expm1(A * emg) / np.expm1(A)
