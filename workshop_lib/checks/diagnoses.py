"""Recognising typical mistakes from a function's outputs, as :class:`Finding` (message, hint).

What the student's source shows is named first (a construct no exercise needs, such as `//`:
:mod:`.code_signatures`), then what the returned value itself shows, whatever the exercise
(:mod:`.value_signatures`). Then the exercise's own diagnosis (the
one its spec names, ``ExerciseSpec.diagnosis``) reads the hand-made cases for the signature
of a mistake in its equation; :func:`diagnose` runs both, most specific first. Messages are built
with an explicit ``+`` (ruff's ISC rules, see pyproject.toml).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ..model.handout import FL_WIDTH
from .calling import Call
from .cases import A_GRID, GENERAL_HINT, HAND_CASES, L_CURVE
from .code_signatures import code_findings
from .compare import (
    all_close,
    describe_inputs,
    fmt,
    fmt_array,
    nearly,
    nearly_array,
)
from .outcome import Finding
from .value_signatures import explain_value, magnitude_only


class HandOutputs:
    """Student outputs and expected values of the hand-made cases, by case id."""

    def __init__(self, name: str, calls: dict[str, Call], expected: dict[str, Any]) -> None:
        self.name, self.calls, self.expected = name, calls, expected
        self.args = {case.case_id: case.args for case in HAND_CASES[name]}

    def got(self, case_id: str) -> np.ndarray | None:
        """The student's value, or None if the call failed or has the wrong shape."""
        call = self.calls[case_id]
        if not call.ok or call.value is None or \
                call.value.shape != np.shape(self.expected[case_id]):
            return None
        return call.value

    def exp(self, case_id: str) -> Any:  # the expected value
        return self.expected[case_id]

    def inputs(self, case_id: str) -> str:  # 'emg = 0.8, a = 0.2, dt = 0.001 s'
        return describe_inputs(self.name, self.args[case_id], (), ())


def diagnose(name: str, cases: HandOutputs,
             diagnosis: Callable[[HandOutputs], list[Finding]]) -> list[Finding]:
    """What the hand-made cases show: the value's own problem (a list, whole numbers), else
    what the source shows (`//` inside, an array made from a comparison), else the size
    without its sign, else the exercise's diagnosis (``diagnosis``, the one its spec names;
    most specific first)."""
    # The largest case first: its shape says most about a list.
    for case_id in sorted(cases.args, key=lambda case_id: -np.size(cases.exp(case_id))):
        named = explain_value(name, cases.calls[case_id], cases.exp(case_id))
        if named is not None:
            return [named]
    in_code = code_findings(next((call.function for call in cases.calls.values()
                                  if call.function), None))
    if in_code:
        return in_code
    sign_lost = magnitude_only(name, [(cases.got(case_id), cases.exp(case_id),
                                       cases.inputs(case_id)) for case_id in cases.args])
    return [sign_lost] if sign_lost is not None else diagnosis(cases)


# --- activation_increment ---------------------------------------------------------------------

def _activation_sign(cases: HandOutputs) -> Finding | None:
    rising, falling = cases.got("rising"), cases.got("falling")
    if rising is None or falling is None:
        return None
    if np.sign(rising) == -np.sign(cases.exp("rising")) and \
            np.sign(falling) == -np.sign(cases.exp("falling")):
        return Finding("wrong sign: da must have the sign of emg − a: for "
                      + f"{cases.inputs('rising')} expected da = {fmt(cases.exp('rising'))}, "
                      + f"got {fmt(rising)}",
                      "Δa = (e − a)/τ·Δt: the active state moves towards the EMG")
    return None


def _activation_time_step(cases: HandOutputs) -> tuple[Finding | None, list[Finding]]:
    """(the decisive finding, further findings) about how da scales with dt."""
    rising, doubled = cases.got("rising"), cases.got("rising_dt2")
    if rising is None or doubled is None or rising == 0:
        return None, []
    ratio = float(doubled / rising)
    if nearly(ratio, cases.exp("rising_dt2") / cases.exp("rising")):
        return None, []
    if nearly(ratio, 1.0):
        return Finding("da does not scale with dt: for dt = 0.002 s it must be twice the value "
                      + f"for dt = 0.001 s, yours is the same ({fmt(rising)})",
                      "multiply by the time step: Δa = (e − a)/τ·Δt"), []
    return None, [Finding("da does not scale like dt: doubling dt multiplied da by "
                         + f"{fmt(ratio)}, expected 2", "Δa = (e − a)/τ·Δt")]


def _returns_the_new_state(cases: HandOutputs) -> Finding | None:
    """Finding when the function returns a + Δa (the next active state), not Δa."""
    right = [case_id for case_id in cases.args if cases.got(case_id) is not None]
    if not right:
        return None
    for case_id in right:
        a = np.asarray(cases.args[case_id][1], dtype=np.float64)
        if not nearly_array(cases.got(case_id), a + cases.exp(case_id)):
            return None
    case_id = right[0]
    return Finding("returns the new active state a + Δa instead of the increment Δa: for "
                  + f"{cases.inputs(case_id)} expected da = {fmt_array(cases.exp(case_id))}, "
                  + f"got {fmt_array(cases.got(case_id))}",
                  "return only the increment (e − a)/τ·Δt: the Euler loop adds it to a itself")


#: The time constant of each branch, as a hint.
_TAU_FORMULA = {
    "emg > a": "τ = τ_act·(0.5 + 1.5a) with τ_act = 0.01 s (activation is fast, and slows as "
               + "a grows)",
    "emg <= a": "τ = τ_deact/(0.5 + 1.5a) with τ_deact = 0.04 s (deactivation is slow): "
                + "divide by (0.5 + 1.5a)",
}


def _time_constants(cases: HandOutputs) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per branch, (a, the τ the student's da implies, the expected τ) on the a grids."""
    taus = {}
    for branch, case_id in (("emg > a", "rising_grid"), ("emg <= a", "falling_grid")):
        got = cases.got(case_id)
        if got is None:
            continue
        emg, a, dt = (np.broadcast_to(np.asarray(x, float), got.shape)
                      for x in cases.args[case_id])
        with np.errstate(all="ignore"):
            taus[branch] = (a, (emg - a) * dt / got, (emg - a) * dt / cases.exp(case_id))
    return taus


def _branches_swapped(taus: dict) -> Finding | None:
    if len(taus) != 2:
        return None
    a_up, tau_up, expected_up = taus["emg > a"]
    a_down, _, expected_down = taus["emg <= a"]
    common = [(i, j) for i, x in enumerate(a_up) for j, y in enumerate(a_down) if x == y]
    if not common or not all(nearly(tau_up[i], expected_down[j]) for i, j in common):
        return None
    i = common[0][0]
    return Finding(f"the two branches are swapped: for emg > a and a = {fmt(a_up[i])} expected "
                  + f"tau = {fmt(expected_up[i])} s, got {fmt(tau_up[i])} s (the deactivation "
                  + "value)",
                  "use the activation time constant when emg > a: " + _TAU_FORMULA["emg > a"])


def _wrong_time_constants(taus: dict) -> list[Finding]:
    findings = []
    for branch, (a, tau_got, tau_expected) in taus.items():
        bad = [i for i in range(a.size) if not nearly(tau_got[i], tau_expected[i])]
        if not bad:
            continue
        i = bad[0]
        finite = np.isfinite(tau_got)
        if np.all(finite) and np.ptp(tau_got) <= 1e-9 * abs(tau_got[0]) and \
                np.ptp(tau_expected) > 0:
            findings.append(Finding(f"tau for {branch} does not change with a: for a = "
                                   + f"{fmt(a[i])} expected {fmt(tau_expected[i])} s, got "
                                   + f"{fmt(tau_got[i])} s", _TAU_FORMULA[branch]))
        elif finite[i]:
            findings.append(Finding(f"tau for {branch} is wrong: for a = {fmt(a[i])} expected "
                                   + f"{fmt(tau_expected[i])} s, got {fmt(tau_got[i])} s",
                                   _TAU_FORMULA[branch]))
    return findings


def _one_choice_for_both_groups(cases: HandOutputs) -> Finding | None:
    groups, rising, falling = cases.got("groups"), cases.got("rising"), cases.got("falling")
    if groups is None or rising is None or falling is None or \
            all_close(groups, cases.exp("groups")) or \
            not (all_close(rising, cases.exp("rising"))
                 and all_close(falling, cases.exp("falling"))):
        return None
    return Finding("wrong when one group rises and the other falls: for "
                  + f"{cases.inputs('groups')} expected da = "
                  + f"{fmt_array(cases.exp('groups'))}, got {fmt_array(groups)}",
                  "each element picks its own τ: np.where(emg > a, τ_rising, τ_falling), not "
                  + "one choice for the whole array")


def _diagnose_activation(cases: HandOutputs) -> list[Finding]:
    sign = _activation_sign(cases)
    if sign is not None:
        return [sign]
    decisive, findings = _activation_time_step(cases)
    if decisive is not None:
        return [decisive]
    returned_state = _returns_the_new_state(cases)
    if returned_state is not None:
        return [returned_state]
    taus = _time_constants(cases)
    swapped = _branches_swapped(taus)
    if swapped is not None:
        return findings + [swapped]
    findings += _wrong_time_constants(taus)
    groups = None if findings else _one_choice_for_both_groups(cases)
    return findings + ([groups] if groups is not None else [])


def _fibre_scale_with_l0M(scale: float, expected_scale: float) -> Finding | None:
    if nearly(scale, expected_scale, 1e-3):
        return None
    if nearly(scale, 1.0, 1e-3):
        message = "l̄ does not change with l0M: divide by the optimal fibre length"
    elif nearly(scale, 1 / expected_scale, 1e-3):
        message = "multiplied by l0M: divide by the optimal fibre length instead"
    elif nearly(scale, expected_scale ** 2, 1e-3):
        message = "divided by l0M twice"
    else:
        message = ("l̄ does not scale as 1/l0M: doubling l0M must halve l̄, yours changed by a "
                   + f"factor of {fmt(scale)}")
    return Finding(message, "divide (once) by the optimal fibre length l0M")


_UNIT_HINT = "use the lengths as they come: all three are in m, and l̄ has no unit"


def _fibre_inputs_wrong_ways(lMT: float, lsT: float, l0M: float
                             ) -> list[tuple[float, str, str]]:
    """(the l̄ it gives, message, hint) of each way of getting l̄ = (lMT − lsT)/l0M wrong
    by what goes in: lsT and l0M swapped, or one length turned into mm or cm."""
    ways = [((lMT - l0M) / lsT, "lsT and l0M are swapped: (lMT − l0M)/lsT",
             "subtract the tendon slack length lsT, then divide by the optimal fibre "
             + "length l0M")]
    lengths = {"lMT": lMT, "lsT": lsT, "l0M": l0M}
    for name in lengths:
        for factor, unit in ((1000.0, "mm"), (100.0, "cm")):
            scaled = {key: value * (factor if key == name else 1.0)
                      for key, value in lengths.items()}
            ways.append(((scaled["lMT"] - scaled["lsT"]) / scaled["l0M"],
                         f"converts {name} to {unit} (×{factor:g}) but not the other lengths",
                         _UNIT_HINT))
    return ways


def _fibre_inputs_wrong(cases: HandOutputs, got: dict[str, float],
                        exp: dict[str, float]) -> Finding | None:
    """Finding when every case's l̄ is what one way of :func:`_fibre_inputs_wrong_ways`
    gives (the same way for every case), with a case where it shows."""
    per_case = [(value, _fibre_inputs_wrong_ways(*(float(x) for x in cases.args[case_id])))
                for case_id, value in got.items()]
    for k, (_, message, hint) in enumerate(per_case[0][1]):
        if all(nearly(value, ways[k][0]) for value, ways in per_case):
            shown = next(c for c in got if not nearly(got[c], exp[c]))
            return Finding(f"{message}: for {cases.inputs(shown)} expected l̄ = "
                           + f"{fmt(exp[shown])}, got {fmt(got[shown])}", hint)
    return None


def _diagnose_fibre_length(cases: HandOutputs) -> list[Finding]:
    scalars = ("optimal", "long", "lMT_up", "lsT_up", "l0M_up")
    values = {case_id: cases.got(case_id) for case_id in scalars}
    if any(value is None for value in values.values()):
        return []
    got = {case_id: float(np.asarray(value)) for case_id, value in values.items()}
    exp = {case_id: float(cases.exp(case_id)) for case_id in scalars}
    base, expected_base = got["optimal"], exp["optimal"]
    step = 0.02  # m: lMT_up and lsT_up differ from optimal by 2 cm
    l0M = cases.args["optimal"][2]
    example = f"for {cases.inputs('optimal')} expected l̄ = {fmt(expected_base)}, got {fmt(base)}"
    if all(nearly(got[c], -exp[c]) for c in scalars):
        return [Finding(f"wrong sign: {example}", "l̄ is positive: the fibre is the muscle-tendon "
                       + "length lMT minus the tendon slack length lsT")]
    inputs_wrong = _fibre_inputs_wrong(cases, got, exp)
    if inputs_wrong is not None:
        return [inputs_wrong]
    if nearly(base, expected_base * l0M) and nearly(got["l0M_up"], exp["l0M_up"] * 0.16):
        return [Finding(f"not divided by l0M: {example} (a length in m; l̄ is dimensionless)",
                       "divide the fibre length by the optimal fibre length l0M")]
    slope_lMT, slope_lsT = ((got[c] - base) / step for c in ("lMT_up", "lsT_up"))
    expected_lMT, expected_lsT = ((exp[c] - expected_base) / step for c in ("lMT_up", "lsT_up"))
    if nearly(slope_lMT, expected_lMT * l0M, 1e-3) and nearly(slope_lsT, expected_lsT, 1e-3):
        return [Finding(f"only lsT is divided by l0M (operator precedence): {example}",
                       "/ binds tighter than −: put the difference in parentheses before "
                       + "dividing by l0M")]
    if nearly(slope_lsT, -expected_lsT, 1e-3):
        return [Finding("lsT has the wrong sign: a longer tendon must give a shorter fibre (for "
                       + f"{cases.inputs('lsT_up')} expected l̄ = {fmt(exp['lsT_up'])}, got "
                       + f"{fmt(got['lsT_up'])})", "subtract the tendon slack length lsT from lMT")]
    if abs(slope_lsT) <= 1e-9 * max(abs(expected_lsT), 1):
        return [Finding("l̄ does not change with lsT: the tendon slack length must be subtracted "
                       + "from lMT", "subtract the tendon slack length lsT from lMT")]
    scale = got["l0M_up"] / base if base != 0 else float("nan")
    named = _fibre_scale_with_l0M(scale, exp["l0M_up"] / expected_base)
    return [named] if named is not None else []


# --- force_length_factor ----------------------------------------------------------------------

def _curve_peak(values: np.ndarray | None) -> float | None:
    """l̄ of the interior maximum of a curve on L_CURVE, or None at an end or not finite."""
    if values is None or not np.all(np.isfinite(values)):
        return None
    i = int(np.argmax(values))
    return float(L_CURVE[i]) if 0 < i < values.size - 1 else None


def _width(values: np.ndarray, optimum: float) -> float | None:
    """Distance from the optimum where a Gaussian-like curve falls to 1/e (median estimate)."""
    inside = (values > 0.05) & (values < 0.95)
    if not np.any(inside):
        return None
    with np.errstate(all="ignore"):
        widths = np.abs(L_CURVE[inside] - optimum) / np.sqrt(-np.log(values[inside]))
    widths = widths[np.isfinite(widths)]
    return float(np.median(widths)) if widths.size else None


def _fl_times_activation(cases: HandOutputs) -> Finding | None:
    grid = cases.got("grid")
    if grid is None or all_close(grid, cases.exp("grid")) or \
            not nearly_array(grid, cases.exp("grid") * A_GRID):
        return None
    return Finding("F_FL is multiplied by a: the pipeline computes F^M = F0M·a·F_FL itself, "
                  + "F_FL has no factor a", "remove the factor a: a only moves the optimum")


def _fl_shape(curve0: np.ndarray, curve1: np.ndarray, optimum1: float) -> Finding | None:
    """A minimum at the optimum, an asymmetric curve or one above 1."""
    lowest = int(np.argmin(curve1))
    if 0 < lowest < curve1.size - 1 and abs(L_CURVE[lowest] - optimum1) < 0.02:
        return Finding("F_FL has a minimum instead of a maximum at the optimum (got "
                      + f"{fmt(curve1[lowest])} at l̄ = {fmt(L_CURVE[lowest])}, a = 1): a minus "
                      + "sign is missing in the exponent",
                      "F_FL = exp(−x²), x = (l̄ − l0(a))/0.45")
    # Symmetry about the student's own peak when the curve has one: a curve that is merely
    # shifted (e.g. l0 = 1 + 0.15·a) is symmetric about its peak and is diagnosed later.
    centre = _curve_peak(curve1) or optimum1
    left, right = (int(np.argmin(np.abs(L_CURVE - (centre + d)))) for d in (-0.3, 0.3))
    if np.all(np.isfinite(curve1)) and not nearly(curve1[left], curve1[right], 1e-3):
        return _square_outside(curve1, optimum1) or Finding(
                      "F_FL is not symmetric about its optimum: at a = 1, l̄ = "
                      + f"{fmt(L_CURVE[left])} gives {fmt(curve1[left])} but l̄ = "
                      + f"{fmt(L_CURVE[right])} gives {fmt(curve1[right])}: did you forget the "
                      + "square?", "F_FL = exp(−x²) with x = (l̄ − l0(a))/0.45: square x")
    both = np.concatenate([curve0, curve1])
    if np.all(np.isfinite(both)) and both.max() > 1 + 1e-9:
        i = int(np.argmax(both)) % curve0.size
        a = 0 if np.argmax(both) < curve0.size else 1
        return Finding(f"F_FL exceeds 1 (got {fmt(both.max())} for l̄ = {fmt(L_CURVE[i])}, "
                      + f"a = {a}): it must peak at 1 at the optimum",
                      GENERAL_HINT["force_length_factor"])
    return None


def _square_outside(curve1: np.ndarray, optimum1: float) -> Finding | None:
    """Finding when the curve at a = 1 is exp(−x)² (= exp(−2x)): squared outside np.exp,
    where the handout squares x inside it."""
    x = (L_CURVE - optimum1) / FL_WIDTH
    if not nearly_array(curve1, np.exp(-x) ** 2):
        return None
    i = int(np.argmin(np.abs(L_CURVE - (optimum1 - 0.3))))
    return Finding("squares the exponential, exp(−x)², instead of x inside it: at a = 1, l̄ = "
                   + f"{fmt(L_CURVE[i])} gives {fmt(curve1[i])}, expected "
                   + f"{fmt(np.exp(-x[i] ** 2))}",
                   "F_FL = exp(−x²) with x = (l̄ − l0(a))/0.45: the square goes on x, inside "
                   + "np.exp: np.exp(-(x ** 2))")


def _fl_optimum(peaks: tuple[float, float], optima: tuple[float, float]) -> Finding | None:
    """Finding when the peaks at a = 0 and a = 1 are not at the expected optima."""
    (peak0, peak1), (optimum0, optimum1) = peaks, optima
    step = 1.5 * (L_CURVE[1] - L_CURVE[0])
    if abs(peak0 - optimum0) <= step and abs(peak1 - optimum1) <= step:
        return None
    if abs(peak0 - peak1) < step:
        message = ("the optimum does not move with activation: at a = 0 it should be at l̄ = "
                   + f"{fmt(optimum0)} and at a = 1 at l̄ = {fmt(optimum1)}, yours stays at "
                   + f"{fmt(peak0)}")
    elif (peak0 - peak1) * (optimum0 - optimum1) < 0:
        # Name both ends: one of them may be right (e.g. 1 + 0.15·(1 + a) is right at a = 0
        # and wrong at a = 1).
        message = ("the optimum moves the wrong way with activation: expected l̄ = "
                   + f"{fmt(optimum0)} at a = 0 falling to {fmt(optimum1)} at a = 1, yours "
                   + f"goes from {fmt(peak0)} to {fmt(peak1)}")
    else:
        message = ("the optimum is at the wrong length: at a = 0 expected l̄ = "
                   + f"{fmt(optimum0)}, yours is at {fmt(peak0)}; at a = 1 expected "
                   + f"{fmt(optimum1)}, yours {fmt(peak1)}")
    return Finding(message, "l0(a) = 1 + 0.15·(1 − a): longer at low activation, 1 at a = 1")


def _fl_peak_and_width(curve1: np.ndarray, expected1: np.ndarray, peak1: float,
                       optimum1: float) -> Finding | None:
    if not nearly(curve1.max(), expected1.max(), 1e-3):
        return Finding(f"the peak of F_FL is {fmt(curve1.max())}, expected "
                      + f"{fmt(expected1.max())}", "F_FL = exp(−x²) is 1 at the optimum")
    width, expected_width = _width(curve1, peak1), _width(expected1, optimum1)
    if width is not None and expected_width is not None and \
            not nearly(width, expected_width, 1e-2):
        return Finding("the curve's width is wrong: F_FL must fall to 1/e = 0.37 at "
                      + f"{fmt(expected_width)} from the optimum, yours does at {fmt(width)}",
                      "divide (l̄ − l0(a)) by 0.45 before squaring")
    return None


def _diagnose_force_length(cases: HandOutputs) -> list[Finding]:
    times_a = _fl_times_activation(cases)
    if times_a is not None:
        return [times_a]
    curve0, curve1 = cases.got("curve_a0"), cases.got("curve_a1")
    if curve1 is None or curve0 is None:
        return []
    expected0, expected1 = cases.exp("curve_a0"), cases.exp("curve_a1")
    optimum0, optimum1 = _curve_peak(expected0), _curve_peak(expected1)
    if optimum0 is None or optimum1 is None:
        return []
    named = _fl_shape(curve0, curve1, optimum1)
    peak0, peak1 = _curve_peak(curve0), _curve_peak(curve1)
    if named is None and peak0 is not None and peak1 is not None:
        named = (_fl_optimum((peak0, peak1), (optimum0, optimum1))
                 or _fl_peak_and_width(curve1, expected1, peak1, optimum1))
    return [named] if named is not None else []


def _diagnose_torques(cases: HandOutputs) -> list[Finding]:
    findings = []
    zero = cases.calls["zero_arm"]
    value = zero.value if zero.ok and zero.value is not None else None
    if zero.problem.startswith("divides by zero") or (
            value is not None and value.size == 1 and not np.isfinite(value).all()):
        what = f"returns {fmt(value.ravel()[0])}" if value is not None else "divides by zero"
        findings.append(Finding(f"{what} for {cases.inputs('zero_arm')}: multiply L by F^M, "
                               + "don't divide", GENERAL_HINT["muscle_torques"]))
    flexor, extensor = cases.got("flexor"), cases.got("extensor")
    if flexor is None or extensor is None:
        return findings
    ratio = flexor / cases.exp("flexor")
    if nearly(extensor / cases.exp("extensor"), ratio) and not nearly(ratio, 1.0):
        example = (f"for {cases.inputs('flexor')} expected T = {fmt(cases.exp('flexor'))} N·m, "
                   + f"got {fmt(flexor)} N·m")
        if nearly(ratio, -1.0):
            findings.append(Finding(f"wrong sign: {example}", "a positive (flexion) moment arm "
                                   + "gives a positive (flexion) torque: T = L·F^M"))
        else:
            findings.append(Finding(f"off by a factor of {fmt(ratio)}: {example}",
                                   "L is in m and F^M in N, so L·F^M is already in N·m: no "
                                   + "unit conversion"))
    return findings
