"""The optional exercise excitation_from_emg (notebook 08): stub, solution, instant check
with named mistakes, hidden check, and that it changes nothing graded."""

import sys
from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT / "tests"))

from mistakes.optional import OPTIONAL_MISTAKES  # noqa: E402


def test_the_stub_says_not_implemented_and_the_solution_passes():
    from workshop_lib.checks import check

    stub = check("excitation_from_emg", functions="student")
    assert not stub.passed and "not implemented yet" in str(stub)
    assert "\n" not in str(stub).split("\n    hint")[0]
    solution = check("excitation_from_emg", functions="solution")
    assert solution.passed, str(solution)
    assert "7 hand-made cases" in str(solution)
    # Its full-dataset check is skipped: the line says so, not "on  of the full dataset".
    assert str(solution).startswith("✓ excitation_from_emg matches the reference on 7 "
                                    "hand-made cases (full dataset skipped"), str(solution)


@pytest.mark.parametrize("mistake, implementation, words", OPTIONAL_MISTAKES,
                         ids=[m[0] for m in OPTIONAL_MISTAKES])
def test_each_planted_mistake_fails_and_is_named(mistake, implementation, words):
    from workshop_lib.checks import check

    report = check("excitation_from_emg",
                   functions={"excitation_from_emg": implementation})
    assert not report.passed
    assert words in str(report), str(report)
    assert "Traceback" not in str(report)


def test_the_hidden_check_passes_the_solution_and_fails_a_mistake():
    from hidden.hidden_checks import build_optional_hidden_checks

    from solutions.exercises import excitation_from_emg
    from workshop_lib.checks.compare import close_mask

    (hidden,) = build_optional_hidden_checks(np.random.default_rng())   # any draw
    assert hidden["points"] == 0
    for args in hidden["cases"]:
        expected = excitation_from_emg(*args)
        assert np.all(np.isfinite(expected))
        assert np.all(close_mask(excitation_from_emg(*args), expected))
    _, wrong, _ = OPTIONAL_MISTAKES[2]
    assert not all(np.all(close_mask(np.asarray(wrong(*args), float), excitation_from_emg(*args)))
                   for args in hidden["cases"])


def test_the_optional_exercise_is_not_graded():
    from workshop_lib.checks import visible_checks
    from workshop_lib.model.functions import EXERCISE_NAMES, OPTIONAL_EXERCISES

    assert "excitation_from_emg" in OPTIONAL_EXERCISES
    assert "excitation_from_emg" not in EXERCISE_NAMES
    assert not any(function == "excitation_from_emg" for _, function, _, _ in visible_checks())
    from hidden.hidden_checks import build_hidden_checks  # noqa: F401  (imports unchanged)


def test_check_all_and_the_release_stub_check_still_work(tmp_path):
    from workshop_lib.checks import check_all
    from workshop_lib.delivery.release import _check_stubs

    report = check_all(functions="solution")
    assert report.passed and "excitation_from_emg" not in str(report)
    _check_stubs(REPO_ROOT / "workshop_lib" / "exercises.py")   # raises if a stub is gone


def test_the_solution_is_lloyd_and_besier():
    from solutions.exercises import excitation_from_emg

    e = np.linspace(0, 1, 101)
    np.testing.assert_array_equal(excitation_from_emg(e, 0.0), e)
    for A in (-0.5, -3.0):
        u = excitation_from_emg(e, A)
        np.testing.assert_allclose(u, (np.exp(A * e) - 1) / (np.exp(A) - 1), rtol=1e-12)
        assert u[0] == 0 and abs(u[-1] - 1) < 1e-12 and np.all(u[1:-1] > e[1:-1])


def test_its_section_reads_as_one_parenthesis():
    from workshop_lib.model.functions import EXERCISE_SECTIONS, exercise_error

    message = str(exercise_error("excitation_from_emg", "returned None"))
    assert f"(section {EXERCISE_SECTIONS['excitation_from_emg']}," in message
    assert "((" not in message and "(optional))" not in message
