"""The trust boundary: every byte from a submission enters the grader here (THREAT_MODEL.md).

Three things a student controls reach the grader process, and each crosses in one place:

- **names** (the entries of SUBMISSIONS): :func:`list_entries` reads the folder with
  ``lstat`` only and gives each entry a printable display name (:mod:`.escaping`), its kind
  and, for a name that is not UTF-8, that fact;
- **the submission's bytes** (its files, its zip): :func:`inspect_submission` reads none of
  them here. A limited child (:mod:`.inspector`: address space, CPU time, no file written,
  a wall-clock deadline) finds the exercises.py, checks the zip's End of Central Directory
  record before reading its directory, and compiles the source; this process reads at most
  ``MAX_SOURCE_BYTES`` and two short JSON lines of its reply, and validates them;
- **the submission's process** (its replies, error texts, refusals, printed output): the
  framing and schema are :mod:`.schema`, which takes every text through :func:`child_text`
  and every returned value through :func:`reply_number`; printed output goes to the log
  through :func:`.escaping.log_text`.
"""

from __future__ import annotations

import json
import os
import re
import select
import signal
import stat
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ..model.functions import EXERCISE_NAMES
from .escaping import is_utf8_name, name_text, neutralise
from .statuses import Status

#: The inspection child: memory (MB), CPU time (s) and wall-clock time (s) it may use.
INSPECT_MEMORY_MB = 256
INSPECT_CPU_S = 20
INSPECT_WALL_S = 40.0
#: Longest JSON line the parent reads from the inspection child (bytes).
MAX_REPLY_LINE = 4096
#: Longest text from a child process kept (characters): an error message, a type name.
MAX_CHILD_TEXT = 2000
INSPECTOR = Path(__file__).resolve().with_name("inspector.py")


# --------------------------------------------------------------------------- names

@dataclass(frozen=True)
class Entry:
    """One entry of the SUBMISSIONS folder, as lstat sees it (no link followed)."""

    name: str            # printable display name (escaped)
    path: Path
    kind: str            # 'folder', 'file', 'symlink', 'special'
    utf8: bool           # the on-disk name is valid UTF-8


def list_entries(folder):
    """Every entry of ``folder`` (a Path), sorted by its name's bytes."""
    found = []
    with os.scandir(folder) as listing:
        for item in listing:
            try:
                mode = item.stat(follow_symlinks=False).st_mode
            except OSError:
                mode = 0
            kind = ("symlink" if stat.S_ISLNK(mode) else "folder" if stat.S_ISDIR(mode)
                    else "file" if stat.S_ISREG(mode) else "special")
            found.append(Entry(name_text(item.name), Path(folder) / item.name, kind,
                               is_utf8_name(item.name)))
    return sorted(found, key=lambda e: os.fsencode(e.path.name))


# --------------------------------------------------------------------------- bytes

@dataclass(frozen=True)
class Inspection:
    """What the inspection child found in a submission.

    ``status`` is None when ``source`` is to be run; otherwise the row's status
    (missing-file, syntax-error, not-graded: unreadable) and ``problem`` says why.
    """

    source: bytes | None
    where: str
    problem: str = ""
    status: Status | None = None


def _config(kind, limits):
    return json.dumps(dict(limits, kind=kind, names=list(EXERCISE_NAMES),
                           memory_mb=INSPECT_MEMORY_MB, cpu_s=INSPECT_CPU_S))


class _BoundedReader:
    """Reads the child's stdout, never more than ``limit`` bytes, before ``deadline``."""

    def __init__(self, process, limit, deadline):
        self.fd = process.stdout.fileno()
        self.buffer = bytearray()
        self.limit = limit
        self.deadline = deadline
        self.closed = False

    def fill(self, size):
        """Until ``size`` bytes are buffered; False on end, limit or deadline."""
        while len(self.buffer) < size:
            remaining = self.deadline - time.monotonic()
            if self.closed or remaining <= 0 or len(self.buffer) >= self.limit:
                return False
            ready, _, _ = select.select([self.fd], [], [], remaining)
            if not ready:
                return False
            chunk = os.read(self.fd, min(1 << 20, self.limit - len(self.buffer)))
            if not chunk:
                self.closed = True
            self.buffer += chunk
        return True

    def line(self):
        """One JSON object line (None when there is none within the limits)."""
        while b"\n" not in self.buffer[:MAX_REPLY_LINE]:
            if len(self.buffer) >= MAX_REPLY_LINE or not self.fill(len(self.buffer) + 1):
                return None
        end = self.buffer.index(b"\n")
        raw, self.buffer = bytes(self.buffer[:end]), self.buffer[end + 1:]
        try:
            value = json.loads(raw.decode("ascii"))
        except ValueError:
            return None
        return value if isinstance(value, dict) else None

    def take(self, size):
        if not self.fill(size):
            return None
        data, self.buffer = bytes(self.buffer[:size]), self.buffer[size:]
        return data


def _run_inspector(path, kind, limits):
    """(first line, source, verdict) from the inspection child; None where it failed."""
    command = [sys.executable, "-I", "-S", "-B", str(INSPECTOR), os.fsencode(path),
               _config(kind, limits)]
    process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                               stderr=subprocess.DEVNULL, start_new_session=True,
                               close_fds=True, env={"LANG": "C.UTF-8"})
    reader = _BoundedReader(process, limits["max_source"] + 2 * MAX_REPLY_LINE,
                            time.monotonic() + INSPECT_WALL_S)
    try:
        first = reader.line()
        size = first.get("source_bytes") if first else None
        if (first is None or type(size) is not int or not 0 <= size <= limits["max_source"]
                or not isinstance(first.get("where_hex"), str)
                or len(first["where_hex"]) > 8192):
            return None, None, None
        source = reader.take(size)
        verdict = reader.line() if source is not None and first.get("found") is True \
            else None
        return first, source, verdict
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        process.wait()
        if process.stdout is not None:
            process.stdout.close()


_PROBLEMS = {
    "not-a-zip": "{name} is not a readable zip archive ({detail})",
    "zip-entries": "{name} lists {detail} entries (at most {max_zip_entries}): not read",
    "zip-directory": "{name}'s central directory is {detail} bytes (at most "
                     "{max_directory_bytes}): not read",
    "unreadable": "{name} could not be read ({detail})",
}


def inspect_submission(path, kind, display_name, limits, source_name="exercises.py"):
    """Find and syntax-check the source of the submission at ``path`` in a limited child.

    Parameters
    ----------
    path : Path
        The submission's folder or zip.
    kind : str
        'folder' or 'zip'.
    display_name : str
        The entry's printable name, for messages.
    limits : dict
        max_source, max_candidates, max_read, max_depth, max_walked, max_zip_entries,
        max_directory_bytes, skipped, source_name (see :mod:`.submissions`).

    Returns
    -------
    Inspection
    """
    first, source, verdict = _run_inspector(path, kind, limits)
    if first is None:
        return Inspection(None, "", f"{display_name} could not be read within the grader's "
                                    f"limits ({INSPECT_WALL_S:g} s, {INSPECT_MEMORY_MB} MB)",
                          Status.NOT_GRADED_UNREADABLE)
    problem = first.get("problem")
    if problem in _PROBLEMS:
        detail = child_text(first.get("detail"), 200)
        text = _PROBLEMS[problem].format(name=display_name, detail=detail, **limits)
        status = Status.NOT_GRADED_UNREADABLE if problem == "unreadable" \
            else Status.MISSING_FILE
        return Inspection(None, "", text, status)
    if first.get("found") is not True or source is None:
        return Inspection(None, "", f"no {source_name} found in the submission",
                          Status.MISSING_FILE)
    try:
        where = name_text(bytes.fromhex(first["where_hex"]), 300)
    except ValueError:
        where = source_name
    if verdict is None or verdict.get("limits") is True:
        why = "too deeply nested or too large for Python"
        return Inspection(source, where, f"{where} does not parse: {why}",
                          Status.SYNTAX_ERROR)
    if verdict.get("ok") is not True:
        line = verdict.get("lineno")
        why = child_text(verdict.get("msg"), 300) + (
            f" (line {line})" if type(line) is int and line > 0 else "")
        return Inspection(source, where, f"{where} does not parse: {why}",
                          Status.SYNTAX_ERROR)
    return Inspection(source, where)


# --------------------------------------------------------------------------- process

def collect_note(folder, name, max_bytes):
    """The reason ``collect`` left in a submission's ``folder`` for a file it refused (the
    file ``name``), as one line the feedback can quote, or ''. Bounded and read as a regular
    file only: no link followed, no FIFO opened (the folder is the student's ground too)."""
    try:
        descriptor = os.open(os.path.join(folder, name),
                             os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return ""
    try:
        if not stat.S_ISREG(os.fstat(descriptor).st_mode):
            return ""
        data = os.read(descriptor, max_bytes)
    except OSError:
        return ""
    finally:
        os.close(descriptor)
    return child_text(data.decode("utf-8", "replace"), max_bytes)


def child_text(value, max_chars=MAX_CHILD_TEXT):
    """A text a child sent (an error message, a type name, a refusal) as the grader keeps
    it: one line, printable, no backtick, bounded (so every later message that quotes it
    is safe in Markdown as it is)."""
    if not isinstance(value, str):
        return ""
    return neutralise(value, max_chars)


def source_lines(source):
    """The submission's source as the lines a check quotes ("line 3 of exercises.py:
    `...`"), numbered as the compiler numbers them, each through :func:`child_text`."""
    text = bytes(source).decode("utf-8", "replace")
    return [child_text(line, 300) + "\n" for line in re.split(r"\r\n|\r|\n", text)]


class NotANumber:
    """A reply that cannot be used as numbers (e.g. ``10**399``): the student's error.

    Each instance's class is named after what was returned, so the checks' own message
    ("returned a <type>, expected numbers") says it; converting it to a float raises
    TypeError, which every check reads as a value that is not numbers.
    """

    description = "value"

    def __repr__(self):
        return f"<{self.description}>"


_NOT_A_NUMBER_TYPES: dict[str, type] = {}


def not_a_number(description):
    """A :class:`NotANumber` whose type name is ``description``."""
    cls = _NOT_A_NUMBER_TYPES.get(description)
    if cls is None:
        cls = type(description, (NotANumber,), {"description": description})
        _NOT_A_NUMBER_TYPES[description] = cls
    return cls()


def reply_number(value):
    """A decoded reply value as the checks can use it: an int becomes a float, and one
    beyond the float range (``10**399``) a :class:`NotANumber`, the student's
    ``invalid-result``, never the grader's error. Other values are returned as they are
    (the schema allows only None, bool, float, int and numeric arrays)."""
    if type(value) is int:
        try:
            return float(value)
        except OverflowError:
            digits = len(str(abs(value)))
            return not_a_number(f"too large int ({digits} digits; a float holds at most "
                                f"about 1.8e308)")
    return value
