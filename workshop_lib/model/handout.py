"""The handout's constants, defined once: the hints of the checks, the explorers' "handout"
positions and the sensitivity study take them from here; the stubs' docstrings and the
solutions (student-shaped files, which a graded submission cannot import from the workbook)
write them out, and ``tests/test_exercise_spec.py`` checks that they are these.

Activation dynamics (section 1.2, activation_function.m)::

    τ = τ_act·(0.5 + 1.5a) when e > a, else τ_deact/(0.5 + 1.5a)

Force-length factor (section 3, F_L_function.m)::

    F_FL = exp(−((l̄ − l0(a))/0.45)²),  l0(a) = 1 + 0.15·(1 − a)
"""

#: Activation time constant τ_act (s): activation is fast.
TAU_ACTIVATION_S = 0.01
#: Deactivation time constant τ_deact (s): deactivation is slow.
TAU_DEACTIVATION_S = 0.04
#: The time constants' dependence on the active state: τ scales with (offset + slope·a).
TAU_SHAPE_OFFSET = 0.5
TAU_SHAPE_SLOPE = 1.5
#: Width of the Gaussian force-length curve (in units of the optimal fibre length).
FL_WIDTH = 0.45
#: Shift of the force-length optimum with activation: l0(a) = 1 + shift·(1 − a).
FL_OPTIMUM_SHIFT = 0.15


def g(value: float) -> str:
    """A constant as the handout writes it (``0.01``, ``1.5``)."""
    return f"{value:g}"
