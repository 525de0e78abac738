"""The limited child that reads a submission's bytes for the grader (THREAT_MODEL.md).

Run only by :func:`workshop_lib.grading.untrusted.inspect_submission` as
``python -I -S -B inspector.py TOP_FD OPENER_FD CONFIG``; it imports the standard library
alone. Where the grader sandboxes submissions it runs in the same confinement as a
submission's sandbox (the launcher, then bubblewrap: its own uid from the reserved range as
root, a fresh session keyring, the seccomp filter, no network, no file of the grader's), so
it opens nothing by a path: ``TOP_FD`` is the submission (its folder, or its zip), opened by
the grader; every folder and ``exercises.py`` below it is opened by the grader on request
over the socket ``OPENER_FD`` (one name in a folder it opened, no link followed, folders and
regular files only: :class:`~workshop_lib.grading.untrusted.Opener`), so files only the
grader may read (``collect``'s 0600) are read without this child's uid reaching them.

Before it reads a byte it limits itself (address space, CPU time, no file written, few
descriptors, no core); the parent adds a wall-clock deadline. It finds the exercises.py to
grade in a submission folder or zip (the zip's End of Central Directory record is checked
before :mod:`zipfile` builds its list; a zip in which two entries would be written to one
file by ``unzip``, by name or by case, is refused, so what is graded is what ``unzip`` gives
and what a reviewer reads), sends it to the parent, and only then compiles it
(the syntax check), so a source that costs the compiler every limit still reaches the
parent as "does not parse".

Its stdout, read by the parent with a size limit: one JSON line (``found``, ``where_hex``
(the path inside the submission, raw bytes in hex), ``problem``, ``detail``,
``source_bytes``), the source's bytes, then one JSON line with the syntax verdict
(``ok``, ``msg``, ``lineno``, ``limits``).
"""

import json
import os
import re
import resource
import stat
import struct
import sys
import unicodedata

_EOCD = struct.Struct("<4s4H2LH")
_ZIP64_LOCATOR = struct.Struct("<4sLQL")
_ZIP64_EOCD = struct.Struct("<4sQ2H2L4Q")


def limit_self(config):
    mb = config["memory_mb"] * 1024 * 1024
    for which, value in ((resource.RLIMIT_AS, mb), (resource.RLIMIT_CPU, config["cpu_s"]),
                         (resource.RLIMIT_FSIZE, 0), (resource.RLIMIT_CORE, 0),
                         (resource.RLIMIT_NOFILE, 64)):
        resource.setrlimit(which, (value, value))


def read_regular(fd, limit):
    """Up to ``limit`` + 1 bytes of the regular file open as ``fd`` (closed), or None."""
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


class Opener:
    """Asks the grader to open one entry of a folder it opened (see the module docstring).

    On the C socket module alone: :mod:`socket`'s import (enum, selectors) would cost more
    than the rest of a folder's inspection.
    """

    def __init__(self, fd):
        import _socket

        self._socket = _socket
        self.socket = _socket.socket(fileno=fd)

    def open(self, folder_fd, name):
        """(kind, fd) of ``name`` in the folder open as ``folder_fd``: kind ``b"d"`` for a
        folder, ``b"f"`` for a regular file; OSError with the grader's errno otherwise."""
        import array

        rights = (self._socket.SOL_SOCKET, self._socket.SCM_RIGHTS)
        self.socket.sendmsg([name], [(*rights, array.array("i", [folder_fd]))])
        reply, ancillary, _, _ = self.socket.recvmsg(64, self._socket.CMSG_SPACE(4))
        fds = array.array("i")
        for level, kind, data in ancillary:
            if (level, kind) == rights:
                fds.frombytes(data[:len(data) - len(data) % fds.itemsize])
        if reply in (b"d", b"f") and len(fds) == 1:
            return reply, fds[0]
        for fd in fds:
            os.close(fd)
        number = int(reply[1:]) if reply[:1] == b"-" and reply[1:].isdigit() else 5
        raise OSError(number, os.strerror(number))


def defined_count(source, names):
    """How many of ``names`` the source defines at module level (def or assignment at
    column 0), by a scan of its bytes: choosing among candidates parses none of them."""
    alternatives = b"|".join(re.escape(name.encode()) for name in names)
    pattern = re.compile(rb"^(?:async[ \t]+)?def[ \t]+(" + alternatives + rb")\b|^("
                         + alternatives + rb")[ \t]*[=:]", re.M)
    return len({a or b for a, b in pattern.findall(source)})


class Chooser:
    """Keeps the best candidate so far: most functions defined, then shallowest, then name."""

    def __init__(self, config):
        self.config = config
        self.best = None
        self.seen = 0
        self.read = 0

    def full(self):
        return self.seen >= self.config["max_candidates"] or self.read > self.config["max_read"]

    def offer(self, where, read):
        if self.full():
            return False
        self.seen += 1
        source = read()
        if source is None or len(source) > self.config["max_source"]:
            return True
        self.read += len(source)
        key = (-defined_count(source, self.config["names"]), where.count(b"/"), where)
        if self.best is None or key < self.best[0]:
            self.best = (key, where, source)
        return True


def from_folder(top, config, chooser, opener):
    """Walk the folder open as ``top`` (sorted, depth first, as os.fwalk would), offering
    every ``exercises.py`` to ``chooser``; folders it cannot open are skipped."""
    skipped = {name.encode() for name in config["skipped"]}
    wanted = config["source_name"].encode()
    walked = 0

    def walk(fd, where, depth):
        nonlocal walked
        with os.scandir(fd) as listing:
            entries = sorted((os.fsencode(e.name), _is_folder(e)) for e in listing)
        walked += len(entries)
        if walked > config["max_walked"]:
            return False
        for name, folder in entries:
            if name == wanted and folder is not True:
                if chooser.full():
                    return False
                try:
                    kind, file_fd = opener.open(fd, name)
                except OSError:
                    continue
                if kind != b"f":
                    os.close(file_fd)
                    continue
                if not chooser.offer(where + name, lambda file_fd=file_fd: read_regular(
                        file_fd, config["max_source"])):
                    return False
        if depth >= config["max_depth"]:
            return True
        for name, folder in entries:
            if folder is False or name in skipped:
                continue
            try:
                kind, sub_fd = opener.open(fd, name)
            except OSError:
                continue
            try:
                if kind == b"d" and not walk(sub_fd, where + name + b"/", depth + 1):
                    return False
            finally:
                os.close(sub_fd)
        return True

    walk(top, b"", 0)


def _is_folder(entry):
    """True, False, or None when the file system does not say (the grader's opener will)."""
    try:
        return entry.is_dir(follow_symlinks=False)
    except OSError:
        return None


def check_end_record(handle, config):
    """(problem, detail) from the zip's End of Central Directory record, before zipfile
    reads the central directory it describes; (None, None) when within the limits."""
    size = handle.seek(0, os.SEEK_END)
    tail_size = min(size, _EOCD.size + 65535)
    handle.seek(size - tail_size)
    tail = handle.read(tail_size)
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or len(tail) - at < _EOCD.size:
        return "not-a-zip", "no end of central directory record"
    fields = _EOCD.unpack_from(tail, at)
    entries, directory_bytes, offset = fields[4], fields[5], fields[6]
    if entries == 0xFFFF or directory_bytes == 0xFFFFFFFF or offset == 0xFFFFFFFF:
        start = size - tail_size + at - _ZIP64_LOCATOR.size
        if start >= 0:
            handle.seek(start)
            locator = _ZIP64_LOCATOR.unpack(handle.read(_ZIP64_LOCATOR.size))
            if locator[0] == b"PK\x06\x07" and locator[2] + _ZIP64_EOCD.size <= size:
                handle.seek(locator[2])
                record = _ZIP64_EOCD.unpack(handle.read(_ZIP64_EOCD.size))
                if record[0] == b"PK\x06\x06":
                    entries, directory_bytes = record[7], record[8]
    if entries > config["max_zip_entries"]:
        return "zip-entries", str(entries)
    if directory_bytes > config["max_directory_bytes"]:
        return "zip-directory", str(directory_bytes)
    return None, None


def unzip_name(name):
    """The path ``unzip`` writes an entry of this name to: backslashes read as slashes, and
    leading slashes, ``.`` and ``..`` parts dropped (Info-ZIP's own rule), no trailing slash."""
    parts = [part for part in name.replace("\\", "/").split("/") if part not in ("", ".", "..")]
    return "/".join(parts)


def colliding_names(listed):
    """'' or the first two entries that would be written to one path by ``unzip`` (the same
    name twice: unzip keeps the last, a reader may take the first) or to one file on a
    case-insensitive disk (``A/exercises.py`` beside ``a/Exercises.py``)."""
    seen: dict[str, str] = {}
    for info in listed:
        key = unicodedata.normalize("NFC", unzip_name(info.filename)).casefold()
        if key in seen:
            return f"{seen[key]!r} and {info.filename!r}"
        seen[key] = info.filename
    return ""


def from_zip(fd, config, chooser):
    # Imported only here: its import alone costs a folder's whole check.
    import zipfile

    handle = os.fdopen(fd, "rb")
    with handle:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return "unreadable", "not a regular file"
        problem, detail = check_end_record(handle, config)
        if problem:
            return problem, detail
        handle.seek(0)
        try:
            archive = zipfile.ZipFile(handle)
        except MemoryError:
            return "not-a-zip", "its central directory does not fit the grader's limits"
        except Exception as error:  # noqa: BLE001  (hostile bytes: any failure is "not a zip")
            return "not-a-zip", str(error)[:200]
        listed = archive.infolist()
        if len(listed) > config["max_zip_entries"]:
            return "zip-entries", str(len(listed))
        clash = colliding_names(listed)
        if clash:
            return "zip-names", clash
        skipped = set(config["skipped"])
        for info in listed:
            parts = unzip_name(info.filename).split("/")
            if (info.is_dir() or parts[-1] != config["source_name"]
                    or info.file_size > config["max_source"]
                    or len(parts) > config["max_depth"] or skipped & set(parts)
                    # A symlink stored in a zip has S_IFLNK in the high external bits.
                    or (info.external_attr >> 16) & 0o170000 == 0o120000):
                continue

            def read(info=info):
                try:
                    with archive.open(info) as entry:
                        return entry.read(config["max_source"] + 1)
                except Exception:  # noqa: BLE001  (bad CRC, zlib.error, encrypted: unread)
                    return None
            raw_name = unzip_name(info.orig_filename).encode(
                "utf-8" if info.flag_bits & 0x800 else "cp437", "surrogateescape")
            if not chooser.offer(raw_name, read):
                break
    return None, None


def syntax_verdict(source):
    try:
        compile(source, "exercises.py", "exec", dont_inherit=True)
    except (SyntaxError, ValueError) as error:
        line = getattr(error, "lineno", None)
        return {"ok": False, "msg": str(getattr(error, "msg", error))[:500],
                "lineno": line if isinstance(line, int) else None, "limits": False}
    except (MemoryError, RecursionError, OverflowError) as error:
        return {"ok": False, "msg": type(error).__name__, "lineno": None, "limits": True}
    return {"ok": True, "msg": "", "lineno": None, "limits": False}


def main(argv):
    config = json.loads(argv[3])
    limit_self(config)
    top = int(argv[1])
    chooser = Chooser(config)
    problem, detail = None, None
    try:
        if config["kind"] == "zip":
            problem, detail = from_zip(top, config, chooser)
        else:
            from_folder(top, config, chooser, Opener(int(argv[2])))
    except OSError as error:
        problem, detail = "unreadable", os.strerror(error.errno or 0)
    except MemoryError:
        problem, detail = "unreadable", "more than the grader's limits allow"
    out = sys.stdout.buffer
    best = chooser.best if problem is None else None
    found = best is not None
    where, source = (best[1], best[2]) if best is not None else (b"", b"")
    out.write(json.dumps({"found": found, "where_hex": where.hex(), "problem": problem,
                          "detail": detail, "source_bytes": len(source)}).encode() + b"\n")
    out.write(source)
    out.flush()
    if found:
        out.write(json.dumps(syntax_verdict(source)).encode() + b"\n")
        out.flush()


if __name__ == "__main__":
    main(sys.argv)
