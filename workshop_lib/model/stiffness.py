r"""Three estimates of wrist joint stiffness from the model's muscle forces.

Sign and units. Torques are positive in flexion (and in ulnar deviation, adduction, for
deviation); the angles are positive the same ways; the moment arm obeys virtual work,
L = -dl^{MT}/dθ (OpenSim's moment arm; it differs from -dl^{MT}/dθ where a path point moves
with a coupled coordinate: FPL's OpenSim moment arm is negative for θ > +1.0 rad, 16 % of the
workshop's samples, an artefact of its path, while its -dl^{MT}/dθ is +10.8 to +21.0 mm, a
flexor throughout; see notebook 05). Joint
stiffness is the restoring stiffness K = -dT/dθ (N·m/rad), positive when a flexion
perturbation is resisted. With T = Σ L·F^M and a rigid tendon (dl^M = dl^{MT}):

.. math:: K = \sum_m L_m^2\,k_m \;-\; \sum_m F^M_m\,\frac{dL_m}{d\theta}

where k_m = ∂F^M/∂l^M (N/m) is the muscle's own stiffness at fixed activation.

(a) ``finite_difference``: the original MATLAB estimate, K_m = ΔF^M/Δl̄ between consecutive
    samples (undefined where |Δl̄| < 6e-6), joint Σ L[1:]²·K_m ignoring undefined terms. Kept to
    reproduce last year's figures; it is noisy and biased: ΔF^M mixes the force change caused
    by activation with the one caused by length, dividing by a tiny Δl̄ blows that up, and
    l̄ is normalised, so the result is in N·m² per unit normalised length, not N·m/rad.
(b) ``analytic``: k_m = F0M·a·(∂F_FL/∂l̄)/l0M from the model's own force-length function at
    fixed activation, plus the geometric term -Σ F^M dL/dθ. With OpenSim's slopes
    (``run --osim``, ``workshop_lib.osim.slopes``) the chain-rule form
    Σ (-dl^MT/dθ)·L·k − Σ F^M·dL/dθ (:func:`chain_rule_joint_stiffness`) equals OpenSim's own
    -dT/dθ to :data:`OPENSIM_AGREEMENT_PERCENT` % of the 99th-percentile |K| wherever the
    muscle paths are smooth; where they are not (a wrapping surface's jump within the
    step), the sample is flagged (:func:`opensim_joint_stiffness`) and summaries leave it
    out (:func:`robust_peak`). Without OpenSim, dL/dθ about flexion comes from
    :func:`moment_arm_slope`'s fit (up to 23 % of max |K| off the model's own -dT/dθ on the
    workshop's data) and about deviation it is missing (the active part only: the deviation
    angle is 0 throughout, so the data hold nothing to fit). The
    geometric term, not the descending limb, is what makes the flexion estimate negative on
    this data. A Gaussian F_FL gives negative k_m on its descending limb.
(c) ``short_range``: the short-range stiffness of the literature, k_m = γ·F^M/l0M with
    γ = 23 (Cui et al. 2008), through Σ L²·k_m.
"""

import numpy as np

#: |Δl̄| below which the original finite-difference estimate is undefined.
FD_MIN_LENGTH_STEP = 6e-6
#: Dimensionless short-range stiffness factor γ (Cui et al. 2008).
SHORT_RANGE_GAMMA = 23.0
#: Step in l̄ for the central difference of the force-length function.
FL_DERIVATIVE_STEP = 1e-5
#: Degree of the Chebyshev fit of each moment arm against the wrist angle.
MOMENT_ARM_FIT_DEGREE = 8


def finite_difference_muscle_stiffness(F_M, l_norm):
    """Original estimate: ΔF^M/Δl̄ between samples (N per unit l̄), shape (N-1, 43).

    NaN where |Δl̄| < 6e-6 (undefined).
    """
    dF = np.diff(F_M, axis=0)
    dl = np.diff(l_norm, axis=0)
    defined = np.abs(dl) >= FD_MIN_LENGTH_STEP
    out = np.full(dF.shape, np.nan)
    np.divide(dF, dl, out=out, where=defined)
    return out


def finite_difference_joint_stiffness(L, muscle_stiffness):
    """Σ over muscles of L[1:]²·K, ignoring undefined terms (MATLAB nansum), shape (N-1,)."""
    return np.nansum(L[1:] ** 2 * muscle_stiffness, axis=1)


def force_length_slope(force_length_factor, l_norm, activation, step=FL_DERIVATIVE_STEP):
    """∂F_FL/∂l̄ at fixed activation, by a central difference of the plugged-in function."""
    upper = force_length_factor(l_norm + step, activation)
    lower = force_length_factor(l_norm - step, activation)
    return (np.asarray(upper) - np.asarray(lower)) / (2 * step)


def analytic_muscle_stiffness(F0M, l0M, activation, fl_slope):
    """k = ∂F^M/∂l^M = F0M·a·(∂F_FL/∂l̄)/l0M (N/m), shape (N, 43)."""
    return F0M * activation * fl_slope / l0M


def short_range_muscle_stiffness(F_M, l0M, gamma=SHORT_RANGE_GAMMA):
    """k = γ·F^M/l0M (N/m), shape (N, 43)."""
    return gamma * F_M / l0M


def moment_arm_slope(L, angle, degree=MOMENT_ARM_FIT_DEGREE):
    """dL/dθ (m/rad) of each muscle, from a Chebyshev fit of L against θ, shape (N, 43).

    L depends on the wrist angle alone in this task (deviation held at 0), so one smooth fit
    per muscle over the angles visited gives a derivative free of the sample-to-sample noise
    that dL/dt ÷ dθ/dt would have where the wrist is still. A degree-8 polynomial is worst at
    the ends of the range (±1.2 rad), where the wrist sits 26 % of the time: OpenSim's exact
    derivative (``workshop_lib.osim.slopes``) is the remedy.
    """
    low, high = float(angle.min()), float(angle.max())
    if high - low < 1e-6:
        return np.zeros_like(L)
    x = (2 * angle - (low + high)) / (high - low)
    cheb = np.polynomial.chebyshev
    vander = cheb.chebvander(x, degree)
    # Least squares by the normal equations: on [-1, 1] the Chebyshev basis is well
    # conditioned (cond(V) ≈ 3.6 on the task's angles, so cond(VᵀV) ≈ 13), and this is ~10x
    # faster than the SVD of np.linalg.lstsq, to the same 1e-16 m.
    coefficients = np.linalg.solve(vander.T @ vander, vander.T @ L)
    slope_coefficients = cheb.chebder(coefficients) * (2 / (high - low))
    # Vandermonde @ coefficients evaluates all 43 fits in one matrix product.
    return cheb.chebvander(x, degree - 1) @ slope_coefficients


#: Two stiffness values of one sample, from the OpenSim slopes with the step h and with one
#: of the checks' steps (2h, h/10), that differ by more than this (N·m/rad) mean the muscle
#: paths are not smooth there: the sample is flagged. On the workshop's own files h and 2h
#: differed by a median 2e-6 and a 99th percentile 0.05 N·m/rad, and by up to 64 N·m/rad
#: across a path's jump; 0.1 N·m/rad is 1-2 % of the 99th-percentile |K|. On the subject
#: posed by the recording's convention it flags 29 flexion and 83 deviation samples of 8240
#: (0.4 % and 1.0 %; tests/test_osim_stiffness.py).
SMOOTHNESS_TOLERANCE_NM_PER_RAD = 0.1
#: How close the chain-rule K from OpenSim's slopes is to OpenSim's own -dT/dθ at the same
#: step, on the samples not flagged, in % of the 99th-percentile |K| (measured 0.02 % about
#: flexion and 0.06 % about deviation on the workshop's data; tests/test_osim_stiffness.py).
OPENSIM_AGREEMENT_PERCENT = 0.1
#: The percentile of |K| that summaries call the peak: one sample across a path's jump is
#: not a peak of the wrist's stiffness.
ROBUST_PEAK_PERCENTILE = 99


def chain_rule_joint_stiffness(L, dlMT_dtheta, muscle_stiffness, F_M, dL_dtheta):
    """K = -dT/dθ = Σ (-dl^MT/dθ)·L·k − Σ F^M·dL/dθ (N·m/rad), shape (N,).

    T = Σ L·F^M(l^M) at fixed activation with a rigid tendon (dl^M = dl^MT): the active term
    is the force's change along the fibre's own length change, which equals Σ L²·k only
    where the moment arm is -dl^MT/dθ (not for FPL in this model; stiffness module notes).
    """
    active = np.sum(-dlMT_dtheta * L * muscle_stiffness, axis=1)
    return active - np.sum(F_M * dL_dtheta, axis=1)


def opensim_joint_stiffness(L, muscle_stiffness, F_M, slopes, axis):
    """K about ``axis`` ('flexion' or 'deviation') from OpenSim's slopes, and where to
    distrust it.

    ``slopes`` maps ``dlMT_d<axis>`` and ``dL_<flex|dev>_d<axis>`` (m/rad, shape like L) and
    the same names + a check's suffix (``_2h``, ``_tenth_h``: the slopes taken with other
    steps, :data:`workshop_lib.osim.slopes.CHECK_STEPS`) for the driven muscles.
    Returns (K (N,) N·m/rad from the step h, flagged (N,) bool: True where K from any of
    the checks' steps differs by more than :data:`SMOOTHNESS_TOLERANCE_NM_PER_RAD`).
    """
    arm = "dL_flex_dflexion" if axis == "flexion" else "dL_dev_ddeviation"
    length = f"dlMT_d{axis}"
    K = chain_rule_joint_stiffness(L, slopes[length], muscle_stiffness, F_M, slopes[arm])
    flagged = np.zeros(K.shape, dtype=bool)
    for suffix in {name[len(length):] for name in slopes
                   if name.startswith(length) and name != length}:
        K_check = chain_rule_joint_stiffness(L, slopes[length + suffix], muscle_stiffness,
                                             F_M, slopes[arm + suffix])
        flagged |= np.abs(K - K_check) > SMOOTHNESS_TOLERANCE_NM_PER_RAD
    return K, flagged


def robust_peak(K, flagged=None, percentile=ROBUST_PEAK_PERCENTILE):
    """The ``percentile``-th percentile of |K| over the samples not ``flagged`` (N·m/rad);
    NaN when none is left."""
    values = np.abs(np.asarray(K, dtype=np.float64))
    if flagged is not None:
        values = values[~np.asarray(flagged, dtype=bool)]
    values = values[np.isfinite(values)]
    return float(np.percentile(values, percentile)) if values.size else float("nan")


def joint_stiffness(L, muscle_stiffness, F_M=None, dL_dtheta=None):
    """K = Σ L²·k − Σ F^M·dL/dθ (N·m/rad), shape (N,); the second sum only when given."""
    K = np.sum(L ** 2 * muscle_stiffness, axis=1)
    if F_M is not None and dL_dtheta is not None:
        K = K - np.sum(F_M * dL_dtheta, axis=1)
    return K


# The tendon force-strain curve of Thelen (2003, J Biomech Eng 125:70-77, eq. 3-4; the curve
# OpenSim's Thelen2003Muscle uses): strain ε0 = 0.04 at F0M, an exponential toe (k_toe = 3) up
# to F̄T = 0.33, and a linear part of slope k_lin = 1.712/ε0 beyond. Its stiffness, in F0M per
# unit strain, at a normalised force F̄T: (F̄T + c)·k_toe/ε_toe in the toe (c = F_toe/
# (e^k_toe − 1), ε_toe = 0.609·ε0), k_lin above it; k_T = F0M/lsT times that (N/m). Used for
# the short-range stiffness in series with the tendon (notebook 06); the model itself keeps a
# rigid tendon.
TENDON_STRAIN_AT_F0M = 0.04
TENDON_TOE_FORCE = 0.33
TENDON_K_TOE = 3.0
TENDON_TOE_STRAIN = 0.609 * TENDON_STRAIN_AT_F0M
TENDON_K_LIN = 1.712 / TENDON_STRAIN_AT_F0M


def tendon_stiffness(F_M, F0M, lsT):
    """k_T (N/m) of the Thelen (2003) tendon at the force F_M (N), per muscle."""
    force = np.clip(F_M / F0M, 0.0, None)
    c = TENDON_TOE_FORCE / (np.exp(TENDON_K_TOE) - 1.0)
    normalised = np.where(force < TENDON_TOE_FORCE,
                          (force + c) * TENDON_K_TOE / TENDON_TOE_STRAIN, TENDON_K_LIN)
    return normalised * F0M / lsT
