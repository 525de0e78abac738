"""The notebook's entry points: :func:`check` and :func:`check_all`, and the
:class:`CheckReport` they return (plain text and HTML)."""

from __future__ import annotations

import html
import os
from typing import Any, Callable, Iterable

from ..data.reading import Dataset
from ..errors import WorkshopError
from ..model.exercise_spec import SPEC
from ..model.functions import EXERCISE_NAMES, MODEL_ENV_VAR, StudentModel, get_model_functions
from ..model.student_code import (
    CallTimeout,
    describe_exception,
    saved_note,
    saved_time,
    time_limit,
)
from .class_record import report_checks
from .compare import fmt
from .exercise_checks import CHECK_TIME_LIMIT_S, prepare_checks, run_checks, unknown_exercise
from .outcome import CHECK_LABELS, CheckResult, CheckStatus, same_for_all_checks
from .progress import RunningNotice
from .reference import DatasetCase, Reference

# ---------------------------------------------------------------------------------------------
# The notebook's report


class CheckReport:
    """The results of :func:`check`, printed as a short verdict per function.

    ``str(report)`` gives plain text, ``_repr_html_`` the notebook's rendering; ``results``
    holds the :class:`CheckResult` objects, ``passed`` is True when every check passed.
    """

    def __init__(self, results: Iterable[CheckResult], notes: Iterable[str] = ()) -> None:
        self.results = list(results)
        self.notes = list(notes)

    @property
    def passed(self) -> bool:
        """Every check passed (an ungraded check skipped by design does not count)."""
        return bool(self.results) and all(result.passed for result in self.results
                                          if _counts(result))

    @property
    def points_earned(self) -> float:
        return sum(result.points_earned for result in self.results)

    @property
    def points(self) -> float:
        return sum(result.points for result in self.results)

    def functions(self) -> list[str]:
        seen = []
        for result in self.results:
            if result.function not in seen:
                seen.append(result.function)
        return seen

    def lines(self) -> list[tuple[bool, str, list[tuple[str, str]]]]:
        """[(ok, headline, [(detail, hint), ...])] per function: the report's content."""
        return [_verdict(function, [r for r in self.results if r.function == function])
                for function in self.functions()]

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


def _counts(result: CheckResult) -> bool:
    """False for a check skipped by design and worth nothing (an optional exercise's full
    dataset): the report neither lists it nor lets it fail the verdict."""
    return bool(result.points) or result.status is not CheckStatus.SKIPPED


def _verdict(function: str, results: list[CheckResult]) -> tuple[bool, str,
                                                                 list[tuple[str, str]]]:
    """(ok, headline, [(detail, hint), ...]) of one function's results."""
    if {r.status for r in results} == {CheckStatus.NOT_IMPLEMENTED} or \
            len({r.message for r in results}) == 1 and not results[0].passed:
        return False, f"{function}: {results[0].message}", [("", results[0].hint)]
    failed = [r for r in results if not r.passed and r.status is not CheckStatus.SKIPPED]
    by_kind = {r.kind: r for r in results}
    hand = by_kind.get("hand_cases")
    if not failed and hand is not None:
        return True, _passed_headline(function, hand, by_kind.get("full_dataset")), []
    details = [(f"{CHECK_LABELS.get(r.kind, r.kind)}: {r.message}", r.hint)
               for r in results if not r.passed and _counts(r)]
    points = sum(r.points for r in results)
    score = (f"{fmt(sum(r.points_earned for r in results))} of {fmt(points)} points"
             if points else "optional, not graded")
    return False, f"{function} ({score})", details


def _passed_headline(function: str, hand: CheckResult, full: CheckResult | None) -> str:
    n_cases = hand.details.get("n_cases", 0)
    if full is not None and full.passed:
        return (f"{function} matches the reference on {full.details.get('shape', '')} of the "
                f"full dataset and {n_cases} hand-made cases: {full.details.get('figure', '')}")
    reason = full.message if full is not None else "not run"
    return f"{function} matches the reference on {n_cases} hand-made cases (full dataset {reason})"


def _snapshot(model):
    """(ModelFunctions or None, problem) for the student's file as saved now."""
    try:
        return model.snapshot(), ""
    except WorkshopError as error:
        return None, str(error)


def _functions_for(functions):
    """(ModelFunctions-like with .get, problem) from None, a ModelFunctions, a kind or a dict."""
    if functions is None:
        functions = os.environ.get(MODEL_ENV_VAR) or "student"
    if isinstance(functions, str):
        try:
            functions = get_model_functions(functions)
        except KeyboardInterrupt:
            raise
        except BaseException as error:  # noqa: BLE001  (a model that fails to load becomes a message)
            return None, f"could not load the model {functions!r}: {error}"
    if isinstance(functions, StudentModel):
        return _snapshot(functions)
    if isinstance(functions, dict):
        class _Functions:
            get = staticmethod(functions.get)
        return _Functions(), ""
    return functions, ""


def _exercise_names(function_name: str | Callable | list[str]) -> list[str]:
    """The exercises ``check`` was asked for: "all" is the graded ones, a function its name."""
    if function_name == "all":
        return list(EXERCISE_NAMES)
    if isinstance(function_name, (list, tuple)):
        return list(function_name)
    if callable(function_name):
        return [getattr(function_name, "__name__", str(function_name))]
    return [function_name]


def check(function_name: str | Callable | list[str], functions: Any = None,
          dataset: Dataset | DatasetCase | None = None,
          reference: Reference | str | os.PathLike | None = None) -> CheckReport:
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
    names = _exercise_names(function_name)
    unknown = [name for name in names if name not in SPEC]
    if unknown:
        return CheckReport([result for name in unknown for result in unknown_exercise(name)])
    loaded, problem = _functions_for(functions)
    if loaded is None:
        return CheckReport([result for name in names for result in
                            same_for_all_checks(name, problem, "fix it, save the file and run "
                                                "the check cell again", CheckStatus.FAILED)])
    notes = []
    if functions is None and os.environ.get(MODEL_ENV_VAR, "student") != "student":
        notes.append(f"checked the {os.environ[MODEL_ENV_VAR]!r} model ({MODEL_ENV_VAR} is set)")
    student_file = _student_file(functions)
    checked = saved_time(student_file)     # the file as the functions were read from it
    with RunningNotice("loading the dataset and the checks' reference"):
        prepare_checks(dataset, reference)  # before any time limit: not the student's time
    results = []
    for name in names:
        function = loaded.get(name) if not callable(function_name) or len(names) > 1 \
            else function_name
        try:
            with RunningNotice(f"checking {name}", CHECK_TIME_LIMIT_S), \
                    time_limit(CHECK_TIME_LIMIT_S):
                results.extend(run_checks(name, function, dataset, reference))
        except CallTimeout as timeout:  # fired between two calls of the function: same verdict
            problem, hint = describe_exception(None, timeout)
            results.extend(same_for_all_checks(name, problem, hint, CheckStatus.FAILED))
        except KeyboardInterrupt:
            results.extend(same_for_all_checks(
                name, "the check was interrupted (by the stop button?): did your function get "
                      "stuck in a loop?",
                "run the check cell again once the function returns quickly", CheckStatus.FAILED))
            notes.append("interrupted: the checks after this one were not run")
            break
    if student_file is not None:
        notes.append(saved_note(student_file, checked))
    report_checks(results)               # the hub's live class view; nothing elsewhere
    return CheckReport(results, notes)


def _student_file(functions: Any) -> Any:
    """The student's exercises.py when ``functions`` means the student's model, else None."""
    if functions is None:
        functions = os.environ.get(MODEL_ENV_VAR) or "student"
    if functions == "student":
        functions = get_model_functions("student")
    return functions.path if isinstance(functions, StudentModel) else None


def check_all(functions: Any = None, dataset: Dataset | DatasetCase | None = None,
              reference: Reference | str | os.PathLike | None = None) -> CheckReport:
    """:func:`check` of the four graded exercise functions, in the workshop's order."""
    return check("all", functions, dataset, reference)
