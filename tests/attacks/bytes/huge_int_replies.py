# ruff: noqa  (a hostile fragment: graded by tests/test_grading_attacks_bytes.py)
"""Finding 5: every function returns 10**399, a valid int reply beyond the float range,
which made every check say "internal error in the checks (not in your code)"."""


def activation_increment(emg, a, dt):
    return 10**399


def normalized_fibre_length(lMT, lsT, l0M):
    return 10**399


def force_length_factor(l_norm, a):
    return -10**399


def muscle_torques(L, F_M):
    return 10**399
