"""What a wrong returned value itself shows, whatever the exercise, as :class:`Finding`: a
Python list, whole numbers (an integer array, ``//``, rounding), a clipped range, the size
without its sign, a difference only where an EMG envelope is below 0, an input handed back.
The hand-made cases' :func:`~.diagnoses.diagnose` and the full-dataset check
(:func:`explain_difference`) both ask here before an exercise's own diagnosis. Messages are
built with an explicit ``+`` (ruff's ISC rules, see pyproject.toml).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .calling import Call
from .cases import OUTPUT_SYMBOL, PARAMETERS
from .code_signatures import code_findings
from .compare import all_close, close_mask, fmt, fmt_shape, nearly_array
from .outcome import Finding

#: Why the EMG envelope can be negative, for when it matters: students rightly find it odd.
NEGATIVE_ENVELOPE = "an EMG envelope can dip slightly below 0: the 6 Hz low-pass that " \
    + "smooths the rectified EMG undershoots after a burst ends"


def explain_value(name: str, call: Call, expected: Any) -> Finding | None:
    """Finding when the value is a list of the wrong shape, or whole numbers where the
    expected values are not (an integer array, ``//``, rounding); None otherwise."""
    got, expected = call.value, np.asarray(expected, dtype=np.float64)
    if not call.ok or got is None:
        return None
    if call.container == "list" and got.shape != expected.shape:
        values = f"{got.size} value{'s' * (got.size != 1)}"
        return Finding(f"returns a Python list of {values} (a loop or a list comprehension?), "
                      + f"not an array of shape {fmt_shape(expected.shape)}",
                      "write the formula once on the whole input arrays, without a loop: "
                      + "NumPy's operators and functions (*, /, np.exp, np.where) work on "
                      + "every element and keep the shape")
    if got.shape != expected.shape or all_close(got, expected):
        return None
    finite = np.isfinite(got) & np.isfinite(expected)
    # Clearly not whole (0.9999999 from (0.31 - 0.23)/0.08 is 1 to the reader).
    fractional = finite & (np.abs(expected - np.round(expected)) > 1e-6)
    integers = call.dtype.startswith(("int", "uint", "bool"))
    # All zeros is whole too, but says nothing (a = 0 times F_FL) unless the type is int.
    if not np.any(fractional) or not (integers or np.any(got[finite])) or \
            not np.all(got[finite] == np.round(got[finite])):
        return None
    index = np.unravel_index(int(np.argmax(fractional)), got.shape) if got.ndim else ()
    symbol, unit = OUTPUT_SYMBOL[name]
    example = f"expected {symbol} = {fmt(expected[index])}{unit}, got {fmt(got[index])}{unit}"
    rounded = {way: np.all(got[fractional] == cut(expected[fractional]))
               for way, cut in (("floor", np.floor), ("trunc", np.trunc), ("round", np.round))}
    if integers and any(rounded.values()):
        return Finding(f"returns whole numbers (an array of dtype {call.dtype}: the fractional "
                      + f"part is cut off; {example})",
                      "an array made with dtype=int (np.zeros_like(x, dtype=int)) holds whole "
                      + "numbers only: compute the result directly, or make the array with "
                      + "dtype=float")
    if rounded["floor"]:
        return Finding(f"rounds down to whole numbers ({example}): `//` is floor division in "
                      + "Python", "use `/` to divide: `//` keeps only the whole part")
    return Finding(f"returns whole numbers only ({example}): something rounds the result",
                  "remove round(), np.round or int(): the result has decimals") \
        if rounded["round"] or rounded["trunc"] else None


def _clipped(name: str, got: np.ndarray, expected: np.ndarray) -> Finding | None:
    """Finding when every wrong element sits at the result's own minimum or maximum while the
    expected value lies beyond it (np.clip, np.minimum, np.maximum)."""
    wrong = ~close_mask(got, expected)
    low, high = float(got.min()), float(got.max())
    if not np.any(wrong) or not np.all(np.isfinite(got)) or low == high:   # a constant
        return None
    below = wrong & (got == low) & (expected < low)
    above = wrong & (got == high) & (expected > high)
    if not np.array_equal(wrong, below | above):
        return None
    symbol = OUTPUT_SYMBOL[name][0]
    limits = " and ".join(text for text, hit in ((f"at least {fmt(low)}", below.any()),
                                                 (f"at most {fmt(high)}", above.any())) if hit)
    return Finding(f"limits {symbol} to {limits} (like np.clip, np.minimum or np.maximum): "
                  + f"the {int(wrong.sum())} of {wrong.size} values that differ are all where "
                  + f"the expected {symbol} is beyond that limit",
                  f"return the formula's value everywhere: the task's data reach {symbol} "
                  + "beyond that limit, and the model takes them as they are")


def _only_where_envelope_negative(name: str, args: Sequence[Any], got: np.ndarray,
                                  expected: np.ndarray) -> Finding | None:
    """Finding when the activation differs only at samples whose EMG envelope is below 0."""
    if name != "activation_increment":
        return None
    emg = np.asarray(args[0], dtype=np.float64)
    wrong = ~close_mask(got, expected)
    if emg.shape != got.shape or not np.any(wrong) or not np.all(emg[wrong] < 0):
        return None
    return Finding(f"differs only where the EMG envelope is below 0 ({NEGATIVE_ENVELOPE})",
                  "the equation holds for any e: do not treat e < 0 apart (no np.maximum(emg, "
                  + "0), no square root or log of emg)")


def magnitude_only(name: str, pairs: Sequence[tuple[np.ndarray | None, Any, str]]
                   ) -> Finding | None:
    """Finding when every value is the expected one's size without its sign (abs(), a square
    root of a square) while some expected values are negative; ``pairs`` are (got,
    expected, the inputs in words or "" for none) of the values compared."""
    pairs = [(got, np.asarray(expected, dtype=np.float64), inputs)
             for got, expected, inputs in pairs if got is not None
             and got.shape == np.shape(expected)]
    if not pairs or not all(nearly_array(got, np.abs(expected)) for got, expected, _ in pairs):
        return None
    negative = [(got, expected, inputs) for got, expected, inputs in pairs
                if not all_close(got, expected)]
    if not negative:
        return None
    got, expected, inputs = negative[0]
    index = np.unravel_index(int(np.argmin(close_mask(got, expected))), got.shape) \
        if got.ndim else ()
    symbol, unit = OUTPUT_SYMBOL[name]
    example = (f"for {inputs} expected {symbol} = {fmt(expected[index])}{unit}, got "
               + f"{fmt(got[index])}{unit}, and " if inputs else "")
    return Finding(f"returns the size of {symbol} without its sign ({example}every positive "
                   + "value is right: abs(), or a square root of a square?)",
                   f"keep the sign: a negative {symbol} is part of the answer, so no abs(), "
                   + "np.abs or np.sqrt(x**2)")


def explain_difference(name: str, call: Call, args: Sequence[Any],
                       expected: Any) -> Finding | None:
    """Finding for a full-dataset difference that the value itself or the source explains
    (in the order of :func:`~.diagnoses.diagnose`); None otherwise."""
    named = explain_value(name, call, expected)
    if named is not None:
        return named
    in_code = code_findings(call.function)
    if in_code:
        return in_code[0]
    if call.value is None:
        return None
    expected = np.asarray(expected, dtype=np.float64)
    if call.value.shape != expected.shape:
        return None
    return (_only_where_envelope_negative(name, args, call.value, expected)
            or magnitude_only(name, [(call.value, expected, "")])
            or _clipped(name, call.value, expected))


def returns_an_input(name: str, args: Sequence[Any], got: np.ndarray | None,
                     expected: Any) -> str | None:
    """The parameter name when the function hands back one of its inputs unchanged.

    An input made only of 0s and 1s is no evidence (a zero result equals a = 0 by chance).
    """
    if got is None:
        return None
    for parameter, value in zip(PARAMETERS[name], args):
        value = np.asarray(value, dtype=np.float64)
        if np.all((value == 0) | (value == 1)):
            continue
        if value.shape == got.shape and np.array_equal(value, got) and \
                not all_close(value, expected):
            return parameter
    return None
