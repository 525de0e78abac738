"""The one place where a student's code is called, the one translator of what it does into
one line, and the guards around it.

What this module trusts: nothing a student's function does to its arguments. Every call of a
student's function passes through :func:`call_on_copies`, which hands it private copies of
its array (and list) arguments, so no in-place mistake (``emg -= a``) can change an array the
workbook keeps: the dataset, the envelopes, the checks' reference, an explorer's curve. The
functions loaded from a module are wrapped by :func:`protected` when they are loaded, so a
direct call (a plot's curve, the stiffness' central difference) is covered too; the chain's
raising form :func:`workshop_lib.model.functions.call_exercise` and the checks' non-raising
``workshop_lib.checks.calling.call_student`` call the unwrapped function on their own copies
(the checks compare them afterwards to name the parameter changed in place).

Whoever runs a student's function goes through :func:`describe_exception` to turn what it
raised into a message and a hint, so a mistake reads the same wherever it shows.
"""

from __future__ import annotations

import builtins
import contextlib
import functools
import io
import os
import signal
import sys
import threading
import time
import traceback
import warnings
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence, TextIO

import numpy as np

#: The file a student edits, as messages name it.
STUDENT_FILE = "workshop_lib/exercises.py"
#: Wall-clock limit (s) of one exercise's check, every call of the student's function in it
#: included: a right answer takes well under a second here, and a class waits for this long at
#: most before an endless loop becomes a message (the README says so).
CALL_TIME_LIMIT_S = 15.0


# ---------------------------------------------------------------------------------------------
# The one call path: private copies of every mutable argument


def _private(value: Any) -> Any:
    """A copy the student may change at will of an ndarray or a list; anything else as it is
    (floats, ints and numpy scalars are immutable)."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, list):
        return [_private(item) for item in value]
    return value


def unprotected(function: Callable) -> Callable:
    """The student's own function behind a :func:`protected` wrapper (else ``function``)."""
    return getattr(function, "__workbook_unprotected__", function)


def call_on_copies(function: Callable, args: Sequence[Any],
                   kwargs: dict[str, Any] | None = None) -> tuple[Any, list[Any]]:
    """Call ``function`` on private copies of its array and list arguments.

    Returns (what it returned, the copies it received, in argument order), so a caller can
    compare them with ``args`` to see what the function changed in place. The caller's own
    arrays are never handed over.
    """
    working = [_private(value) for value in args]
    named = {key: _private(value) for key, value in (kwargs or {}).items()}
    return unprotected(function)(*working, **named), working


def protected(function: Callable) -> Callable:
    """``function`` wrapped so that each call receives copies of its array arguments.

    Applied to every exercise function loaded from a module
    (:func:`workshop_lib.model.functions.functions_from_module`): whoever calls it, even
    directly, cannot hand it an array the workbook keeps.
    """
    if not callable(function) or hasattr(function, "__workbook_unprotected__"):
        return function

    @functools.wraps(function)
    def on_copies(*args: Any, **kwargs: Any) -> Any:
        # Plain floats need no copy: the Euler loop's 16 000 calls take the short way.
        if not kwargs:
            for value in args:
                if type(value) is not float:
                    break
            else:
                return function(*args)
        return call_on_copies(function, args, kwargs)[0]

    on_copies.__workbook_unprotected__ = function  # type: ignore[attr-defined]
    return on_copies


class CallTimeout(BaseException):
    """A student's function ran past its time limit; ``seconds`` is that limit (a
    BaseException, so that the student's own ``except Exception`` cannot swallow it)."""

    def __init__(self, seconds: float) -> None:
        super().__init__(seconds)
        self.seconds = seconds


@contextlib.contextmanager
def traced_time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`CallTimeout` in the Python code running after ``seconds`` of wall-clock
    time, from a trace function (``sys.settrace``) of this thread.

    For a Python without interval timers (Pyodide in the JupyterLite site, which also cannot
    be interrupted from the page; Windows): the time is read at every line and call of Python
    code, so an endless Python loop stops, while one NumPy operation that runs long in C
    finishes first. It slows Python code a few times over, NumPy's work not at all.
    """
    deadline = time.monotonic() + seconds
    previous = sys.gettrace()

    def tracer(_frame: Any, _event: str, _arg: Any) -> Any:
        if time.monotonic() > deadline:
            raise CallTimeout(seconds)
        return tracer

    sys.settrace(tracer)
    try:
        yield
    finally:
        sys.settrace(previous)


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`CallTimeout` after ``seconds`` of wall-clock time, where that is possible.

    With an interval timer (SIGALRM) in the main thread, when nobody else uses the alarm (a
    grader's own machinery keeps its handler); where the platform has no interval timer at
    all (Pyodide in the browser, Windows), from a trace function (:func:`traced_time_limit`);
    elsewhere (another thread of a Linux process: the grader's) it does nothing.
    """
    if not (hasattr(signal, "SIGALRM") and hasattr(signal, "setitimer")):
        with traced_time_limit(seconds):
            yield
        return
    usable = (threading.current_thread() is threading.main_thread()
              and signal.getsignal(signal.SIGALRM) in (signal.SIG_DFL, None)
              and signal.getitimer(signal.ITIMER_REAL)[0] == 0)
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
    notebook); remembers how much, and the first ``keep`` characters."""

    def __init__(self, keep: int = 0) -> None:
        self.characters = 0
        self.lines = 0
        self.keep = keep
        self._head: list[str] = []

    def write(self, text: str) -> int:
        if self.characters < self.keep:
            self._head.append(text[:self.keep - self.characters])
        self.characters += len(text)
        self.lines += text.count("\n")
        return len(text)

    @property
    def head(self) -> str:
        """The first ``keep`` characters printed."""
        return "".join(self._head)


class _CountingStdout(io.TextIOBase):
    """sys.stdout while any thread counts a student function's prints: each write goes to the
    PrintCounter of the thread that makes it, or, from a thread counting nothing, to the
    stdout that was there before."""

    def write(self, text: str) -> int:
        target = getattr(_counting, "counter", None) or _swap.saved
        return target.write(text) if target is not None else len(text)

    def flush(self) -> None:
        if getattr(_counting, "counter", None) is None and _swap.saved is not None:
            _swap.saved.flush()


_counting = threading.local()
_COUNTING_STDOUT = _CountingStdout()


class _Swap:
    """Which stdout _CountingStdout replaced, and how many threads are inside."""

    lock = threading.Lock()
    depth = 0
    saved: TextIO | None = None


_swap = _Swap()


@contextlib.contextmanager
def count_prints(printed: PrintCounter) -> Iterator[None]:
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
            stack.enter_context(count_prints(printed))
        yield


def _where_in_student_code(function: Callable | None, error: BaseException) -> str:
    """' (line 42 of exercises.py: `return x`)' for the last frame in the function's file."""
    code = getattr(unprotected(function), "__code__", None) if function is not None else None
    filename = getattr(code, "co_filename", None)
    if filename is None:
        return ""
    frames = [frame for frame in traceback.extract_tb(error.__traceback__)
              if frame.filename == filename]
    if not frames:
        return ""
    frame = frames[-1]
    line = f": `{frame.line.strip()}`" if frame.line else ""
    return f" (line {frame.lineno} of {Path(filename).name}{line})"


def _seconds(value: float) -> str:
    return f"{value:.4g}"


def _typo_distance(a: str, b: str) -> int:
    """Edits between two names (insert, delete, replace, swap two neighbours: `tua`/`tau`)."""
    previous, current = None, list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        before, previous, current = previous, current, [i] + [0] * len(b)
        for j, y in enumerate(b, 1):
            current[j] = min(previous[j] + 1, current[j - 1] + 1, previous[j - 1] + (x != y))
            if before is not None and i > 1 and j > 1 and x == b[j - 2] and a[i - 2] == y:
                current[j] = min(current[j], before[j - 2] + 1)
    return current[-1]


def closest_name(name: str, candidates: Any) -> str | None:
    """The candidate ``name`` is most probably a typo of, or None: the same letters in
    another case (F_m, F_M), else one edit away (two for names longer than 4 letters)."""
    candidates = sorted({str(c) for c in candidates if c != name})
    same_letters = [c for c in candidates if c.lower() == name.lower()]
    if same_letters:
        return same_letters[0]
    allowed = 1 if len(name) <= 4 else 2
    scored = sorted((_typo_distance(name, c), c) for c in candidates
                    if abs(len(c) - len(name)) <= allowed)
    return scored[0][1] if scored and scored[0][0] <= allowed else None


def _notebook_variables() -> set[str]:
    """The names defined in the running notebook's kernel (empty outside IPython)."""
    shell = getattr(sys.modules.get("IPython"), "get_ipython", lambda: None)()
    names = getattr(shell, "user_ns", None) or {}
    return {name for name in names if not name.startswith("_")}


def _name_not_defined(function: Callable | None, error: NameError,
                      where: str) -> tuple[str, str]:
    name = getattr(error, "name", None) or str(error).split("'")[1 if "'" in str(error) else 0]
    student = unprotected(function) if function is not None else None
    code = getattr(student, "__code__", None)
    known = set(getattr(student, "__globals__", {})) | set(dir(builtins)) | set(
        getattr(code, "co_varnames", ()))
    typo = closest_name(name, known)
    if name in _notebook_variables():
        return (f"uses `{name}`, a variable of your notebook, but {Path(STUDENT_FILE).name} "
                f"cannot see the notebook's variables{where}",
                f"compute `{name}` inside the function from its parameters, or define it at "
                f"the top of {STUDENT_FILE}")
    if typo is not None:
        return (f"`{name}` is not defined{where}: did you mean `{typo}`?",
                "check the spelling: Python names are case-sensitive")
    return (f"`{name}` is not defined in {Path(STUDENT_FILE).name}, which cannot see the "
            f"notebook's variables{where}",
            f"use the function's parameters, or define `{name}` in the function (or at the "
            f"top of {STUDENT_FILE}, like `import numpy as np`)")


#: What a plain number is called in a message, by its Python type.
_PLAIN_NUMBERS = {bool: "a bool", int: "an int", float: "a float", complex: "a complex number"}


def _no_such_attribute(error: AttributeError, text: str, where: str) -> tuple[str, str]:
    name, owner = getattr(error, "name", None), getattr(error, "obj", None)
    if name and type(owner) in _PLAIN_NUMBERS and hasattr(np.ndarray, name):
        # An array's method on a plain number: the function works on arrays, and is also
        # called with single numbers (Python floats), which have no such method.
        return (f"calls `.{name}` on {_PLAIN_NUMBERS[type(owner)]}, which has no `.{name}` "
                f"(only NumPy arrays do){where}: your function is also called with single "
                f"numbers, not only arrays",
                f"write it so that it works for numbers and arrays alike: NumPy's functions "
                f"take both (np.asarray(x), np.transpose(x)), and the inputs already come in "
                f"the shape the result needs, so `.{name}` is usually not needed")
    typo = closest_name(name, dir(owner)) if name and owner is not None else None
    if typo is None:
        return (f"raised AttributeError: {text}{where}",
                "check the spelling of the name after the dot")
    what = getattr(owner, "__name__", type(owner).__name__)
    return (f"{what} has no `{name}`{where}: did you mean `{typo}`?",
            "check the spelling of the name after the dot")


#: (exception types, words in its message, message, hint) of the mistakes recognised by what
#: the exception says; ``{text}`` is the exception's first line.
_BY_MESSAGE: tuple[tuple[tuple[type, ...], tuple[str, ...], str, str], ...] = (
    ((ValueError,), ("truth value of an array",), "your function uses `if` on an array: use "
     "np.where", "`if x > y:` needs one True/False, but comparing arrays gives one value per "
     "element: np.where(condition, value_if_true, value_if_false) chooses per element"),
    ((ValueError,), ("could not be broadcast",), "broadcasting failed: {text}",
     "the arrays' shapes must match or broadcast (e.g. (N, 43) with (43,)): do not reshape, "
     "transpose or index the inputs, work on them as they come"),
    ((ValueError, TypeError), ("matmul", "not aligned", "for @"),
     "uses a matrix product (@, np.dot or np.matmul): {text}",
     "the model is elementwise: use * (and /) between arrays, not @ or np.dot"),
    ((TypeError,), ("for ^", "bitwise_xor"), "uses `^`, which is bitwise xor in Python, not a "
     "power", "use `**` for powers: x**2 squares x (MATLAB's .^ is ** in Python)"),
    ((TypeError,), ("converted to Python scalars",), "uses a function of the `math` module "
     "(math.exp, math.sqrt, ...), which takes one number only, on an array",
     "use NumPy's functions, which work on whole arrays: np.exp, np.sqrt, np.log"),
    ((TypeError,), ("'ellipsis'",), "a `...` placeholder is still in your code",
     "replace each `...` with the value it stands for"),
)


def _by_message(error: BaseException, text: str, where: str) -> tuple[str, str] | None:
    """A mistake recognised by what the exception says (:data:`_BY_MESSAGE`), or None."""
    for types, words, message, hint in _BY_MESSAGE:
        if isinstance(error, types) and any(word in text for word in words):
            return message.format(text=text) + where, hint
    return None


def _by_type(function: Callable | None, error: BaseException, text: str,
             where: str) -> tuple[str, str] | None:
    """A mistake recognised by the exception's type alone, or None."""
    if isinstance(error, NameError):
        return _name_not_defined(function, error, where)
    if isinstance(error, AttributeError):
        return _no_such_attribute(error, text, where)
    if isinstance(error, ZeroDivisionError):
        return (f"divides by zero ({text}){where}",
                "look for a division by an input that can be 0")
    if isinstance(error, RecursionError):
        return (f"calls itself without end (RecursionError){where}",
                "compute the result directly instead of calling the function again")
    if isinstance(error, CallTimeout):
        return (f"did not finish within {_seconds(error.seconds)} s: is there a loop that "
                f"never ends?{where}",
                f"a check stops after {_seconds(error.seconds)} s; the function needs no "
                f"loop: arithmetic on whole arrays does every element at once")
    if isinstance(error, SystemExit):
        return (f"calls sys.exit() or exit(){where}", "return the result instead of exiting")
    return None


def _unrecognised(error: BaseException, text: str, where: str) -> tuple[str, str]:
    """Any other exception: its public type's name and its first line."""
    # numpy's private subclasses (_UFuncNoLoopError) read better as their public base.
    name = next(cls.__name__ for cls in type(error).__mro__ if not cls.__name__.startswith("_"))
    return (f"raised {name}: {text}{where}" if text else f"raised {name}{where}",
            "run the function by hand on the inputs above to see the error")


def describe_exception(function: Callable | None, error: BaseException) -> tuple[str, str]:
    """(message, hint) for an exception raised by an exercise function, one line each.

    ``function`` (None when unknown) locates the line in the student's file and the names
    it could have meant. A mistake is recognised by what the exception says first (an `if`
    on an array is a ValueError of a particular text), then by its type, else it is named as
    it was raised.
    """
    text = str(error).splitlines()[0] if str(error) else ""
    where = _where_in_student_code(function, error)
    return (_by_message(error, text, where) or _by_type(function, error, text, where)
            or _unrecognised(error, text, where))


def _body_is_a_placeholder(function: Callable | None) -> bool:
    """True when the function's body (after its docstring) is only `...` or `pass`."""
    code = getattr(unprotected(function), "__code__", None) if function is not None else None
    if code is None:
        return False
    import ast
    import linecache

    source = "".join(linecache.getlines(code.co_filename))
    try:
        tree = ast.parse(source)
    except (SyntaxError, ValueError):
        return False
    for node in ast.walk(tree):
        first = node.decorator_list[0].lineno if isinstance(node, ast.FunctionDef) and \
            node.decorator_list else getattr(node, "lineno", None)
        if isinstance(node, ast.FunctionDef) and node.name == code.co_name and \
                first == code.co_firstlineno:
            body = node.body[1:] if ast.get_docstring(node) is not None else node.body
            return all(isinstance(statement, ast.Pass) or (
                isinstance(statement, ast.Expr) and isinstance(statement.value, ast.Constant)
                and statement.value.value is Ellipsis) for statement in body)
    return False


def returned_none(name: str, function: Callable | None) -> tuple[str, str]:
    """(message, hint) for a function that returned None: a body left as `...`, or a
    forgotten `return`."""
    if _body_is_a_placeholder(function):
        return (f"the body of {name} is still `...`: write its computation there",
                "replace the `...` with your code and end it with `return <the result>`")
    return ("returned None: did you forget `return`?",
            "end the function with `return <the result>`")


def _ago(seconds: float) -> str:
    if seconds < 90:
        return f"{max(seconds, 0):.0f} s ago"
    if seconds < 90 * 60:
        return f"{seconds / 60:.0f} min ago"
    return f"{seconds / 3600:.0f} h ago"


def saved_time(path: str | os.PathLike | None) -> float | None:
    """When ``path`` was last saved (its mtime, s since the epoch), or None."""
    try:
        return os.stat(path).st_mtime if path is not None else None
    except OSError:
        return None


def saved_note(path: str | os.PathLike, checked: float | None = None,
               now: float | None = None) -> str:
    """'checked exercises.py as saved 3 s ago (10:42:07); ...', one line.

    ``checked`` is the file's :func:`saved_time` when the check read it (default: now's); a
    file saved again since (an autosave during a long check) is said so.
    """
    latest = saved_time(path)
    saved = checked if checked is not None else latest
    if saved is None:
        return f"{Path(path).name} cannot be read"
    now = time.time() if now is None else now
    clock = time.strftime("%H:%M:%S", time.localtime(saved))
    again = ("; it was saved again while the check ran: run the check again to check that"
             if latest is not None and latest != saved else "")
    return (f"checked {Path(path).name} as saved {_ago(now - saved)} ({clock}); an edit not "
            f"saved yet (● on its tab) is not checked{again}")


def not_implemented_message(name: str) -> str:
    """The one line a stub gives, wherever it is called."""
    return f"not implemented yet: edit {STUDENT_FILE}, function {name}"
