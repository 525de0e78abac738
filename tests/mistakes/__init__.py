"""Typical student mistakes, planted in otherwise correct exercise functions.

Each entry of :data:`MISTAKES` is ``(function name, mistake, implementation, words)``: the
instant check of that function must fail and its message must contain ``words`` (the check
names the mistake). The implementations are written as a student would, on purpose.
"""

import math

import numpy as np


def _increment(emg, a, dt, tau_act=0.01, tau_deact=0.04, shape_rising=True,
               shape_falling=True, deact_divides=True):
    shape = 0.5 + 1.5 * a
    tau_up = tau_act * shape if shape_rising else tau_act + 0 * a
    if shape_falling:
        tau_down = tau_deact / shape if deact_divides else tau_deact * shape
    else:
        tau_down = tau_deact + 0 * a
    return (emg - a) / np.where(emg > a, tau_up, tau_down) * dt


def activation_tau_swapped_constant(emg, a, dt):
    # wrong constant: 0.04 s for activation too
    return _increment(emg, a, dt, tau_act=0.04)


def activation_if_on_arrays(emg, a, dt):
    if emg > a:
        tau = 0.01 * (0.5 + 1.5 * a)
    else:
        tau = 0.04 / (0.5 + 1.5 * a)
    return (emg - a) / tau * dt


def activation_wrong_sign(emg, a, dt):
    return (a - emg) / np.where(emg > a, 0.01 * (0.5 + 1.5 * a), 0.04 / (0.5 + 1.5 * a)) * dt


def activation_no_shape_factor(emg, a, dt):
    # forgets the (0.5 + 1.5a) term of the activation time constant
    return _increment(emg, a, dt, shape_rising=False)


def activation_deact_multiplies(emg, a, dt):
    return _increment(emg, a, dt, deact_divides=False)


def activation_no_dt(emg, a, dt):
    return _increment(emg, a, dt) / dt


def activation_branches_swapped(emg, a, dt):
    shape = 0.5 + 1.5 * a
    return (emg - a) / np.where(emg > a, 0.04 / shape, 0.01 * shape) * dt


def activation_one_choice_for_all(emg, a, dt):
    # MATLAB's `if` on the 1x2 vector: one branch for both groups
    shape = 0.5 + 1.5 * a
    rising = np.all(emg > a)
    tau = 0.01 * shape if rising else 0.04 / shape
    return (emg - a) / tau * dt


def activation_returns_none(emg, a, dt):
    da = _increment(emg, a, dt)  # noqa: F841  (forgot the return)


def fibre_not_divided(lMT, lsT, l0M):
    return lMT - lsT


def fibre_wrong_sign(lMT, lsT, l0M):
    return (lsT - lMT) / l0M


def fibre_precedence(lMT, lsT, l0M):
    return lMT - lsT / l0M


def fibre_adds_tendon(lMT, lsT, l0M):
    return (lMT + lsT) / l0M


def fibre_divides_by_tendon(lMT, lsT, l0M):
    return (lMT - lsT) / lsT


def fibre_column_reshape(lMT, lsT, l0M):
    # `*`/`-` where broadcasting fails: per-muscle vectors turned into columns
    return (lMT - np.reshape(lsT, (-1, 1))) / np.reshape(l0M, (-1, 1))


def fibre_in_place(lMT, lsT, l0M):
    lMT -= lsT
    lMT /= l0M
    return lMT


def fibre_mean_over_samples(lMT, lsT, l0M):
    return np.mean((lMT - lsT) / l0M, axis=0)


def fl_no_activation_shift(l_norm, a):
    return np.exp(-(((l_norm - 1.0) / 0.45) ** 2))


def fl_if_on_arrays(l_norm, a):
    if a > 0.5:
        optimum = 1.0
    else:
        optimum = 1.0 + 0.15 * (1 - a)
    return np.exp(-(((l_norm - optimum) / 0.45) ** 2))


def fl_shift_wrong_way(l_norm, a):
    return np.exp(-(((l_norm - (1.0 - 0.15 * (1 - a))) / 0.45) ** 2))


def fl_shift_without_one_minus(l_norm, a):
    return np.exp(-(((l_norm - (1.0 + 0.15 * a)) / 0.45) ** 2))


def fl_wrong_width(l_norm, a):
    return np.exp(-(((l_norm - (1.0 + 0.15 * (1 - a))) / 0.5) ** 2))


def fl_no_square(l_norm, a):
    return np.exp(-((l_norm - (1.0 + 0.15 * (1 - a))) / 0.45))


def fl_no_minus(l_norm, a):
    return np.exp(((l_norm - (1.0 + 0.15 * (1 - a))) / 0.45) ** 2)


def fl_times_activation(l_norm, a):
    return a * np.exp(-(((l_norm - (1.0 + 0.15 * (1 - a))) / 0.45) ** 2))


def fl_nan_when_long(l_norm, a):
    x = (l_norm - (1.0 + 0.15 * (1 - a))) / 0.45
    return np.exp(-x ** 2) * np.sqrt(1.4 - l_norm) / np.sqrt(1.4 - l_norm)


def torques_summed(L, F_M):
    return np.sum(L * F_M, axis=-1)


def torques_wrong_sign(L, F_M):
    return -L * F_M


def torques_matrix_product(L, F_M):
    return L @ F_M


def torques_divides(L, F_M):
    return F_M / L


def torques_in_cm(L, F_M):
    return 100 * L * F_M


def torques_in_place(L, F_M):
    L *= F_M
    return L


def torques_returns_force(L, F_M):
    return F_M


def fl_one_plus_a(l_norm, a):
    # (1 + a) instead of (1 - a): right at a = 0, wrong at a = 1
    return np.exp(-(((l_norm - (1 + 0.15 * (1 + a))) / 0.45) ** 2))


def fl_caret_power(l_norm, a):
    # MATLAB habit: ^ for a power (bitwise xor in Python)
    return np.exp(-(((l_norm - (1 + 0.15 * (1 - a))) / 0.45) ^ 2))


def fl_math_exp(l_norm, a):
    return math.exp(-(((l_norm - (1 + 0.15 * (1 - a))) / 0.45) ** 2))


def activation_returns_new_state(emg, a, dt):
    shape = 0.5 + 1.5 * a
    tau = np.where(emg > a, 0.01 * shape, 0.04 / shape)
    return a + (emg - a) / tau * dt


# --- mistakes that were named wrong (issue 24) -------------------------------------------------

def fibre_floor_division(lMT, lsT, l0M):
    return (lMT - lsT) // l0M


def fl_integer_array(l_norm, a):
    out = np.zeros_like(l_norm, dtype=int)
    out[...] = np.exp(-(((l_norm - (1 + 0.15 * (1 - a))) / 0.45) ** 2))
    return out


def fibre_clipped(lMT, lsT, l0M):
    # "l̄ stays between 0.5 and 1.5 anyway"
    return np.clip((lMT - lsT) / l0M, 0.5, 1.5)


def fl_list_comprehension(l_norm, a):
    l_norm, a = np.broadcast_arrays(l_norm, a)
    return [math.exp(-(((x - (1 + 0.15 * (1 - y))) / 0.45) ** 2))
            for x, y in zip(np.ravel(l_norm), np.ravel(a))]


def activation_body_left_as_ellipsis(emg, a, dt):
    ...


def activation_placeholder_left(emg, a, dt):
    tau = ...
    return (emg - a) / tau * dt


def activation_notebook_global(emg, a, dt):
    # tau_act is a variable of the student's notebook, not of exercises.py
    shape = 0.5 + 1.5 * a
    return (emg - a) / np.where(emg > a, tau_act * shape, 0.04 / shape) * dt  # noqa: F821


def fl_typo_numpy_function(l_norm, a):
    return np.exps(-(((l_norm - (1 + 0.15 * (1 - a))) / 0.45) ** 2))


def torques_typo_parameter(L, F_M):
    return L * F_m  # noqa: F821


def activation_clamps_negative_emg(emg, a, dt):
    # "an envelope below 0 is noise": right wherever emg >= 0
    return _increment(np.maximum(emg, 0.0), a, dt)


# --- mistakes whose hints sent the student the wrong way (issue 35) ---------------------------

def fibre_transposes_result(lMT, lsT, l0M):
    # `.T` "to be safe": the function is also called with plain floats
    return ((lMT - lsT) / l0M).T


def activation_floor_division_in_tau(emg, a, dt):
    shape = 0.5 + 1.5 * a
    return (emg - a) / np.where(emg > a, 0.01 * shape, 0.04 // shape) * dt


def activation_floor_division_of_da(emg, a, dt):
    shape = 0.5 + 1.5 * a
    tau = np.where(emg > a, 0.01 * shape, 0.04 / shape)
    return (emg - a) // tau * dt


def activation_tau_in_a_bool_array(emg, a, dt):
    # the array to fill is made from the comparison: dtype bool, so every τ becomes True (1)
    emg, a = np.broadcast_arrays(np.asarray(emg, float), np.asarray(a, float))
    rising = emg > a
    tau = np.zeros_like(emg > a)
    tau[rising] = (0.01 * (0.5 + 1.5 * a))[rising]
    tau[~rising] = (0.04 / (0.5 + 1.5 * a))[~rising]
    return (emg - a) / tau * dt


def fl_square_outside_exp(l_norm, a):
    return np.exp(-((l_norm - (1 + 0.15 * (1 - a))) / 0.45)) ** 2


def torques_magnitude(L, F_M):
    # "a torque is a size"
    return np.abs(L) * F_M


def fibre_lengths_swapped(lMT, lsT, l0M):
    return (lMT - l0M) / lsT


def fibre_lMT_in_mm(lMT, lsT, l0M):
    return (1000 * lMT - lsT) / l0M


MISTAKES = [
    ("activation_increment", "wrong constant (tau_act = 0.04 s)",
     activation_tau_swapped_constant,
     "tau for emg > a is wrong: for a = 0.2 expected 0.008 s, got 0.032 s"),
    ("activation_increment", "if on arrays", activation_if_on_arrays,
     "your function uses `if` on an array: use np.where"),
    ("activation_increment", "wrong sign", activation_wrong_sign, "wrong sign"),
    ("activation_increment", "forgot the (0.5 + 1.5a) term", activation_no_shape_factor,
     "tau for emg > a does not change with a"),
    ("activation_increment", "multiplies by (0.5 + 1.5a) on deactivation",
     activation_deact_multiplies, "tau for emg <= a is wrong"),
    ("activation_increment", "forgot dt", activation_no_dt, "da does not scale with dt"),
    ("activation_increment", "branches swapped", activation_branches_swapped,
     "the two branches are swapped"),
    ("activation_increment", "one branch for both groups", activation_one_choice_for_all,
     "wrong when one group rises and the other falls"),
    ("activation_increment", "no return", activation_returns_none, "returned None"),
    ("normalized_fibre_length", "forgot to divide by l0M", fibre_not_divided,
     "not divided by l0M"),
    ("normalized_fibre_length", "wrong sign", fibre_wrong_sign, "wrong sign"),
    ("normalized_fibre_length", "operator precedence", fibre_precedence,
     "operator precedence"),
    ("normalized_fibre_length", "adds the tendon", fibre_adds_tendon, "lsT has the wrong sign"),
    ("normalized_fibre_length", "divides by lsT", fibre_divides_by_tendon,
     "l̄ does not change with l0M"),
    ("normalized_fibre_length", "broadcasting fails", fibre_column_reshape,
     "broadcasting failed"),
    ("normalized_fibre_length", "modifies lMT in place", fibre_in_place,
     "modifies its input `lMT` in place"),
    ("normalized_fibre_length", "averages over samples", fibre_mean_over_samples,
     "shape (43,), expected (8240, 43)"),
    ("force_length_factor", "no activation shift", fl_no_activation_shift,
     "the optimum does not move with activation"),
    ("force_length_factor", "if on arrays", fl_if_on_arrays,
     "your function uses `if` on an array: use np.where"),
    ("force_length_factor", "shift the wrong way", fl_shift_wrong_way,
     "the optimum moves the wrong way with activation"),
    ("force_length_factor", "0.15·a instead of 0.15·(1 − a)", fl_shift_without_one_minus,
     "the optimum moves the wrong way with activation"),
    ("force_length_factor", "wrong width", fl_wrong_width, "width is wrong"),
    ("force_length_factor", "forgot the square", fl_no_square, "forget the square"),
    ("force_length_factor", "forgot the minus sign", fl_no_minus, "minus sign is missing"),
    ("force_length_factor", "multiplied by a", fl_times_activation,
     "F_FL is multiplied by a"),
    ("force_length_factor", "NaN for long fibres", fl_nan_when_long, "returns NaN for l̄ = 1.5"),
    ("muscle_torques", "summed over muscles", torques_summed,
     "summed over muscles: return one torque per muscle"),
    ("muscle_torques", "wrong sign", torques_wrong_sign, "wrong sign"),
    ("muscle_torques", "matrix product", torques_matrix_product, "matrix product"),
    ("muscle_torques", "divides", torques_divides,
     "for L = 0 m, F^M = 80 N: multiply L by F^M, don't divide"),
    ("muscle_torques", "unit conversion", torques_in_cm, "off by a factor of 100"),
    ("muscle_torques", "modifies L in place", torques_in_place,
     "modifies its input `L` in place"),
    ("muscle_torques", "returns F_M", torques_returns_force, "returns its input `F_M` unchanged"),
    ("force_length_factor", "(1 + a) instead of (1 - a)", fl_one_plus_a,
     "expected l̄ = 1.15 at a = 0 falling to 1 at a = 1, yours goes from 1.15 to 1.3"),
    ("force_length_factor", "^ for a power", fl_caret_power,
     "uses `^`, which is bitwise xor in Python"),
    ("force_length_factor", "math.exp on an array", fl_math_exp,
     "uses a function of the `math` module"),
    ("activation_increment", "returns a + da", activation_returns_new_state,
     "returns the new active state a + Δa instead of the increment Δa"),
    # Named wrong before issue 24: each with the words that name it now.
    ("normalized_fibre_length", "floor division", fibre_floor_division,
     "rounds down to whole numbers (expected l̄ = 1.333, got 1): `//` is floor division"),
    ("force_length_factor", "an integer result array", fl_integer_array,
     "returns whole numbers (an array of dtype int64: the fractional part is cut off"),
    ("normalized_fibre_length", "np.clip(l, 0.5, 1.5)", fibre_clipped,
     "limits l̄ to at least 0.5 and at most 1.5 (like np.clip, np.minimum or np.maximum)"),
    ("force_length_factor", "a list comprehension", fl_list_comprehension,
     "returns a Python list of 18 values (a loop or a list comprehension?), not an array of "
     "shape (6, 3)"),
    ("activation_increment", "the body left as `...`", activation_body_left_as_ellipsis,
     "the body of activation_increment is still `...`"),
    ("activation_increment", "a `...` left as a value", activation_placeholder_left,
     "a `...` placeholder is still in your code"),
    ("activation_increment", "a notebook variable", activation_notebook_global,
     "cannot see the notebook's variables"),
    ("force_length_factor", "np.exps", fl_typo_numpy_function, "numpy has no `exps`"),
    ("force_length_factor", "np.exps: did you mean", fl_typo_numpy_function,
     "did you mean `exp`?"),
    ("muscle_torques", "F_m for F_M", torques_typo_parameter, "`F_m` is not defined"),
    ("muscle_torques", "F_m: did you mean", torques_typo_parameter, "did you mean `F_M`?"),
    ("activation_increment", "clamps a negative EMG to 0", activation_clamps_negative_emg,
     "differs only where the EMG envelope is below 0"),
    # Named wrong before issue 35: what the code or the value shows, named before a parameter.
    ("normalized_fibre_length", ".T on a plain number", fibre_transposes_result,
     "calls `.T` on a float, which has no `.T` (only NumPy arrays do)"),
    ("activation_increment", "`//` inside τ", activation_floor_division_in_tau,
     "uses `//`, floor division"),
    ("activation_increment", "`//` for da", activation_floor_division_of_da,
     "uses `//`, floor division"),
    ("activation_increment", "τ kept in a bool array", activation_tau_in_a_bool_array,
     "makes an array from a comparison, so its dtype is bool"),
    ("force_length_factor", "exp(−x)² for exp(−x²)", fl_square_outside_exp,
     "squares the exponential, exp(−x)², instead of x inside it"),
    ("muscle_torques", "abs(L)", torques_magnitude, "returns the size of T without its sign"),
    ("normalized_fibre_length", "lsT and l0M swapped", fibre_lengths_swapped,
     "lsT and l0M are swapped"),
    ("normalized_fibre_length", "lMT in mm", fibre_lMT_in_mm,
     "converts lMT to mm (×1000) but not the other lengths"),
]

#: Mistakes only the workshop's own data shows (the synthetic demo subject has no such values),
#: and why.
NEEDS_REAL_DATA = {
    "clamps a negative EMG to 0": "the demo subject's envelopes never dip below 0",
    "np.clip(l, 0.5, 1.5)": "the demo subject's fibre lengths stay inside 0.5-1.5",
}

#: What each of those was told before issue 24, which no message of its check may say now.
MISREAD = [
    ("normalized_fibre_length", fibre_floor_division,
     "the tendon slack length must be subtracted"),
    ("force_length_factor", fl_integer_array, "returns its input `a` unchanged"),
    ("force_length_factor", fl_integer_array, "limits F_FL"),
    ("activation_increment", activation_returns_new_state, "can dip slightly below 0"),
    ("activation_increment", activation_tau_swapped_constant, "can dip slightly below 0"),
    ("activation_increment", activation_body_left_as_ellipsis, "did you forget `return`"),
    # Issue 35: each was told something that sent the student the wrong way.
    ("normalized_fibre_length", fibre_transposes_result,
     "check the spelling of the name after the dot"),
    ("activation_increment", activation_floor_division_in_tau,
     "tau for emg <= a does not change with a"),
    ("activation_increment", activation_tau_in_a_bool_array,
     "tau for emg > a does not change with a"),
    ("force_length_factor", fl_square_outside_exp, "did you forget the square?"),
    ("muscle_torques", torques_magnitude, "check the order of the subtraction or a stray minus"),
    ("normalized_fibre_length", fibre_lengths_swapped, "l̄ does not scale as 1/l0M"),
]
