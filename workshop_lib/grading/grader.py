"""Grade a class: every submission in its own sandboxed process, every check in the grader.

Per submission: find its exercises.py (:mod:`.submissions`), refuse it early if it does not
parse, start a :class:`~.sandbox.SubmissionProcess` (a bubblewrap sandbox) and, for each of
the four functions with a fresh wall-clock budget, run the visible checks
(:func:`workshop_lib.checks.run_checks`, the notebook's own checks, given a stand-in function
that calls into the child). Then the same process is sealed
(:meth:`~.sandbox.SubmissionProcess.seal`: everything it wrote so far is read, and from then
on no text of its reaches a note, an error or the log) and only then gets the hidden checks'
inputs (:mod:`.hidden`): the feedback quotes only what the child said before it held a hidden
input, and of the hidden checks only pass/fail and points. A child that dies is restarted
for the next function (a restart after the seal is sealed too), so one broken function does
not cost the others; a child that cannot even import is not.

Statuses (the ``status`` column, worst first):

``forbidden``     tried to read outside its submission (the solutions, the hidden checks,
                  other submissions, the gradebook...), to write outside its scratch folder,
                  or to start processes, signal, load C libraries or use sockets (refused,
                  and the rest graded)
``protocol-error`` its process sent the grader something that is not a valid reply (stopped;
                  what did not run scores 0)
``timeout``       a function ran past the time limit (killed; its remaining checks score 0)
``timeout: total budget``
                  the submission's total time (all its processes and restarts, --budget,
                  4 x --timeout by default) ran out: nothing of it started again, and every
                  check not yet run scores 0
``memory``        ran out of memory under the limit (MemoryError, or killed at the limit)
``crash``         the process exited or was killed (sys.exit, os._exit, a signal)
``syntax-error``  exercises.py does not parse: nothing runs, every check scores 0
``import-error``  importing exercises.py raised: every check scores 0
``missing-file``  no exercises.py in the submission: every check scores 0
``output-limit``  printed more than 1 MB (the rest was dropped; graded normally)
``ok``            ran to completion (checks may still fail)
``not-graded: symlink``, ``not-graded: dot-named``
                  the submission's entry is a symbolic link or its name starts with a dot:
                  not read at all, every check scores 0

A dead process is never "passed": every check that did not run scores 0.
"""

from __future__ import annotations

import concurrent.futures
import time
from dataclasses import dataclass, field

from ..checks.outcome import CheckResult
from ..model.functions import EXERCISE_NAMES
from .hidden import GradingError, HiddenChecks, new_seed, run_hidden_check
from .limits import BUDGET_MULTIPLE, TimeBudget
from .sandbox import SubmissionProcess, SubmissionStopped
from .site import SandboxSite, SandboxUnavailable
from .statuses import Status, worst
from .submissions import locate_source

#: Defaults a normal submission never comes near (it needs ~0.3 s and ~150 MB).
DEFAULT_TIMEOUT_S = 60.0
DEFAULT_MEMORY_MB = 2048
#: The status of a submission its total budget stopped.
BUDGET_STATUS = Status.TIMEOUT_BUDGET


@dataclass
class ColumnSpec:
    """One gradebook column: a check, its function, its points, visible or hidden."""

    check_id: str
    function: str
    points: float
    visible: bool
    label: str = ""


@dataclass
class SubmissionGrade:
    """Everything the gradebook and the feedback say about one student."""

    student: str                     # the raw student name (the row's key)
    status: str
    items: dict                      # check_id -> CheckResult
    notes: list = field(default_factory=list)
    source_path: str = ""
    log: bytes = b""
    elapsed_s: float = 0.0

    @property
    def total(self):
        return round(sum(item.points_earned for item in self.items.values()), 2)


class ClassGrader:
    """The references of one grading run, computed once, and the sandbox site.

    Parameters
    ----------
    dataset : Dataset
        The full dataset of the checks.
    solution : ModelFunctions
        The reference functions.
    timeout_s, memory_mb : float, int
        Per-function wall-clock limit (s) and the child's address-space limit (MB).
    forbidden_roots : iterable of path
        Folders the submission may not read (the project, the submissions, the output).
    hidden_path : path, optional
        The hidden checks' file (default tests/hidden/hidden_checks.py).
    sandboxed : bool
        Run each submission under bubblewrap (default). False: the Python-level guard only
        (``--no-sandbox``), and every row says "not sandboxed".
    budget_s : float, optional
        Total wall-clock time of one submission, all its processes and restarts together
        (s; default :data:`~.limits.BUDGET_MULTIPLE` x ``timeout_s``).
    seed : int, optional
        The seed of the hidden inputs (default: a fresh secret one, :attr:`seed`; give a
        past run's to reproduce its grades).

    Raises
    ------
    GradingError
        bubblewrap cannot run here (and ``sandboxed``), or the reference is stale.
    """

    def __init__(self, dataset, solution, timeout_s=DEFAULT_TIMEOUT_S,
                 memory_mb=DEFAULT_MEMORY_MB, forbidden_roots=(), hidden_path=None,
                 sandboxed=True, budget_s=None, seed=None):
        from .. import checks
        from ..checks.reference import Reference

        # First, so a machine without bubblewrap is told in a second, not after the
        # reference values.
        try:
            self.site = SandboxSite(forbidden_roots, sandboxed, memory_mb)
        except SandboxUnavailable as error:
            raise GradingError(str(error)) from None
        self.dataset = dataset
        self.timeout_s = float(timeout_s)
        self.budget_s = float(budget_s) if budget_s else BUDGET_MULTIPLE * self.timeout_s
        self.memory_mb = int(memory_mb)
        self.run_checks = checks.run_checks
        self.reference = Reference.from_solution(solution, datasets=[dataset])
        self.seed = new_seed() if seed is None else int(seed)
        self.hidden = HiddenChecks(dataset, solution, self.seed, hidden_path)
        self.columns = [ColumnSpec(check_id, function, points, True, label)
                        for check_id, function, points, label in checks.visible_checks()]
        self.columns += [ColumnSpec(h.check_id, h.function, h.points, False)
                         for h in self.hidden.checks]
        order = {name: i for i, name in enumerate(EXERCISE_NAMES)}
        self.columns.sort(key=lambda c: (order[c.function], not c.visible))
        try:
            self._check_reference(solution)
        except BaseException:
            self.site.close()
            raise

    @property
    def sandbox_description(self):
        """How submissions are isolated and limited (the gradebook's ``sandbox`` column)."""
        return self.site.description

    def _check_reference(self, solution):
        """The solution must score full marks on the visible checks (catches a stale setup)."""
        for name in EXERCISE_NAMES:
            for result in self.run_checks(name, solution.get(name), self.dataset,
                                          self.reference):
                if not result.passed:
                    raise GradingError(f"the reference solution fails its own visible check "
                                       f"{result.check_id}: {result.message}")

    @property
    def max_total(self):
        return sum(column.points for column in self.columns)

    def close(self):
        self.site.close()

    # ----------------------------------------------------------------- one submission

    def _zero(self, message):
        return {c.check_id: CheckResult(c.check_id, c.function, False, 0.0, c.points, message,
                                        visible=c.visible) for c in self.columns}

    def grade(self, submission):
        """Grade one Submission; never raises for anything the submission does."""
        started = time.monotonic()
        if submission.not_graded:
            note = submission.note
            grade = SubmissionGrade(submission.student, submission.not_graded,
                                    self._zero(note), [note])
        else:
            # One uid (grader as root) for all of the submission's processes, its
            # inspection included: read and compiled in a child confined like its sandbox.
            uid = self.site.next_uid()
            located = locate_source(submission, self.site, uid)
            if located.status is not None:
                grade = SubmissionGrade(submission.student, located.status,
                                        self._zero(located.problem), [located.problem],
                                        located.where)
            else:
                grade = self._grade_source(submission, located, uid)
        grade.notes = list(dict.fromkeys([*grade.notes, *submission.flags]))
        grade.elapsed_s = time.monotonic() - started
        return grade

    def _grade_source(self, submission, located, uid):
        # One process for the visible and then the hidden checks, with one time budget for
        # it and its restarts (one interpreter per submission: its start is most of the
        # cost of grading one). Its hidden inputs are its own, drawn for this run.
        hidden = self.hidden.draw(submission.identity)
        process = SubmissionProcess(self.site, located.source, self.memory_mb, uid=uid,
                                    budget=TimeBudget(self.budget_s))
        try:
            return self._run_functions(submission.student, located, process, hidden)
        finally:
            process.close()

    def _run_functions(self, student, located, process, hidden):
        items = {}
        import_problem = self._start(process)
        if import_problem is not None:
            grade = SubmissionGrade(student, "import-error", self._zero(import_problem),
                                    [import_problem], located.where)
            return self._finish(grade, process)
        for name in EXERCISE_NAMES:
            if not process.alive:
                import_problem = self._start(process)
                if import_problem is not None:
                    break
            process.set_budget(self.timeout_s)
            function = process.function(name)
            for result in self.run_checks(name, function, self.dataset, self.reference):
                items[result.check_id] = result
        # Every visible result is final: from here on nothing the child says reaches a file
        # (see the module docstring), and only then does it get a hidden input.
        process.seal()
        for name in EXERCISE_NAMES:
            if not process.alive and self._start(process) is not None:
                break
            process.set_budget(self.timeout_s)
            for check in hidden:
                if check.function == name:
                    items[check.check_id] = run_hidden_check(check, process)
        zero = self._zero(import_problem or "not run: the submission's process had stopped")
        items = {c.check_id: items.get(c.check_id, zero[c.check_id]) for c in self.columns}
        grade = SubmissionGrade(student, "ok", items, [], located.where)
        return self._finish(grade, process)

    def _start(self, process):
        """Start the child; None, or a one-line reason nothing can be graded."""
        if process.budget is not None and process.budget.remaining() <= 0:
            process.budget.spent = True
            return f"not run: {process.budget.describe()}"
        try:
            error = process.start(self.timeout_s)
        except SubmissionStopped as stopped:
            return f"the submission stopped while being imported: {stopped}"
        if error is None:
            return None
        type_name, message = error
        return f"importing exercises.py raised {type_name}: {message}".rstrip(": ")

    def _finish(self, grade, process):
        process.close()
        grade.log = process.log                 # what it printed before the seal
        grade.notes = list(dict.fromkeys(process.notes + grade.notes))
        grade.status = worst(grade.status, process.status)
        if process.budget is not None and process.budget.spent:
            # The gradebook says which limit ended it (see BUDGET_STATUS).
            if not any(process.budget.describe() in note for note in grade.notes):
                grade.notes.append(f"not run: {process.budget.describe()}")
            if grade.status in ("ok", "timeout"):
                grade.status = BUDGET_STATUS
        return grade

    # ----------------------------------------------------------------- the class

    def grade_all(self, submissions, jobs=1, progress=None):
        """Grade every submission, ``jobs`` at a time; returns grades sorted by student.

        ``progress(grade)`` is called as each one finishes (from the calling thread).
        """
        grades = {}
        if jobs <= 1:
            for submission in submissions:
                grade = self.grade(submission)
                grades[submission.student] = grade
                if progress:
                    progress(grade)
        else:
            with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
                futures = [pool.submit(self.grade, s) for s in submissions]
                try:
                    for future in concurrent.futures.as_completed(futures):
                        grade = future.result()
                        grades[grade.student] = grade
                        if progress:
                            progress(grade)
                except BaseException:
                    for future in futures:
                        future.cancel()
                    raise
        return [grades[name] for name in sorted(grades)]

