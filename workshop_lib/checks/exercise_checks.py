"""The visible checks of an exercise function (hand-made cases, full dataset, inputs
unchanged) and :func:`run_checks`, which the notebook's report and the grader both use.

What runs for an exercise follows from its spec (:data:`workshop_lib.model.exercise_spec.SPEC`):
its hand-made cases, its diagnosis (a function of :mod:`.diagnoses`), its full-dataset check
(:mod:`.full_dataset`), its points; an optional exercise gets its hand-made cases only."""

from __future__ import annotations

import os
from typing import Any, Callable

import numpy as np

from ..data.reading import Dataset, load_dataset, resolve_data_dir
from ..errors import WorkshopError
from ..model.exercise_spec import SPEC, ExerciseSpec, HandCase
from ..model.functions import EXERCISE_NAMES
from ..model.student_code import (
    CALL_TIME_LIMIT_S,
    STUDENT_FILE,
    CallTimeout,
    describe_exception,
    quiet_numerics,
)
from . import diagnoses, optional_diagnoses
from .calling import Call, call_student
from .cases import GENERAL_HINT, HAND_CASES
from .compare import compare_values, describe_inputs
from .diagnoses import HandOutputs, diagnose
from .full_dataset import full_dataset_check
from .outcome import (
    CheckResult,
    CheckStatus,
    Finding,
    not_implemented_results,
    result_for,
    same_for_all_checks,
)
from .reference import DatasetCase, Reference, ReferenceUnavailable, hand_case_key, load_reference
from .value_signatures import returns_an_input

#: Wall-clock limit (s) of check() for one function: an endless loop becomes a message.
CHECK_TIME_LIMIT_S = CALL_TIME_LIMIT_S


def diagnosis_of(name: str) -> Callable[..., Any]:
    """The diagnosis the spec of ``name`` names: a function of :mod:`.diagnoses` (the optional
    exercise's, of :mod:`.optional_diagnoses`)."""
    for module in (diagnoses, optional_diagnoses):
        if hasattr(module, SPEC[name].diagnosis):
            return getattr(module, SPEC[name].diagnosis)
    raise AttributeError(f"no diagnosis {SPEC[name].diagnosis} for {name}")


# ---------------------------------------------------------------------------------------------
# The three checks


def _inputs_named(message):
    """The 'for <inputs>' part of a message ('' when none), to avoid saying it twice."""
    start = message.find("for ")
    end = message.find(" expected", start)
    return message[start:end] if start >= 0 and end > start else "\0"


_EXCEPTION_PREFIXES = ("your function uses `if`", "broadcasting failed", "uses a matrix",
                       "divides by zero", "raised ", "returned ", "calls ")


def _case_problems(name: str, cases: tuple[HandCase, ...], calls: dict[str, Call],
                   expected: dict[str, Any]) -> list[Finding]:
    """What is wrong on each hand-made case that is wrong (a failed call or a value)."""
    problems = []
    for case in cases:
        call = calls[case.case_id]
        if not call.ok:
            problems.append(Finding(f"{call.problem} (for "
                                    f"{describe_inputs(name, case.args, (), ())})", call.hint))
            continue
        message, hint, _ = compare_values(name, case.args, call.value, expected[case.case_id])
        if not message:
            continue
        returned = returns_an_input(name, case.args, call.value, expected[case.case_id])
        if returned:
            message = f"returns its input `{returned}` unchanged ({message})"
            hint = GENERAL_HINT[name]
        problems.append(Finding(message, hint))
    return problems


def _check_hand_cases(name: str, calls: dict[str, Call], reference: Reference) -> CheckResult:
    cases = HAND_CASES[name]
    expected = {case.case_id: reference.hand[name][case.case_id] for case in cases}
    problems = _case_problems(name, cases, calls, expected)
    right = len(cases) - len(problems)
    if right == len(cases):
        return result_for(name, "hand_cases", True, 1.0,
                       f"matches the reference on {len(cases)} hand-made cases",
                       n_cases=len(cases))
    # Exceptions name the problem better than the values they prevented.
    problems.sort(key=lambda problem: not problem[0].startswith(_EXCEPTION_PREFIXES))
    with np.errstate(all="ignore"):
        findings = diagnose(name, HandOutputs(name, calls, expected), diagnosis_of(name)) \
            + problems
    # The most specific finding first, then one more of another kind if there is.
    message, hint = findings[0]
    others = [m for m, _ in findings[1:] if m.split(":")[0] != message.split(":")[0]
              and _inputs_named(m) not in message]
    if others and not message.startswith("your function uses `if`"):
        message += f"; also: {others[0]}"
    return result_for(name, "hand_cases", False, right / len(cases),
                   f"{len(cases) - right} of {len(cases)} hand-made cases wrong: {message}",
                   hint, n_cases=len(cases))


def _check_inputs_unchanged(name: str, calls: list[Call]) -> CheckResult:
    modified = sorted({parameter for call in calls for parameter in call.modified})
    if modified:
        names = ", ".join(f"`{parameter}`" for parameter in modified)
        return result_for(name, "inputs_unchanged", False, 0.0,
                       f"modifies its input {names} in place", "compute a new array (e.g. "
                       "`x = a * b`) instead of changing an input (`a *= b`, `a[...] = ...`): "
                       "the caller still needs it")
    if not any(call.ok for call in calls):
        return result_for(name, "inputs_unchanged", False, 0.0,
                       f"could not be checked: {calls[0].problem}" if calls else
                       "could not be checked", calls[0].hint if calls else "")
    return result_for(name, "inputs_unchanged", True, 1.0, "leaves its inputs unchanged")

# ---------------------------------------------------------------------------------------------
# Entry points


def _resolve_reference(reference: Reference | str | os.PathLike | None) -> Reference:
    if reference is None:
        return load_reference()
    if isinstance(reference, Reference):
        return reference
    return Reference.load(reference)


def _stale_hand_cases(name: str, reference: Reference) -> str | None:
    stored_keys = reference.hand_keys.get(name, {})
    for case in HAND_CASES[name]:
        if case.case_id not in reference.hand.get(name, {}) or \
                stored_keys.get(case.case_id) != hand_case_key(case.args):
            return case.case_id
    return None

def run_checks(function_name: str, function: Callable | None,
               dataset: Dataset | DatasetCase | None = None,
               reference: Reference | str | os.PathLike | None = None) -> list[CheckResult]:
    """The visible checks of one exercise function; never raises.

    Parameters
    ----------
    function_name : str
        An exercise of :data:`workshop_lib.model.exercise_spec.SPECS`: a graded one gets
        the three checks below, an optional one its hand-made cases only
        (:func:`_optional_checks`).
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
    except CallTimeout as timeout:
        problem, hint = describe_exception(None, timeout)
        return same_for_all_checks(function_name, problem, hint, CheckStatus.FAILED)
    except BaseException as error:  # noqa: BLE001  (a check must never show a traceback)
        return same_for_all_checks(str(function_name),
                                   f"internal error in the checks (not in your code): "
                                   f"{type(error).__name__}: {error}",
                                   "tell your instructor", CheckStatus.UNAVAILABLE)


def unknown_exercise(name: Any) -> list[CheckResult]:
    """The one result for a name that is no exercise."""
    return [CheckResult(f"{name}.hand_cases", str(name), False, 0.0, 0.0,
                        f"unknown exercise {name!r}: expected one of "
                        f"{', '.join(EXERCISE_NAMES)}", "check the spelling",
                        CheckStatus.UNAVAILABLE)]


def _run_checks(name: str, function: Callable | None, dataset: Dataset | DatasetCase | None,
                reference: Reference | str | os.PathLike | None) -> list[CheckResult]:
    if name not in SPEC:
        return unknown_exercise(name)
    if SPEC[name].optional:
        return _optional_checks(SPEC[name], function)
    if not callable(function):
        return same_for_all_checks(name, f"no function named {name} in {STUDENT_FILE}",
                                   f"restore the function {name}(...) with its original "
                                   f"signature", CheckStatus.FAILED)
    try:
        resolved = _resolve_reference(reference)
    except ReferenceUnavailable as error:
        return same_for_all_checks(name, str(error), "tell your instructor",
                                   CheckStatus.UNAVAILABLE)
    stale = _stale_hand_cases(name, resolved)
    if stale:
        return same_for_all_checks(
            name, f"the reference ({resolved.source}) has no value for the hand-made case "
                  f"{name}/{stale}: it was baked for other cases",
            "rebuild it with workshop_lib.reference.build_reference_bundle",
            CheckStatus.UNAVAILABLE)
    calls = {case.case_id: call_student(name, function, case.args)
             for case in HAND_CASES[name]}
    if any(call.kind == "not_implemented" for call in calls.values()):
        return not_implemented_results(name)
    all_calls = list(calls.values())
    hand = _check_hand_cases(name, calls, resolved)
    case, reason = _dataset_case(dataset, resolved)
    if case is None:
        full = result_for(name, "full_dataset", False, 0.0,
                          f"not checked: {reason}; the hand-made cases were checked",
                          "", CheckStatus.SKIPPED)
    else:
        def record(call: Call) -> Call:
            all_calls.append(call)
            return call
        full = full_dataset_check(name, function, case, record)
        if any(call.kind == "not_implemented" for call in all_calls):
            return not_implemented_results(name)
    return [hand, full, _check_inputs_unchanged(name, all_calls)]



def prepare_checks(dataset: Dataset | DatasetCase | None = None,
                   reference: Reference | str | os.PathLike | None = None) -> None:
    """Load the dataset and the reference's values for it now (both cached for the session),
    so that a check's time limit counts the student's code, not the workbook's loading."""
    try:
        _dataset_case(dataset, _resolve_reference(reference))
    except (ReferenceUnavailable, WorkshopError):
        pass  # run_checks says so in its results

_DATASETS: dict[str, tuple[Dataset | None, str]] = {}


def _default_dataset() -> tuple[Dataset | None, str]:
    """load_dataset() once per data folder and session: (Dataset or None, reason)."""
    key = str(resolve_data_dir())
    if key not in _DATASETS:
        try:
            _DATASETS[key] = (load_dataset(), "")
        except WorkshopError as error:
            _DATASETS[key] = (None, f"the dataset could not be loaded ({error})")
    return _DATASETS[key]


def _dataset_case(dataset: Dataset | DatasetCase | None, reference: Reference
                  ) -> tuple[DatasetCase | None, str]:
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
# An optional exercise (notebook 08): hand-made cases only, 0 points, not in the gradebook


def _optional_result(spec: ExerciseSpec, passed: bool, score: float, message: str,
                     hint: str = "", status: CheckStatus | None = None,
                     **details: Any) -> CheckResult:
    return CheckResult(f"{spec.name}.hand_cases", spec.name, passed, score,
                       spec.points["hand_cases"], message, hint, status, details)


def _optional_checks(spec: ExerciseSpec, function: Callable | None) -> list[CheckResult]:
    """The instant check of an optional exercise: its hand-made cases, with named mistakes.

    Returns the ``hand_cases`` result and a ``full_dataset`` one, skipped, worth 0 points
    (:data:`~workshop_lib.model.exercise_spec.OPTIONAL_POINTS`): the optional exercises are
    not graded and have no gradebook column.
    """
    name = spec.name
    skipped = CheckResult(f"{name}.full_dataset", name, False, 0.0,
                          spec.points["full_dataset"],
                          "skipped: an optional exercise is checked on hand-made cases only",
                          "", CheckStatus.SKIPPED)
    if function is None:
        return [_optional_result(spec, False, 0.0, f"{STUDENT_FILE} has no function {name}: "
                                 f"copy its stub from the notebook's instructions (an "
                                 f"optional exercise)", "add the function and save the file")]
    cases = spec.hand_cases
    got: dict[str, Any] = {}
    problems: list[Finding] = []
    with quiet_numerics():
        for case in cases:
            call = call_student(name, function, case.args)
            if call.kind == "not_implemented":
                return [_optional_result(
                    spec, False, 0.0, f"not implemented yet: edit {STUDENT_FILE}, function "
                                      f"{name}", f"replace the `raise NotImplementedError(...)` "
                                                 f"line of {name} with your code",
                    CheckStatus.NOT_IMPLEMENTED)]
            got[case.case_id] = call.value if call.ok else None
            if not call.ok:
                problems.append(Finding(f"{call.problem} (for "
                                        f"{describe_inputs(name, case.args, (), ())})",
                                        call.hint))
                continue
            message, hint, _ = compare_values(name, case.args, call.value, case.expected)
            if message:
                problems.append(Finding(message, hint))
    right = len(cases) - len(problems)
    if not problems:
        return [_optional_result(spec, True, 1.0, f"matches the reference on {len(cases)} "
                                 f"hand-made cases", n_cases=len(cases)), skipped]
    named = diagnosis_of(name)({case.case_id: case.args for case in cases}, got,
                               {case.case_id: case.expected for case in cases})
    message, hint = named or problems[0]
    if named:
        message = f"{message} ({problems[0][0]})"
    return [_optional_result(spec, False, right / len(cases), f"{message}; {right} of "
                             f"{len(cases)} hand-made cases right", hint,
                             n_cases=len(cases)), skipped]
