"""The three visible checks of an exercise function (hand-made cases, full dataset, inputs
unchanged) and :func:`run_checks`, which the notebook's report and the grader both use."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import numpy as np

from ..data.formats import GROUP_NAMES
from ..data.reading import Dataset, load_dataset, resolve_data_dir
from ..errors import WorkshopError
from ..model.chain import integrate_activation, map_activations_to_muscles, muscle_forces
from ..model.functions import EXERCISE_NAMES
from ..model.student_code import (
    CALL_TIME_LIMIT_S,
    STUDENT_FILE,
    CallTimeout,
    PrintCounter,
    describe_exception,
    quiet_numerics,
)
from .calling import call_student
from .cases import GENERAL_HINT, HAND_CASES
from .compare import close_mask, compare_values, describe_inputs, fmt
from .diagnoses import HandOutputs, diagnose, explain_difference, returns_an_input
from .outcome import (
    CHECK_KINDS,
    POINTS,
    CheckResult,
    CheckStatus,
    not_implemented_results,
    result_for,
    same_for_all_checks,
)
from .reference import DatasetCase, Reference, ReferenceUnavailable, hand_case_key, load_reference

#: Wall-clock limit (s) of check() for one function: an endless loop becomes a message.
CHECK_TIME_LIMIT_S = CALL_TIME_LIMIT_S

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
            problems.append((f"{call.problem} (for {describe_inputs(name, case.args, (), ())})",
                             call.hint))
            continue
        message, hint, _ = compare_values(name, case.args, call.value, expected[case.case_id])
        if not message:
            right += 1
            continue
        returned = returns_an_input(name, case.args, call.value, expected[case.case_id])
        if returned:
            message = f"returns its input `{returned}` unchanged ({message})"
            hint = GENERAL_HINT[name]
        problems.append((message, hint))
    if right == len(cases):
        return result_for(name, "hand_cases", True, 1.0,
                       f"matches the reference on {len(cases)} hand-made cases",
                       n_cases=len(cases))
    # Exceptions name the problem better than the values they prevented.
    problems.sort(key=lambda problem: not problem[0].startswith(_EXCEPTION_PREFIXES))
    with np.errstate(all="ignore"):
        findings = diagnose(name, HandOutputs(name, calls, expected)) + problems
    # The most specific finding first, then one more of another kind if there is.
    message, hint = findings[0]
    others = [m for m, _ in findings[1:] if m.split(":")[0] != message.split(":")[0]
              and _inputs_named(m) not in message]
    if others and not message.startswith("your function uses `if`"):
        message += f"; also: {others[0]}"
    return result_for(name, "hand_cases", False, right / len(cases),
                   f"{len(cases) - right} of {len(cases)} hand-made cases wrong: {message}",
                   hint, n_cases=len(cases))


def _sample_where(case, group_names=None):
    """Describe element (i, j) of a full-dataset array: sample, time and muscle or group."""
    time = case.inputs["time"]
    columns = group_names or case.inputs["muscles"]

    def where(index):
        i, j = index
        column = f"{columns[j]} group" if group_names else f"muscle {columns[j]}"
        return f"sample {i} (t = {fmt(time[i])} s), {column}"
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
        message = f"{message} (inputs {describe_inputs(name, args, index, expected.shape)})"
    named = explain_difference(name, call, args, expected) if message else None
    if named is not None:
        message, hint = f"{named.message} ({message})", named.hint
    return message, hint, fraction


class _FullDatasetParts:
    """What one exercise's full-dataset check found: weighted parts, notes, the figure."""

    def __init__(self):
        self.parts = []      # (weight, message, hint, fraction right)
        self.notes = []
        self.shape_text = ""
        self.figure = ""

    def add(self, weight, message, hint, fraction):
        self.parts.append((weight, message, hint, fraction))


def _activation_on_dataset(name, function, case, record, found):
    """Half the increment on every sample, half the Euler trajectory it integrates to."""
    expected, inputs = case.expected, case.inputs
    emg, activation = expected["emg"], expected["activation"]
    dt = np.diff(inputs["time"])[:, None]
    args = (emg[:-1], activation[:-1], dt)
    call = record(call_student(name, function, args))
    found.add(0.5, *_compare_on_dataset(name, call, args, expected["increment"],
                                        _sample_where(case, GROUP_NAMES)))
    if not call.ok:
        found.add(0.5, "", "", 0.0)
    else:
        printed = PrintCounter()
        try:
            with quiet_numerics(printed):
                trajectory = integrate_activation(function, emg, inputs["time"])
        except (KeyboardInterrupt, CallTimeout):
            raise
        except WorkshopError as error:
            found.add(0.5, f"the Euler integration failed: {error}", GENERAL_HINT[name], 0.0)
        except BaseException as error:  # noqa: BLE001  (student code may raise anything)
            problem, hint = describe_exception(function, error)
            found.add(0.5, f"the Euler integration failed: {problem}", hint, 0.0)
        else:
            message, hint, fraction = compare_values(
                name, (), trajectory, activation, _sample_where(case, GROUP_NAMES))
            if message:
                message = ("the activation a(t) integrated with your increment differs: "
                           + message.replace("expected da", "expected a")
                           .replace("got", "got a =", 1).replace("a = a =", "a ="))
            found.add(0.5, message, hint, fraction)
        if printed.characters:
            found.notes.append(f"your function printed {printed.characters} characters during "
                               f"the Euler loop of {activation.shape[0]} samples; they were "
                               f"not shown")
    found.shape_text = f"{activation.shape[0]}×2 samples"
    found.figure = ", ".join(
        f"peak {group} activation {fmt(activation[:, g].max())} at t = "
        f"{fmt(inputs['time'][int(np.argmax(activation[:, g]))])} s"
        for g, group in enumerate(GROUP_NAMES))


def _fibre_length_on_dataset(name, function, case, record, found):
    inputs = case.inputs
    args = (inputs["lMT"], inputs["lsT"], inputs["l0M"])
    call = record(call_student(name, function, args))
    found.add(1.0, *_compare_on_dataset(name, call, args, case.expected["l_norm"],
                                        _sample_where(case)))
    found.figure = _muscle_range(case, case.expected["l_norm"], "l̄")


def _force_length_on_dataset(name, function, case, record, found):
    expected, inputs = case.expected, case.inputs
    muscle_activation = map_activations_to_muscles(expected["activation"], inputs["muscles"])
    args = (expected["l_norm"], muscle_activation)
    call = record(call_student(name, function, args))
    found.add(1.0, *_compare_on_dataset(name, call, args, expected["force_length"],
                                        _sample_where(case)))
    found.figure = _muscle_range(case, expected["force_length"], "F_FL")


def _torques_on_dataset(name, function, case, record, found):
    """Half the torques about flexion, half about deviation, from the reference's F^M."""
    expected, inputs = case.expected, case.inputs
    muscle_activation = map_activations_to_muscles(expected["activation"], inputs["muscles"])
    muscle_force = muscle_forces(inputs["F0M"], muscle_activation, expected["force_length"])
    figures = []
    for axis, arm in (("flexion", "L_flex"), ("deviation", "L_dev")):
        args = (inputs[arm], muscle_force)
        call = record(call_student(name, function, args))
        message, hint, fraction = _compare_on_dataset(
            name, call, args, expected[f"torque_{axis}"], _sample_where(case))
        found.add(0.5, f"{axis}: {message}" if message else "", hint, fraction)
        total = expected[f"torque_{axis}"].sum(axis=1)
        peak = int(np.argmax(np.abs(total)))
        figures.append(f"peak {axis} torque {fmt(total[peak])} N·m at t = "
                       f"{fmt(inputs['time'][peak])} s")
    found.shape_text += " (flexion and deviation)"
    found.figure = ", ".join(figures)


#: The full-dataset check of each exercise: one entry per function, in the workshop's order.
FULL_DATASET_CHECKS = {
    "activation_increment": _activation_on_dataset,
    "normalized_fibre_length": _fibre_length_on_dataset,
    "force_length_factor": _force_length_on_dataset,
    "muscle_torques": _torques_on_dataset,
}


def _full_dataset(name, function, case, record):
    """Run the full-dataset check on a DatasetCase; ``record(call)`` collects the calls."""
    n, m = case.inputs["lMT"].shape
    found = _FullDatasetParts()
    found.shape_text = f"{n}×{m} samples"
    FULL_DATASET_CHECKS[name](name, function, case, record, found)
    score = sum(weight * fraction for weight, _, _, fraction in found.parts)
    failed = [(message, hint) for _, message, hint, fraction in found.parts if message]
    source = f" ({Path(case.label).name})" if case.label else ""
    note = "".join(f" ({text})" for text in found.notes)
    if not failed:
        return result_for(name, "full_dataset", True, 1.0,
                          f"matches the reference on {found.shape_text} of the full dataset"
                          f"{source}: {found.figure}{note}", shape=found.shape_text,
                          figure=found.figure + note)
    return result_for(name, "full_dataset", False, score,
                      f"differs on the full dataset{source}: {failed[0][0]}{note}",
                      failed[0][1], shape=found.shape_text)


def _muscle_range(case, values, symbol):
    muscles = case.inputs["muscles"]
    muscle = "EDCL" if "EDCL" in muscles else muscles[0]
    column = values[:, muscles.index(muscle)]
    return f"{symbol} of {muscle} from {fmt(column.min())} to {fmt(column.max())}"


def _check_inputs_unchanged(name, calls):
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

def run_checks(function_name: str, function: Callable | None,
               dataset: Dataset | DatasetCase | None = None,
               reference: Reference | str | os.PathLike | None = None) -> list[CheckResult]:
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
    except CallTimeout as timeout:
        problem, hint = describe_exception(None, timeout)
        return same_for_all_checks(function_name, problem, hint, CheckStatus.FAILED)
    except BaseException as error:  # noqa: BLE001  (a check must never show a traceback)
        name = function_name if function_name in EXERCISE_NAMES else str(function_name)
        message = (f"internal error in the checks (not in your code): "
                   f"{type(error).__name__}: {error}")
        return [CheckResult(f"{name}.{kind}", name, False, 0.0, POINTS[kind], message,
                            "tell your instructor", CheckStatus.UNAVAILABLE)
                for kind in CHECK_KINDS]


def _run_checks(name, function, dataset, reference):
    if name not in EXERCISE_NAMES:
        return [CheckResult(f"{name}.hand_cases", str(name), False, 0.0, 0.0,
                            f"unknown exercise {name!r}: expected one of "
                            f"{', '.join(EXERCISE_NAMES)}", "check the spelling",
                            CheckStatus.UNAVAILABLE)]
    if not callable(function):
        return same_for_all_checks(name, f"no function named {name} in {STUDENT_FILE}",
                        f"restore the function {name}(...) with its original signature",
                        CheckStatus.FAILED)
    try:
        reference = _resolve_reference(reference)
    except ReferenceUnavailable as error:
        return same_for_all_checks(name, str(error), "tell your instructor",
                                   CheckStatus.UNAVAILABLE)
    stale = _stale_hand_cases(name, reference)
    if stale:
        return same_for_all_checks(name, f"the reference ({reference.source}) has no value for the "
                              f"hand-made case {name}/{stale}: it was baked for other cases",
                        "rebuild it with workshop_lib.reference.build_reference_bundle",
                        CheckStatus.UNAVAILABLE)

    calls = {case.case_id: call_student(name, function, case.args)
             for case in HAND_CASES[name]}
    if any(call.kind == "not_implemented" for call in calls.values()):
        return not_implemented_results(name)
    all_calls = list(calls.values())
    hand = _check_hand_cases(name, calls, reference)

    case, reason = _dataset_case(dataset, reference)
    if case is None:
        full = result_for(name, "full_dataset", False, 0.0,
                       f"not checked: {reason}; the hand-made cases were checked",
                       "", CheckStatus.SKIPPED)
        full.hint = ""
    else:
        def record(call):
            all_calls.append(call)
            return call
        full = _full_dataset(name, function, case, record)
        if any(call.kind == "not_implemented" for call in all_calls):
            return not_implemented_results(name)
    return [hand, full, _check_inputs_unchanged(name, all_calls)]


def prepare_checks(dataset=None, reference=None) -> None:
    """Load the dataset and the reference's values for it now (both cached for the session),
    so that a check's time limit counts the student's code, not the workbook's loading."""
    try:
        _dataset_case(dataset, _resolve_reference(reference))
    except (ReferenceUnavailable, WorkshopError):
        pass  # run_checks says so in its results


_DATASETS = {}


def _default_dataset():
    """load_dataset() once per data folder and session: (Dataset or None, reason)."""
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
# The optional exercise (notebook 08): hand-made cases only, 0 points, not in the gradebook


def run_optional_check(name, function):
    """The instant check of an optional exercise: its hand-made cases, with named mistakes.

    Returns two :class:`CheckResult` (``hand_cases``, and ``full_dataset`` skipped), worth 0
    points: the optional exercises are not graded and have no gradebook column.
    """
    from .cases import OPTIONAL_HAND_CASES
    from .optional_diagnoses import DIAGNOSE_OPTIONAL

    skipped = CheckResult(f"{name}.full_dataset", name, True, 1.0, 0.0,
                          "skipped: an optional exercise is checked on hand-made cases only",
                          "", CheckStatus.SKIPPED)
    if function is None:
        message = (f"{STUDENT_FILE} has no function {name}: copy its stub from the notebook's "
                   f"instructions (an optional exercise)")
        return [CheckResult(f"{name}.hand_cases", name, False, 0.0, 0.0, message,
                            "add the function and save the file", CheckStatus.FAILED)]
    cases = OPTIONAL_HAND_CASES[name]
    args = {case.case_id: case.args for case, _ in cases}
    expected = {case.case_id: value for case, value in cases}
    got, problems = {}, []
    with quiet_numerics():
        for case, value in cases:
            call = call_student(name, function, case.args)
            if call.kind == "not_implemented":
                message = f"not implemented yet: edit {STUDENT_FILE}, function {name}"
                return [CheckResult(f"{name}.hand_cases", name, False, 0.0, 0.0, message,
                                    f"replace the `raise NotImplementedError(...)` line of "
                                    f"{name} with your code", CheckStatus.NOT_IMPLEMENTED)]
            got[case.case_id] = call.value if call.ok else None
            if not call.ok:
                problems.append((f"{call.problem} (for "
                                 f"{describe_inputs(name, case.args, (), ())})", call.hint))
                continue
            message, hint, _ = compare_values(name, case.args, call.value, value)
            if message:
                problems.append((message, hint))
    right = len(cases) - len(problems)
    if not problems:
        return [CheckResult(f"{name}.hand_cases", name, True, 1.0, 0.0,
                            f"matches the reference on {len(cases)} hand-made cases", "",
                            details={"n_cases": len(cases)}), skipped]
    named = DIAGNOSE_OPTIONAL[name](args, got, expected)
    message, hint = named or problems[0]
    if named:
        message = f"{message} ({problems[0][0]})"
    return [CheckResult(f"{name}.hand_cases", name, False, right / len(cases), 0.0,
                        f"{message}; {right} of {len(cases)} hand-made cases right", hint,
                        details={"n_cases": len(cases)}), skipped]
