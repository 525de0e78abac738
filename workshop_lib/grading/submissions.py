"""Find the students' submissions and the exercises.py inside each.

A SUBMISSIONS folder holds one entry per student: a folder or a ``.zip`` (the student's name
is the entry's name without ``.zip``). The ``exercises.py`` may be anywhere inside (a whole
copy of the workbook is fine): the one that defines the four exercise functions is graded.
Files are only read, never executed here, never modified.

Nothing a student hands in is trusted: an entry that is a symbolic link (it could point at
solutions/) or whose name starts with a dot is not graded but gets a row saying why; inside a
submission, links and oversized files are skipped; a zip is read entry by entry with limits
(entries, bytes per entry and in all, path depth; zips inside zips are never opened), and
only the best candidate so far is kept in memory; a source that makes the parser fail in any
way (RecursionError, MemoryError, ...) counts as not parsing.
"""

from __future__ import annotations

import ast
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from ..model.functions import EXERCISE_NAMES
from .hidden import GradingError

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
#: Limits of one zip: entries listed, exercises.py candidates read, bytes read in all,
#: folders deep.
MAX_ZIP_ENTRIES = 10_000
MAX_CANDIDATES = 50
MAX_READ_BYTES = 32 * 1024 * 1024
MAX_DEPTH = 32
#: Limit of one submission folder: files and folders looked at.
MAX_WALKED = 100_000


@dataclass(frozen=True)
class Submission:
    """One student's entry in the SUBMISSIONS folder.

    ``not_graded`` is why it is not graded ('symlink', 'dot-named'), or '' to grade it.
    """

    student: str
    path: Path
    not_graded: str = ""


@dataclass(frozen=True)
class LocatedSource:
    """The exercises.py chosen in a submission (``source`` None when there is none)."""

    source: bytes | None
    where: str                    # path inside the submission, for the feedback
    problem: str = ""             # why nothing was found


def find_submissions(folder):
    """Every submission in ``folder``, sorted by student name.

    Raises
    ------
    GradingError
        The folder is missing, empty, or two entries give the same student name.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise GradingError(f"{folder}: submissions folder not found (expected a folder with "
                           f"one folder or .zip per student)")
    found = {}
    for entry in sorted(folder.iterdir()):
        not_graded = ""
        if entry.is_symlink():
            not_graded = "symlink"
        elif entry.name in SKIPPED_FOLDERS:
            continue                          # a tool's folder (.git, __MACOSX, ...): no one's
        elif entry.name.startswith(".") and (entry.is_dir() or entry.suffix.lower() == ".zip"):
            not_graded = "dot-named"
        if entry.is_dir() or entry.suffix.lower() != ".zip":
            if not entry.is_dir() and not not_graded:
                continue                      # a loose file (notes.txt): not a submission
            student = entry.name
        else:
            student = entry.name[: -len(".zip")]
        if student in found:
            raise GradingError(f"{folder}: two submissions for student {student!r}: "
                               f"{found[student].path.name} and {entry.name}")
        found[student] = Submission(student, entry, not_graded)
    if not found:
        raise GradingError(f"{folder}: no submissions (expected one folder or .zip per "
                           f"student)")
    return [found[name] for name in sorted(found)]


def defined_exercises(source):
    """How many of the four exercise functions a source defines at module level (no run).

    Returns -1 when the source does not parse, for whatever reason (a hostile file can make
    the parser raise RecursionError or MemoryError as well as SyntaxError).
    """
    try:
        tree = ast.parse(source)
    except Exception:                                  # noqa: BLE001
        return -1
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    return len(names & set(EXERCISE_NAMES))


def _folder_candidates(root):
    walked = 0
    for current, folders, files in os.walk(root, followlinks=False):
        walked += len(folders) + len(files)
        if walked > MAX_WALKED:
            return
        folders[:] = sorted(f for f in folders if f not in SKIPPED_FOLDERS)
        if SOURCE_NAME in files:
            path = Path(current) / SOURCE_NAME
            if path.is_symlink() or not path.is_file():
                continue
            if path.stat().st_size > MAX_SOURCE_BYTES:
                continue
            yield path.relative_to(root).as_posix(), path.read_bytes


def _zip_candidates(archive, budget):
    """(name, read) of each exercises.py in ``archive``, within the zip limits.

    ``read()`` streams the entry and stops past MAX_SOURCE_BYTES whatever its header says
    (a zip's sizes are the student's word); ``budget`` counts bytes read in all.
    """
    listed = 0
    for info in archive.infolist():
        listed += 1
        if listed > MAX_ZIP_ENTRIES:
            return
        name = PurePosixPath(info.filename)
        if (info.is_dir() or name.name != SOURCE_NAME or info.file_size > MAX_SOURCE_BYTES
                or len(name.parts) > MAX_DEPTH or set(name.parts) & SKIPPED_FOLDERS):
            continue
        # A symlink stored in a zip has the S_IFLNK bits in the high external attributes.
        if (info.external_attr >> 16) & 0o170000 == 0o120000:
            continue

        def read(info=info):
            with archive.open(info) as handle:
                data = handle.read(MAX_SOURCE_BYTES + 1)
            budget[0] += len(data)
            return None if len(data) > MAX_SOURCE_BYTES else data
        yield info.filename, read
        if budget[0] > MAX_READ_BYTES:
            return


def _choose(candidates):
    """The candidate defining the most exercise functions; ties: shallowest, then name.

    Reads one candidate at a time and keeps only the best so far.
    """
    best = None
    for count, (where, read) in enumerate(candidates):
        if count >= MAX_CANDIDATES:
            break
        source = read()
        if source is None:
            continue
        key = (-defined_exercises(source), where.count("/"), where)
        if best is None or key < best[0]:
            best = (key, where, source)
    if best is None:
        return None
    return LocatedSource(best[2], best[1])


def locate_source(submission):
    """The exercises.py to grade in ``submission`` (a LocatedSource)."""
    path = submission.path
    if path.is_dir():
        chosen = _choose(_folder_candidates(path))
    else:
        try:
            with zipfile.ZipFile(path) as archive:
                chosen = _choose(_zip_candidates(archive, [0]))
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, RuntimeError,
                NotImplementedError, ValueError, EOFError, zlib.error) as error:
            return LocatedSource(None, path.name, f"{path.name} is not a readable zip "
                                                  f"archive ({error})")
    if chosen is None:
        note = _collect_note(path)
        if note:
            return LocatedSource(None, "", f"not collected from your home: {note}")
        return LocatedSource(None, "", f"no {SOURCE_NAME} found in the submission")
    return chosen


def _collect_note(folder):
    """The reason ``collect`` wrote into a folder for a refused file, or '' (read as a regular
    file only, never through a link, at most MAX_NOTE_BYTES)."""
    note = Path(folder) / COLLECT_NOTE_NAME
    if not Path(folder).is_dir() or note.is_symlink() or not note.is_file():
        return ""
    with open(note, "rb") as handle:
        text = handle.read(MAX_NOTE_BYTES).decode("utf-8", "replace")
    return " ".join(text.split())
