"""The instant checks: the solution passes, stubs say "not implemented yet", planted student
mistakes are named, nothing ever raises, and the baked reference works without solutions/."""

import json
import shutil
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import mistakes
import numpy as np
import pytest
from mistakes import MISTAKES, NEEDS_REAL_DATA

from workshop_lib import checks
from workshop_lib.checks import (
    CHECK_KINDS,
    CheckReport,
    check,
    check_all,
    run_checks,
    visible_checks,
)
from workshop_lib.checks.reference import Reference, build_reference_bundle
from workshop_lib.model import EXERCISE_NAMES

REPO_ROOT = Path(__file__).resolve().parents[1]


def _report_text(results):
    return str(CheckReport(results))


# --- the reference implementation and the stubs ------------------------------------------------

def test_solution_passes_every_check_on_the_dataset(dataset, solution_functions):
    report = check_all(solution_functions, dataset=dataset)
    assert [r.check_id for r in report.results] == [c[0] for c in visible_checks()]
    failed = [(r.check_id, r.message) for r in report.results if not r.passed]
    assert not failed
    assert report.passed and report.points_earned == report.points == 20
    text = str(report)
    assert text.count("✓") == 4 and "✗" not in text
    n, m = dataset.lMT.shape
    assert f"matches the reference on {n}×{m} samples of the full dataset" in text
    # The ✓ line names the figure it reproduces, with the number.
    peak = np.abs(simulate_torque(dataset, solution_functions)).max()
    assert f"peak flexion torque {peak:.4g} N·m" in text


def simulate_torque(dataset, functions):
    from workshop_lib import simulate

    return simulate(dataset, functions).torque_flexion


def test_stubs_say_not_implemented(dataset):
    # Default functions: the student's workshop_lib/exercises.py, which ships as stubs.
    report = check_all(dataset=dataset)
    assert {r.status for r in report.results} == {"not_implemented"}
    assert all(r.score == 0 for r in report.results)
    lines = str(report).splitlines()
    for name in EXERCISE_NAMES:
        assert (f"✗ {name}: not implemented yet: edit workshop_lib/exercises.py, "
                f"function {name}") in lines
    assert sum(line.startswith("✗") for line in lines) == 4
    assert "Traceback" not in str(report)


def test_points_are_documented_and_total_20():
    """The points the checks give are the points the package's docstring and the README say,
    check by check, per function and in all (20)."""
    import re
    from pathlib import Path

    doc = checks.__doc__
    said = {kind: float(points) for kind, points in
            re.findall(r"``F\.(\w+)`` \((\d+) points?\)", doc)}
    per_function, in_all = map(float, re.search(
        r"Total: (\d+) points per function, (\d+) in all", doc).groups())
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    readme_said = {kind: float(points) for kind, points in re.findall(
        r"`(\w+)` \((\d+)(?: points)?\)", readme[readme.index("feed the\ngrader"):][:300])}
    catalogue = visible_checks()
    assert set(said) == set(readme_said) == set(CHECK_KINDS)
    by_function = {}
    for check_id, function, points, _ in catalogue:
        kind = check_id.removeprefix(function + ".")
        assert points == said[kind] == readme_said[kind], check_id
        by_function[function] = by_function.get(function, 0.0) + points
    assert set(by_function) == set(EXERCISE_NAMES)
    assert set(by_function.values()) == {per_function}
    assert sum(by_function.values()) == in_all == 20


# --- planted mistakes: every one fails and the message names it --------------------------------

@pytest.mark.parametrize("function_name, mistake, implementation, words", MISTAKES,
                         ids=[f"{m[0]}-{m[1]}" for m in MISTAKES])
def test_planted_mistake_is_named(dataset, real_data_found, function_name, mistake,
                                  implementation, words):
    if mistake in NEEDS_REAL_DATA and not real_data_found:
        pytest.skip(f"{mistake}: {NEEDS_REAL_DATA[mistake]}")
    results = run_checks(function_name, implementation, dataset)
    assert [r.check_id for r in results] == [f"{function_name}.{k}" for k in CHECK_KINDS]
    assert not all(r.passed for r in results)
    assert sum(r.points_earned for r in results) < sum(r.points for r in results)
    named = [r.message for r in results if not r.passed and words in r.message]
    assert named, f"{mistake}: no message says {words!r}:\n{_report_text(results)}"
    text = _report_text(results)
    assert "✗" in text and "Traceback" not in text


def test_at_least_three_planted_mistakes_per_function():
    for name in EXERCISE_NAMES:
        assert sum(entry[0] == name for entry in MISTAKES) >= 3


def test_issue_examples_read_as_promised(dataset):
    """The messages of the issue: tau at a = 0.2, shape, NaN for l̄ = 1.5."""
    def tau_act_is_tau_deact(emg, a, dt):
        shape = 0.5 + 1.5 * a
        return (emg - a) / np.where(emg > a, 0.05 * shape, 0.04 / shape) * dt
    results = run_checks("activation_increment", tau_act_is_tau_deact, dataset)
    assert "tau for emg > a is wrong: for a = 0.2 expected 0.008 s, got 0.04 s" in \
        results[0].message

    def one_column(lMT, lsT, l0M):
        return ((lMT - lsT) / l0M)[..., :1]
    results = run_checks("normalized_fibre_length", one_column, dataset)
    assert "shape (8240, 1), expected (8240, 43)" in results[1].message


# --- anything a student function does becomes a failed result, never an exception -------------

def _raises_type_error(*args):
    return args[0] + "text"


def _returns_text(*args):
    return "done"


def _returns_tuple(*args):
    return args[0], args[1]


def _returns_inf(*args):
    return np.full(np.broadcast(*args).shape, np.inf)


def _exits(*args):
    sys.exit(3)


def _recurses(*args):
    return _recurses(*args)


@pytest.mark.parametrize("implementation, words", [
    (_raises_type_error, "raised TypeError"),
    (_returns_text, "returned a str, expected numbers"),
    (_returns_tuple, "returned a tuple of 2 values"),
    (_returns_inf, "returns inf for"),
    (_exits, "calls sys.exit()"),
    (_recurses, "calls itself without end"),
    (None, "no function named"),
])
@pytest.mark.parametrize("function_name", EXERCISE_NAMES)
def test_bad_behaviour_becomes_a_message(dataset, function_name, implementation, words):
    results = run_checks(function_name, implementation, dataset)
    by_kind = {r.kind: r for r in results}
    assert not by_kind["hand_cases"].passed and not by_kind["full_dataset"].passed
    assert any(words in r.message for r in results), _report_text(results)


def test_check_reports_a_syntax_error_in_the_module(tmp_path, dataset):
    broken = tmp_path / "exercises.py"
    broken.write_text("def activation_increment(emg, a, dt)\n    return 0\n")
    report = check("activation_increment", functions=str(broken), dataset=dataset)
    assert not report.passed
    assert "syntax" in str(report).lower() and "Traceback" not in str(report)


def test_unknown_name_and_function_object(dataset, solution_functions):
    assert "unknown exercise 'force_length'" in str(check("force_length"))
    report = check(solution_functions.muscle_torques, dataset=dataset)
    assert report.passed and report.functions() == ["muscle_torques"]


def test_prints_inside_the_euler_loop_are_hidden_and_counted(dataset, solution_functions,
                                                              capsys):
    def chatty(emg, a, dt):
        print("da")
        return solution_functions.activation_increment(emg, a, dt)
    results = run_checks("activation_increment", chatty, dataset)
    assert all(r.passed for r in results)
    assert "printed" in results[1].message
    assert capsys.readouterr().out.count("da") < 50


def test_html_rendering_escapes_and_marks(dataset, solution_functions):
    from mistakes import torques_summed

    good = check("muscle_torques", solution_functions, dataset)._repr_html_()
    bad = check("muscle_torques", {"muscle_torques": torques_summed}, dataset)
    html = bad._repr_html_()
    assert "✓" in good and "✗" in html and "summed over muscles" in html
    assert "<script" not in html and "hint:" in html


# --- the reference: live, baked, self-contained -------------------------------------------------

def test_baked_reference_gives_the_live_verdicts(tmp_path, dataset):
    bundle = build_reference_bundle(tmp_path / "_reference.npz", [dataset])
    assert bundle.stat().st_size < 5e6
    baked = Reference.load(bundle)
    assert baked.solution is None
    for name, _, implementation, _ in MISTAKES[::8]:       # a sample that covers every exercise
        live = run_checks(name, implementation, dataset)
        from_bundle = run_checks(name, implementation, dataset, reference=baked)
        assert [(r.check_id, r.score, r.message) for r in live] == \
            [(r.check_id, r.score, r.message) for r in from_bundle]


def test_dataset_missing_from_the_bundle_checks_hand_cases_only(tmp_path, dataset,
                                                                solution_functions):
    bundle = build_reference_bundle(tmp_path / "_reference.npz", datasets=[],
                                    include_demo=False)
    baked = Reference.load(bundle)
    results = run_checks("force_length_factor", solution_functions.force_length_factor,
                         dataset, reference=baked)
    by_kind = {r.kind: r for r in results}
    assert by_kind["hand_cases"].passed and by_kind["inputs_unchanged"].passed
    assert by_kind["full_dataset"].status == "skipped"
    assert "not in the baked reference" in by_kind["full_dataset"].message
    text = _report_text(results)
    assert text.startswith("✓ force_length_factor matches the reference on 6 hand-made cases")
    assert "not in the baked reference" in text


def test_self_contained_reference_runs_without_the_dataset(tmp_path, dataset,
                                                           solution_functions):
    live = Reference.from_solution(solution_functions, [dataset])
    path = live.save(tmp_path / "grader_reference.npz", include_inputs=True, compress=False)
    reference = Reference.load(path)
    assert reference.self_contained_case() is not None
    for name in EXERCISE_NAMES:
        results = run_checks(name, solution_functions.get(name), reference=reference)
        assert all(r.passed for r in results), _report_text(results)


def test_stale_bundle_is_refused(tmp_path, solution_functions):
    reference = Reference.from_solution(solution_functions)
    reference.hand_keys["muscle_torques"]["flexor"] = "0" * 16
    results = run_checks("muscle_torques", solution_functions.muscle_torques,
                         reference=reference)
    assert {r.status for r in results} == {"unavailable"}
    assert "baked for other cases" in results[0].message


RELEASE_SCRIPT = textwrap.dedent("""
    import importlib.util, json, sys
    assert importlib.util.find_spec("solutions") is None, "solutions is importable"
    import workshop_lib
    from workshop_lib.checks import check, check_all
    from workshop_lib.checks.reference import load_reference
    out = {"workshop_lib": workshop_lib.__file__, "source": load_reference().source}
    out["stubs"] = str(check_all())
    out["correct"] = str(check_all(functions=sys.argv[1]))
    out["correct_passed"] = check_all(functions=sys.argv[1]).passed
    out["mistake"] = str(check("force_length_factor", functions=sys.argv[2]))
    print(json.dumps(out))
""")


@pytest.mark.slow
def test_checks_work_from_a_bundle_without_solutions(tmp_path, dataset, data_dir):
    """A copy of workshop_lib alone, with the baked bundle, in a Python without the project's
    editable install (``-S`` skips its .pth finder): the checks still run."""
    release = tmp_path / "release"
    shutil.copytree(REPO_ROOT / "workshop_lib", release / "workshop_lib",
                    ignore=shutil.ignore_patterns("__pycache__", "_reference.npz"))
    build_reference_bundle(release / "workshop_lib" / "_reference.npz", [dataset])
    # A student's correct answer and a wrong one (both are files a student could hand in).
    correct = tmp_path / "correct.py"
    shutil.copy(REPO_ROOT / "solutions" / "exercises.py", correct)
    wrong = tmp_path / "wrong.py"
    wrong.write_text(correct.read_text().replace("FL_OPTIMUM_SHIFT = 0.15",
                                                 "FL_OPTIMUM_SHIFT = 0.0"))
    site_packages = sysconfig.get_paths()["purelib"]
    completed = subprocess.run(
        [sys.executable, "-S", "-c", RELEASE_SCRIPT, str(correct), str(wrong)],
        cwd=release, capture_output=True, text=True, timeout=240,
        env={"PYTHONPATH": f"{release}:{site_packages}", "WORKSHOP_DATA": str(data_dir),
             "PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "MPLBACKEND": "Agg"})
    assert completed.returncode == 0, completed.stderr
    out = json.loads(completed.stdout.strip().splitlines()[-1])
    assert Path(out["workshop_lib"]).is_relative_to(release)
    assert out["source"].endswith("_reference.npz")
    assert out["stubs"].count("not implemented yet") == 4
    assert out["correct_passed"], out["correct"]
    assert "full dataset" in out["correct"]
    assert "the optimum does not move with activation" in out["mistake"]


def test_check_follows_workshop_model(monkeypatch, dataset):
    monkeypatch.setenv("WORKSHOP_MODEL", "solution")
    report = check("normalized_fibre_length", dataset=dataset)
    assert report.passed
    assert "checked the 'solution' model" in str(report)


def test_an_endless_loop_becomes_a_message(monkeypatch, dataset):
    monkeypatch.setattr(checks.report, "CHECK_TIME_LIMIT_S", 0.5)

    def endless(l_norm, a):
        while True:
            pass
    report = check("force_length_factor", {"force_length_factor": endless}, dataset)
    assert not report.passed
    assert "did not finish within 0.5 s: is there a loop that never ends?" in str(report)
    assert {r.status for r in report.results} == {"failed"}


def test_no_dataset_checks_the_hand_cases_and_says_so(monkeypatch, tmp_path,
                                                      solution_functions):
    monkeypatch.setattr(checks.exercise_checks, "_DATASETS", {})
    monkeypatch.setenv("WORKSHOP_DATA", str(tmp_path / "nowhere"))
    report = check("muscle_torques", solution_functions)
    text = str(report)
    assert text.startswith("✓ muscle_torques matches the reference on 5 hand-made cases")
    assert "nowhere" in text and "data folder not found" in text
    assert report.results[1].status == "skipped" and not report.passed


@pytest.mark.parametrize("implementation, hint", [
    (mistakes.fl_caret_power, "use `**` for powers"),
    (mistakes.fl_math_exp, "use NumPy's functions, which work on whole arrays: np.exp"),
])
def test_python_habits_from_matlab_get_their_own_hint(dataset, implementation, hint):
    results = run_checks("force_length_factor", implementation, dataset)
    assert any(hint in r.hint for r in results if not r.passed), _report_text(results)


def test_a_negative_envelope_is_explained_only_where_it_is_the_difference(real_dataset):
    """The workshop's flexor envelope dips below 0 (-0.003772 at sample 0): the aside that
    says why is given when the differences are all there (issue 24: not added to every
    failure whose example sample happens to be negative)."""
    from workshop_lib.checks.value_signatures import NEGATIVE_ENVELOPE

    results = run_checks("activation_increment", mistakes.activation_returns_new_state,
                         real_dataset)
    full = next(r for r in results if r.kind == "full_dataset")
    assert "emg = -0.003772" in full.message and NEGATIVE_ENVELOPE not in full.message, \
        full.message
    results = run_checks("activation_increment", mistakes.activation_clamps_negative_emg,
                         real_dataset)
    full = next(r for r in results if r.kind == "full_dataset")
    assert "differs only where the EMG envelope is below 0" in full.message, full.message
    assert NEGATIVE_ENVELOPE in full.message and "np.maximum(emg, 0)" in full.hint


def test_counting_prints_in_two_threads_at_once_restores_stdout():
    """The grader checks two submissions at once (--jobs 2): each thread's prints are counted
    for it, and sys.stdout is the original afterwards (contextlib.redirect_stdout left the
    other thread's counter there, and grade's summary line vanished into it)."""
    import io
    import sys
    import threading

    from workshop_lib.model.student_code import PrintCounter, quiet_numerics

    original = sys.stdout
    started = threading.Barrier(2)
    counters = [PrintCounter(), PrintCounter()]

    def student(index, lines, hold):
        started.wait()
        with quiet_numerics(counters[index]):
            for _ in range(lines):
                print("x" * 9)                       # 10 characters with the newline
            hold.wait(timeout=10)

    for first_out in (0, 1):                          # either thread may leave first
        counters[:] = [PrintCounter(), PrintCounter()]
        holds = [threading.Event(), threading.Event()]
        threads = [threading.Thread(target=student, args=(i, 3 + i, holds[i]))
                   for i in (0, 1)]
        for thread in threads:
            thread.start()
        holds[first_out].set()
        threads[first_out].join(timeout=10)
        holds[1 - first_out].set()
        threads[1 - first_out].join(timeout=10)
        assert sys.stdout is original
        assert [c.characters for c in counters] == [30, 40]
    captured = io.StringIO()
    sys.stdout = captured
    try:
        with quiet_numerics(PrintCounter()):
            pass
        print("summary")
    finally:
        sys.stdout = original
    assert captured.getvalue() == "summary\n"
