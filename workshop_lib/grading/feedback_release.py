"""``grade --release-feedback``: each student's feedback written back into the home that
``collect`` took their work from, as that student (nbgrader's release_feedback).

Where it goes: ``<home>/<copy>/FEEDBACK.md`` (the copy is ``workbook`` on the hub), beside the
student's work, mode 0600: their file, which their JupyterLab shows. Which home: the one
``collect`` recorded for that submission (``COLLECTED.json`` in the submissions folder); a
submission it did not collect (a zip handed in by hand) has none, and gets one line saying so.

What it trusts: the instructor's own files (the feedback just written, the collect's record of
the homes) and nothing below a home, which is the student's ground. The write runs as the
home's owner (a child with their uid and gid, no other group), walking from the home down
with ``O_NOFOLLOW`` at every step: a symbolic link planted as ``workbook`` or as
``FEEDBACK.md`` (to a classmate's file, to ``/etc/passwd``) is refused, and whatever the
student's permissions allow is all it could ever touch. Writing the same feedback again
gives the same file (idempotent).
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

from .collect import DEFAULT_COPY, MANIFEST_NAME
from .escaping import name_text

#: The feedback's name beside the student's work, and its mode (the student's only).
FEEDBACK_FILE = "FEEDBACK.md"
FILE_MODE = 0o600
def recorded_homes(submissions: Path) -> dict[str, tuple[str, str]]:
    """{student: (home, copy)} from the collect's record in ``submissions`` ({} without one)."""
    try:
        record = json.loads((Path(submissions) / MANIFEST_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    homes = {}
    for student, entry in (record.get("students") or {}).items():
        if isinstance(entry, dict) and isinstance(entry.get("home"), str):
            homes[student] = (entry["home"], str(entry.get("copy") or DEFAULT_COPY))
    return homes


def _write_below(home: str, copy: str, data: bytes) -> None:
    """In the child, as the student: walk from ``home`` through ``copy`` without following a
    link, then write ``data`` to FEEDBACK.md (0600). Only system calls: nothing of the
    student's is read but the folders' entries."""
    flags = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC
    fd = os.open(home, flags)
    for part in [p for p in Path(copy).parts if p not in ("/", ".")]:
        fd = os.open(part, flags, dir_fd=fd)
    out = os.open(FEEDBACK_FILE, os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK
                  | os.O_CLOEXEC, FILE_MODE, dir_fd=fd)
    if not stat.S_ISREG(os.fstat(out).st_mode):
        raise OSError(0, f"{FEEDBACK_FILE} is not a regular file")
    os.ftruncate(out, 0)
    view = memoryview(data)
    while view:
        view = view[os.write(out, view):]
    os.fchmod(out, FILE_MODE)


def _write_as_owner(home: str, copy: str, data: bytes) -> str | None:
    """Write ``data`` to home/copy/FEEDBACK.md as the home's owner (a forked child with their
    uid and gid and no other group); the problem in one line, or None."""
    if os.path.islink(home):
        return f"{home} is a symbolic link: refused, not followed"
    try:
        owner = os.stat(home, follow_symlinks=False)
    except OSError as error:
        return f"{home} cannot be read ({error.strerror})"
    if os.geteuid() not in (0, owner.st_uid):
        return f"{home} belongs to uid {owner.st_uid}: release the feedback as root"
    reader, writer = os.pipe()
    pid = os.fork()
    if pid == 0:                                   # the child: never returns
        status = 1
        try:
            os.close(reader)
            if os.geteuid() == 0:
                os.setgroups([])
                os.setgid(owner.st_gid)
                os.setuid(owner.st_uid)
            _write_below(home, copy, data)
            status = 0
        except OSError as error:
            os.write(writer, str(error.strerror or error).encode("utf-8", "replace")[:300])
        finally:
            os._exit(status)
    os.close(writer)
    with os.fdopen(reader, "rb") as pipe:
        said = pipe.read().decode("utf-8", "replace")
    _, status = os.waitpid(pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        return said or "the writer failed"
    return None


def release_feedback(submissions: Path, feedback: dict[str, bytes]) -> list[tuple[str, bool]]:
    """Write each student's feedback (``feedback``: {raw name: the Markdown's bytes}) into
    their recorded home; (one line, whether it was released) per student, in name order."""
    homes = recorded_homes(submissions)
    results = []
    for student in sorted(feedback):
        shown = name_text(student)
        if student not in homes:
            results.append((f"{shown}: feedback not released: collect recorded no home for "
                            f"it (hand it over yourself)", False))
            continue
        home, copy = homes[student]
        problem = _write_as_owner(home, copy, feedback[student])
        target = f"{home}/{copy}/{FEEDBACK_FILE}"
        results.append((f"{shown}: feedback not released to {target}: {problem}", False)
                       if problem else (f"{shown}: feedback released to {target}", True))
    return results
