"""``python -m workshop_lib collect``: homes in a temporary folder, as a hub leaves them.

Each student's ``workbook/workshop_lib/exercises.py`` lands in ``OUT/<student>/``, the layout
``grade`` reads; a home without one gets an empty folder and a line; a symbolic link anywhere
on the way (to another student's file, to /etc/shadow), a FIFO, a file of another owner or
one over the size limit is refused, saying so (and the reason reaches that student's
feedback); the output is replaced whole or not at all, and is the instructor's only (0700,
0600); only the students of a students.txt are collected when one is given.
"""

import os
import stat
from pathlib import Path

import pytest

from workshop_lib.grading import collect as collect_module
from workshop_lib.grading.collect import REPORT_NAME, collect, read_home
from workshop_lib.grading.hidden import GradingError
from workshop_lib.grading.submissions import find_submissions, locate_source

ROOT = Path(__file__).resolve().parents[1]


def make_home(homes, name, text=None):
    home = homes / name
    (home / "workbook" / "workshop_lib").mkdir(parents=True)
    if text is not None:
        (home / "workbook" / "workshop_lib" / "exercises.py").write_text(text)
    return home


@pytest.fixture
def run_cli(run_cli):
    """``collect ARGS`` through the command line's own code (tests/conftest.py's run_cli)."""
    return lambda *args: run_cli("collect", *args)


def test_collect_copies_each_file_into_the_grader_layout(tmp_path, run_cli):
    homes = tmp_path / "homes"
    make_home(homes, "ada", "def activation_increment(emg, a, dt):\n    return 0\n")
    make_home(homes, "alan", "# alan's work\n")
    make_home(homes, "grace")                                  # never saved anything
    (homes / "lost+found").mkdir()
    out = tmp_path / "class"
    result = run_cli("--homes", str(homes), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [
        f"grace: nothing collected: no workbook/workshop_lib/exercises.py in {homes / 'grace'}",
        f"collected 2 of 3 homes into {out} (grade it: python -m workshop_lib grade {out})"]
    assert (out / "ada" / "exercises.py").read_text().startswith("def activation_increment")
    assert (out / "alan" / "exercises.py").read_text() == "# alan's work\n"
    assert (out / "grace").is_dir() and not any((out / "grace").iterdir())
    assert "grace: nothing collected" in (out / REPORT_NAME).read_text()
    # What grade reads: one submission per student, the missing one without a file.
    submissions = find_submissions(out)
    assert [s.student for s in submissions] == ["ada", "alan", "grace"]
    assert locate_source(submissions[2]).problem == "no exercises.py found in the submission"
    assert locate_source(submissions[0]).where == "exercises.py"


def test_symlinks_are_refused_wherever_they_are(tmp_path):
    homes = tmp_path / "homes"
    victim = make_home(homes, "victim", "# the victim's own work\n")
    victim_file = victim / "workbook" / "workshop_lib" / "exercises.py"
    secret = tmp_path / "shadow"
    secret.write_text("root:$6$secret\n")
    # The file itself links to another student's file.
    mallory = make_home(homes, "mallory")
    (mallory / "workbook" / "workshop_lib" / "exercises.py").symlink_to(victim_file)
    # A folder on the way links elsewhere.
    (homes / "eve" / "workbook").mkdir(parents=True)
    (homes / "eve" / "workbook" / "workshop_lib").symlink_to(victim_file.parent)
    # The copy itself, and the whole home.
    (homes / "oscar").mkdir()
    (homes / "oscar" / "workbook").symlink_to(victim / "workbook")
    (homes / "trudy").symlink_to(secret.parent)
    fifo_home = make_home(homes, "peggy")
    os.mkfifo(fifo_home / "workbook" / "workshop_lib" / "exercises.py")
    out = tmp_path / "class"
    results = {r.student: r for r in collect(homes, out)}
    assert results["victim"].source == b"# the victim's own work\n"
    for name in ("mallory", "eve", "oscar", "trudy"):
        assert results[name].source is None
        assert "symbolic link: refused, not followed" in results[name].problem, name
        assert not (out / name / "exercises.py").exists()
    assert "not a regular file" in results["peggy"].problem
    assert not any(b"secret" in path.read_bytes() or b"victim" in path.read_bytes()
                   for path in out.rglob("exercises.py") if path.parent.name != "victim")


def test_a_file_of_another_owner_and_an_oversized_file_are_refused(tmp_path, monkeypatch):
    homes = tmp_path / "homes"
    big = make_home(homes, "big", "x" * 100)
    monkeypatch.setattr(collect_module, "MAX_SOURCE_BYTES", 50)
    assert "larger than" in read_home(big).problem
    if os.geteuid() != 0:
        pytest.skip("changing a file's owner needs root")
    other = make_home(homes, "other", "# someone else's\n")
    os.chown(other / "workbook" / "workshop_lib" / "exercises.py", 65534, 65534)
    problem = read_home(other).problem
    assert "belongs to uid 65534, not to the home's owner" in problem


def test_output_is_replaced_whole_or_not_at_all(tmp_path, monkeypatch):
    homes = tmp_path / "homes"
    make_home(homes, "ada", "# first\n")
    out = tmp_path / "class"
    collect(homes, out)
    (homes / "ada" / "workbook" / "workshop_lib" / "exercises.py").write_text("# second\n")
    collect(homes, out)                                       # a previous collect: replaced
    assert (out / "ada" / "exercises.py").read_text() == "# second\n"

    def broken(*args, **kwargs):
        raise OSError("disk full")
    monkeypatch.setattr(collect_module, "_write_private", broken)
    with pytest.raises(OSError):
        collect(homes, out)
    assert (out / "ada" / "exercises.py").read_text() == "# second\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["class", "homes"]   # no leftovers


def test_one_line_errors(tmp_path, run_cli):
    (tmp_path / "notes").mkdir()
    result = run_cli("--homes", str(tmp_path / "missing"), "--out", str(tmp_path / "c"))
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"error: {tmp_path / 'missing'}: --homes must be the folder that holds the students' "
        f"homes (e.g. /home)"]
    with pytest.raises(GradingError, match="is not a previous collect"):
        collect(tmp_path, tmp_path / "notes")
    with pytest.raises(GradingError, match="must be a folder inside each home"):
        read_home(tmp_path / "notes", copy="../elsewhere")


def test_the_output_is_the_instructors_only_and_a_refusal_reaches_the_feedback(tmp_path):
    homes = tmp_path / "homes"
    make_home(homes, "ada", "# ada's work\n")
    peggy = make_home(homes, "peggy")
    os.mkfifo(peggy / "workbook" / "workshop_lib" / "exercises.py")
    mallory = make_home(homes, "mallory")
    (mallory / "workbook" / "workshop_lib" / "exercises.py").symlink_to(
        homes / "ada" / "workbook" / "workshop_lib" / "exercises.py")
    make_home(homes, "grace")                                  # never saved anything
    out = tmp_path / "class"
    collect(homes, out)
    modes = {p.relative_to(out).as_posix(): stat.S_IMODE(p.lstat().st_mode)
             for p in [out, *out.rglob("*")]}
    assert modes["."] == 0o700
    assert {mode for name, mode in modes.items() if (out / name).is_dir()} == {0o700}
    assert {mode for name, mode in modes.items() if (out / name).is_file()} == {0o600}
    problems = {s.student: locate_source(s).problem for s in find_submissions(out)}
    assert problems["peggy"] == (f"not collected from your home: {peggy}/workbook/workshop_lib/"
                                 f"exercises.py is not a regular file: refused")
    assert problems["mallory"].startswith("not collected from your home: ") and \
        "is a symbolic link: refused, not followed" in problems["mallory"]
    assert problems["grace"] == "no exercises.py found in the submission"
    assert problems["ada"] == ""


def test_only_the_students_of_students_txt_are_collected(tmp_path, run_cli):
    homes = tmp_path / "homes"
    for name in ("ada", "alan", "instructor", "backup"):
        make_home(homes, name, f"# {name}\n")
    listed = tmp_path / "students.txt"
    listed.write_text("# the class\nada\nalan\n\n")
    out = tmp_path / "class"
    result = run_cli("--homes", str(homes), "--students-file", str(listed), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0] == f"students: the 2 of {listed}"
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["ada", "alan"]
    listed.write_text("# nobody yet\n")
    result = run_cli("--homes", str(homes), "--students-file", str(listed), "--out", str(out))
    assert result.returncode == 2
    assert result.stderr.strip() == (f"error: {listed}: --students-file lists no students "
                                     f"(one user name a line)")


def test_a_deadline_marks_work_changed_after_it_even_with_its_time_stamp_set_back(
        tmp_path, run_cli):
    """Issue 36, item 2: each file's saved time and home are recorded (COLLECTED.txt for the
    instructor, COLLECTED.json for grade); with --deadline, work changed after it is late,
    judged by the inode's change time: a `touch -d` that sets the modification time back
    before the deadline does not make late work look on time."""
    import json
    import time
    from datetime import datetime, timedelta, timezone

    homes = tmp_path / "homes"
    make_home(homes, "ada", "# on time\n")
    zone = timezone(timedelta(hours=1))
    time.sleep(0.05)
    deadline = datetime.now(zone)
    time.sleep(0.05)
    bob = make_home(homes, "bob", "# after the deadline\n")
    late_file = bob / "workbook" / "workshop_lib" / "exercises.py"
    os.utime(late_file, (deadline.timestamp() - 3600, deadline.timestamp() - 3600))
    out = tmp_path / "class"
    result = run_cli("--homes", str(homes), "--out", str(out),
                     "--deadline", deadline.isoformat())
    assert result.returncode == 0, result.stderr
    assert f"late: 1 of 2 (changed after {deadline.isoformat()}): bob" in result.stdout
    report = (out / REPORT_NAME).read_text().splitlines()
    assert report[0].startswith(f"ada: 10 bytes from {homes / 'ada'}, saved ")
    assert "LATE" not in report[0]
    assert "; LATE: changed 0 s after the deadline" in report[1]
    manifest = json.loads((out / collect_module.MANIFEST_NAME).read_text())
    assert manifest["deadline"] == deadline.isoformat()
    assert manifest["students"]["ada"]["late_s"] is None
    assert manifest["students"]["bob"]["late_s"] > 0
    assert manifest["students"]["bob"]["home"] == str(homes / "bob")
    assert manifest["students"]["bob"]["saved"].endswith("+01:00")     # the deadline's offset
    assert stat.S_IMODE((out / collect_module.MANIFEST_NAME).stat().st_mode) == 0o600
    # A deadline without its offset is one line.
    refused = run_cli("--homes", str(homes), "--out", str(tmp_path / "other"),
                      "--deadline", "2026-12-24T17:00")
    assert refused.returncode == 2
    assert refused.stderr.strip() == ("error: --deadline 2026-12-24T17:00: expected an ISO "
                                      "8601 time with its offset, e.g. "
                                      "2026-12-24T17:00+01:00 (or ...Z for UTC)")
