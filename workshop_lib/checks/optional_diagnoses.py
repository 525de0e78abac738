"""Recognising typical mistakes in the optional exercise of notebook 08 (ungraded, hand-made
cases only), as :class:`~workshop_lib.checks.outcome.Finding`."""

from __future__ import annotations

from typing import Callable

import numpy as np

from .compare import nearly_array
from .outcome import Finding

#: Wrong forms of u = (e^(A·e) − 1)/(e^A − 1) and what to say about each.
_EXCITATION_MISTAKES: tuple[tuple[Callable[[np.ndarray, float], np.ndarray], Finding], ...] = (
    (lambda e, A: np.exp(A * e) / np.expm1(A),
     Finding("the numerator lacks its − 1: e^(A·e)/(e^A − 1) instead of (e^(A·e) − 1)/(e^A − 1), "
            + "so u(0) is not 0", "subtract 1 in the numerator too (np.expm1(x) is e^x − 1)")),
    (lambda e, A: np.expm1(-A * e) / np.expm1(-A),
     Finding("uses −A: the curve bends the wrong way (u below e for A < 0)",
            "A is negative already: write np.exp(A * emg), not np.exp(-A * emg)")),
    (lambda e, A: np.expm1(A) / np.expm1(A * e),
     Finding("numerator and denominator are swapped",
            "u = (e^(A·e) − 1)/(e^A − 1): the part with e on top")),
    (lambda e, A: e + 0.0,
     Finding("returns e unchanged: that is only right at A = 0",
            "for A ≠ 0 compute u = (e^(A·e) − 1)/(e^A − 1)")),
)


def _diagnose_excitation(args: dict, got: dict, expected: dict) -> Finding | None:
    """Finding for typical mistakes in u = (e^(A·e) − 1)/(e^A − 1); None otherwise.

    ``args``, ``got`` (None when the call failed) and ``expected`` are dicts by case id.
    """
    for formula, advice in _EXCITATION_MISTAKES:
        with np.errstate(all="ignore"):
            wrong_values = {c: formula(np.asarray(args[c][0], dtype=float), args[c][1])
                            for c, value in got.items()
                            if value is not None and args[c][1] != 0}
        matches = [c for c, value in wrong_values.items() if np.all(np.isfinite(value))]
        if matches and all(nearly_array(got[c], wrong_values[c]) for c in matches):
            return advice
    linear = got.get("linear")
    if linear is None or not np.all(np.isfinite(linear)):
        return Finding("returns NaN (or fails) at A = 0, where the formula is 0/0",
                      "at A = 0 return e itself (its limit, the linear map): test the scalar A "
                      + "with `if A == 0:` before dividing")
    return None


#: Diagnoses of the optional exercises, by name.
DIAGNOSE_OPTIONAL = {"excitation_from_emg": _diagnose_excitation}
