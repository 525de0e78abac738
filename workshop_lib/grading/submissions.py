"""Find the students' submissions and the exercises.py inside each.

A SUBMISSIONS folder holds one entry per student: a folder or a ``.zip`` (the student's name
is the entry's name without ``.zip``, in any case). The ``exercises.py`` may be anywhere
inside (a whole copy of the workbook is fine): the one that defines the most exercise
functions is graded. Files are only read, never executed here, never modified.

Nothing a student hands in is trusted, and one bad entry is one bad row: an entry that is a
symbolic link (it could point at solutions/), a pipe or a device, whose name starts with a
dot or is not UTF-8, or whose name another entry also gives (``alice/`` beside
``alice.Zip``) is not graded but gets a row saying why; every other student is graded.
The names cross the trust boundary in :func:`.untrusted.list_entries` (printable, escaped);
the submission's bytes are read, and its source compiled, only by the limited child of
:func:`.untrusted.inspect_submission`, with the limits below.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

from .escaping import name_text
from .hidden import GradingError
from .lookalike import lookalike_line, lookalike_pairs
from .statuses import Status
from .untrusted import Inspection, collect_note, inspect_submission, list_entries

#: The file graded in each submission.
SOURCE_NAME = "exercises.py"
#: The note ``collect`` leaves in a student's folder instead of a refused exercises.py (a link,
#: a FIFO, too large): why, shown in their feedback.
COLLECT_NOTE_NAME = "NOT_COLLECTED.txt"
#: Most of that note read (bytes).
MAX_NOTE_BYTES = 2000
#: Largest exercises.py read (bytes): a student's file is a few kB.
MAX_SOURCE_BYTES = 2 * 1024 * 1024
#: Folders never searched (and, at the top of SUBMISSIONS, tools' folders that are no one's).
SKIPPED_FOLDERS = {"__MACOSX", ".ipynb_checkpoints", "__pycache__", ".git", ".venv", "venv",
                   "node_modules"}
#: Limits of one zip: entries listed, size of its central directory (bytes, checked in its
#: End of Central Directory record before it is read), exercises.py candidates read, bytes
#: read in all, folders deep.
MAX_ZIP_ENTRIES = 10_000
MAX_DIRECTORY_BYTES = 4 * 1024 * 1024
MAX_CANDIDATES = 50
MAX_READ_BYTES = 32 * 1024 * 1024
MAX_DEPTH = 32
#: Limit of one submission folder: files and folders looked at.
MAX_WALKED = 100_000
#: The limits the inspection child applies (see :mod:`.inspector`).
LIMITS = {"source_name": SOURCE_NAME, "max_source": MAX_SOURCE_BYTES,
          "max_candidates": MAX_CANDIDATES, "max_read": MAX_READ_BYTES,
          "max_depth": MAX_DEPTH, "max_walked": MAX_WALKED,
          "max_zip_entries": MAX_ZIP_ENTRIES, "max_directory_bytes": MAX_DIRECTORY_BYTES,
          "skipped": sorted(SKIPPED_FOLDERS)}
#: Why an entry is not graded, for its note.
NOT_GRADED_NOTES = {
    Status.NOT_GRADED_SYMLINK: "the submission is a symbolic link: not graded (hand in a "
                               "folder or a .zip)",
    Status.NOT_GRADED_DOT_NAMED: "the submission's name starts with a dot: not graded "
                                 "(rename it)",
    Status.NOT_GRADED_NAME_NOT_UTF8: "the submission's name is not UTF-8 (shown with "
                                     "backslash escapes): not graded (rename it)",
    Status.NOT_GRADED_SPECIAL_FILE: "the submission is not a folder or a regular .zip "
                                    "file: not graded",
}


@dataclass(frozen=True)
class Submission:
    """One student's entry in the SUBMISSIONS folder.

    ``student`` is the raw student name (the entry's raw name, without ``.zip``): the key of
    its gradebook row, feedback file and LMS row, never a display form (the outputs derive
    those from it). ``not_graded`` is the status of an entry that is not graded
    (``not-graded: ...``), or None to grade it, and ``note`` why; ``flags`` are notes for a
    graded one (a look-alike name).
    """

    student: str
    path: Path
    not_graded: Status | None = None
    note: str = ""
    flags: tuple[str, ...] = ()

    @property
    def identity(self) -> bytes:
        """The submission's identity: its raw entry name (bytes, as the folder lists it)."""
        return os.fsencode(self.path.name)


#: What :func:`locate_source` returns (the source, where it is, or why nothing runs).
LocatedSource = Inspection


def _student_of(entry):
    """(raw student name, Submission status or None) of one entry; student None: not one's."""
    name = entry.path.name
    is_zip = entry.kind in ("file", "special") and name.lower().endswith(".zip")
    if entry.kind == "file" and not is_zip:
        return None, None                      # a loose file (notes.txt): not a submission
    if entry.kind == "folder" and name in SKIPPED_FOLDERS:
        return None, None                      # a tool's folder (.git, __MACOSX): no one's
    student = name[: -len(".zip")] if is_zip and len(name) > len(".zip") else name
    if entry.kind == "symlink":
        return student, Status.NOT_GRADED_SYMLINK
    if entry.kind == "special":
        return student, Status.NOT_GRADED_SPECIAL_FILE
    if not entry.utf8:
        return student, Status.NOT_GRADED_NAME_NOT_UTF8
    if name.startswith("."):
        return student, Status.NOT_GRADED_DOT_NAMED
    return student, None


def find_submissions(folder):
    """Every submission in ``folder``, sorted by student name; one per student name.

    Raises
    ------
    GradingError
        The folder is missing, cannot be listed, or holds no submission.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise GradingError(f"{folder}: submissions folder not found (expected a folder with "
                           f"one folder or .zip per student)")
    try:
        entries = list_entries(folder)
    except OSError as error:
        raise GradingError(f"{folder}: cannot list the submissions folder "
                           f"({error.strerror})") from None
    found: dict[str, list] = {}
    for entry in entries:
        student, status = _student_of(entry)
        if student is not None:
            found.setdefault(student, []).append((entry, status))
    if not found:
        raise GradingError(f"{folder}: no submissions (expected one folder or .zip per "
                           f"student)")
    submissions = []
    for student in sorted(found):
        (entry, status), *others = found[student]
        if others:
            names = " and ".join(e.name + ("/" if e.kind == "folder" else "")
                                 for e, _ in found[student])
            submissions.append(Submission(
                student, entry.path, Status.NOT_GRADED_DUPLICATE,
                f"two submissions give the student name {name_text(student)!r} ({names}): "
                f"neither was graded (keep one and grade again)"))
        elif status is not None:
            submissions.append(Submission(student, entry.path, status,
                                          NOT_GRADED_NOTES[status]))
        else:
            submissions.append(Submission(student, entry.path))
    return _flag_lookalikes(submissions)


#: The note a look-alike name's feedback gets (the other name is the instructor's to see).
LOOKALIKE_NOTE = ("another submission's name looks the same as yours (the same {kind}): both were "
                  "graded, each in its own row (your instructor was told both names)")


def _flag_lookalikes(submissions):
    """Each submission whose name looks like another's, flagged (both stay graded)."""
    pairs = lookalike_pairs(s.student for s in submissions)
    kinds: dict[str, list[str]] = {}
    for name, other, kind in pairs:
        for one in (name, other):
            kinds.setdefault(one, []).append(kind)
    return [replace(s, flags=tuple(LOOKALIKE_NOTE.format(kind=kind)
                                   for kind in dict.fromkeys(kinds[s.student])))
            if s.student in kinds else s for s in submissions]


def lookalike_lines(submissions):
    """One line per pair of look-alike names, for the instructor (both raw names spelled
    out with their code points)."""
    return [lookalike_line(*pair) for pair in lookalike_pairs(s.student for s in submissions)]


def locate_source(submission, site=None, uid=None):
    """The exercises.py to grade in ``submission`` and its syntax check (an Inspection),
    read by the limited inspection child: in a submission's confinement where ``site`` (the
    run's SandboxSite) is sandboxed, as ``uid`` (the submission's, grader as root)."""
    kind = "folder" if submission.path.is_dir() and not submission.path.is_symlink() \
        else "zip"
    inspection = inspect_submission(submission.path, kind, name_text(submission.path.name),
                                    LIMITS, SOURCE_NAME, site, uid)
    if inspection.status == Status.MISSING_FILE and kind == "folder":
        # collect refused the student's file (a link, a FIFO, too large): say why.
        note = collect_note(submission.path, COLLECT_NOTE_NAME, MAX_NOTE_BYTES)
        if note:
            return Inspection(None, "", f"not collected from your home: {note}",
                              Status.MISSING_FILE)
    return inspection
