"""The grader's side of a sandboxed submission's functions: a stand-in callable per function,
the child's exceptions rebuilt harmlessly, and arguments made plain for the pipe."""

from __future__ import annotations

import builtins

import numpy as np

from .statuses import Status
from .untrusted import NotANumber

_EXCEPTION_TYPES: dict[str, type] = {}


def student_exception(type_name, message):
    """An exception in the grader that carries the child's exception type name and message.

    Built-in Exception types are rebuilt as themselves (so ``ValueError: The truth value of an
    array ...`` reads the same to a check); anything else, including SystemExit and
    KeyboardInterrupt, becomes an Exception subclass of the same name that cannot stop the
    grader.
    """
    cls = getattr(builtins, type_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Exception)):
        cls = _EXCEPTION_TYPES.setdefault(type_name, type(type_name, (Exception,), {}))
    try:
        return cls(message)
    except Exception:  # noqa: BLE001  (a type that cannot be rebuilt from one message)
        return _EXCEPTION_TYPES.setdefault(
            type_name, type(type_name, (Exception,), {}))(message)


class SubmittedFunction:
    """Stands in, in the grader, for one function of a sandboxed submission.

    Calling it sends the arguments to the child and returns the child's result (or raises
    the child's error). ``__code__`` carries the submission's source label, so the checks'
    "line N of exercises.py" locator finds the submission's frames. ``integrate_euler`` lets
    pipeline.integrate_activation run its Euler loop in the child: one round trip instead of
    one per sample.
    """

    def __init__(self, process, name):
        self._process = process
        self.__name__ = self.__qualname__ = name
        self.__code__ = compile("pass", process.source_label, "exec")

    def __call__(self, *args, **kwargs):
        return self._noted(self._process.call(self.__name__, args, kwargs))

    def integrate_euler(self, emg, dt, initial):
        return self._noted(self._process.euler(self.__name__, emg, dt, initial))

    def _noted(self, value):
        """``value``; a reply that is not numbers also marks the row ``invalid-result``."""
        if isinstance(value, NotANumber):
            note = f"{self.__name__} returned a {value.description}, not usable as numbers"
            if note not in self._process.notes:
                self._process.notes.append(note)
            self._process.events.append(Status.INVALID_RESULT)
        return value

    def __repr__(self):
        return f"<sandboxed {self.__name__}>"


def plain_argument(value):
    """Arguments as the child can receive them: ndarray, float, int, bool, None."""
    if isinstance(value, (np.ndarray, float, int, bool)) or value is None:
        return value
    if isinstance(value, np.generic):
        return value
    return np.asarray(value)
