"""The hidden checks: drawn for each submission in each run, scored in the grader.

The checks themselves (their generators) live in ``tests/hidden/hidden_checks.py``, which the
student release leaves out. :class:`HiddenChecks` loads that file and the solution's
intermediates once per grading run; :meth:`HiddenChecks.draw` then builds one submission's
inputs from a generator seeded by the run's secret seed and the submission's identity (its
raw entry name), and computes every expected output on those draws with the solution
functions, in the grader. So the inputs differ between students and between runs, and the
only secret is the seed: drawn fresh for each run (:func:`new_seed`), written only into the
instructor's output folder, and given back with ``grade --seed`` to reproduce a run.
:func:`run_hidden_check` sends a check's inputs to the submission's sandboxed process,
compares what comes back in the grader, and returns a
:class:`~workshop_lib.checks.CheckResult` (``visible=False``) whose message says only
passed/failed and how many cases: never the inputs or the expected values.
"""

from __future__ import annotations

import hashlib
import importlib.util
import secrets
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..checks.compare import close_mask
from ..checks.outcome import CheckResult
from ..errors import WorkshopError
from ..model.chain import INITIAL_ACTIVATION, simulate
from .sandbox import SubmissionStopped

#: The instructor-only file that defines the hidden checks.
HIDDEN_CHECKS_PATH = Path(__file__).resolve().parents[2] / "tests" / "hidden" / "hidden_checks.py"


class GradingError(WorkshopError):
    """A grading or release problem the instructor must fix (one line)."""


@dataclass
class HiddenCheck:
    """A hidden check with its inputs and the solution's outputs (never sent to students)."""

    check_id: str
    function: str
    points: float
    kind: str                                   # 'values', 'no-mutation' or 'trajectory'
    cases: list
    expected: list = field(default_factory=list)


def load_hidden_module(path=None):
    """Import the hidden checks' file by path (it is not a package and not a test module)."""
    path = Path(path or HIDDEN_CHECKS_PATH)
    if not path.is_file():
        raise GradingError(f"{path}: hidden checks not found (grading needs the instructor's "
                           f"copy of the workbook, with tests/hidden/)")
    spec = importlib.util.spec_from_file_location("_workshop_hidden_checks", path)
    if spec is None or spec.loader is None:
        raise GradingError(f"{path}: cannot be imported as a Python file")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def reference_intermediates(dataset, solution):
    """The solution's intermediates on ``dataset`` that the hidden checks take as inputs."""
    results = simulate(dataset, solution)
    return {"emg": results.emg, "activation": results.activation,
            "muscle_activation": results.muscle_activation, "l_norm": results.l_norm,
            "muscle_force": results.muscle_force, "L_flex": results.L_flex,
            "L_dev": results.L_dev}


#: Bits of a run's seed.
SEED_BITS = 128


def new_seed():
    """A fresh secret seed for one grading run."""
    return secrets.randbits(SEED_BITS)


def seed_text(seed):
    """The seed as ``grade --seed`` takes it (hexadecimal)."""
    return f"{seed:#x}"


def parse_seed(text):
    """``--seed``'s value (hexadecimal, as :func:`seed_text` writes it) as an int."""
    try:
        seed = int(text, 16)
    except ValueError:
        raise GradingError(f"--seed: expected the hexadecimal seed of a run (as in its "
                           f"hidden_seed.txt, e.g. 0x3f2a...), got {text!r}") from None
    if not 0 <= seed < 2 ** SEED_BITS:
        raise GradingError(f"--seed: expected a seed of at most {SEED_BITS} bits, got {text!r}")
    return seed


def submission_generator(seed, identity):
    """The generator of one submission's hidden inputs: the run's ``seed`` and the
    submission's ``identity`` (bytes: its raw entry name), through numpy's SeedSequence."""
    digest = hashlib.sha256(identity).digest()
    key = tuple(int.from_bytes(digest[i:i + 4], "little") for i in range(0, len(digest), 4))
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


class HiddenChecks:
    """The hidden checks of one grading run: the generators, the solution's intermediates and
    the run's seed, loaded once; each submission's inputs drawn by :meth:`draw`.

    Parameters
    ----------
    dataset : Dataset
    solution : ModelFunctions
        The reference functions (solutions/exercises.py).
    seed : int
        The run's secret seed (:func:`new_seed`, or ``grade --seed``).
    path : str or Path, optional
        The hidden checks' file (default :data:`HIDDEN_CHECKS_PATH`).

    Raises
    ------
    GradingError
        The file is missing, or its checks' ids, functions, points or numbers of cases
        depend on the draws (the gradebook's columns must not).
    """

    def __init__(self, dataset, solution, seed, path=None):
        self.module = load_hidden_module(path)
        self.dataset = dataset
        self.solution = solution
        self.seed = int(seed)
        self.reference = reference_intermediates(dataset, solution)
        self._fixed: dict[str, HiddenCheck] = {}
        # The columns: the layout of any draw (an entry name is never empty).
        self.checks = self.draw(b"")
        self.draw(b"\0")                   # a second draw must have the same layout

    @staticmethod
    def _layout(checks):
        return [(c.check_id, c.function, c.points, c.kind, len(c.cases)) for c in checks]

    def draw(self, identity):
        """The hidden checks of the submission ``identity`` (bytes) in this run, with the
        solution's outputs on its inputs (a list of HiddenCheck)."""
        rng = submission_generator(self.seed, identity)
        checks = []
        with np.errstate(all="ignore"):
            for spec in self.module.build_hidden_checks(self.dataset, self.reference, rng):
                if spec.get("fixed") and spec["check_id"] in self._fixed:
                    # The public dataset's cases: the same in every draw, computed once.
                    checks.append(self._fixed[spec["check_id"]])
                    continue
                hidden = HiddenCheck(spec["check_id"], spec["function"],
                                     float(spec["points"]), spec["kind"],
                                     [tuple(case) for case in spec["cases"]])
                if hidden.kind == "trajectory":
                    hidden.expected = [self.reference["activation"] for _ in hidden.cases]
                else:
                    function = self.solution.get(hidden.function)
                    hidden.expected = [np.asarray(function(*case), dtype=np.float64)
                                       for case in hidden.cases]
                if spec.get("fixed"):
                    self._fixed[hidden.check_id] = hidden
                checks.append(hidden)
        if hasattr(self, "checks") and self._layout(checks) != self._layout(self.checks):
            raise GradingError(f"{self.module.__file__}: the hidden checks' ids, points or "
                               f"numbers of cases depend on the draws (they must not)")
        return checks


def outputs_match(result, expected):
    """True when ``result`` has the expected shape, the same NaN and inf, and the values
    within the checks' one tolerance (:func:`workshop_lib.checks.compare.close_mask`)."""
    if result is None:
        return False
    try:
        got = np.asarray(result, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    if got.shape != expected.shape:
        return False
    if not np.array_equal(np.isnan(got), np.isnan(expected)):
        return False
    finite = np.isfinite(expected)
    if not np.array_equal(np.isfinite(got), finite):
        return False
    # The checks' own tolerance (workshop_lib.checks.compare), on the finite elements.
    return bool(np.all(close_mask(got[finite], expected[finite])))


def _copy_case(case):
    return tuple(np.array(value, copy=True) if isinstance(value, np.ndarray) else value
                 for value in case)


def _case_passes(check, process, case, expected):
    if check.kind == "trajectory":
        emg, dt = case
        trajectory = process.euler(check.function, emg, dt, INITIAL_ACTIVATION)
        return outputs_match(trajectory, expected)
    # Send copies: the proxy writes the child's in-place changes back into them.
    sent = _copy_case(case)
    result = process.call(check.function, sent)
    if check.kind == "no-mutation":
        # As the visible "inputs unchanged" judges it: a call that returned numbers, with its
        # inputs as they were; how right the numbers are is the values checks' (a wrong
        # value scored here too read "✓ inputs unchanged" and "✗ no mutation").
        return _is_numbers(result) and all(
            not isinstance(original, np.ndarray)
            or np.array_equal(original, after, equal_nan=True)
            for original, after in zip(case, sent))
    return outputs_match(result, expected)


def _is_numbers(result):
    """True when ``result`` is a value the checks can compare (numbers, any shape)."""
    if result is None:
        return False
    try:
        np.asarray(result, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        return False
    return True


def run_hidden_check(check, process):
    """Score ``check`` against the submission running in ``process`` (a SubmissionProcess).

    Partial credit: the fraction of the check's cases that pass. Any error the submission
    raises, and a process that is gone, fail the case.
    """
    if not process.confidential:
        # The one place hidden inputs are sent: never to a process whose text still
        # reaches the feedback (the grader's fault, not the submission's).
        raise GradingError("hidden inputs would go to a process that is not sealed")
    passed_cases = 0
    for case, expected in zip(check.cases, check.expected):
        try:
            passed_cases += bool(_case_passes(check, process, case, expected))
        except SubmissionStopped:
            break
        except Exception:                        # noqa: BLE001 - the submission's own error: case fails
            continue
    total = len(check.cases)
    passed = passed_cases == total
    message = "passed" if passed else f"failed ({passed_cases} of {total} cases passed)"
    return CheckResult(check.check_id, check.function, passed,
                       passed_cases / total if total else 0.0, check.points, message,
                       visible=False)
