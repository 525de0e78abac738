"""What each exercise function takes and gives (parameter names, symbols, units, the hint
that follows from its equation) and its hand-made cases, as the checks look them up by name.

Views of the exercises' one declaration, :data:`workshop_lib.model.exercise_spec.SPECS`:
nothing here declares an exercise. The hand-made cases are visible: students may read them;
unseen inputs live in the hidden checks (``tests/hidden/``, instructors only).
"""

from __future__ import annotations

from typing import Any

from ..model.exercise_spec import (
    A_GRID,
    E_CURVE,
    GRADED_SPECS,
    L_CURVE,
    L_GRID,
    SPECS,
    HandCase,
)

__all__ = ["A_GRID", "E_CURVE", "GENERAL_HINT", "HAND_CASES", "L_CURVE", "L_GRID",
           "OPTIONAL_HAND_CASES", "OUTPUT_SYMBOL", "PARAMETERS", "SYMBOLS", "HandCase"]

#: Python parameter names of each exercise function (for "modifies its input X").
PARAMETERS: dict[str, tuple[str, ...]] = {spec.name: spec.parameter_names for spec in SPECS}
#: Symbols and units (as they follow a number: ``" s"``) of each parameter, for messages.
SYMBOLS: dict[str, tuple[tuple[str, str], ...]] = {
    spec.name: tuple((p.symbol, p.quantity.unit_suffix) for p in spec.parameters)
    for spec in SPECS}
#: Symbol and unit of each function's output.
OUTPUT_SYMBOL: dict[str, tuple[str, str]] = {
    spec.name: (spec.output.symbol, spec.output.unit_suffix) for spec in SPECS}
#: Hints that follow from the equations in the docstrings of workshop_lib/exercises.py.
GENERAL_HINT: dict[str, str] = {spec.name: spec.hint for spec in SPECS}
#: The hand-made cases of each graded exercise function.
HAND_CASES: dict[str, tuple[HandCase, ...]] = {spec.name: spec.hand_cases
                                               for spec in GRADED_SPECS}
#: (case, expected value) of each optional exercise, by name (no solution to compute them).
OPTIONAL_HAND_CASES: dict[str, tuple[tuple[HandCase, Any], ...]] = {
    spec.name: tuple((case, case.expected) for case in spec.hand_cases)
    for spec in SPECS if spec.optional}
