"""Instant checks: compare an exercise function with the reference and say *what* differs.

A check is data: :func:`run_checks` returns :class:`CheckResult` objects (passed, score,
points, message, hint) that the notebook prints (:func:`check` wraps them in a
:class:`CheckReport` that renders as text and HTML) and the grader writes to its gradebook.
The checks never raise and never show a traceback: a stub, an exception, a wrong shape, NaN,
``if`` on an array or an input modified in place each become a failed result whose message
names the problem.

Visible checks and their points (see :func:`visible_checks`), for each of the four exercise
functions ``F`` of :data:`workshop_lib.model.EXERCISE_NAMES`:

- ``F.hand_cases`` (2 points): the small hand-made cases of :data:`HAND_CASES` (scalars, the
  two muscle groups, small matrices); score = fraction of the cases right.
- ``F.full_dataset`` (2 points): the function on every sample of the dataset (N x 2 or
  N x 43), given the reference's own inputs so that errors do not cascade; for
  ``activation_increment`` half is the vectorised increment and half the Euler trajectory of
  :func:`workshop_lib.pipeline.integrate_activation`, for ``muscle_torques`` half flexion and
  half deviation; score = fraction of the elements right.
- ``F.inputs_unchanged`` (1 point): the function does not modify its input arrays in place.

Total: 5 points per function, 20 in all. A stub gives every check of its function the same
message, "not implemented yet: edit workshop_lib/exercises.py, function F", so the gradebook
keeps one column per check; the report prints it as one line.

The reference comes from :func:`workshop_lib.reference.load_reference`: live from
``solutions/`` in the instructor's tree, else the baked bundle of the student release. When the
dataset is not in the baked bundle, the full-dataset check is *skipped* (score 0, status
``skipped``) and the report says the hand-made cases were checked only.
"""

from __future__ import annotations

import contextlib
import html
import io
import math
import os
import signal
import threading
import traceback
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .errors import WorkshopError
from .model import EXERCISE_NAMES, EXERCISE_SECTIONS, MODEL_ENV_VAR
from .reference import (DatasetCase, Reference, ReferenceUnavailable, hand_case_key,
                        load_reference)

#: Relative tolerance of every comparison (the reference's float32 rounding is ~6e-8).
RTOL = 1e-6
#: Absolute tolerance, relative to the largest |expected| value of the compared array.
ATOL_OF_SCALE = 1e-9

#: Wall-clock limit (s) of check() for one function: an endless loop becomes a message.
CHECK_TIME_LIMIT_S = 60.0

#: Points of each visible check, by kind (the same for the four functions).
POINTS = {"hand_cases": 2.0, "full_dataset": 2.0, "inputs_unchanged": 1.0}
CHECK_KINDS = tuple(POINTS)
CHECK_LABELS = {"hand_cases": "hand-made cases", "full_dataset": "full dataset",
                "inputs_unchanged": "inputs unchanged"}

#: Python parameter names of each exercise function (for "modifies its input X").
PARAMETERS = {
    "activation_increment": ("emg", "a", "dt"),
    "normalized_fibre_length": ("lMT", "lsT", "l0M"),
    "force_length_factor": ("l_norm", "a"),
    "muscle_torques": ("L", "F_M"),
}
#: Symbols and units used in messages, for each parameter and for the output.
SYMBOLS = {
    "activation_increment": (("emg", ""), ("a", ""), ("dt", " s")),
    "normalized_fibre_length": (("lMT", " m"), ("lsT", " m"), ("l0M", " m")),
    "force_length_factor": (("l̄", ""), ("a", "")),
    "muscle_torques": (("L", " m"), ("F^M", " N")),
}
OUTPUT_SYMBOL = {"activation_increment": ("da", ""), "normalized_fibre_length": ("l̄", ""),
                 "force_length_factor": ("F_FL", ""), "muscle_torques": ("T", " N·m")}
STUDENT_FILE = "workshop_lib/exercises.py"

#: Hints that follow from the equations in the docstrings of workshop_lib/exercises.py.
GENERAL_HINT = {
    "activation_increment": "Δa = (e − a)/τ·Δt with τ = 0.01·(0.5 + 1.5a) s when e > a, "
                            "else τ = 0.04/(0.5 + 1.5a) s; choose per element with np.where",
    "normalized_fibre_length": "rigid tendon: the fibre takes lMT minus the tendon slack "
                               "length, divided by the optimal fibre length l0M",
    "force_length_factor": "F_FL = exp(−((l̄ − l0(a))/0.45)²) with l0(a) = 1 + 0.15·(1 − a)",
    "muscle_torques": "one torque per muscle, T = L·F^M elementwise (N·m); the pipeline sums "
                      "them",
}


# ---------------------------------------------------------------------------------------------
# Results


@dataclass
class CheckResult:
    """The outcome of one visible check of one exercise function.

    Attributes
    ----------
    check_id : str
        ``"<function>.<kind>"``, e.g. ``"force_length_factor.hand_cases"`` (a gradebook column).
    function : str
        The exercise function checked.
    passed : bool
    score : float
        Fraction of the points earned, 0..1.
    points : float
        The check's points (see :data:`POINTS`).
    message : str
        One line: what matched, or what differs (element, expected vs got).
    hint : str
        One line towards the fix (empty when passed).
    status : str
        ``passed``, ``failed``, ``not_implemented``, ``skipped`` (not run: no dataset or not in
        the baked reference) or ``unavailable`` (no reference to compare with).
    details : dict
        Plain values for the report (numbers of cases, dataset shape, the figure reproduced).
    """

    check_id: str
    function: str
    passed: bool
    score: float
    points: float
    message: str
    hint: str = ""
    status: str = ""
    details: dict = field(default_factory=dict)

    def __post_init__(self):
        if not self.status:
            self.status = "passed" if self.passed else "failed"
        self.score = float(min(1.0, max(0.0, self.score)))

    @property
    def kind(self):
        return self.check_id.rsplit(".", 1)[-1]

    @property
    def earned(self):
        """Points earned: score x points."""
        return self.score * self.points

    def to_dict(self):
        return asdict(self)


def visible_checks():
    """Every visible check as ``(check_id, function, points, label)``, in gradebook order."""
    return [(f"{name}.{kind}", name, POINTS[kind], CHECK_LABELS[kind])
            for name in EXERCISE_NAMES for kind in CHECK_KINDS]


def _result(name, kind, passed, score, message, hint="", status="", **details):
    return CheckResult(f"{name}.{kind}", name, bool(passed), score, POINTS[kind], message,
                       "" if passed else hint, status, details)


def _uniform(name, message, hint, status):
    """The same failed result for every check of a function (stub, missing, no reference)."""
    return [_result(name, kind, False, 0.0, message, hint, status) for kind in CHECK_KINDS]


def _not_implemented(name):
    return _uniform(name, f"not implemented yet: edit {STUDENT_FILE}, function {name}",
                    f"replace the `raise NotImplementedError(...)` line of {name} (section "
                    f"{EXERCISE_SECTIONS[name]}) with your code", "not_implemented")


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

    @property
    def ok(self):
        return self.kind == "ok"


class _PrintCounter(io.TextIOBase):
    """Swallows what the student's function prints (a loop of 8240 prints would flood the
    notebook); remembers how much."""

    def __init__(self):
        self.characters = 0

    def write(self, text):
        self.characters += len(text)
        return len(text)


@contextlib.contextmanager
def quiet_numerics(printed=None):
    """No numpy warnings while student code runs (NaN and inf are checked instead).

    With a :class:`_PrintCounter` ``printed``, what the code prints is swallowed and counted.
    """
    with contextlib.ExitStack() as stack:
        stack.enter_context(np.errstate(all="ignore"))
        stack.enter_context(warnings.catch_warnings())
        warnings.simplefilter("ignore")
        if printed is not None:
            stack.enter_context(contextlib.redirect_stdout(printed))
        yield


def _where_in_student_code(function, error):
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


def describe_exception(function, error):
    """(message, hint) for an exception raised by an exercise function."""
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
    if isinstance(error, ZeroDivisionError):
        return (f"divides by zero ({text}){where}",
                "look for a division by an input that can be 0")
    if isinstance(error, RecursionError):
        return (f"calls itself without end (RecursionError){where}",
                "compute the result directly instead of calling the function again")
    if isinstance(error, CheckTimeout):
        return (f"did not finish within {_fmt(CHECK_TIME_LIMIT_S)} s: is there a loop that "
                f"never ends?{where}", "the function needs no loop: arithmetic on whole "
                                       "arrays does every element at once")
    if isinstance(error, SystemExit):
        return (f"calls sys.exit() or exit(){where}", "return the result instead of exiting")
    # numpy's private subclasses (_UFuncNoLoopError) read better as their public base.
    name = next(cls.__name__ for cls in type(error).__mro__ if not cls.__name__.startswith("_"))
    return (f"raised {name}: {text}{where}" if text else f"raised {name}{where}",
            "run the function by hand on the inputs above to see the error")


def call_student(name, function, args):
    """Call ``function(*args)`` on copies of ``args``; never raises (except KeyboardInterrupt).

    Returns a :class:`Call`: the value as a float64 array, or the problem in one line, and
    which inputs the function changed in place.
    """
    originals = [np.array(value, dtype=np.float64, copy=True) for value in args]
    working = [np.array(value, copy=True) if isinstance(value, np.ndarray) else value
               for value in args]
    try:
        with quiet_numerics():
            raw = function(*working)
    except NotImplementedError:
        return Call(kind="not_implemented", problem=f"not implemented yet: edit "
                    f"{STUDENT_FILE}, function {name}")
    except (KeyboardInterrupt, CheckTimeout):
        raise
    except BaseException as error:  # noqa: BLE001  (student code may raise anything)
        problem, hint = describe_exception(function, error)
        return Call(kind="error", problem=problem, hint=hint)
    modified = tuple(PARAMETERS[name][i] for i, (before, after) in
                     enumerate(zip(originals, working))
                     if isinstance(after, np.ndarray) and i < len(PARAMETERS[name])
                     and not _same_array(before, after))
    if raw is None:
        return Call(kind="error", problem="returned None: did you forget `return`?",
                    hint="end the function with `return <the result>`", modified=modified)
    if isinstance(raw, tuple):
        return Call(kind="error", problem=f"returned a tuple of {len(raw)} values: return a "
                    f"single array", hint="`return x, y` returns a tuple: return only the "
                    "result", modified=modified)
    try:
        with quiet_numerics():
            value = np.array(raw, dtype=np.float64)
    except (TypeError, ValueError):
        return Call(kind="error", problem=f"returned a {type(raw).__name__}, expected numbers",
                    hint="return a NumPy array (or a float) of numbers", modified=modified)
    return Call(value=value, modified=modified)


def _same_array(before, after):
    try:
        after = np.asarray(after, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return before.shape == after.shape and np.array_equal(before, after, equal_nan=True)


# ---------------------------------------------------------------------------------------------
# Comparing


def _fmt(value):
    """A number as in a message: 4 significant digits, no '-0'."""
    value = float(value)
    if value == 0:
        return "0"
    if not math.isfinite(value):
        return str(value)
    return f"{value:.4g}"


def _fmt_array(value):
    value = np.asarray(value, dtype=np.float64)
    if value.ndim == 0:
        return _fmt(value)
    return "[" + ", ".join(_fmt(x) for x in value.ravel()[:6]) + \
        (", …]" if value.size > 6 else "]")


def _fmt_shape(shape):
    return "(" + ", ".join(str(n) for n in shape) + (",)" if len(shape) == 1 else ")")


def close_mask(got, expected):
    """Elementwise agreement within RTOL (and ATOL_OF_SCALE of the largest |expected|)."""
    scale = float(np.max(np.abs(expected))) if np.size(expected) else 0.0
    with np.errstate(all="ignore"):
        return np.abs(got - expected) <= RTOL * np.abs(expected) + ATOL_OF_SCALE * scale + 1e-15


def _close(got, expected):
    got = np.asarray(got, dtype=np.float64)
    expected = np.asarray(expected, dtype=np.float64)
    return got.shape == expected.shape and bool(np.all(close_mask(got, expected)))


def _nearly(x, y, rtol=1e-4):
    """Loose scalar agreement, for recognising a mistake's signature."""
    try:
        x, y = float(x), float(y)
    except (TypeError, ValueError):
        return False
    return math.isfinite(x) and math.isfinite(y) and abs(x - y) <= rtol * max(abs(y), 1e-12)


def _nearly_array(got, expected, rtol=1e-4):
    got = np.asarray(got, dtype=np.float64)
    expected = np.asarray(expected, dtype=np.float64)
    if got.shape != expected.shape or not np.all(np.isfinite(got)):
        return False
    scale = max(float(np.max(np.abs(expected))), 1e-12) if expected.size else 1.0
    return bool(np.all(np.abs(got - expected) <= rtol * scale))


def _describe_inputs(name, args, index, shape):
    """'emg = 0.8, a = 0.2, dt = 0.001 s' for the element ``index`` of the output."""
    parts = []
    for (symbol, unit), value in zip(SYMBOLS[name], args):
        value = np.asarray(value, dtype=np.float64)
        try:
            element = np.broadcast_to(value, shape)[index] if shape else value
        except ValueError:
            element = value
        element = np.asarray(element)
        parts.append(f"{symbol} = {_fmt_array(element) if element.ndim else _fmt(element)}"
                     f"{unit}")
    return ", ".join(parts)


def _shape_problem(name, got, expected):
    """(message, hint) when the shapes differ, recognising a sum over muscles."""
    if got.shape == expected.shape:
        return None
    if name == "muscle_torques" and expected.ndim >= 1:
        summed = expected.sum(axis=-1)
        if got.size == summed.size and _nearly_array(got.reshape(summed.shape), summed):
            return (f"summed over muscles: return one torque per muscle (shape "
                    f"{_fmt_shape(expected.shape)}), got shape {_fmt_shape(got.shape)}",
                    "do not call .sum() or np.sum here: the pipeline adds the muscles' "
                    "torques itself")
        if got.size == 1 and _nearly(got.ravel()[0], expected.sum()):
            return ("summed everything into one number: return one torque per muscle "
                    f"(shape {_fmt_shape(expected.shape)})",
                    "do not sum: the pipeline adds the muscles' torques itself")
    if got.shape == expected.shape[::-1] and got.ndim == 2:
        return (f"shape {_fmt_shape(got.shape)}, expected {_fmt_shape(expected.shape)} "
                f"(transposed)", "do not transpose (.T) the inputs or the result")
    return (f"shape {_fmt_shape(got.shape)}, expected {_fmt_shape(expected.shape)}",
            "work elementwise on the inputs as they come (no sums, means, reshapes or "
            "indexing), so the result has the inputs' broadcast shape")


def compare_values(name, args, got, expected, where=None):
    """(message, hint, fraction right) for a computed value against the expected one.

    ``where(index)`` describes an element (default: the inputs at that element). The message
    is empty when everything agrees.
    """
    symbol, unit = OUTPUT_SYMBOL[name]
    expected = np.asarray(expected, dtype=np.float64)
    shape_problem = _shape_problem(name, got, expected)
    if shape_problem:
        return shape_problem + (0.0,)
    describe = where or (lambda index: _describe_inputs(name, args, index, expected.shape))
    bad_values = ~np.isfinite(got) & np.isfinite(expected)
    mask = close_mask(got, expected)
    fraction = float(np.mean(mask)) if mask.size else 1.0
    if np.any(bad_values):
        index = np.unravel_index(int(np.argmax(bad_values)), got.shape) if got.ndim else ()
        kind = "NaN" if np.isnan(got[index]) else "inf"
        return (f"returns {kind} for {describe(index)} (expected {symbol} = "
                f"{_fmt(expected[index])}{unit})",
                "look for a division by zero, a square root or log of a negative number, or "
                "an overflow in exp", fraction)
    if np.all(mask):
        return "", "", 1.0
    index = np.unravel_index(int(np.argmin(mask)), got.shape) if got.ndim else ()
    if _nearly_array(got, -expected):
        return (f"wrong sign: for {describe(index)} expected {symbol} = "
                f"{_fmt(expected[index])}{unit}, got {_fmt(got[index])}{unit}",
                "check the order of the subtraction or a stray minus sign", fraction)
    return (f"for {describe(index)} expected {symbol} = {_fmt(expected[index])}{unit}, got "
            f"{_fmt(got[index])}{unit}", GENERAL_HINT[name], fraction)


# ---------------------------------------------------------------------------------------------
# Hand-made cases (visible: students may read them; unseen inputs live in the hidden checks)


@dataclass(frozen=True)
class HandCase:
    case_id: str
    args: tuple
    description: str


def _cases(*rows):
    return tuple(HandCase(case_id, tuple(args), description)
                 for case_id, description, args in rows)


_L_CURVE = np.round(np.linspace(0.4, 1.9, 301), 6)
_L_GRID, _A_GRID = np.meshgrid([0.5, 0.8, 1.0, 1.2, 1.5, 2.0], [0.0, 0.5, 1.0], indexing="ij")

#: The hand-made cases of each exercise function: (case id, description, arguments).
HAND_CASES = {
    "activation_increment": _cases(
        ("rising", "EMG above the active state", (0.8, 0.2, 0.001)),
        ("falling", "EMG below the active state", (0.1, 0.6, 0.001)),
        ("equal", "EMG equal to the active state", (0.3, 0.3, 0.001)),
        ("rising_dt2", "EMG above, twice the time step", (0.8, 0.2, 0.002)),
        ("groups", "the two groups, one rising and one falling",
         (np.array([0.5, 0.05]), np.array([0.2, 0.3]), 0.001)),
        ("rising_grid", "EMG 1, several active states",
         (np.ones(4), np.array([0.2, 0.0, 0.5, 0.9]), 0.001)),
        ("falling_grid", "EMG 0, several active states",
         (np.zeros(4), np.array([0.2, 0.5, 0.9, 1.0]), 0.001)),
        ("samples", "3 samples x 2 groups with a column of time steps, as the pipeline calls it",
         (np.array([[0.5, 0.1], [0.2, 0.4], [0.9, 0.9]]),
          np.array([[0.1, 0.3], [0.3, 0.2], [0.5, 0.95]]), np.array([[0.001], [0.001],
                                                                     [0.002]]))),
    ),
    "normalized_fibre_length": _cases(
        ("optimal", "a muscle at its optimal length", (0.31, 0.23, 0.08)),
        ("long", "a stretched muscle", (0.35, 0.23, 0.08)),
        ("lMT_up", "lMT 2 cm longer", (0.33, 0.23, 0.08)),
        ("lsT_up", "a tendon 2 cm longer", (0.31, 0.25, 0.08)),
        ("l0M_up", "fibres twice as long", (0.31, 0.23, 0.16)),
        ("muscles", "three muscles", (np.array([0.31, 0.20, 0.28]),
                                      np.array([0.23, 0.12, 0.25]),
                                      np.array([0.08, 0.06, 0.03]))),
        ("samples", "4 samples x 3 muscles, per-muscle lsT and l0M (as N x 43 with 43)",
         (np.array([[0.31, 0.20, 0.28], [0.32, 0.19, 0.279], [0.30, 0.21, 0.281],
                    [0.305, 0.205, 0.282]]),
          np.array([0.23, 0.12, 0.25]), np.array([0.08, 0.06, 0.03]))),
    ),
    "force_length_factor": _cases(
        ("peak_a1", "optimum at full activation", (1.0, 1.0)),
        ("peak_a0", "optimum at zero activation", (1.15, 0.0)),
        ("long_a0", "a long muscle at zero activation", (1.5, 0.0)),
        ("grid", "l̄ from 0.5 to 2 x a in {0, 0.5, 1}", (_L_GRID, _A_GRID)),
        ("curve_a0", "the curve at a = 0", (_L_CURVE, np.zeros_like(_L_CURVE))),
        ("curve_a1", "the curve at a = 1", (_L_CURVE, np.ones_like(_L_CURVE))),
    ),
    "muscle_torques": _cases(
        ("flexor", "a flexion moment arm", (0.02, 75.0)),
        ("extensor", "an extension (negative) moment arm", (-0.025, 40.0)),
        ("zero_arm", "a muscle that does not cross the axis", (0.0, 80.0)),
        ("muscles", "three muscles", (np.array([0.012, -0.008, 0.0]),
                                      np.array([120.0, 60.0, 30.0]))),
        ("samples", "4 samples x 3 muscles",
         (np.array([[0.012, -0.008, 0.0], [0.011, -0.009, 0.001], [0.010, -0.010, 0.002],
                    [0.009, -0.011, 0.003]]),
          np.array([[120.0, 60.0, 30.0], [110.0, 70.0, 30.0], [100.0, 80.0, 35.0],
                    [90.0, 85.0, 40.0]]))),
    ),
}


class _Cases:
    """Student outputs and expected values of the hand-made cases, by case id."""

    def __init__(self, name, calls, expected):
        self.name, self.calls, self.expected = name, calls, expected
        self.args = {case.case_id: case.args for case in HAND_CASES[name]}

    def got(self, case_id):
        """The student's value, or None if the call failed or has the wrong shape."""
        call = self.calls[case_id]
        if not call.ok or call.value.shape != np.shape(self.expected[case_id]):
            return None
        return call.value

    def exp(self, case_id):
        return self.expected[case_id]

    def inputs(self, case_id):
        return _describe_inputs(self.name, self.args[case_id], (), ())


# ---------------------------------------------------------------------------------------------
# Diagnostics: recognise typical mistakes from the outputs on the hand-made cases.
# Each returns a list of (message, hint), most specific first.


def _diagnose_activation(cases):
    findings = []
    rising, falling = cases.got("rising"), cases.got("falling")
    if rising is not None and falling is not None:
        if np.sign(rising) == -np.sign(cases.exp("rising")) and \
                np.sign(falling) == -np.sign(cases.exp("falling")):
            return [(f"wrong sign: da must have the sign of emg − a: for "
                     f"{cases.inputs('rising')} expected da = {_fmt(cases.exp('rising'))}, got "
                     f"{_fmt(rising)}",
                     "Δa = (e − a)/τ·Δt: the active state moves towards the EMG")]
    doubled = cases.got("rising_dt2")
    if rising is not None and doubled is not None and rising != 0:
        ratio = float(doubled / rising)
        if not _nearly(ratio, cases.exp("rising_dt2") / cases.exp("rising")):
            if _nearly(ratio, 1.0):
                return [("da does not scale with dt: for dt = 0.002 s it must be twice the "
                         f"value for dt = 0.001 s, yours is the same ({_fmt(rising)})",
                         "multiply by the time step: Δa = (e − a)/τ·Δt")]
            findings.append((f"da does not scale like dt: doubling dt multiplied da by "
                             f"{_fmt(ratio)}, expected 2", "Δa = (e − a)/τ·Δt"))
    taus = {}
    for branch, case_id in (("emg > a", "rising_grid"), ("emg <= a", "falling_grid")):
        got = cases.got(case_id)
        if got is None:
            continue
        emg, a, dt = (np.broadcast_to(np.asarray(x, float), got.shape)
                      for x in cases.args[case_id])
        with np.errstate(all="ignore"):
            tau_got = (emg - a) * dt / got
            tau_expected = (emg - a) * dt / cases.exp(case_id)
        taus[branch] = (a, tau_got, tau_expected)
    formula = {"emg > a": "τ = τ_act·(0.5 + 1.5a) with τ_act = 0.01 s (activation is fast, "
                          "and slows as a grows)",
               "emg <= a": "τ = τ_deact/(0.5 + 1.5a) with τ_deact = 0.04 s (deactivation is "
                           "slow): divide by (0.5 + 1.5a)"}
    if len(taus) == 2:
        a_up, tau_up, _ = taus["emg > a"]
        a_down, _, expected_down = taus["emg <= a"]
        common = [(i, j) for i, x in enumerate(a_up) for j, y in enumerate(a_down) if x == y]
        if common and all(_nearly(tau_up[i], expected_down[j]) for i, j in common):
            i, j = common[0]
            return findings + [(f"the two branches are swapped: for emg > a and a = "
                                f"{_fmt(a_up[i])} expected tau = "
                                f"{_fmt(taus['emg > a'][2][i])} s, got {_fmt(tau_up[i])} s "
                                f"(the deactivation value)",
                                "use the activation time constant when emg > a: "
                                + formula["emg > a"])]
    for branch, (a, tau_got, tau_expected) in taus.items():
        bad = [i for i in range(a.size) if not _nearly(tau_got[i], tau_expected[i])]
        if not bad:
            continue
        i = bad[0]
        finite = np.isfinite(tau_got)
        if np.all(finite) and np.ptp(tau_got) <= 1e-9 * abs(tau_got[0]) and \
                np.ptp(tau_expected) > 0:
            findings.append((f"tau for {branch} does not change with a: for a = {_fmt(a[i])} "
                             f"expected {_fmt(tau_expected[i])} s, got {_fmt(tau_got[i])} s",
                             formula[branch]))
        elif finite[i]:
            findings.append((f"tau for {branch} is wrong: for a = {_fmt(a[i])} expected "
                             f"{_fmt(tau_expected[i])} s, got {_fmt(tau_got[i])} s",
                             formula[branch]))
    groups = cases.got("groups")
    if not findings and groups is not None and not _close(groups, cases.exp("groups")) and \
            rising is not None and falling is not None and _close(rising, cases.exp("rising")) \
            and _close(falling, cases.exp("falling")):
        findings.append((f"wrong when one group rises and the other falls: for "
                         f"{cases.inputs('groups')} expected da = "
                         f"{_fmt_array(cases.exp('groups'))}, got {_fmt_array(groups)}",
                         "each element picks its own τ: np.where(emg > a, τ_rising, "
                         "τ_falling), not one choice for the whole array"))
    return findings


def _diagnose_fibre_length(cases):
    base, expected_base = cases.got("optimal"), cases.exp("optimal")
    if base is None:
        return []
    scalars = ("optimal", "long", "lMT_up", "lsT_up", "l0M_up")
    got = {case_id: cases.got(case_id) for case_id in scalars}
    if any(value is None for value in got.values()):
        return []
    exp = {case_id: cases.exp(case_id) for case_id in scalars}
    step = 0.02  # m: lMT_up and lsT_up differ from optimal by 2 cm
    l0M = cases.args["optimal"][2]
    if all(_nearly(got[c], -exp[c]) for c in scalars):
        return [(f"wrong sign: for {cases.inputs('optimal')} expected l̄ = "
                 f"{_fmt(expected_base)}, got {_fmt(base)}",
                 "l̄ is positive: the fibre is the muscle-tendon length lMT minus the tendon "
                 "slack length lsT")]
    if _nearly(base, expected_base * l0M) and _nearly(got["l0M_up"], exp["l0M_up"] * 0.16):
        return [(f"not divided by l0M: for {cases.inputs('optimal')} expected l̄ = "
                 f"{_fmt(expected_base)}, got {_fmt(base)} (a length in m; l̄ is "
                 f"dimensionless)", "divide the fibre length by the optimal fibre length l0M")]
    slope_lMT = (got["lMT_up"] - base) / step
    slope_lsT = (got["lsT_up"] - base) / step
    expected_lMT = (exp["lMT_up"] - expected_base) / step
    expected_lsT = (exp["lsT_up"] - expected_base) / step
    if _nearly(slope_lMT, expected_lMT * l0M, 1e-3) and _nearly(slope_lsT, expected_lsT, 1e-3):
        return [(f"only lsT is divided by l0M (operator precedence): for "
                 f"{cases.inputs('optimal')} expected l̄ = {_fmt(expected_base)}, got "
                 f"{_fmt(base)}", "/ binds tighter than −: put the difference in parentheses "
                                  "before dividing by l0M")]
    if _nearly(slope_lsT, -expected_lsT, 1e-3):
        return [(f"lsT has the wrong sign: a longer tendon must give a shorter fibre (for "
                 f"{cases.inputs('lsT_up')} expected l̄ = {_fmt(exp['lsT_up'])}, got "
                 f"{_fmt(got['lsT_up'])})", "subtract the tendon slack length lsT from lMT")]
    if abs(slope_lsT) <= 1e-9 * max(abs(expected_lsT), 1):
        return [("l̄ does not change with lsT: the tendon slack length must be subtracted "
                 "from lMT", "subtract the tendon slack length lsT from lMT")]
    scale = got["l0M_up"] / base if base != 0 else float("nan")
    expected_scale = exp["l0M_up"] / expected_base
    if not _nearly(scale, expected_scale, 1e-3):
        if _nearly(scale, 1.0, 1e-3):
            message = "l̄ does not change with l0M: divide by the optimal fibre length"
        elif _nearly(scale, 1 / expected_scale, 1e-3):
            message = "multiplied by l0M: divide by the optimal fibre length instead"
        elif _nearly(scale, expected_scale ** 2, 1e-3):
            message = "divided by l0M twice"
        else:
            message = (f"l̄ does not scale as 1/l0M: doubling l0M must halve l̄, yours "
                       f"changed by a factor of {_fmt(scale)}")
        return [(message, "divide (once) by the optimal fibre length l0M")]
    return []


def _curve_peak(values):
    """l̄ of the interior maximum of a curve on _L_CURVE, or None at an end or not finite."""
    if values is None or not np.all(np.isfinite(values)):
        return None
    i = int(np.argmax(values))
    return float(_L_CURVE[i]) if 0 < i < values.size - 1 else None


def _diagnose_force_length(cases):
    grid, curve0, curve1 = cases.got("grid"), cases.got("curve_a0"), cases.got("curve_a1")
    if grid is not None and not _close(grid, cases.exp("grid")) and \
            _nearly_array(grid, cases.exp("grid") * _A_GRID):
        return [("F_FL is multiplied by a: the pipeline computes F^M = F0M·a·F_FL itself, "
                 "F_FL has no factor a", "remove the factor a: a only moves the optimum")]
    if curve1 is None or curve0 is None:
        return []
    expected0, expected1 = cases.exp("curve_a0"), cases.exp("curve_a1")
    optimum0, optimum1 = _curve_peak(expected0), _curve_peak(expected1)
    lowest = int(np.argmin(curve1))
    if 0 < lowest < curve1.size - 1 and abs(_L_CURVE[lowest] - optimum1) < 0.02:
        return [(f"F_FL has a minimum instead of a maximum at the optimum (got "
                 f"{_fmt(curve1[lowest])} at l̄ = {_fmt(_L_CURVE[lowest])}, a = 1): a minus "
                 f"sign is missing in the exponent", "F_FL = exp(−x²), x = (l̄ − l0(a))/0.45")]
    # Symmetry about the student's own peak when the curve has one: a curve that is merely
    # shifted (e.g. l0 = 1 + 0.15·a) is symmetric about its peak and is diagnosed below.
    centre = _curve_peak(curve1) or optimum1
    left, right = (int(np.argmin(np.abs(_L_CURVE - (centre + d)))) for d in (-0.3, 0.3))
    if np.all(np.isfinite(curve1)) and not _nearly(curve1[left], curve1[right], 1e-3):
        return [(f"F_FL is not symmetric about its optimum: at a = 1, l̄ = "
                 f"{_fmt(_L_CURVE[left])} gives {_fmt(curve1[left])} but l̄ = "
                 f"{_fmt(_L_CURVE[right])} gives {_fmt(curve1[right])}: did you forget the "
                 f"square?", "F_FL = exp(−x²) with x = (l̄ − l0(a))/0.45: square x")]
    both = np.concatenate([curve0, curve1])
    if np.all(np.isfinite(both)) and both.max() > 1 + 1e-9:
        i = int(np.argmax(both)) % curve0.size
        a = 0 if np.argmax(both) < curve0.size else 1
        return [(f"F_FL exceeds 1 (got {_fmt(both.max())} for l̄ = {_fmt(_L_CURVE[i])}, "
                 f"a = {a}): it must peak at 1 at the optimum",
                 GENERAL_HINT["force_length_factor"])]
    peak0, peak1 = _curve_peak(curve0), _curve_peak(curve1)
    if peak0 is not None and peak1 is not None:
        step = 1.5 * (_L_CURVE[1] - _L_CURVE[0])
        if abs(peak0 - optimum0) > step or abs(peak1 - optimum1) > step:
            if abs(peak0 - peak1) < step:
                message = (f"the optimum does not move with activation: at a = 0 it should be "
                           f"at l̄ = {_fmt(optimum0)} and at a = 1 at l̄ = {_fmt(optimum1)}, "
                           f"yours stays at {_fmt(peak0)}")
            elif (peak0 - peak1) * (optimum0 - optimum1) < 0:
                message = (f"the optimum moves the wrong way with activation: at a = 0 "
                           f"expected l̄ = {_fmt(optimum0)}, yours is at {_fmt(peak0)}")
            else:
                message = (f"the optimum is at the wrong length: at a = 0 expected l̄ = "
                           f"{_fmt(optimum0)}, yours is at {_fmt(peak0)}; at a = 1 expected "
                           f"{_fmt(optimum1)}, yours {_fmt(peak1)}")
            return [(message, "l0(a) = 1 + 0.15·(1 − a): longer at low activation, 1 at "
                              "a = 1")]
        if not _nearly(curve1.max(), expected1.max(), 1e-3):
            return [(f"the peak of F_FL is {_fmt(curve1.max())}, expected "
                     f"{_fmt(expected1.max())}", "F_FL = exp(−x²) is 1 at the optimum")]
        width, expected_width = _width(curve1, peak1), _width(expected1, optimum1)
        if width is not None and not _nearly(width, expected_width, 1e-2):
            return [(f"the curve's width is wrong: F_FL must fall to 1/e = 0.37 at "
                     f"{_fmt(expected_width)} from the optimum, yours does at {_fmt(width)}",
                     "divide (l̄ − l0(a)) by 0.45 before squaring")]
    return []


def _width(values, optimum):
    """Distance from the optimum where a Gaussian-like curve falls to 1/e (median estimate)."""
    inside = (values > 0.05) & (values < 0.95)
    if not np.any(inside):
        return None
    with np.errstate(all="ignore"):
        widths = np.abs(_L_CURVE[inside] - optimum) / np.sqrt(-np.log(values[inside]))
    widths = widths[np.isfinite(widths)]
    return float(np.median(widths)) if widths.size else None


def _diagnose_torques(cases):
    findings = []
    zero = cases.calls["zero_arm"]
    divided = zero.problem.startswith("divides by zero") or (
        zero.ok and zero.value.size == 1 and not np.isfinite(zero.value).all())
    if divided:
        what = f"returns {_fmt(zero.value.ravel()[0])}" if zero.ok else "divides by zero"
        findings.append((f"{what} for {cases.inputs('zero_arm')}: multiply L by F^M, don't "
                         f"divide", GENERAL_HINT["muscle_torques"]))
    flexor, extensor = cases.got("flexor"), cases.got("extensor")
    if flexor is None or extensor is None:
        return findings
    ratio = flexor / cases.exp("flexor")
    if _nearly(extensor / cases.exp("extensor"), ratio) and not _nearly(ratio, 1.0):
        if _nearly(ratio, -1.0):
            findings.append((f"wrong sign: for {cases.inputs('flexor')} expected T = "
                             f"{_fmt(cases.exp('flexor'))} N·m, got {_fmt(flexor)} N·m",
                             "a positive (flexion) moment arm gives a positive (flexion) "
                             "torque: T = L·F^M"))
        else:
            findings.append((f"off by a factor of {_fmt(ratio)}: for {cases.inputs('flexor')} "
                             f"expected T = {_fmt(cases.exp('flexor'))} N·m, got "
                             f"{_fmt(flexor)} N·m",
                             "L is in m and F^M in N, so L·F^M is already in N·m: no unit "
                             "conversion"))
    return findings


DIAGNOSE = {
    "activation_increment": _diagnose_activation,
    "normalized_fibre_length": _diagnose_fibre_length,
    "force_length_factor": _diagnose_force_length,
    "muscle_torques": _diagnose_torques,
}


def _returns_an_input(name, args, got, expected):
    """The parameter name when the function hands back one of its inputs unchanged."""
    for parameter, value in zip(PARAMETERS[name], args):
        value = np.asarray(value, dtype=np.float64)
        if value.shape == got.shape and np.array_equal(value, got) and \
                not _close(value, expected):
            return parameter
    return None


# ---------------------------------------------------------------------------------------------
# The three checks


def _inputs_named(message):
    """The 'for <inputs>' part of a message ('' when none), to avoid saying it twice."""
    start = message.find("for ")
    end = message.find(" expected", start)
    return message[start:end] if start >= 0 and end > start else "\0"


_EXCEPTION_PREFIXES = ("your function uses `if`", "broadcasting failed", "uses a matrix",
                       "divides by zero", "raised ", "returned ", "calls ")


def _check_hand_cases(name, calls, reference):
    cases = HAND_CASES[name]
    expected = {case.case_id: reference.hand[name][case.case_id] for case in cases}
    problems = []
    right = 0
    for case in cases:
        call = calls[case.case_id]
        if not call.ok:
            problems.append((f"{call.problem} (for {_describe_inputs(name, case.args, (), ())})",
                             call.hint))
            continue
        message, hint, _ = compare_values(name, case.args, call.value, expected[case.case_id])
        if not message:
            right += 1
            continue
        returned = _returns_an_input(name, case.args, call.value, expected[case.case_id])
        if returned:
            message = f"returns its input `{returned}` unchanged ({message})"
            hint = GENERAL_HINT[name]
        problems.append((message, hint))
    if right == len(cases):
        return _result(name, "hand_cases", True, 1.0,
                       f"matches the reference on {len(cases)} hand-made cases",
                       n_cases=len(cases))
    # Exceptions name the problem better than the values they prevented.
    problems.sort(key=lambda problem: not problem[0].startswith(_EXCEPTION_PREFIXES))
    with np.errstate(all="ignore"):
        findings = DIAGNOSE[name](_Cases(name, calls, expected)) + problems
    # The most specific finding first, then one more of another kind if there is.
    message, hint = findings[0]
    others = [m for m, _ in findings[1:] if m.split(":")[0] != message.split(":")[0]
              and _inputs_named(m) not in message]
    if others and not message.startswith("your function uses `if`"):
        message += f"; also: {others[0]}"
    return _result(name, "hand_cases", False, right / len(cases),
                   f"{len(cases) - right} of {len(cases)} hand-made cases wrong: {message}",
                   hint, n_cases=len(cases))


def _sample_where(case, group_names=None):
    """Describe element (i, j) of a full-dataset array: sample, time and muscle or group."""
    time = case.inputs["time"]
    columns = group_names or case.inputs["muscles"]

    def where(index):
        i, j = index
        column = f"{columns[j]} group" if group_names else f"muscle {columns[j]}"
        return f"sample {i} (t = {_fmt(time[i])} s), {column}"
    return where


def _compare_on_dataset(name, call, args, expected, where):
    """(message, hint, fraction right) for one full-dataset call."""
    if not call.ok:
        return call.problem, call.hint, 0.0
    message, hint, fraction = compare_values(name, args, call.value, expected, where)
    if message and call.value.shape == expected.shape and call.value.ndim == 2:
        # The inputs of that element are named by the sample/muscle; add them for context.
        index = np.unravel_index(int(np.argmin(close_mask(call.value, expected))),
                                 expected.shape)
        message = f"{message} (inputs {_describe_inputs(name, args, index, expected.shape)})"
    return message, hint, fraction


def _full_dataset(name, function, case, record):
    """Run the full-dataset check on a DatasetCase; ``record(call)`` collects the calls."""
    from .muscles import GROUP_NAMES
    from .pipeline import integrate_activation, map_activations_to_muscles

    expected, inputs = case.expected, case.inputs
    n, m = inputs["lMT"].shape
    parts = []   # (weight, message, hint, fraction)
    notes = []
    if name == "activation_increment":
        emg, activation = expected["emg"], expected["activation"]
        dt = np.diff(inputs["time"])[:, None]
        args = (emg[:-1], activation[:-1], dt)
        call = record(call_student(name, function, args))
        parts.append((0.5,) + _compare_on_dataset(
            name, call, args, expected["increment"], _sample_where(case, GROUP_NAMES)))
        if call.ok:
            printed = _PrintCounter()
            try:
                with quiet_numerics(printed):
                    trajectory = integrate_activation(function, emg, inputs["time"])
            except (KeyboardInterrupt, CheckTimeout):
                raise
            except WorkshopError as error:
                parts.append((0.5, f"the Euler integration failed: {error}",
                              GENERAL_HINT[name], 0.0))
            except BaseException as error:  # noqa: BLE001
                problem, hint = describe_exception(function, error)
                parts.append((0.5, f"the Euler integration failed: {problem}", hint, 0.0))
            else:
                message, hint, fraction = compare_values(
                    name, (), trajectory, activation, _sample_where(case, GROUP_NAMES))
                if message:
                    message = ("the activation a(t) integrated with your increment differs: "
                               + message.replace("expected da", "expected a")
                               .replace("got", "got a =", 1).replace("a = a =", "a ="))
                parts.append((0.5, message, hint, fraction))
            if printed.characters:
                notes.append(f"your function printed {printed.characters} characters during "
                             f"the Euler loop of {n} samples; they were not shown")
        else:
            parts.append((0.5, "", "", 0.0))
        shape_text = f"{n}×2 samples"
        figure = ", ".join(
            f"peak {group} activation {_fmt(activation[:, g].max())} at t = "
            f"{_fmt(inputs['time'][int(np.argmax(activation[:, g]))])} s"
            for g, group in enumerate(GROUP_NAMES))
    elif name == "normalized_fibre_length":
        args = (inputs["lMT"], inputs["lsT"], inputs["l0M"])
        call = record(call_student(name, function, args))
        parts.append((1.0,) + _compare_on_dataset(name, call, args, expected["l_norm"],
                                                  _sample_where(case)))
        shape_text = f"{n}×{m} samples"
        figure = _muscle_range(case, expected["l_norm"], "l̄")
    elif name == "force_length_factor":
        muscle_activation = map_activations_to_muscles(expected["activation"],
                                                       inputs["muscles"])
        args = (expected["l_norm"], muscle_activation)
        call = record(call_student(name, function, args))
        parts.append((1.0,) + _compare_on_dataset(name, call, args, expected["force_length"],
                                                  _sample_where(case)))
        shape_text = f"{n}×{m} samples"
        figure = _muscle_range(case, expected["force_length"], "F_FL")
    else:
        muscle_activation = map_activations_to_muscles(expected["activation"],
                                                       inputs["muscles"])
        muscle_force = inputs["F0M"] * muscle_activation * expected["force_length"]
        figures = []
        for axis, arm in (("flexion", "L_flex"), ("deviation", "L_dev")):
            args = (inputs[arm], muscle_force)
            call = record(call_student(name, function, args))
            message, hint, fraction = _compare_on_dataset(
                name, call, args, expected[f"torque_{axis}"], _sample_where(case))
            parts.append((0.5, f"{axis}: {message}" if message else "", hint, fraction))
            total = expected[f"torque_{axis}"].sum(axis=1)
            peak = int(np.argmax(np.abs(total)))
            figures.append(f"peak {axis} torque {_fmt(total[peak])} N·m at t = "
                           f"{_fmt(inputs['time'][peak])} s")
        shape_text = f"{n}×{m} samples (flexion and deviation)"
        figure = ", ".join(figures)
    score = sum(weight * fraction for weight, _, _, fraction in parts)
    failed = [(message, hint) for _, message, hint, fraction in parts if message]
    source = f" ({Path(case.label).name})" if case.label else ""
    note = "".join(f" ({text})" for text in notes)
    if not failed:
        return _result(name, "full_dataset", True, 1.0,
                       f"matches the reference on {shape_text} of the full dataset{source}: "
                       f"{figure}{note}", shape=shape_text, figure=figure + note)
    return _result(name, "full_dataset", False, score,
                   f"differs on the full dataset{source}: {failed[0][0]}{note}", failed[0][1],
                   shape=shape_text)


def _muscle_range(case, values, symbol):
    muscles = case.inputs["muscles"]
    muscle = "EDCL" if "EDCL" in muscles else muscles[0]
    column = values[:, muscles.index(muscle)]
    return f"{symbol} of {muscle} from {_fmt(column.min())} to {_fmt(column.max())}"


def _check_inputs_unchanged(name, calls):
    modified = sorted({parameter for call in calls for parameter in call.modified})
    if modified:
        names = ", ".join(f"`{parameter}`" for parameter in modified)
        return _result(name, "inputs_unchanged", False, 0.0,
                       f"modifies its input {names} in place", "compute a new array (e.g. "
                       "`x = a * b`) instead of changing an input (`a *= b`, `a[...] = ...`): "
                       "the caller still needs it")
    if not any(call.ok for call in calls):
        return _result(name, "inputs_unchanged", False, 0.0,
                       f"could not be checked: {calls[0].problem}" if calls else
                       "could not be checked", calls[0].hint if calls else "")
    return _result(name, "inputs_unchanged", True, 1.0, "leaves its inputs unchanged")


# ---------------------------------------------------------------------------------------------
# Entry points


def _resolve_reference(reference):
    if reference is None:
        return load_reference()
    if isinstance(reference, (str, Path)):
        return Reference.load(reference)
    return reference


def _stale_hand_cases(name, reference):
    stored_keys = reference.hand_keys.get(name, {})
    for case in HAND_CASES[name]:
        if case.case_id not in reference.hand.get(name, {}) or \
                stored_keys.get(case.case_id) != hand_case_key(case.args):
            return case.case_id
    return None


class CheckTimeout(BaseException):
    """Raised in the main thread by check()'s alarm (a BaseException, like
    KeyboardInterrupt, so student code's `except Exception` cannot swallow it)."""


@contextlib.contextmanager
def time_limit(seconds):
    """Raise CheckTimeout after ``seconds`` of wall-clock time, where that is possible.

    Only in the main thread, on systems with SIGALRM, and when nobody else uses the alarm
    (a grader's own machinery keeps its handler); elsewhere it does nothing.
    """
    usable = (hasattr(signal, "SIGALRM") and threading.current_thread() is
              threading.main_thread() and signal.getsignal(signal.SIGALRM) in
              (signal.SIG_DFL, None) and signal.getitimer(signal.ITIMER_REAL)[0] == 0)
    if not usable:
        yield
        return

    def expire(signum, frame):
        raise CheckTimeout()
    signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, signal.SIG_DFL)


def run_checks(function_name, function, dataset=None, reference=None):
    """The visible checks of one exercise function; never raises.

    Parameters
    ----------
    function_name : str
        One of :data:`workshop_lib.model.EXERCISE_NAMES`.
    function : callable
        The implementation to check (the student's, a submission's, or the solution's).
    dataset : Dataset or DatasetCase, optional
        Where to run the full-dataset check. Default: the reference's self-contained case
        (a reference saved with ``include_inputs=True``) if it has one, else the default
        dataset of :func:`workshop_lib.load_dataset` (loaded once per session). If no dataset
        can be loaded, or it is not in a baked reference, that check is skipped.
    reference : Reference or path, optional
        Default: :func:`workshop_lib.reference.load_reference`.

    Returns
    -------
    list of CheckResult
        One per kind in :data:`CHECK_KINDS` (``hand_cases``, ``full_dataset``,
        ``inputs_unchanged``), in that order.
    """
    try:
        return _run_checks(function_name, function, dataset, reference)
    except KeyboardInterrupt:
        raise
    except CheckTimeout:
        problem, hint = describe_exception(None, CheckTimeout())
        return _uniform(function_name, problem, hint, "failed")
    except BaseException as error:  # noqa: BLE001  (a check must never show a traceback)
        name = function_name if function_name in EXERCISE_NAMES else str(function_name)
        message = (f"internal error in the checks (not in your code): "
                   f"{type(error).__name__}: {error}")
        return [CheckResult(f"{name}.{kind}", name, False, 0.0, POINTS[kind], message,
                            "tell your instructor", "unavailable") for kind in CHECK_KINDS]


def _run_checks(name, function, dataset, reference):
    if name not in EXERCISE_NAMES:
        return [CheckResult(f"{name}.hand_cases", str(name), False, 0.0, 0.0,
                            f"unknown exercise {name!r}: expected one of "
                            f"{', '.join(EXERCISE_NAMES)}", "check the spelling",
                            "unavailable")]
    if not callable(function):
        return _uniform(name, f"no function named {name} in {STUDENT_FILE}",
                        f"restore the function {name}(...) with its original signature",
                        "failed")
    try:
        reference = _resolve_reference(reference)
    except ReferenceUnavailable as error:
        return _uniform(name, str(error), "tell your instructor", "unavailable")
    stale = _stale_hand_cases(name, reference)
    if stale:
        return _uniform(name, f"the reference ({reference.source}) has no value for the "
                              f"hand-made case {name}/{stale}: it was baked for other cases",
                        "rebuild it with workshop_lib.reference.build_reference_bundle",
                        "unavailable")

    calls = {case.case_id: call_student(name, function, case.args)
             for case in HAND_CASES[name]}
    if any(call.kind == "not_implemented" for call in calls.values()):
        return _not_implemented(name)
    all_calls = list(calls.values())
    hand = _check_hand_cases(name, calls, reference)

    case, reason = _dataset_case(dataset, reference)
    if case is None:
        full = _result(name, "full_dataset", False, 0.0,
                       f"not checked: {reason}; the hand-made cases were checked",
                       "", "skipped")
        full.hint = ""
    else:
        def record(call):
            all_calls.append(call)
            return call
        full = _full_dataset(name, function, case, record)
        if any(call.kind == "not_implemented" for call in all_calls):
            return _not_implemented(name)
    return [hand, full, _check_inputs_unchanged(name, all_calls)]


_DATASETS = {}


def _default_dataset():
    """load_dataset() once per data folder and session: (Dataset or None, reason)."""
    from .data import load_dataset, resolve_data_dir

    key = str(resolve_data_dir())
    if key not in _DATASETS:
        try:
            _DATASETS[key] = (load_dataset(), "")
        except WorkshopError as error:
            _DATASETS[key] = (None, f"the dataset could not be loaded ({error})")
    return _DATASETS[key]


def _dataset_case(dataset, reference):
    """(DatasetCase or None, reason it is None)."""
    if isinstance(dataset, DatasetCase):
        return dataset, ""
    if dataset is None:
        own = reference.self_contained_case()
        if own is not None:
            return own, ""
        dataset, reason = _default_dataset()
        if dataset is None:
            return None, reason
    case = reference.for_dataset(dataset)
    if case is None:
        return None, (f"this dataset ({getattr(dataset, 'source', '')}) is not in the baked "
                      f"reference, which knows only the workshop's own data")
    return case, ""


# ---------------------------------------------------------------------------------------------
# The notebook's report


class CheckReport:
    """The results of :func:`check`, printed as a short verdict per function.

    ``str(report)`` gives plain text, ``_repr_html_`` the notebook's rendering; ``results``
    holds the :class:`CheckResult` objects, ``passed`` is True when every check passed.
    """

    def __init__(self, results, notes=()):
        self.results = list(results)
        self.notes = list(notes)

    @property
    def passed(self):
        return bool(self.results) and all(result.passed for result in self.results)

    @property
    def earned(self):
        return sum(result.earned for result in self.results)

    @property
    def points(self):
        return sum(result.points for result in self.results)

    def functions(self):
        seen = []
        for result in self.results:
            if result.function not in seen:
                seen.append(result.function)
        return seen

    def lines(self):
        """[(ok, headline, [(detail, hint), ...])] per function: the report's content."""
        out = []
        for function in self.functions():
            results = [r for r in self.results if r.function == function]
            by_kind = {r.kind: r for r in results}
            statuses = {r.status for r in results}
            if statuses == {"not_implemented"} or len({r.message for r in results}) == 1 \
                    and not results[0].passed:
                out.append((False, f"{function}: {results[0].message}",
                            [("", results[0].hint)]))
                continue
            hand, full = by_kind.get("hand_cases"), by_kind.get("full_dataset")
            failed = [r for r in results if not r.passed and r.status != "skipped"]
            if not failed and hand is not None:
                n_cases = hand.details.get("n_cases", 0)
                if full is not None and full.passed:
                    headline = (f"{function} matches the reference on "
                                f"{full.details.get('shape', '')} of the full dataset and "
                                f"{n_cases} hand-made cases: {full.details.get('figure', '')}")
                else:
                    reason = full.message if full is not None else "not run"
                    headline = (f"{function} matches the reference on {n_cases} hand-made "
                                f"cases (full dataset {reason})")
                out.append((True, headline, []))
                continue
            details = [(f"{CHECK_LABELS.get(r.kind, r.kind)}: {r.message}", r.hint)
                       for r in results if not r.passed]
            out.append((False, f"{function} ({_fmt(sum(r.earned for r in results))} of "
                               f"{_fmt(sum(r.points for r in results))} points)", details))
        return out

    def __str__(self):
        text = []
        for ok, headline, details in self.lines():
            text.append(f"{'✓' if ok else '✗'} {headline}")
            for detail, hint in details:
                if detail:
                    text.append(f"    {detail}")
                if hint:
                    text.append(f"    hint: {hint}")
        text.extend(f"note: {note}" for note in self.notes)
        return "\n".join(text) if text else "no checks were run"

    __repr__ = __str__

    def _repr_html_(self):
        rows = []
        for ok, headline, details in self.lines():
            colour = "#1a7f37" if ok else "#cf222e"
            mark = "✓" if ok else "✗"
            items = "".join(
                (f"<div style='margin-left:1.6em'>{html.escape(detail)}</div>" if detail else "")
                + (f"<div style='margin-left:1.6em;color:#57606a'>hint: {html.escape(hint)}"
                   f"</div>" if hint else "")
                for detail, hint in details)
            rows.append(f"<div><span style='color:{colour};font-weight:bold'>{mark}</span> "
                        f"{html.escape(headline)}{items}</div>")
        rows.extend(f"<div style='color:#57606a'>note: {html.escape(note)}</div>"
                    for note in self.notes)
        return "<div style='font-family:monospace;line-height:1.5'>" + "".join(rows) + "</div>"


def _student_functions():
    """(ModelFunctions or None, problem) for workshop_lib/exercises.py, reloaded."""
    from .model import student_functions

    try:
        return student_functions(), ""
    except KeyboardInterrupt:
        raise
    except SyntaxError as error:
        line = f" line {error.lineno}" if error.lineno else ""
        return None, f"{STUDENT_FILE} has a syntax error on{line}: {error.msg}"
    except WorkshopError as error:
        return None, str(error)
    except BaseException as error:  # noqa: BLE001
        problem, _ = describe_exception(lambda: None, error)
        return None, f"{STUDENT_FILE} fails on import: {problem}"


def _functions_for(functions):
    """(ModelFunctions-like with .get, problem) from None, a ModelFunctions, a kind or a dict."""
    if functions is None and os.environ.get(MODEL_ENV_VAR, "student") == "student":
        return _student_functions()
    if functions is None:
        functions = os.environ[MODEL_ENV_VAR]
    if isinstance(functions, str):
        from .model import get_model_functions

        try:
            return get_model_functions(functions), ""
        except KeyboardInterrupt:
            raise
        except BaseException as error:  # noqa: BLE001
            return None, f"could not load the model {functions!r}: {error}"
    if isinstance(functions, dict):
        class _Functions:
            get = staticmethod(functions.get)
        return _Functions(), ""
    return functions, ""


def check(function_name, functions=None, dataset=None, reference=None):
    """Check one exercise function (or several) and return a printable report.

    The notebook's entry point: ``check("force_length_factor")``. Never shows a traceback.

    Parameters
    ----------
    function_name : str, callable or list of str
        An exercise name (or the function itself, or a list of names, or "all").
    functions : ModelFunctions, str or dict, optional
        Default: the student's functions, reloaded from workshop_lib/exercises.py so edits
        count; with ``$WORKSHOP_MODEL`` set (e.g. ``solution`` for instructors and CI), that
        model, as the notebooks use it. A string is passed to
        :func:`workshop_lib.model.get_model_functions` ('student', 'solution' or a path to
        a .py file).
    dataset : Dataset, optional
        Default: :func:`workshop_lib.load_dataset` (cached for the session).
    reference : Reference or path, optional
        Default: :func:`workshop_lib.reference.load_reference`.

    Returns
    -------
    CheckReport
    """
    if function_name == "all":
        names = list(EXERCISE_NAMES)
    elif isinstance(function_name, (list, tuple)):
        names = list(function_name)
    elif callable(function_name):
        names = [getattr(function_name, "__name__", str(function_name))]
    else:
        names = [function_name]
    unknown = [name for name in names if name not in EXERCISE_NAMES]
    if unknown:
        results = [CheckResult(f"{name}.hand_cases", str(name), False, 0.0, 0.0,
                               f"unknown exercise {name!r}: expected one of "
                               f"{', '.join(EXERCISE_NAMES)}", "check the spelling",
                               "unavailable") for name in unknown]
        return CheckReport(results)
    loaded, problem = _functions_for(functions)
    if loaded is None:
        return CheckReport([result for name in names for result in
                            _uniform(name, problem, "fix it, save the file and run the check "
                                                    "cell again", "failed")])
    notes = []
    if functions is None and os.environ.get(MODEL_ENV_VAR, "student") != "student":
        notes.append(f"checked the {os.environ[MODEL_ENV_VAR]!r} model ({MODEL_ENV_VAR} is set)")
    results = []
    for name in names:
        function = loaded.get(name) if not callable(function_name) or len(names) > 1 \
            else function_name
        try:
            with time_limit(CHECK_TIME_LIMIT_S):
                results.extend(run_checks(name, function, dataset, reference))
        except CheckTimeout:  # fired between two calls of the function: same verdict
            problem, hint = describe_exception(None, CheckTimeout())
            results.extend(_uniform(name, problem, hint, "failed"))
        except KeyboardInterrupt:
            results.extend(_uniform(name, "the check was interrupted (by the stop button?): "
                                          "did your function get stuck in a loop?",
                                    "run the check cell again once the function returns "
                                    "quickly", "failed"))
            notes.append("interrupted: the checks after this one were not run")
            break
    return CheckReport(results, notes)


def check_all(functions=None, dataset=None, reference=None):
    """:func:`check` of the four exercise functions, in the workshop's order."""
    return check("all", functions, dataset, reference)
