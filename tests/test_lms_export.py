"""Grades straight into the course's gradebook (issue 26): ``grade --export canvas|moodle|csv
--roster FILE`` writes the file each LMS imports, checked against each format's documented
columns; a bad roster is one line before any grading; unmapped students are listed.

The fast tests write the LMS files from graded rows as the grader holds them (raw student
names); the slow one grades a small class with the real command (sandboxed) and reads what it
exported.
"""

import csv
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def _write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def _graded(folder, rows):
    """The output folder and the graded rows (raw student name, total, percent, status)."""
    from workshop_lib.grading.lms_export import GradedRow

    folder.mkdir(exist_ok=True)
    return folder, [GradedRow(*row[:4]) for row in rows]


ROSTER = ("student,lms_id,email,name,sis_user_id,sis_login_id,section\n"
          "alice,1001,alice@uni.example,Alice A,S1,alice,Lab 1\n"
          "bob,1002,bob@uni.example,Bob B,S2,bob,Lab 2\n"
          "carol,1003,carol@uni.example,Carol C,S3,carol,Lab 1\n")


@pytest.fixture
def graded(tmp_path):
    out, rows = _graded(tmp_path / "graded", [["alice", "60", "100.0", "ok"],
                                              ["bob", "12.5", "20.8", "ok"],
                                              ["=HYPERLINK(1)", "0", "0.0", "not-graded"]])
    roster_text = ROSTER + "=HYPERLINK(1),1004,,@evil,,,\n"
    return out, rows, _write(tmp_path / "roster.csv", roster_text)


def _read(path):
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.reader(handle))


def test_canvas_file_has_canvas_columns_points_possible_and_ids(graded):
    from workshop_lib.grading.lms_export import read_roster, write_export

    out, rows, roster_path = graded
    path, unmapped, without = write_export(out, "canvas", rows, read_roster(roster_path),
                                           "Wrist torque", "60")
    assert path.name == "canvas_grades.csv"
    rows = _read(path)
    # Canvas's import: these five columns, in this order, then the assignment.
    assert rows[0] == ["Student", "ID", "SIS User ID", "SIS Login ID", "Section",
                       "Wrist torque"]
    assert rows[1][0] == "Points Possible" and rows[1][-1] == "60"
    by_id = {row[1]: row for row in rows[2:]}
    assert by_id["1001"] == ["Alice A", "1001", "S1", "alice", "Lab 1", "60"]
    assert by_id["1002"][-1] == "12.5"
    # A cell a spreadsheet would run as a formula is text: OWASP's leading quote.
    assert by_id["1004"][0] == "'@evil"
    assert unmapped == [] and without == ["carol"]
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


def test_moodle_file_identifies_students_by_email_and_id_number(graded):
    from workshop_lib.grading.lms_export import read_roster, write_export

    out, rows, roster_path = graded
    path, _, _ = write_export(out, "moodle", rows, read_roster(roster_path), "Wrist torque",
                              "60")
    rows = _read(path)
    assert path.name == "moodle_grades.csv"
    assert rows[0] == ["Email address", "ID number", "Wrist torque"]
    assert ["alice@uni.example", "1001", "60"] in rows
    assert ["bob@uni.example", "1002", "12.5"] in rows


def test_generic_file_and_unmapped_students(tmp_path):
    from workshop_lib.grading.lms_export import read_roster, write_export

    out, graded_rows = _graded(tmp_path / "graded", [["alice", "60", "100.0", "ok"],
                                                     ["mallory", "3", "5.0", "ok"]])
    roster = read_roster(_write(tmp_path / "roster.csv", ROSTER))
    path, unmapped, without = write_export(out, "csv", graded_rows, roster, "A", "60")
    rows = _read(path)
    assert rows[0] == ["student", "lms_id", "email", "points", "max_points", "percent",
                       "status"]
    assert rows[1:] == [["alice", "1001", "alice@uni.example", "60", "60", "100.0", "ok"]]
    assert unmapped == ["mallory"] and without == ["bob", "carol"]


def test_a_student_name_that_is_a_formula_stays_text(graded):
    from workshop_lib.grading.lms_export import read_roster, write_export

    out, rows, roster_path = graded
    path, _, _ = write_export(out, "csv", rows, read_roster(roster_path), "A", "60")
    assert ["'=HYPERLINK(1)", "1004", "", "0", "60", "0.0", "not-graded"] in _read(path)


@pytest.mark.parametrize("text, words", [
    ("student,email\nalice,a@x\n", "the roster's header lacks lms_id"),
    ("student,lms_id,email\n,1,a@x\n", "row 2: column 'student' is empty"),
    ("student,lms_id,email\nalice,1,a@x\nalice,2,b@x\n", "row 3: student 'alice' is listed twice"),
    ("student,lms_id,email\nalice,,\n", "has neither lms_id nor email"),
    ("student,lms_id,email\n@amy,7,a@x\n'@amy,7,b@x\n", "row 3: lms_id '7' is also student"),
    ("student,lms_id,email\namy,7,a@x\namy2,8,a@x\n", "row 3: email 'a@x' is also student"),
    ("student,lms_id,email\n", "the roster has no students"),
])
def test_a_bad_roster_is_one_line_naming_the_file_row_and_column(tmp_path, text, words):
    from workshop_lib.grading.hidden import GradingError
    from workshop_lib.grading.lms_export import read_roster

    path = _write(tmp_path / "roster.csv", text)
    with pytest.raises(GradingError) as error:
        read_roster(path)
    message = str(error.value)
    assert words in message and str(path) in message and "\n" not in message


def test_a_roster_that_is_not_utf8_or_missing_is_one_line(tmp_path):
    from workshop_lib.grading.hidden import GradingError
    from workshop_lib.grading.lms_export import read_roster

    path = tmp_path / "roster.csv"
    path.write_bytes(b"student,lms_id,email\n\xff\xfe,1,a\n")
    with pytest.raises(GradingError, match="not UTF-8"):
        read_roster(path)
    with pytest.raises(GradingError, match="roster not found"):
        read_roster(tmp_path / "nowhere.csv")


def test_grade_refuses_export_without_roster_before_grading(tmp_path):
    """In-process through the CLI's main: exit 2, one line, no output folder."""
    from workshop_lib.cli import main

    submissions = tmp_path / "submissions"
    submissions.mkdir()
    out = tmp_path / "graded"
    assert main(["grade", str(submissions), "--out", str(out), "--export", "canvas"]) == 2
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("bwrap") is None, reason="grading needs bubblewrap (apt-get "
                                                          "install bubblewrap)")
def test_grade_exports_canvas_for_a_real_class(tmp_path):
    """The real command on two submissions: the solution and an untouched stub."""
    submissions = tmp_path / "submissions"
    for student, source in (("alice", REPO_ROOT / "solutions" / "exercises.py"),
                            ("bob", REPO_ROOT / "workshop_lib" / "exercises.py")):
        (submissions / student).mkdir(parents=True)
        shutil.copy(source, submissions / student / "exercises.py")
    roster = _write(tmp_path / "roster.csv", ROSTER)
    out = tmp_path / "graded"
    completed = subprocess.run(
        [sys.executable, "-m", "workshop_lib", "grade", str(submissions), "--out", str(out),
         "--no-progress", "--export", "canvas", "--export", "csv", "--roster", str(roster),
         "--assignment", "Workshop 5"], capture_output=True, text=True, timeout=900,
        env=os.environ.copy(), cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    assert "no submission: 1 in the roster, left out of canvas_grades.csv: carol" in \
        completed.stdout
    gradebook = {row["student"]: row for row in csv.DictReader(open(out / "gradebook.csv"))}
    canvas = {row[1]: row for row in _read(out / "canvas_grades.csv")[2:]}
    assert canvas["1001"][-1] == gradebook["alice"]["total"]
    assert canvas["1002"][-1] == gradebook["bob"]["total"] == "0"
    assert float(gradebook["alice"]["total"]) > 0
    assert (out / "lms_grades.csv").is_file()


#: Canvas's own gradebook export (Grades > Export), as it comes: its five leading columns, an
#: assignment already there, the "Points Possible" row and the test student Canvas adds.
CANVAS_EXPORT = ('Student,ID,SIS User ID,SIS Login ID,Section,Quiz 1 (881)\n'
                 '    Points Possible,,,,,10.00\n'
                 '"Lovelace, Ada",4411,S1,ada,Lab 1,9.00\n'
                 '"Turing, Alan",4412,S2,alan,Lab 2,7.00\n'
                 '"Student, Test",4499,,a1b2c3,,\n')
#: Moodle's own user export (Site administration > Users > Bulk user actions > Download).
MOODLE_EXPORT = ("id,username,email,firstname,lastname,idnumber\n"
                 "12,ada,ada@uni.example,Ada,Lovelace,S1\n"
                 "13,alan,alan@uni.example,Alan,Turing,S2\n")


def test_the_lms_own_exports_are_rosters_as_they_come(tmp_path):
    """Issue 36, item 5: Canvas's gradebook export and Moodle's user export read as rosters
    without hand work: the submission's name is the login (SIS Login ID, username), the
    LMS's identity its own id; the rows the LMS adds itself are no students."""
    from workshop_lib.grading.lms_export import read_roster

    canvas = read_roster(_write(tmp_path / "canvas.csv", CANVAS_EXPORT))
    assert sorted(canvas) == ["ada", "alan"]
    assert (canvas["ada"].lms_id, canvas["ada"].name, canvas["ada"].sis_user_id,
            canvas["ada"].section) == ("4411", "Lovelace, Ada", "S1", "Lab 1")
    moodle = read_roster(_write(tmp_path / "moodle.csv", MOODLE_EXPORT))
    assert sorted(moodle) == ["ada", "alan"]
    assert (moodle["alan"].email, moodle["alan"].lms_id) == ("alan@uni.example", "S2")


def test_canvas_gets_its_assignment_by_id_and_every_lms_what_it_lacks(tmp_path):
    """The Canvas column "Name (ID)" matches an existing assignment; a name with 'final' is
    warned about (Canvas ignores it on import); Moodle's file says it carries no maximum."""
    from workshop_lib.grading.hidden import GradingError
    from workshop_lib.grading.lms_export import (
        assignment_column,
        export_notes,
        read_roster,
        write_export,
    )

    out, rows = _graded(tmp_path / "graded", [("ada", "18", "90.0", "ok")])
    roster = read_roster(_write(tmp_path / "canvas.csv", CANVAS_EXPORT))
    column = assignment_column("canvas", "Workbook", "12345")
    path, _, _ = write_export(out, "canvas", rows, roster, column, "20")
    header, points, ada = list(csv.reader(open(path, newline="")))
    assert header[-1] == "Workbook (12345)" and points[-1] == "20" and ada[1] == "4411"
    assert assignment_column("moodle", "Workbook", "12345") == "Workbook"
    with pytest.raises(GradingError, match="expected Canvas's number for the assignment"):
        assignment_column("canvas", "Workbook", "12a")
    assert export_notes("canvas", "Workbook", "20") == []
    assert "ignores a column whose name contains 'final'" in export_notes(
        "canvas", "Final project", "20")[0]
    assert export_notes("moodle", "Workbook", "20") == [
        "note: moodle_grades.csv carries no maximum: create the grade item with a maximum of "
        "20 points before importing, and map the grade column to it"]
