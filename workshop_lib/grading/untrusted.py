"""The trust boundary: every byte from a submission enters the grader here (THREAT_MODEL.md).

Three things a student controls reach the grader process, and each crosses in one place:

- **names** (the entries of SUBMISSIONS): :func:`list_entries` reads the folder with
  ``lstat`` only and gives each entry a printable display name (:mod:`.escaping`), its kind
  and, for a name that is not UTF-8, that fact;
- **the submission's bytes** (its files, its zip): :func:`inspect_submission` reads none of
  them here. A limited child (:mod:`.inspector`: address space, CPU time, no file written,
  a wall-clock deadline; where the grader sandboxes submissions, also a submission's
  confinement: the launcher and bubblewrap of :class:`.site.SandboxSite`, its own uid as
  root) finds the exercises.py, checks the zip's End of Central Directory record before
  reading its directory, and compiles the source; it opens nothing itself: this process
  opens the submission, and each folder and file below it that the child names
  (:class:`Opener`), and reads at most ``MAX_SOURCE_BYTES`` and two short JSON lines of its
  reply, and validates them;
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
import socket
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
    """Reads the child's stdout, never more than ``limit`` bytes, before ``deadline``,
    answering its ``opener`` requests meanwhile."""

    def __init__(self, process, limit, deadline, opener=None):
        self.fd = process.stdout.fileno()
        self.buffer = bytearray()
        self.limit = limit
        self.deadline = deadline
        self.closed = False
        self.opener = opener           # answered while waiting (the child's requests)

    def fill(self, size):
        """Until ``size`` bytes are buffered; False on end, limit or deadline."""
        while len(self.buffer) < size:
            remaining = self.deadline - time.monotonic()
            if self.closed or remaining <= 0 or len(self.buffer) >= self.limit:
                return False
            watched = [self.fd] + ([self.opener.socket] if self.opener else [])
            ready, _, _ = select.select(watched, [], [], remaining)
            if not ready:
                return False
            if self.opener is not None and self.opener.socket in ready:
                if not self.opener.serve():
                    self.opener = None
                continue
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


class Opener:
    """The grader's side of the inspection child's opener (:class:`.inspector.Opener`).

    Each request is one name and the descriptor of a folder this opener gave the child (or
    the submission's own folder); the reply is the descriptor of that entry, opened here
    with the grader's rights: a folder (``O_DIRECTORY``) or a regular file, never through a
    link (``O_NOFOLLOW``, and the entry's inode checked against its ``lstat``), never a
    name with a slash, ``.`` or ``..``, never below a folder it did not open, and at most
    ``limit`` times. Anything else is answered with an errno.
    """

    def __init__(self, sock, top_fd, limit):
        # Non-blocking: a child that stops reading its replies stops being answered, and
        # never holds this process.
        sock.setblocking(False)
        self.socket = sock
        self.limit = limit
        self.served = 0
        self.folders = set()
        info = os.fstat(top_fd)
        if stat.S_ISDIR(info.st_mode):
            self.folders.add((info.st_dev, info.st_ino))

    def serve(self):
        """Answer one request; False once the child has closed its end or stopped reading
        its replies."""
        try:
            name, fds, flags, _ = socket.recv_fds(self.socket, 256, 1)
        except BlockingIOError:
            return True
        except OSError:
            return False
        if not name and not fds:
            return False
        opened = None
        try:
            reply, opened = self._open(name, fds, flags)
        except OSError as error:
            reply = b"-%d" % (error.errno or 5)
        finally:
            for fd in fds:
                os.close(fd)
        try:
            socket.send_fds(self.socket, [reply], [opened] if opened is not None else [])
        except OSError:
            return False
        finally:
            if opened is not None:
                os.close(opened)
        return True

    def _open(self, name, fds, flags):
        self.served += 1
        if (self.served > self.limit or len(fds) != 1 or flags & socket.MSG_TRUNC
                or flags & socket.MSG_CTRUNC or not name or b"/" in name or b"\0" in name
                or name in (b".", b"..")):
            raise OSError(1, "refused")
        folder = os.fstat(fds[0])
        if not stat.S_ISDIR(folder.st_mode) or (folder.st_dev, folder.st_ino) \
                not in self.folders:
            raise OSError(1, "refused")
        entry = os.stat(name, dir_fd=fds[0], follow_symlinks=False)
        if stat.S_ISDIR(entry.st_mode):
            kind, mode = b"d", os.O_DIRECTORY
        elif stat.S_ISREG(entry.st_mode):
            kind, mode = b"f", os.O_NONBLOCK | os.O_NOCTTY
        else:
            raise OSError(19, "not a folder or a regular file")      # ENODEV
        fd = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC | mode, dir_fd=fds[0])
        opened = os.fstat(fd)
        if (opened.st_dev, opened.st_ino) != (entry.st_dev, entry.st_ino):
            os.close(fd)                      # swapped between lstat and open
            raise OSError(11, "changed while opened")
        if kind == b"d":
            self.folders.add((opened.st_dev, opened.st_ino))
        return kind, fd


def _open_submission(path, kind):
    """The submission's folder or zip, opened here (no link followed; a zip only when it
    is a regular file), for the child; raises OSError."""
    if kind == "folder":
        return os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC)
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_NOCTTY
                 | os.O_CLOEXEC)
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise OSError(19, "not a regular file")
    return fd


def start_inspector(top_fd, opener_fd, config, site=None, uid=None, program=None):
    """Start the inspection child on the submission open as ``top_fd``.

    Parameters
    ----------
    top_fd, opener_fd : int
        The submission's folder or zip, and the child's end of the opener's socket.
    config : str
        The child's JSON settings (:func:`_config`).
    site : SandboxSite, optional
        Where it is ``sandboxed``: the child runs as a submission's sandbox does (the launcher:
        ``uid``, a fresh session keyring; then bubblewrap: namespaces, no network, the
        seccomp filter, a read-only view of the interpreter and ``/grader/inspector.py``
        only). Otherwise (``--no-sandbox``, or no site): the grader's interpreter as the
        grader's user, with the child's own rlimits only.
    uid : int, optional
        The submission's uid (grader as root), as for its sandboxes.
    program : list of str, optional
        What the interpreter runs instead of the inspector (tests probe the confinement).

    Returns
    -------
    subprocess.Popen
        Its stdout a pipe; its arguments end with ``TOP_FD OPENER_FD CONFIG``.
    """
    args = [str(top_fd), str(opener_fd), config]
    fds: tuple[int, ...] = (top_fd, opener_fd)
    if site is not None and site.sandboxed:
        filter_fd = site.seccomp_fd()
        try:
            command = site.inspector_command(filter_fd, args, uid, program)
            return subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                    stderr=subprocess.DEVNULL, start_new_session=True,
                                    close_fds=True, pass_fds=(*fds, filter_fd),
                                    cwd=site.root, env={"PATH": "/usr/bin:/bin",
                                                        "LANG": "C.UTF-8"})
        finally:
            os.close(filter_fd)
    command = [sys.executable, "-I", "-S", "-B", *(program or [str(INSPECTOR)]), *args]
    return subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, start_new_session=True,
                            close_fds=True, pass_fds=fds, env={"LANG": "C.UTF-8"})


def _run_inspector(path, kind, limits, site=None, uid=None):
    """(first line, source, verdict) from the inspection child; None where it failed."""
    try:
        top = _open_submission(path, kind)
    except OSError as error:
        return ({"found": False, "where_hex": "", "problem": "unreadable",
                 "detail": os.strerror(error.errno or 5), "source_bytes": 0}, b"", None)
    ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        opener = Opener(ours, top, limits["max_walked"] + limits["max_candidates"] + 1)
        process = start_inspector(top, theirs.fileno(), _config(kind, limits), site, uid)
    except BaseException:
        ours.close()
        raise
    finally:
        os.close(top)
        theirs.close()
    reader = _BoundedReader(process, limits["max_source"] + 2 * MAX_REPLY_LINE,
                            time.monotonic() + INSPECT_WALL_S, opener)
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
        ours.close()
        if process.stdout is not None:
            process.stdout.close()


_PROBLEMS = {
    "not-a-zip": "{name} is not a readable zip archive ({detail})",
    "zip-entries": "{name} lists {detail} entries (at most {max_zip_entries}): not read",
    "zip-directory": "{name}'s central directory is {detail} bytes (at most "
                     "{max_directory_bytes}): not read",
    "zip-names": "{name} holds two entries that unzip would write to one file ({detail}): "
                 "not read (which one would be graded is a matter of the reader: hand in a zip "
                 "whose names differ, also in case)",
    "unreadable": "{name} could not be read ({detail})",
}


def inspect_submission(path, kind, display_name, limits, source_name="exercises.py",
                       site=None, uid=None):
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
    site : SandboxSite, optional
        The grading run's sandbox site: where it is sandboxed, the child is confined as a
        submission's sandbox is (see :func:`start_inspector`).
    uid : int, optional
        The submission's uid from the reserved range (grader as root).

    Returns
    -------
    Inspection
    """
    first, source, verdict = _run_inspector(path, kind, limits, site, uid)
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
