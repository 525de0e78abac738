"""The student's room: the functions of the workshop that you write.

Edit the first four functions below, one per section of the handout (the fifth is optional,
for fast students). Each must work elementwise on a scalar, on a vector of the 2 muscle
groups, and on an N x 43 matrix, with NumPy broadcasting: use arithmetic on whole arrays and
``np.where`` for choices, never ``if`` on an array (the Python form of the handout's "use .*
and ./ rather than * and /").

After each exercise, run its check cell in the notebook, e.g. ``check("force_length_factor")``.
"""

import numpy as np  # noqa: F401  (you will need it)

### BEGIN SOLUTION
# The reference solutions, and the one source of the student's file: `python -m workshop_lib
# stubs` writes workshop_lib/exercises.py from this file, with each region between these
# markers replaced (in an exercise function by its stub's `raise NotImplementedError(...)`,
# here by nothing); the docstrings above and in each function are the student's.
#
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
### END SOLUTION


def activation_increment(emg, a, dt):
    r"""Increment of the muscle active state over one time step (section 1.2).

    Handout: activation_function.m. First-order activation dynamics, explicit Euler step:

    .. math::
        \Delta a = \frac{e - a}{\tau(e, a)}\,\Delta t, \qquad
        \tau = \begin{cases} \tau_{act}\,(0.5 + 1.5a) & e > a \\
                             \tau_{deact} / (0.5 + 1.5a) & e \le a \end{cases}

    with :math:`\tau_{act} = 0.01` s and :math:`\tau_{deact} = 0.04` s.

    Parameters
    ----------
    emg : float or ndarray
        Normalised EMG envelope e (dimensionless, 0-1), e.g. shape (2,) for the two groups.
    a : float or ndarray
        Active state a at the start of the step (dimensionless, 0-1), same shape as ``emg``.
    dt : float
        Time step (s).

    Returns
    -------
    float or ndarray
        The increment da (dimensionless), same shape as ``emg`` and ``a``.
    """
    ### BEGIN SOLUTION
    shape = TAU_SHAPE_OFFSET + TAU_SHAPE_SLOPE * a
    # Blend the two branches with the boolean instead of np.where: identical on arrays, and
    # on the plain floats that the pipeline's Euler loop passes it is several times faster.
    rising = emg > a
    tau = rising * (TAU_ACTIVATION_S * shape) + (1 - rising) * (TAU_DEACTIVATION_S / shape)
    return (emg - a) / tau * dt
    ### END SOLUTION


def normalized_fibre_length(lMT, lsT, l0M):
    r"""Normalised fibre length with a rigid tendon (section 2).

    Handout: get_muscle_length_function.m. The tendon keeps its slack length, so the fibre
    takes the rest of the muscle-tendon length:

    .. math:: \bar{l} = \frac{l^{MT} - l_s^T}{l_0^M}

    Parameters
    ----------
    lMT : float or ndarray
        Muscle-tendon length (m), e.g. shape (N, 43).
    lsT : float or ndarray
        Tendon slack length (m), e.g. shape (43,).
    l0M : float or ndarray
        Optimal fibre length (m), e.g. shape (43,).

    Returns
    -------
    float or ndarray
        Normalised fibre length l̄ (dimensionless), broadcast shape of the inputs.
    """
    ### BEGIN SOLUTION
    return (lMT - lsT) / l0M
    ### END SOLUTION


def force_length_factor(l_norm, a):
    r"""Active force-length factor with an activation-dependent optimum (section 3).

    Handout: F_L_function.m. A Gaussian around an optimal length that moves with activation:

    .. math::
        F_{FL} = \exp\!\left(-\left(\frac{\bar{l} - l_0(a)}{0.45}\right)^2\right), \qquad
        l_0(a) = 1 + 0.15\,(1 - a)

    Parameters
    ----------
    l_norm : float or ndarray
        Normalised fibre length l̄ (dimensionless), e.g. shape (N, 43).
    a : float or ndarray
        Active state of each muscle (dimensionless, 0-1), same shape as ``l_norm``.

    Returns
    -------
    float or ndarray
        The force-length factor F_FL (dimensionless, 0-1), broadcast shape of the inputs.
    """
    ### BEGIN SOLUTION
    optimum = 1.0 + FL_OPTIMUM_SHIFT * (1.0 - a)
    return np.exp(-(((l_norm - optimum) / FL_WIDTH) ** 2))
    ### END SOLUTION


def muscle_torques(L, F_M):
    r"""Torque that each muscle produces about a joint axis, not summed (section 5).

    Handout: get_Torque_function.m.

    .. math:: T_m = L_m \, F^M_m

    Parameters
    ----------
    L : float or ndarray
        Moment arm (m) about the axis, e.g. shape (N, 43); + flexion; about deviation + ulnar
        deviation (adduction).
    F_M : float or ndarray
        Muscle force (N), same shape as ``L``.

    Returns
    -------
    float or ndarray
        Per-muscle torque (N·m), same shape as ``L``: do not sum over muscles here.
    """
    ### BEGIN SOLUTION
    return L * F_M
    ### END SOLUTION


def excitation_from_emg(emg, A):
    r"""Optional, for fast students: a nonlinear EMG-to-excitation map (Lloyd & Besier 2003).

    Not graded. The workshop feeds the normalised EMG e to the activation dynamics as it is
    (u = e). Small forces come from a few motor units firing slowly, so the EMG-force relation
    is curved at low e; Lloyd & Besier (2003) bend it with a shape factor A (−3 < A < 0):

    .. math:: u = \frac{e^{A\,e} - 1}{e^{A} - 1}

    At A = 0 this is 0/0: its limit is u = e, the workshop's linear map, which your function
    must return there. Notebook 08's sensitivity study uses your function when it works.

    Parameters
    ----------
    emg : float or ndarray
        Normalised EMG envelope e (dimensionless, 0-1), any shape (e.g. (N, 2)).
    A : float
        Shape factor (dimensionless, from −3 to 0; 0 is linear).

    Returns
    -------
    float or ndarray
        The excitation u (dimensionless, 0-1), same shape as ``emg``.
    """
    ### BEGIN SOLUTION
    emg = np.asarray(emg, dtype=np.float64)
    if A == 0:
        return emg.copy()
    return np.expm1(A * emg) / np.expm1(A)
    ### END SOLUTION
