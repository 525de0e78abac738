"""The full-dataset check of each graded exercise: the function on every sample of the
dataset (N x 2 or N x 43), given the reference's own inputs so that errors do not cascade.

Each exercise's spec (:class:`workshop_lib.model.exercise_spec.ExerciseSpec`) names its check
here (``full_dataset_check``); :func:`full_dataset_check` runs it and scores its parts."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..data.formats import GROUP_NAMES
from ..errors import WorkshopError
from ..model.chain import integrate_activation, map_activations_to_muscles, muscle_forces
from ..model.exercise_spec import SPEC
from ..model.student_code import CallTimeout, PrintCounter, describe_exception, quiet_numerics
from .calling import Call, call_student
from .cases import GENERAL_HINT
from .compare import close_mask, compare_values, describe_inputs, fmt
from .outcome import CheckResult, result_for
from .reference import DatasetCase
from .value_signatures import explain_difference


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
    # What the value itself explains (a list, whole numbers, a clipped range, a difference
    # only where the envelope dips below 0...), said first.
    named = explain_difference(name, call, args, expected) if message else None
    if named is not None:
        message, hint = f"{named.message} ({message})", named.hint
    return message, hint, fraction


class _FullDatasetParts:
    """What one exercise's full-dataset check found: weighted parts, notes, the figure."""

    def __init__(self) -> None:
        self.parts: list[tuple[float, str, str, float]] = []  # weight, message, hint, right
        self.notes: list[str] = []
        self.shape_text = ""
        self.figure = ""

    def add(self, weight: float, message: str, hint: str, fraction: float) -> None:
        self.parts.append((weight, message, hint, fraction))


def activation_on_dataset(name, function, case, record, found):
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
        _euler_trajectory(name, function, case, found)
    found.shape_text = f"{activation.shape[0]}×2 samples"
    found.figure = ", ".join(
        f"peak {group} activation {fmt(activation[:, g].max())} at t = "
        f"{fmt(inputs['time'][int(np.argmax(activation[:, g]))])} s"
        for g, group in enumerate(GROUP_NAMES))


def _euler_trajectory(name, function, case, found):
    """The second half of the activation check: a(t) integrated with the increment."""
    emg, activation = case.expected["emg"], case.expected["activation"]
    printed = PrintCounter()
    try:
        with quiet_numerics(printed):
            trajectory = integrate_activation(function, emg, case.inputs["time"])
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


def fibre_length_on_dataset(name, function, case, record, found):
    inputs = case.inputs
    args = (inputs["lMT"], inputs["lsT"], inputs["l0M"])
    call = record(call_student(name, function, args))
    found.add(1.0, *_compare_on_dataset(name, call, args, case.expected["l_norm"],
                                        _sample_where(case)))
    found.figure = _muscle_range(case, case.expected["l_norm"], "l̄")


def force_length_on_dataset(name, function, case, record, found):
    expected, inputs = case.expected, case.inputs
    muscle_activation = map_activations_to_muscles(expected["activation"], inputs["muscles"])
    args = (expected["l_norm"], muscle_activation)
    call = record(call_student(name, function, args))
    found.add(1.0, *_compare_on_dataset(name, call, args, expected["force_length"],
                                        _sample_where(case)))
    found.figure = _muscle_range(case, expected["force_length"], "F_FL")


def torques_on_dataset(name, function, case, record, found):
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


def full_dataset_check(name: str, function: Callable, case: DatasetCase,
                       record: Callable[[Call], Call]) -> CheckResult:
    """Run the full-dataset check of ``name`` (its spec's ``full_dataset_check``) on a
    DatasetCase; ``record(call)`` collects the calls (for the inputs-unchanged check)."""
    inputs: dict[str, Any] = case.inputs or {}
    n, m = inputs["lMT"].shape
    found = _FullDatasetParts()
    found.shape_text = f"{n}×{m} samples"
    check = SPEC[name].full_dataset_check
    if check is None:
        raise ValueError(f"{name} has no full-dataset check (an optional exercise)")
    globals()[check](name, function, case, record, found)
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
