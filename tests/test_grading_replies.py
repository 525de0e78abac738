"""Every reply is a number or it is the student's error (issue 23, finding 5; THREAT_MODEL.md,
"Replies"): submissions whose four functions return each kind of hostile value are graded
through the real path (a sandboxed child, the schema, the proxy, the notebook's checks, the
hidden checks), and no check ever says "internal error", which is kept for the grader's own
faults. The control shows the detector sees an internal error where the grader itself
fails, and that the values do break a naive conversion.
"""

import numpy as np
import pytest

from workshop_lib.checks import run_checks
from workshop_lib.grading.grader import ClassGrader
from workshop_lib.grading.statuses import Status
from workshop_lib.grading.submissions import Submission

INTERNAL = "internal error"
#: name -> the expression every function returns (``args`` are its arguments).
REPLIES = {
    "int_beyond_float": "10**399",
    "negative_int_beyond_float": "-10**399",
    "largest_finite": "10**308",
    "nan": "float('nan')",
    "inf_array": "np.full(np.shape(args[0]), np.inf)",
    "empty_list": "[]",
    "nested_empty": "[[]]",
    "ragged": "[[1, 2], [3]]",
    "deep_nesting": "nest(3000)",
    "huge_list": "[0.0] * 9_000_000",
    "extra_axis": "np.zeros(np.shape(args[0]) + (1,))",
    "eight_axes": "np.zeros((1,) * 8)",
    "transposed": "np.asarray(args[0], float).T",
    "zero_size": "np.zeros((0,))",
    "uint64_max": "np.full(np.shape(args[0]), 2**64 - 1, dtype=np.uint64)",
    "bools": "np.ones(np.shape(args[0]), bool)",
    "float16": "np.float16(65504)",
    "int8_scalar": "np.int8(-128)",
    "complex": "np.ones(np.shape(args[0])) * 1j",
    "text": "'60 / 60'",
    "dict": "{'a': 1}",
    "object_array": "np.array([1, 'a'], dtype=object)",
    "strings_array": "np.array(['1.0'])",
    "none": "None",
    "tuple": "(1.0, 2.0)",
    "class_with_array": "WithArray()",
    "many_elements": "np.zeros(8 * 1024 * 1024)",
}
SOURCE = """
import numpy as np

def nest(depth):
    value = 1.0
    for _ in range(depth):
        value = [value]
    return value

class WithArray:
    def __array__(self, dtype=None, copy=None):
        raise OverflowError("no")

def activation_increment(*args):
    return {expression}

def normalized_fibre_length(*args):
    return {expression}

def force_length_factor(*args):
    return {expression}

def muscle_torques(*args):
    return {expression}
"""


@pytest.fixture(scope="module")
def grades(tmp_path_factory, dataset, solution_functions):
    root = tmp_path_factory.mktemp("replies")
    submissions = []
    for name, expression in REPLIES.items():
        (root / name).mkdir()
        (root / name / "exercises.py").write_text(SOURCE.format(expression=expression))
        submissions.append(Submission(name, root / name))
    grader = ClassGrader(dataset, solution_functions, timeout_s=20, memory_mb=1024)
    try:
        return {g.student: g for g in grader.grade_all(submissions, jobs=2)}
    finally:
        grader.close()


@pytest.mark.slow
def test_no_reply_reaches_an_internal_error(grades):
    assert sorted(grades) == sorted(REPLIES)
    for student, grade in grades.items():
        texts = [item.message for item in grade.items.values()] + grade.notes
        assert not [text for text in texts if INTERNAL in text], student
        assert not any(item.status == "unavailable" for item in grade.items.values()), student


@pytest.mark.slow
def test_a_value_that_is_not_numbers_is_the_students_invalid_result(grades):
    for student in ("int_beyond_float", "negative_int_beyond_float"):
        grade = grades[student]
        assert grade.status == Status.INVALID_RESULT, (student, grade.status, grade.notes)
        assert grade.total == 0
        message = grade.items["muscle_torques.hand_cases"].message
        assert "returned a too large int (400 digits" in message, message
    # The others end as a wrong answer (ok), a refused reply (protocol-error) or a limit
    # the child met (memory, time: 8 M-element replies are slow on a busy machine); every
    # one scores nothing on the values but where a value is right by chance (True is 1.0,
    # the answer at l̄ = 1; an input handed back is the answer where it equals it), and
    # there it scores exactly what the notebook's own check gives the same function.
    for student, grade in grades.items():
        assert grade.status in (Status.OK, Status.INVALID_RESULT, Status.PROTOCOL_ERROR,
                                Status.MEMORY, Status.TIMEOUT, "timeout: total budget"), (
            student, grade.status)
        earned = {check_id: item.points_earned for check_id, item in grade.items.items()
                  if "inputs_unchanged" not in check_id and "no_mutation" not in check_id
                  and item.points_earned}
        assert not [check_id for check_id in earned if check_id.startswith("hidden.")], \
            (student, earned)
        for check_id, points in earned.items():
            # The same expression as the submission returns, here in the notebook's process.
            reply = eval(f"lambda *args: {REPLIES[student]}", {"np": np})
            name = check_id.split(".")[0]
            in_the_notebook = {r.check_id: r.points_earned for r in run_checks(name, reply)}
            assert points == in_the_notebook[check_id], (student, check_id, points,
                                                         in_the_notebook[check_id])


def test_in_the_notebook_too_a_reply_beyond_float_is_the_students(dataset):
    """check() runs the student's function in the kernel: the same value, the same verdict."""
    for result in run_checks("muscle_torques", lambda L, F_M: 10**399, dataset):
        assert INTERNAL not in result.message and not result.passed, result.message
    assert "returned a int, expected numbers" in result.message


@pytest.mark.slow
def test_control_the_detector_sees_the_graders_own_fault(dataset):
    """A grader fault (here: a reference that breaks) is an internal error, and the
    attack's value does break a plain float conversion."""
    class BrokenReference:
        def __getattr__(self, name):
            raise OverflowError("the grader's own fault")
    results = run_checks("muscle_torques", lambda L, F_M: L * F_M, dataset,
                         BrokenReference())
    assert all(INTERNAL in result.message for result in results)
    with pytest.raises(OverflowError):
        np.array(10**399, dtype=np.float64)


@pytest.mark.slow
def test_a_right_answer_as_a_0_d_array_is_graded_right(tmp_path, dataset, solution_functions):
    """np.array(x) returned for a scalar input is a 0-d array: the notebook's checks take it,
    and so must the sandbox's reply (np.ascontiguousarray made it 1-d, and every scalar check
    of a right answer failed)."""
    from pathlib import Path

    solution = (Path(__file__).resolve().parents[1] / "solutions" / "exercises.py").read_text()
    names = ("activation_increment", "normalized_fibre_length", "force_length_factor",
             "muscle_torques")
    source = solution + "\n\nimport numpy as _np\n\n\ndef _zero_d(function):\n" \
        "    return lambda *args: _np.array(function(*args))\n\n\n" + \
        "".join(f"{name} = _zero_d({name})\n" for name in names)
    (tmp_path / "zero_d").mkdir()
    (tmp_path / "zero_d" / "exercises.py").write_text(source)
    grader = ClassGrader(dataset, solution_functions, timeout_s=20, memory_mb=1024)
    try:
        grade, = grader.grade_all([Submission("zero_d", tmp_path / "zero_d")], jobs=1)
    finally:
        grader.close()
    assert grade.status == Status.OK, (grade.status, grade.notes)
    lost = {check_id: item.message for check_id, item in grade.items.items()
            if item.points_earned < item.points}
    assert not lost, lost
