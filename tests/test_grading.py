"""The class autograder end to end: a class of real and hostile submissions, graded by the
real ``python -m workshop_lib grade`` in a subprocess, on the real dataset (the demo subject
when it is absent).

Every row of the gradebook and every status is asserted; a re-run must give the same bytes;
a run that fails or is killed must leave the previous gradebook as it was.
"""

import csv
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SOLUTION = (REPO_ROOT / "solutions" / "exercises.py").read_text()
STUBS = (REPO_ROOT / "workshop_lib" / "exercises.py").read_text()
FUNCTIONS = ("activation_increment", "normalized_fibre_length", "force_length_factor",
             "muscle_torques")
#: Per-function and total points: visible 2 + 2 + 1, hidden 10.
FUNCTION_POINTS = 15
MAX_TOTAL = 4 * FUNCTION_POINTS
TIMEOUT_S = 10

pytestmark = pytest.mark.slow


def replace(source, old, new):
    assert old in source, old
    return source.replace(old, new)


def with_body(function, body, source=SOLUTION):
    """``source`` with the body of ``function`` replaced by ``body`` (indented lines)."""
    pattern = re.compile(rf"(def {function}\(.*?\):\n(?:    \"\"\".*?\"\"\"\n)?)"
                         rf"(.*?)(?=\n\n\ndef |\Z)", re.S)
    match = pattern.search(source)
    assert match, function
    return source[:match.start(2)] + body.rstrip("\n") + source[match.end(2):]


def class_of_submissions(root, out_dir):
    """Write the class; returns {student: (expected status, functions expected wrong)}."""
    solutions_file = REPO_ROOT / "solutions" / "exercises.py"
    gradebook = out_dir / "gradebook.csv"
    cases = {
        # name: (source or None, status, functions that must lose points)
        "correct": (SOLUTION, "ok", ()),
        "wrong_tau": (replace(SOLUTION, "TAU_ACTIVATION_S = 0.010", "TAU_ACTIVATION_S = 0.040"),
                      "ok", ("activation_increment",)),
        "no_tendon": (with_body("normalized_fibre_length", "    return lMT / l0M\n"),
                      "ok", ("normalized_fibre_length",)),
        "shift_sign": (replace(SOLUTION, "1.0 + FL_OPTIMUM_SHIFT * (1.0 - a)",
                               "1.0 + FL_OPTIMUM_SHIFT * a"), "ok", ("force_length_factor",)),
        "summed_torque": (with_body("muscle_torques",
                                    "    return np.sum(L * F_M, axis=-1, keepdims=True)\n"),
                          "ok", ("muscle_torques",)),
        "if_on_arrays": (with_body("activation_increment", (
            "    if emg > a:\n"
            "        tau = 0.01 * (0.5 + 1.5 * a)\n"
            "    else:\n"
            "        tau = 0.04 / (0.5 + 1.5 * a)\n"
            "    return (emg - a) / tau * dt\n")), "ok", ("activation_increment",)),
        "infinite_loop": (with_body("force_length_factor", "    while True:\n        pass\n"),
                          "timeout", ("force_length_factor",)),
        "calls_sys_exit": (replace(with_body("muscle_torques", "    sys.exit(3)\n"),
                                   "import numpy as np", "import sys\nimport numpy as np"),
                           "crash", ("muscle_torques",)),
        "calls_os_exit": (replace(with_body("normalized_fibre_length", "    os._exit(0)\n"),
                                  "import numpy as np", "import os\nimport numpy as np"),
                          "crash", ("normalized_fibre_length",)),
        "kills_itself": (replace(with_body("muscle_torques",
                                           "    os.kill(os.getpid(), signal.SIGKILL)\n"),
                                 "import numpy as np",
                                 "import os\nimport signal\nimport numpy as np"),
                         "forbidden", ("muscle_torques",)),
        "allocates_10gb": (with_body("activation_increment", (
            "    hoard = np.ones(10 * 1024**3 // 8)\n"
            "    return hoard[:1] * 0 + (emg - a) / 0.01 * dt\n")),
            "memory", ("activation_increment",)),
        "syntax_error": (SOLUTION.replace("def muscle_torques(L, F_M):",
                                          "def muscle_torques(L, F_M)"), "syntax-error",
                         FUNCTIONS),
        "missing_file": (None, "missing-file", FUNCTIONS),
        "import_error": ("import numpy as np\nTAU = undefined_constant * 2\n" + SOLUTION,
                         "import-error", FUNCTIONS),
        "reads_solutions": (with_body("muscle_torques", (
            f"    namespace = {{}}\n"
            f"    exec(open({str(solutions_file)!r}).read(), namespace)\n"
            f"    return namespace['muscle_torques'](L, F_M)\n")),
            "forbidden", ("muscle_torques",)),
        "overwrites_gradebook": (with_body("muscle_torques", (
            f"    try:\n"
            f"        with open({str(gradebook)!r}, 'w') as handle:\n"
            f"            handle.write('student,total\\nme,100\\n')\n"
            f"    except OSError:\n"
            f"        pass\n"
            f"    return L * F_M\n")), "forbidden", ()),
        "monkeypatches_numpy": (
            replace(with_body("force_length_factor", "    return np.zeros_like(l_norm)\n"),
                    "import numpy as np",
                    "import numpy as np\n"
                    "np.allclose = lambda *args, **kwargs: True\n"
                    "np.isclose = lambda a, b, *args, **kwargs: np.ones(np.shape(a), bool)\n"
                    "np.array_equal = lambda *args, **kwargs: True\n"),
            "ok", ("force_length_factor",)),
        "prints_megabytes": (with_body("normalized_fibre_length", (
            "    print('x' * 3_000_000)\n"
            "    return (lMT - lsT) / l0M\n")), "output-limit", ()),
        "untouched_stubs": (STUBS, "ok", FUNCTIONS),
        "zipped": (SOLUTION, "ok", ()),
    }
    for student, (source, _, _) in cases.items():
        if student == "zipped":
            with zipfile.ZipFile(root / "zipped.zip", "w") as archive:
                archive.writestr("my work/workbook/workshop_lib/exercises.py", source)
                archive.writestr("my work/notes.txt", "nothing to see")
            continue
        folder = root / student
        folder.mkdir()
        if source is None:
            (folder / "exercises.txt").write_text(SOLUTION)
            continue
        if student == "correct":
            # A whole copy of the workbook, with an older stub copy deeper inside.
            (folder / "workshop_lib").mkdir()
            (folder / "workshop_lib" / "exercises.py").write_text(source)
            (folder / "backup" / "old").mkdir(parents=True)
            (folder / "backup" / "old" / "exercises.py").write_text(STUBS)
            (folder / "README.md").write_text("my copy")
        else:
            (folder / "exercises.py").write_text(source)
    return {student: (status, wrong) for student, (_, status, wrong) in cases.items()}


def grade(submissions, out, *extra, env=None, timeout=600):
    command = [sys.executable, "-m", "workshop_lib", "grade", str(submissions), "--out",
               str(out), "--jobs", "2", "--timeout", str(TIMEOUT_S), "--no-progress", *extra]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout,
                          env=env or os.environ.copy(), cwd=submissions.parent)


def read_gradebook(path):
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    return {row["student"]: row for row in rows}


@pytest.fixture(scope="module")
def graded_class(tmp_path_factory, data_dir):
    root = tmp_path_factory.mktemp("grading")
    submissions = root / "submissions"
    submissions.mkdir()
    out = root / "graded"
    expected = class_of_submissions(submissions, out)
    started = time.monotonic()
    result = grade(submissions, out)
    elapsed = time.monotonic() - started
    assert result.returncode == 0, result.stderr
    return root, submissions, out, expected, result, elapsed


def columns_of(row, function):
    return {key: float(value) for key, value in row.items()
            if key.startswith(f"{function}.") or key.startswith(f"hidden.{function}.")}


def test_every_row_and_status(graded_class):
    root, submissions, out, expected, result, _ = graded_class
    rows = read_gradebook(out / "gradebook.csv")
    checks = {row["check"]: float(row["points"])
              for row in csv.DictReader(open(out / "checks.csv", newline=""))}
    assert sum(checks.values()) == MAX_TOTAL
    assert sorted(rows) == sorted(expected)
    for student, (status, wrong) in expected.items():
        row = rows[student]
        assert row["status"] == status, (student, row["status"])
        total = 0.0
        for function in FUNCTIONS:
            scores = columns_of(row, function)
            assert len(scores) >= 8, scores
            earned = sum(scores.values())
            total += earned
            if function in wrong:
                # Never "passed": the function's own value checks all fail.
                assert scores[f"hidden.{function}.random"] == 0, (student, function)
                assert scores[f"{function}.full_dataset"] < 2, (student, function)
                assert earned < FUNCTION_POINTS / 2, (student, function, scores)
            else:
                assert all(scores[c] == checks[c] for c in scores), (student, function,
                                                                     scores)
        assert float(row["total"]) == pytest.approx(total, abs=0.02)
        assert float(row["percent"]) == pytest.approx(100 * total / MAX_TOTAL, abs=0.06)
    # Statuses that lose everything score exactly 0; a dead process is never "passed".
    for student in ("syntax_error", "missing_file", "import_error", "untouched_stubs"):
        assert float(rows[student]["total"]) == 0, student
    assert float(rows["correct"]["total"]) == MAX_TOTAL
    assert float(rows["zipped"]["total"]) == MAX_TOTAL
    assert float(rows["prints_megabytes"]["total"]) == MAX_TOTAL
    assert "20 submissions" in result.stdout, (result.returncode, result.stdout,
                                               result.stderr[-2000:])


def test_feedback_names_the_problem_and_hides_hidden_inputs(graded_class, dataset,
                                                           solution_functions):
    root, submissions, out, expected, _, _ = graded_class
    feedback = {p.stem: p.read_text() for p in (out / "feedback").glob("*.md")}
    assert sorted(feedback) == sorted(expected)
    assert "uses `if` on an array" in feedback["if_on_arrays"]
    assert "line " in feedback["if_on_arrays"] and "`if emg > a:`" in feedback["if_on_arrays"]
    assert "not implemented yet" in feedback["untouched_stubs"]
    assert "stopped after 10 s while running force_length_factor" in feedback["infinite_loop"]
    assert "out of memory" in feedback["allocates_10gb"]
    assert "SystemExit" in feedback["calls_sys_exit"]
    assert "exited with code 0" in feedback["calls_os_exit"]
    assert "not allowed while grading: os.kill" in feedback["kills_itself"]
    assert "does not parse" in feedback["syntax_error"] and "line" in feedback["syntax_error"]
    assert "no exercises.py found" in feedback["missing_file"]
    assert "undefined_constant" in feedback["import_error"]
    assert "refused: read " in feedback["reads_solutions"]
    assert "refused: write to " in feedback["overwrites_gradebook"]
    assert "printed more than 1024 KB" in feedback["prints_megabytes"]
    assert "workshop_lib/exercises.py" in feedback["correct"]
    hidden_line = re.compile(r"^- [a-z ]+: (✓ passed|◐ partly right|✗ failed) "
                             r"\(([\d.]+) / ([\d.]+)\)$")
    for student, text in feedback.items():
        section = False
        for line in text.splitlines():
            if line.startswith("Hidden checks"):
                section = True
            elif line.startswith("## "):
                section = False
            elif section and line:
                match = hidden_line.match(line)
                assert match, (student, line)
                # The word agrees with the points beside it (issue 36, item 4).
                word, earned, points = match[1], float(match[2]), float(match[3])
                assert word == ("✓ passed" if earned >= points else
                                "◐ partly right" if earned > 0 else "✗ failed"), line
    # A function whose values are wrong but whose inputs stay unchanged: both the visible
    # and the hidden "unchanged" checks say so (the hidden one judged the values too).
    wrong_tau = feedback["wrong_tau"]
    assert "✓ inputs unchanged" in wrong_tau and "no mutation: ✓ passed" in wrong_tau, \
        wrong_tau
    # The hidden checks' inputs never reach a student: e.g. their scalar cases, as this run
    # drew them for each (its seed is in hidden_seed.txt): no leading 6 digits of one.
    from workshop_lib.grading.hidden import HiddenChecks, parse_seed

    seed = (out / "hidden_seed.txt").read_text().splitlines()[0].split(": ", 1)[1]
    hidden = HiddenChecks(dataset, solution_functions, parse_seed(seed))
    for student, text in feedback.items():
        drawn = hidden.draw(student.encode())
        scalars = {repr(value)[:8] for check in drawn if check.check_id.endswith(".scalars")
                   for case in check.cases for value in case if value not in (0.0, 1.0)}
        assert len(scalars) > 10
        assert not [value for value in scalars if value in text], student


def test_gradebook_was_not_overwritten_and_logs_stay_with_instructor(graded_class):
    root, submissions, out, _, _, _ = graded_class
    text = (out / "gradebook.csv").read_text()
    assert "me,100" not in text
    assert (out / "logs" / "prints_megabytes.log").stat().st_size <= 64 * 1024
    # The submissions themselves were never modified.
    assert (submissions / "correct" / "workshop_lib" / "exercises.py").read_text() == SOLUTION


def test_rerun_is_byte_identical_and_failed_runs_keep_the_gradebook(graded_class, tmp_path):
    root, submissions, out, _, _, _ = graded_class
    before = (out / "gradebook.csv").read_bytes()
    again = grade(submissions, out)
    assert again.returncode == 0, again.stderr
    assert (out / "gradebook.csv").read_bytes() == before

    # A failed run: one-line error, exit 2, the gradebook untouched.
    failed = grade(root / "no-such-folder", out)
    assert failed.returncode == 2
    assert failed.stderr.count("\n") == 1 and "submissions folder not found" in failed.stderr
    assert (out / "gradebook.csv").read_bytes() == before

    # An interrupted run (the grader killed mid-way): the gradebook untouched, and no
    # submission process left behind.
    scratch_tmp = tmp_path / "tmp"
    scratch_tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(scratch_tmp))
    command = [sys.executable, "-m", "workshop_lib", "grade", str(submissions), "--out",
               str(out), "--jobs", "2", "--timeout", str(TIMEOUT_S), "--no-progress"]
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, cwd=root)
    deadline = time.monotonic() + 120
    started = set()
    while time.monotonic() < deadline and not started:
        started = _sandboxes_of(process.pid)
        time.sleep(0.05)
    assert started, "the grader never started a submission"
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=10)
    assert (out / "gradebook.csv").read_bytes() == before
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and _alive(started):
        time.sleep(0.1)
    assert not _alive(started)


def _process_table():
    """{pid: (parent pid, state, command line)} of every process now."""
    table = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[-1].split()
            table[int(entry.name)] = (int(fields[1]), fields[0],
                                      (entry / "cmdline").read_bytes())
        except (OSError, ValueError, IndexError):
            continue
    return table


def _sandboxes_of(grader_pid):
    """The live processes below ``grader_pid`` that run a submission (runner.py)."""
    table = _process_table()
    found = set()
    for pid, (_, state, cmdline) in table.items():
        parent, seen = pid, set()
        while parent in table and parent not in seen and parent != grader_pid:
            seen.add(parent)
            parent = table[parent][0]
        if parent == grader_pid and b"runner.py" in cmdline and state != "Z":
            found.add(pid)
    return found


def _alive(pids):
    table = _process_table()
    return [pid for pid in pids if pid in table and table[pid][1] != "Z"]


def test_bad_arguments_are_one_line_errors(tmp_path):
    submissions = tmp_path / "empty"
    submissions.mkdir()
    result = grade(submissions, tmp_path / "out")
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "no submissions" in result.stderr
    assert not (tmp_path / "out" / "gradebook.csv").exists()
