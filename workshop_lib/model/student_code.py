"""The one translator of what a student's code does into one line, and the guards around it.

Whoever runs a student's function (the chain, the explorers, the instant checks, loading
``exercises.py``) goes through :func:`describe_exception` to turn what it raised into a message
and a hint, so a mistake reads the same wherever it shows. The raising form the chain uses is
:func:`workshop_lib.model.functions.call_exercise`; the checks build their non-raising calls on
the same translator (``workshop_lib.checks.calling``).
"""

from __future__ import annotations

import contextlib
import io
import signal
import sys
import threading
import traceback
import warnings
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

#: The file a student edits, as messages name it.
STUDENT_FILE = "workshop_lib/exercises.py"
#: Wall-clock limit for one call of a student's function inside a check (s).
CALL_TIME_LIMIT_S = 60.0


class CallTimeout(BaseException):
    """A student's function ran past its time limit; ``seconds`` is that limit (a
    BaseException, so that the student's own ``except Exception`` cannot swallow it)."""

    def __init__(self, seconds: float) -> None:
        super().__init__(seconds)
        self.seconds = seconds


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`CallTimeout` after ``seconds`` of wall-clock time, where that is possible.

    Only in the main thread, on systems with SIGALRM and interval timers (Pyodide, in the
    browser, has neither ``setitimer`` nor a way to interrupt), and when nobody else uses the
    alarm (a grader's own machinery keeps its handler); elsewhere it does nothing.
    """
    usable = (hasattr(signal, "SIGALRM") and hasattr(signal, "setitimer")
              and threading.current_thread() is
              threading.main_thread() and signal.getsignal(signal.SIGALRM) in
              (signal.SIG_DFL, None) and signal.getitimer(signal.ITIMER_REAL)[0] == 0)
    if not usable:
        yield
        return

    def expire(_signum, _frame):
        raise CallTimeout(seconds)
    signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, signal.SIG_DFL)


class PrintCounter(io.TextIOBase):
    """Swallows what the student's function prints (a loop of 8240 prints would flood the
    notebook); remembers how much."""

    def __init__(self) -> None:
        self.characters = 0

    def write(self, text: str) -> int:
        self.characters += len(text)
        return len(text)


class _CountingStdout(io.TextIOBase):
    """sys.stdout while any thread counts a student function's prints: each write goes to the
    PrintCounter of the thread that makes it, or, from a thread counting nothing, to the
    stdout that was there before."""

    def write(self, text: str) -> int:
        counter = getattr(_counting, "counter", None)
        return (counter or _swap.saved).write(text)

    def flush(self) -> None:
        if getattr(_counting, "counter", None) is None and _swap.saved is not None:
            _swap.saved.flush()


_counting = threading.local()
_COUNTING_STDOUT = _CountingStdout()


class _Swap:
    """Which stdout _CountingStdout replaced, and how many threads are inside."""

    lock = threading.Lock()
    depth = 0
    saved: Any = None          # the replaced sys.stdout while depth > 0


_swap = _Swap()


@contextlib.contextmanager
def _count_prints(printed: PrintCounter) -> Iterator[None]:
    """Send this thread's prints to ``printed``.

    Not contextlib.redirect_stdout: with the grader's ``--jobs 2`` two threads swapped
    sys.stdout at once, one restored the other's counter, and every later print of the
    process (grade's summary line) vanished into it. Here the first thread in installs one
    shared stdout, the last one out puts the original back, and each thread counts its own.
    """
    with _swap.lock:
        if _swap.depth == 0:
            _swap.saved, sys.stdout = sys.stdout, _COUNTING_STDOUT
        _swap.depth += 1
    previous = getattr(_counting, "counter", None)
    _counting.counter = printed
    try:
        yield
    finally:
        _counting.counter = previous
        with _swap.lock:
            _swap.depth -= 1
            if _swap.depth == 0:
                sys.stdout, _swap.saved = _swap.saved, None


@contextlib.contextmanager
def quiet_numerics(printed: PrintCounter | None = None) -> Iterator[None]:
    """No numpy warnings while student code runs (NaN and inf are checked instead).

    With a :class:`PrintCounter` ``printed``, what the code prints is swallowed and counted.
    """
    with contextlib.ExitStack() as stack:
        stack.enter_context(np.errstate(all="ignore"))
        stack.enter_context(warnings.catch_warnings())
        warnings.simplefilter("ignore")
        if printed is not None:
            stack.enter_context(_count_prints(printed))
        yield


def _where_in_student_code(function: Callable | None, error: BaseException) -> str:
    """' (line 42 of exercises.py: `return x`)' for the last frame in the function's file."""
    filename = getattr(getattr(function, "__code__", None), "co_filename", None)
    if filename is None:
        return ""
    frames = [frame for frame in traceback.extract_tb(error.__traceback__)
              if frame.filename == filename]
    if not frames:
        return ""
    frame = frames[-1]
    code = f": `{frame.line.strip()}`" if frame.line else ""
    return f" (line {frame.lineno} of {Path(filename).name}{code})"


def _seconds(value: float) -> str:
    return f"{value:.4g}"


def describe_exception(function: Callable | None, error: BaseException) -> tuple[str, str]:
    """(message, hint) for an exception raised by an exercise function, one line each."""
    text = str(error).splitlines()[0] if str(error) else ""
    where = _where_in_student_code(function, error)
    if isinstance(error, ValueError) and "truth value of an array" in text:
        return (f"your function uses `if` on an array: use np.where{where}",
                "`if x > y:` needs one True/False, but comparing arrays gives one value per "
                "element: np.where(condition, value_if_true, value_if_false) chooses per "
                "element")
    if isinstance(error, ValueError) and "could not be broadcast" in text:
        return (f"broadcasting failed: {text}{where}",
                "the arrays' shapes must match or broadcast (e.g. (N, 43) with (43,)): do not "
                "reshape, transpose or index the inputs, work on them as they come")
    if isinstance(error, (ValueError, TypeError)) and (
            "matmul" in text or "not aligned" in text or "for @" in text):
        return (f"uses a matrix product (@, np.dot or np.matmul): {text}{where}",
                "the model is elementwise: use * (and /) between arrays, not @ or np.dot")
    if isinstance(error, TypeError) and ("for ^" in text or "bitwise_xor" in text):
        return (f"uses `^`, which is bitwise xor in Python, not a power{where}",
                "use `**` for powers: x**2 squares x (MATLAB's .^ is ** in Python)")
    if isinstance(error, TypeError) and "converted to Python scalars" in text:
        return (f"uses a function of the `math` module (math.exp, math.sqrt, ...), which takes "
                f"one number only, on an array{where}",
                "use NumPy's functions, which work on whole arrays: np.exp, np.sqrt, np.log")
    if isinstance(error, ZeroDivisionError):
        return (f"divides by zero ({text}){where}",
                "look for a division by an input that can be 0")
    if isinstance(error, RecursionError):
        return (f"calls itself without end (RecursionError){where}",
                "compute the result directly instead of calling the function again")
    if isinstance(error, CallTimeout):
        return (f"did not finish within {_seconds(error.seconds)} s: is there a loop that "
                f"never ends?{where}", "the function needs no loop: arithmetic on whole "
                                       "arrays does every element at once")
    if isinstance(error, SystemExit):
        return (f"calls sys.exit() or exit(){where}", "return the result instead of exiting")
    # numpy's private subclasses (_UFuncNoLoopError) read better as their public base.
    name = next(cls.__name__ for cls in type(error).__mro__ if not cls.__name__.startswith("_"))
    return (f"raised {name}: {text}{where}" if text else f"raised {name}{where}",
            "run the function by hand on the inputs above to see the error")


def not_implemented_message(name: str) -> str:
    """The one line a stub gives, wherever it is called."""
    return f"not implemented yet: edit {STUDENT_FILE}, function {name}"
