"""``python -m workshop_lib collect``: the students' exercises.py from their homes, for grade.

On a class hub (README, "Teaching a class on JupyterHub") every student has a home with their
copy of the workbook in it (``~/workbook`` by default). ``collect`` copies each student's
``workbook/workshop_lib/exercises.py`` into the layout ``grade`` reads: one folder per student,
named after the home, holding that one file. A home without the file still gets its (empty)
folder, so the gradebook has a ``missing-file`` row for that student, and one line saying so.

A home is the student's ground: nothing in it is trusted. Every part of the path is opened
relative to the one before with ``O_NOFOLLOW`` (a symbolic link anywhere, at the home itself,
the copy, ``workshop_lib/`` or ``exercises.py``, could point at someone else's file or at
``/etc/shadow``: it is refused, and said so), the file must be a regular file owned by the
home's owner (a hard link to another user's file is refused too), and at most
MAX_SOURCE_BYTES are read. A home whose file is refused gets, instead of the file, a note
(submissions.COLLECT_NOTE_NAME) that ``grade`` puts in that student's feedback: they see why
(a link, a FIFO, too large), not only that no exercises.py was found.

Only the class's students are collected: ``--students``, else the names in ``--students-file``
(default: the hub's ``$WORKBOOK_CLASS_DIR/students.txt`` when it exists), else every folder of
``--homes``. ``COLLECTED.txt`` (for the instructor) and ``COLLECTED.json`` (for ``grade``) say
per student where the file came from, when it was saved (its modification time, which the
student can set: shown, never trusted) and, with ``--deadline``, whether it is late, judged
by its inode's change time (the kernel sets it at every change, a ``touch -d`` included).

The output is the instructor's only (the folder 0700, each file 0600; collect refuses to run
while solutions/ or the hidden checks are open to other users), written into a temporary
folder beside ``--out`` and renamed into place: an error leaves no half-collected class
behind.
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import shutil
import stat
import tempfile
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from .hidden import GradingError
from .private_files import PRIVATE_FOLDER_MODE, refuse_if_private_files_are_readable
from .submissions import COLLECT_NOTE_NAME, MAX_SOURCE_BYTES, SOURCE_NAME

#: Where the student's file sits inside their copy of the workbook.
FILE_IN_COPY = ("workshop_lib", SOURCE_NAME)
#: The copy's folder inside each home: the hub's pre_spawn_hook and nbgitpuller both use it.
DEFAULT_COPY = "workbook"
#: Written into --out: what was collected from where, and what was not (grade skips it).
REPORT_NAME = "COLLECTED.txt"
#: Written beside it, for grade: each student's home, times and lateness, as JSON.
MANIFEST_NAME = "COLLECTED.json"
#: Home folders that are no student's.
SKIPPED_HOMES = {"lost+found"}
#: The hub's list of students (hub/add_students.sh writes it), collect's default list.
HUB_STUDENTS_FILE = Path(os.environ.get("WORKBOOK_CLASS_DIR", "/srv/workbook")) / "students.txt"
#: Every collected file: the instructor's only.
PRIVATE_FILE_MODE = 0o600


@dataclass(frozen=True)
class Collected:
    """One home's outcome: ``source`` is the file's bytes, or None with ``problem`` saying why
    (``missing``: there is no file at all, rather than one refused). ``home`` is where it was
    read; ``modified`` the file's modification time (s since the epoch, the student's to set:
    shown, never trusted) and ``changed`` its inode's change time (set by the kernel at every
    change of the file, a ``touch`` included: what lateness is judged by)."""

    student: str
    source: bytes | None
    problem: str = ""
    missing: bool = False
    home: str = ""
    modified: float | None = None
    changed: float | None = None


def _open_below(parent_fd, name, directory):
    # O_NONBLOCK: a FIFO planted as exercises.py must not hang the collect (fstat refuses it).
    flags = (os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC
             | (os.O_DIRECTORY if directory else os.O_NONBLOCK))
    return os.open(name, flags, dir_fd=parent_fd)


def read_home(home: Path, copy: str = DEFAULT_COPY) -> Collected:
    """The exercises.py of one home, never following a link and within the size limit."""
    student, where = home.name, str(home)
    parts = [p for p in Path(copy).parts if p not in ("", ".")] + list(FILE_IN_COPY)
    shown = "/".join(parts)
    if any(p == ".." for p in parts) or Path(copy).is_absolute():
        raise GradingError(f"--copy {copy}: must be a folder inside each home, like "
                           f"'{DEFAULT_COPY}'")
    fds = []
    try:
        try:
            fds.append(_open_below(None, str(home), directory=True))
        except OSError as error:
            if error.errno in (errno.ELOOP, errno.ENOTDIR) and home.is_symlink():
                return Collected(student, None, f"{home} is a symbolic link: refused, "
                                                f"not followed")
            return Collected(student, None, f"{home} cannot be opened ({error.strerror})")
        owner = os.fstat(fds[0]).st_uid
        walked = home
        for index, part in enumerate(parts):
            last = index == len(parts) - 1
            walked = walked / part
            try:
                fds.append(_open_below(fds[-1], part, directory=not last))
            except OSError as error:
                if error.errno == errno.ENOENT:
                    return Collected(student, None, f"no {shown} in {home}", missing=True,
                                     home=where)
                if error.errno in (errno.ELOOP, errno.ENOTDIR, errno.EMLINK) and \
                        os.path.islink(walked):
                    return Collected(student, None, f"{walked} is a symbolic link: refused, "
                                                    f"not followed (it could point at another "
                                                    f"student's file)", home=where)
                return Collected(student, None, f"{walked} cannot be opened "
                                                f"({error.strerror})", home=where)
        info = os.fstat(fds[-1])
        if not stat.S_ISREG(info.st_mode):
            return Collected(student, None, f"{walked} is not a regular file: refused", home=where)
        if info.st_uid != owner:
            return Collected(student, None, f"{walked} belongs to uid {info.st_uid}, not to "
                                            f"the home's owner (uid {owner}): refused", home=where)
        with os.fdopen(fds.pop(), "rb") as handle:
            data = handle.read(MAX_SOURCE_BYTES + 1)
        if len(data) > MAX_SOURCE_BYTES:
            return Collected(student, None, f"{walked} is larger than "
                                            f"{MAX_SOURCE_BYTES // (1024 * 1024)} MB: refused",
                             home=where)
        return Collected(student, data, home=where, modified=info.st_mtime,
                         changed=info.st_ctime)
    finally:
        for fd in fds:
            os.close(fd)


def student_homes(homes: Path, students=None):
    """The homes to collect from: every folder of ``homes`` (or only ``students``), sorted."""
    if not homes.is_dir():
        raise GradingError(f"{homes}: --homes must be the folder that holds the students' "
                           f"homes (e.g. /home)")
    if students:
        return [homes / name for name in sorted(set(students))]
    found = [entry for entry in homes.iterdir()
             if not entry.name.startswith(".") and entry.name not in SKIPPED_HOMES
             and (entry.is_dir() or entry.is_symlink())]
    if not found:
        raise GradingError(f"{homes}: no homes found")
    return sorted(found)


def _write_private(path, data):
    """Write ``data`` into a new file that is the instructor's only (0600 from its creation)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, PRIVATE_FILE_MODE)
    with os.fdopen(fd, "wb") as handle:
        handle.write(data)


def read_students_file(path):
    """The user names of a students.txt (one a line, '#' comments), or a one-line error."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise GradingError(f"{path}: --students-file cannot be read "
                           f"({getattr(error, 'strerror', None) or error})") from None
    names = [line.strip() for line in text.splitlines()
             if line.strip() and not line.lstrip().startswith("#")]
    if not names:
        raise GradingError(f"{path}: --students-file lists no students (one user name a line)")
    return names


def parse_deadline(text: str) -> datetime:
    """``--deadline``: an ISO 8601 time with its offset (2026-12-24T17:00+01:00), or a
    one-line error."""
    try:
        deadline = datetime.fromisoformat(text)
    except ValueError:
        deadline = None
    if deadline is None or deadline.tzinfo is None:
        raise GradingError(f"--deadline {text}: expected an ISO 8601 time with its offset, "
                           f"e.g. 2026-12-24T17:00+01:00 (or ...Z for UTC)")
    return deadline


def _stamp(seconds: float | None, zone) -> str | None:
    if seconds is None:
        return None
    return datetime.fromtimestamp(seconds, tz=zone).isoformat(timespec="seconds")


def _duration(seconds: float) -> str:
    minutes = int(seconds // 60)
    if minutes < 1:
        return f"{seconds:.0f} s"
    return f"{minutes // 60} h {minutes % 60} min" if minutes >= 60 else f"{minutes} min"


def late_by(result: Collected, deadline: datetime | None) -> float | None:
    """Seconds after ``deadline`` that the collected file last changed (its inode's change
    time: a student can set the modification time back, not this), or None (on time, no
    file, no deadline)."""
    if deadline is None or result.changed is None:
        return None
    late = result.changed - deadline.timestamp()
    return late if late > 0 else None


def _report_line(result: Collected, deadline: datetime | None, zone) -> str:
    if result.source is None:
        return f"{result.student}: nothing collected: {result.problem}"
    line = (f"{result.student}: {len(result.source)} bytes from {result.home}, saved "
            f"{_stamp(result.modified, zone)} (its time stamp)")
    late = late_by(result, deadline)
    if late is not None:
        line += (f"; LATE: changed {_duration(late)} after the deadline (the file's change "
                 f"time, {_stamp(result.changed, zone)})")
    return line


def _manifest(results, copy, deadline, zone) -> bytes:
    """What grade and --release-feedback read: per student, where and when."""
    students = {}
    for result in results:
        late = late_by(result, deadline)
        students[result.student] = {
            "home": result.home or None, "copy": copy,
            "file": SOURCE_NAME if result.source is not None else None,
            "bytes": None if result.source is None else len(result.source),
            "saved": _stamp(result.modified, zone), "changed": _stamp(result.changed, zone),
            "late_s": None if late is None else round(late, 1),
            "problem": result.problem}
    return json.dumps({"deadline": None if deadline is None else deadline.isoformat(),
                       "collected": _stamp(time.time(), zone), "students": students},
                      indent=1, ensure_ascii=False).encode("utf-8")


def collect(homes, out, copy=DEFAULT_COPY, students=None, deadline=None):
    """Copy every home's exercises.py into ``out/<student>/``; return the Collected list.

    ``out`` is replaced only when it is missing or holds a previous collect (its REPORT_NAME).
    With ``deadline`` (a timezone-aware datetime) each file changed after it is marked late.
    """
    out = Path(out)
    if out.exists() and not (out.is_dir() and (out / REPORT_NAME).is_file()):
        raise GradingError(f"{out}: exists and is not a previous collect (no {REPORT_NAME}): "
                           f"pick a new --out")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise GradingError(f"{out}: its folder {parent} does not exist")
    refuse_if_private_files_are_readable(Path(__file__).resolve().parents[2], command="collect")
    results = [read_home(home, copy) for home in student_homes(Path(homes), students)]
    building = Path(tempfile.mkdtemp(dir=parent, prefix=f".{out.name}."))
    try:
        os.chmod(building, PRIVATE_FOLDER_MODE)   # every student's work: the instructor's only
        # Times in the deadline's own offset, else in UTC.
        zone = deadline.tzinfo if deadline is not None else timezone.utc
        lines = []
        for result in results:
            folder = building / result.student
            folder.mkdir(mode=PRIVATE_FOLDER_MODE)
            lines.append(_report_line(result, deadline, zone))
            if result.source is None:
                if not result.missing:          # refused: grade shows the student why
                    _write_private(folder / COLLECT_NOTE_NAME, result.problem.encode("utf-8"))
                continue
            _write_private(folder / SOURCE_NAME, result.source)
        _write_private(building / REPORT_NAME, ("\n".join(lines) + "\n").encode("utf-8"))
        _write_private(building / MANIFEST_NAME, _manifest(results, copy, deadline, zone))
        old = None
        if out.exists():
            old = Path(tempfile.mkdtemp(dir=parent, prefix=f".{out.name}.old."))
            os.replace(out, old / out.name)
        os.replace(building, out)
        if old is not None:
            shutil.rmtree(old)
    except BaseException:
        shutil.rmtree(building, ignore_errors=True)
        raise
    return results


def register(subparsers):
    command = subparsers.add_parser(
        "collect", help="collect the students' exercises.py from their homes (instructor)",
        description="Copy each student's exercises.py from their copy of the workbook in their "
                    "home into one folder per student, the layout `grade` reads. Symbolic "
                    "links are never followed and files of another owner are refused.")
    command.add_argument("--homes", default="/home", metavar="DIR",
                         help="folder holding one home per student (default: /home)")
    command.add_argument("--copy", default=DEFAULT_COPY, metavar="FOLDER",
                         help=f"the workbook's folder inside each home (default: "
                              f"{DEFAULT_COPY})")
    command.add_argument("--students", metavar="NAME", nargs="+",
                         help="collect only these homes (default: those of --students-file)")
    command.add_argument("--students-file", metavar="FILE",
                         help=f"the class's students, one user name a line (default: "
                              f"{HUB_STUDENTS_FILE} when it exists, else every folder in "
                              f"--homes)")
    command.add_argument("--deadline", metavar="TIME",
                         help="ISO 8601 with its offset, e.g. 2026-12-24T17:00+01:00: a file "
                              "changed after it is marked late (by its change time, which a "
                              "student cannot set back)")
    command.add_argument("--out", required=True, metavar="DIR",
                         help="folder to create, one folder per student (replaced if it "
                              "holds a previous collect)")
    command.set_defaults(handler=command_collect)


def command_collect(args: argparse.Namespace) -> int:
    students = args.students
    if not students and (args.students_file or HUB_STUDENTS_FILE.is_file()):
        listed = args.students_file or HUB_STUDENTS_FILE
        students = read_students_file(listed)
        print(f"students: the {len(students)} of {listed}")
    deadline = parse_deadline(args.deadline) if args.deadline else None
    results = collect(args.homes, args.out, args.copy, students, deadline)
    found = sum(result.source is not None for result in results)
    for result in results:
        if result.source is None:
            print(f"{result.student}: nothing collected: {result.problem}")
    late = [result.student for result in results if late_by(result, deadline) is not None]
    if deadline is not None:
        print(f"late: {len(late)} of {found} (changed after {args.deadline})"
              + (f": {', '.join(late)}" if late else ""))
    print(f"collected {found} of {len(results)} homes into {args.out} "
          f"(grade it: python -m workshop_lib grade {args.out})")
    return 0
