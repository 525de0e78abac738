"""Calling a student's function safely inside a check: on copies of the inputs, never
raising, noticing inputs changed in place; failures described by the one translator of
:mod:`workshop_lib.model.student_code`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ..model.student_code import (
    CallTimeout,
    call_on_copies,
    describe_exception,
    not_implemented_message,
    quiet_numerics,
    returned_none,
)
from .cases import PARAMETERS

# ---------------------------------------------------------------------------------------------
# Calling the student's function safely


@dataclass
class Call:
    """One call of an exercise function: its value as float64, or the one-line problem."""

    value: np.ndarray | None = None
    problem: str = ""
    hint: str = ""
    kind: str = "ok"          # ok | not_implemented | error
    modified: tuple = ()      # parameter names changed in place
    container: str = ""       # "list" when the function returned a Python list
    dtype: str = ""           # the numpy dtype of what it returned, e.g. "int64", "float64"
    #: The function called, for what its source shows (:mod:`.code_signatures`).
    function: Callable | None = field(default=None, repr=False, compare=False)

    @property
    def ok(self):
        return self.kind == "ok"


def call_student(name: str, function: Callable, args: Sequence[Any]) -> Call:
    """Call ``function(*args)`` on copies of ``args``; never raises (except KeyboardInterrupt).

    Returns a :class:`Call`: the value as a float64 array, or the problem in one line, and
    which inputs the function changed in place.
    """
    working: list = []
    try:
        with quiet_numerics():
            raw, working = call_on_copies(function, args)
    except NotImplementedError:
        return Call(kind="not_implemented", problem=not_implemented_message(name))
    except (KeyboardInterrupt, CallTimeout):
        raise
    except BaseException as error:  # noqa: BLE001  (student code may raise anything)
        problem, hint = describe_exception(function, error)
        return Call(kind="error", problem=problem, hint=hint, function=function)
    modified = tuple(PARAMETERS[name][i] for i, (before, after) in
                     enumerate(zip(args, working))
                     if isinstance(after, np.ndarray) and i < len(PARAMETERS[name])
                     and not _same_array(before, after))
    if raw is None:
        problem, hint = returned_none(name, function)
        return Call(kind="error", problem=problem, hint=hint, modified=modified,
                    function=function)
    if isinstance(raw, tuple):
        return Call(kind="error", problem=f"returned a tuple of {len(raw)} values: return a "
                    f"single array", hint="`return x, y` returns a tuple: return only the "
                    "result", modified=modified, function=function)
    try:
        with quiet_numerics():
            returned = np.asarray(raw)
            value = np.array(returned, dtype=np.float64)
    except Exception:  # noqa: BLE001  (10**399's OverflowError, MemoryError...: the student's value)
        return Call(kind="error", problem=f"returned a {type(raw).__name__}, expected numbers",
                    hint="return a NumPy array (or a float) of numbers", modified=modified,
                    function=function)
    return Call(value=value, modified=modified, function=function,
                container="list" if isinstance(raw, list) else "", dtype=str(returned.dtype))


def _same_array(before, after):
    """True when the copy ``after`` still holds the caller's ``before`` (shape and values)."""
    try:
        before = np.asarray(before, dtype=np.float64)
        after = np.asarray(after, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return before.shape == after.shape and np.array_equal(before, after, equal_nan=True)

