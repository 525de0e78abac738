"""Grades where the course keeps them: the file a learning-management system imports, written
beside the gradebook by ``grade ... --export canvas|moodle|csv --roster ROSTER.csv``.

The roster is the instructor's CSV that maps a submission's name to the student's identity in
the LMS: a header row with at least ``student`` (the submission's folder or zip name, as it
is on disk: matched to the raw name, never to the escaped gradebook cell), ``lms_id`` and
``email``; optional ``name``, ``sis_user_id``, ``sis_login_id`` and ``section`` (Canvas's
own columns). It is read, and refused in one line, before any submission is graded; so is a
roster giving two students one ``lms_id`` or ``email`` (one LMS student, two rows).

Formats (each file's name says which):

- ``canvas_grades.csv``: Canvas's gradebook import. Canvas requires the columns ``Student``,
  ``ID`` (its numeric user id: the roster's ``lms_id``), ``SIS User ID``, ``SIS Login ID`` and
  ``Section``, in that order, before the assignment columns; a column whose name Canvas does
  not know creates that assignment, and the row that begins ``Points Possible`` gives its
  maximum (Canvas guides, "How do I import grades in the Gradebook?").
- ``moodle_grades.csv``: Moodle's "Import grades: CSV file". The importer identifies each
  student by a column the instructor maps ("Map from" -> "Map to": ``Email address`` or
  ``ID number``) and maps the grade column to a grade item; both identifier columns are
  written, named as Moodle's own export names them, then the grade.
- ``lms_grades.csv``: a generic table: ``student``, ``lms_id``, ``email``, ``points``,
  ``max_points``, ``percent``, ``status``.

A graded student missing from the roster is left out of the LMS file and listed in one line
(``unmapped``); a roster student without a submission is listed too and left out, so an
import never writes a 0 the instructor did not decide on. Every cell passes through
:func:`.escaping.csv_cell`, the grader's one CSV escaping (a spreadsheet must never read a
student's text as a formula).
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path

from ..data.caches import write_atomically
from .escaping import csv_cell
from .hidden import GradingError

#: The export formats and the file each writes beside gradebook.csv.
EXPORT_FILES = {"canvas": "canvas_grades.csv", "moodle": "moodle_grades.csv",
                "csv": "lms_grades.csv"}
#: Canvas's required leading columns of a gradebook import, in order.
CANVAS_COLUMNS = ("Student", "ID", "SIS User ID", "SIS Login ID", "Section")
#: The identifier columns of Moodle's own grade export, which its importer maps from.
MOODLE_COLUMNS = ("Email address", "ID number")
#: The roster's required and optional columns.
ROSTER_REQUIRED = ("student", "lms_id", "email")
ROSTER_OPTIONAL = ("name", "sis_user_id", "sis_login_id", "section")
#: Largest roster accepted (bytes): a class list, not a data file.
MAX_ROSTER_BYTES = 5_000_000
@dataclass(frozen=True)
class RosterEntry:
    """One student of the roster: the submission's name and the LMS's identity."""

    student: str
    lms_id: str
    email: str
    name: str = ""
    sis_user_id: str = ""
    sis_login_id: str = ""
    section: str = ""


#: The LMSs' own exports, taken as rosters as they come: {kind: {our column: theirs}}.
#: Canvas's gradebook export (Grades > Export): a student is named by their SIS Login ID
#: (the university login, which is their hub user name), identified in the import by its ID.
#: Moodle's user export (Site administration > Users > Bulk user actions > Download):
#: username, email and idnumber (the "ID number" its grade import maps from).
LMS_ROSTERS = {
    "canvas": {"student": "sis login id", "lms_id": "id", "email": "email", "name": "student",
               "sis_user_id": "sis user id", "sis_login_id": "sis login id",
               "section": "section"},
    "moodle": {"student": "username", "lms_id": "idnumber", "email": "email"},
}
#: Rows of Canvas's export that are no student: its points row and its test student.
CANVAS_NON_STUDENTS = ("points possible", "student, test", "test student")


def _roster_kind(header: list[str]) -> str:
    """'ours' (student, lms_id, email), 'canvas' or 'moodle', from the header's columns."""
    if all(name in header for name in ROSTER_REQUIRED):
        return "ours"
    for kind, columns in LMS_ROSTERS.items():
        needed = {theirs for ours, theirs in columns.items() if ours in ("student", "lms_id")}
        if needed <= set(header):
            return kind
    return "ours"


def _not_a_student(row: dict) -> bool:
    """Canvas's 'Points Possible' row and its test student (rows the LMS adds itself)."""
    name = (row.get("student") or "").strip().lower()
    return name in CANVAS_NON_STUDENTS


def read_roster(path: str | os.PathLike) -> dict[str, RosterEntry]:
    """``{student: RosterEntry}`` from the roster CSV; a GradingError naming the file, the
    row and the column for anything else."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_ROSTER_BYTES:
            raise GradingError(f"{path}: the roster is {size} bytes, expected a class list "
                               f"under {MAX_ROSTER_BYTES} bytes")
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise GradingError(f"{path}: roster not found (--roster: a CSV with columns "
                           f"{', '.join(ROSTER_REQUIRED)})") from None
    except UnicodeDecodeError:
        raise GradingError(f"{path}: the roster is not UTF-8 text (save it as CSV UTF-8)") \
            from None
    except OSError as error:
        raise GradingError(f"{path}: cannot read the roster ({error.strerror})") from None
    rows = csv.DictReader(io.StringIO(text))
    header = [name.strip().lower() for name in rows.fieldnames or []]
    as_ours = LMS_ROSTERS.get(_roster_kind(header), {})
    missing = [name for name in ROSTER_REQUIRED if name not in header and name not in as_ours]
    if missing:
        raise GradingError(f"{path}: the roster's header lacks {', '.join(missing)} (expected "
                           f"at least {', '.join(ROSTER_REQUIRED)}, or Canvas's gradebook "
                           f"export, or Moodle's user export; got "
                           f"{', '.join(header) or 'no header'})")
    rows.fieldnames = header
    roster: dict[str, RosterEntry] = {}
    seen: dict[str, dict[str, str]] = {"lms_id": {}, "email": {}}
    for number, row in enumerate(rows, start=2):
        values = {key: (row.get(as_ours.get(key, key)) or "").strip()
                  for key in ROSTER_REQUIRED + ROSTER_OPTIONAL}
        if _not_a_student(row):
            continue
        if not values["student"]:
            raise GradingError(f"{path}: row {number}: column 'student' is empty (expected the "
                               f"submission's name, as in gradebook.csv)")
        if values["student"] in roster:
            raise GradingError(f"{path}: row {number}: student {values['student']!r} is listed "
                               f"twice")
        if not values["lms_id"] and not values["email"]:
            raise GradingError(f"{path}: row {number}: student {values['student']!r} has "
                               f"neither lms_id nor email (the LMS could not tell who it is)")
        for column in ("lms_id", "email"):
            if values[column] and values[column] in seen[column]:
                # Two submissions would become two rows of one LMS student.
                raise GradingError(f"{path}: row {number}: {column} {values[column]!r} is "
                                   f"also student {seen[column][values[column]]!r}'s (expected "
                                   f"one {column} per student)")
            seen[column][values[column]] = values["student"]
        roster[values["student"]] = RosterEntry(**values)
    if not roster:
        raise GradingError(f"{path}: the roster has no students")
    return roster


def assignment_column(lms: str, assignment: str, assignment_id: str | None) -> str:
    """The assignment's column title: Canvas matches "Name (ID)" to its existing assignment
    of that id (else a column of an unknown name creates a new assignment)."""
    if assignment_id is None or lms != "canvas":      # Canvas's alone: the others ignore it
        return assignment
    if not assignment_id.isdigit():
        raise GradingError(f"--assignment-id {assignment_id}: expected Canvas's number for "
                           f"the assignment (in its URL: .../assignments/12345)")
    return f"{assignment} ({assignment_id})"


def export_notes(lms: str, assignment: str, max_points: str) -> list[str]:
    """What an instructor must know before importing the file, one line each."""
    notes = []
    if lms == "canvas" and "final" in assignment.lower():
        notes.append(f"warning: Canvas ignores a column whose name contains 'final' on import "
                     f"(canvas-lms issue 2134): rename --assignment {assignment!r}")
    if lms == "moodle":
        notes.append(f"note: {EXPORT_FILES['moodle']} carries no maximum: create the grade "
                     f"item with a maximum of {max_points} points before importing, and map "
                     f"the grade column to it")
    return notes


@dataclass(frozen=True)
class GradedRow:
    """One graded student as the export needs it: ``student`` is the raw student name (the
    submission's identity, as the roster names it), never a display form read back from
    gradebook.csv (whose cells are escaped: ``-dash`` is written ``'-dash``)."""

    student: str
    points: str
    percent: str
    status: str


def export_rows(lms: str, rows: list[GradedRow], roster: dict[str, RosterEntry],
                assignment: str, max_points: str) -> list[list[str]]:
    """The LMS file's rows (header first) for the graded students found in the roster."""
    mapped = [(row, roster[row.student]) for row in rows if row.student in roster]
    if lms == "canvas":
        table = [list(CANVAS_COLUMNS) + [assignment],
                 ["Points Possible", "", "", "", "", max_points]]
        table += [[entry.name or entry.student, entry.lms_id, entry.sis_user_id,
                   entry.sis_login_id, entry.section, row.points] for row, entry in mapped]
    elif lms == "moodle":
        table = [list(MOODLE_COLUMNS) + [assignment]]
        table += [[entry.email, entry.lms_id, row.points] for row, entry in mapped]
    elif lms == "csv":
        table = [["student", "lms_id", "email", "points", "max_points", "percent", "status"]]
        table += [[row.student, entry.lms_id, entry.email, row.points, max_points,
                   row.percent, row.status] for row, entry in mapped]
    else:
        raise GradingError(f"--export must be one of {', '.join(EXPORT_FILES)}, got {lms!r}")
    return table


def write_export(out_dir: str | os.PathLike, lms: str, rows: list[GradedRow],
                 roster: dict[str, RosterEntry], assignment: str,
                 max_points: str) -> tuple[Path, list[str], list[str]]:
    """Write the ``lms`` file of the graded ``rows`` beside ``out_dir``'s gradebook.csv (mode
    0600, atomically), matching the roster by each row's raw student name.

    Returns (its path, graded students missing from the roster, roster students without a
    submission)."""
    out_dir = Path(out_dir)
    table = export_rows(lms, rows, roster, assignment, max_points)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    for row in table:
        writer.writerow([csv_cell(cell) for cell in row])
    target = out_dir / EXPORT_FILES[lms]
    # The project's one atomic writer: its temporary file is mkstemp's, mode 0600.
    write_atomically(target, lambda handle: handle.write(buffer.getvalue().encode("utf-8")))
    graded = {row.student for row in rows}
    unmapped = sorted(graded - set(roster))
    without_submission = sorted(set(roster) - graded)
    return target, unmapped, without_submission
