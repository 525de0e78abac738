"""Who a submission runs as: its own unprivileged uid from a reserved range (grader as root).

A bubblewrap sandbox shows uid 65534 inside, but the kernel counts and checks the uid
*outside* it: the grader's. Run as root, every submission would share root's kernel
accounting (process counts, pipe buffers, inotify and key quotas, the user keyring, which
root is exempt from or shares). So as root each submission gets one uid of its own from
:data:`DEFAULT_RANGE`, for its inspection (:mod:`.inspector`) and all its sandboxes and
restarts (and only one submission at a time holds it), and the launcher (``launch.py``)
switches to it before it starts bubblewrap.
As a normal user the kernel uid is the grader's own for every sandbox; the seccomp filter
and the fresh session keyring carry that load (THREAT_MODEL.md says what differs).

How the range is chosen: 0x70000000 (1 879 048 192) and the 65 536 uids after it, above
the range systemd gives containers (524 288 - 1 879 048 191) and the subordinate-uid ranges
``useradd`` hands out by default (login.defs SUB_UID_MIN 100 000 - SUB_UID_MAX 600 100 000),
below 2**31 (uids above are unsafe for programs that keep a uid in a signed int). At every
run :func:`reserve_block` checks it against this machine: /etc/login.defs (UID_MIN-UID_MAX,
SYS_UID_MIN-SYS_UID_MAX, SUB_UID_MIN-SUB_UID_MAX, and the same for gids), every user and group
the name service knows (``pwd.getpwall``, ``grp.getgrall``: LDAP included) and every range
in /etc/subuid and /etc/subgid; any overlap refuses with one line.
``$WORKSHOP_GRADER_UIDS=FIRST-LAST`` picks another range (checked the same way). The range is
split into blocks of :data:`BLOCK` uids; a run holds one block under an exclusive lock
(``flock`` on /run/workshop-grader/uids-N.lock), so two grading runs at once never share a
uid.
"""

from __future__ import annotations

import fcntl
import grp
import os
import pwd
import threading
from pathlib import Path

DEFAULT_RANGE = (0x70000000, 0x70000000 + 65535)
#: Uids one run holds: submission k of the run runs as block start + k % BLOCK.
BLOCK = 1024
LOCK_DIR = Path("/run/workshop-grader")


class IdentityUnavailable(RuntimeError):
    """The reserved range collides with this machine's users, or no block is free (one line)."""


def _login_defs(path="/etc/login.defs"):
    values = {}
    try:
        for line in Path(path).read_text(errors="replace").splitlines():
            parts = line.split()
            if len(parts) >= 2 and not parts[0].startswith("#") and parts[1].isdigit():
                values[parts[0]] = int(parts[1])
    except OSError:
        pass
    return values


def _sub_ranges(path):
    found = []
    try:
        for line in Path(path).read_text(errors="replace").splitlines():
            parts = line.strip().split(":")
            if len(parts) == 3 and parts[1].isdigit() and parts[2].isdigit():
                found.append((int(parts[1]), int(parts[1]) + int(parts[2]) - 1, path))
    except OSError:
        pass
    return found


def collisions(first, last):
    """What on this machine uses an id in [first, last]: a list of one-line reasons."""
    defs = _login_defs()
    used = []
    for kind in ("UID", "GID"):
        for prefix in ("", "SYS_", "SUB_"):
            low, high = f"{prefix}{kind}_MIN", f"{prefix}{kind}_MAX"
            if low in defs and high in defs:
                used.append((defs[low], defs[high], f"/etc/login.defs {low}-{high}"))
    used += _sub_ranges("/etc/subuid") + _sub_ranges("/etc/subgid")
    used += [(u.pw_uid, u.pw_uid, f"user {u.pw_name}") for u in pwd.getpwall()]
    used += [(g.gr_gid, g.gr_gid, f"group {g.gr_name}") for g in grp.getgrall()]
    return [f"{why} ({lo}-{hi})" if lo != hi else f"{why} ({lo})"
            for lo, hi, why in used if lo <= last and hi >= first]


def configured_range():
    """(first, last) of the reserved range: $WORKSHOP_GRADER_UIDS or :data:`DEFAULT_RANGE`."""
    text = os.environ.get("WORKSHOP_GRADER_UIDS", "").strip()
    if not text:
        return DEFAULT_RANGE
    first, _, last = text.partition("-")
    if not (first.isdigit() and last.isdigit()) or not (
            65536 <= int(first) <= int(last) < 2**31 - 1):
        raise IdentityUnavailable(f"$WORKSHOP_GRADER_UIDS={text!r}: expected FIRST-LAST, "
                                  f"two uids between 65536 and 2147483646")
    return int(first), int(last)


class UidBlock:
    """The uids one grading run holds (see the module docstring); ``close()`` frees them."""

    def __init__(self, first, size, lock_fd):
        self.first = first
        self.size = size
        self._lock_fd = lock_fd
        self._next = 0
        self._mutex = threading.Lock()

    def next_uid(self):
        """A uid for the next submission (thread-safe; wraps after ``size`` submissions,
        when the first one's processes are long gone)."""
        with self._mutex:
            uid = self.first + self._next % self.size
            self._next += 1
        return uid

    def close(self):
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None


def reserve_block():
    """Check the reserved range against this machine and lock one free block of it.

    Raises
    ------
    IdentityUnavailable
        The range overlaps a user, a group or a login.defs/subuid range, or every block is
        held by other grading runs.
    """
    first, last = configured_range()
    clash = collisions(first, last)
    if clash:
        raise IdentityUnavailable(
            f"the uid range {first}-{last} reserved for submissions is in use on this "
            f"machine: {'; '.join(clash[:3])}; set WORKSHOP_GRADER_UIDS=FIRST-LAST to a free "
            f"range (identity.py says how the default is chosen)")
    LOCK_DIR.mkdir(mode=0o700, exist_ok=True)
    size = min(BLOCK, last - first + 1)
    blocks = (last - first + 1) // size
    for index in range(blocks):
        fd = os.open(LOCK_DIR / f"uids-{first + index * size}.lock",
                     os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return UidBlock(first + index * size, size, fd)
    raise IdentityUnavailable(f"all {blocks} blocks of the uid range {first}-{last} are held "
                              f"by other grading runs; wait for one to finish")


def unreachable_roots(paths, uid):
    """The folders to bind where ``uid`` (not root, in no group) can reach them: for each of
    ``paths`` with an ancestor it cannot search (e.g. a mode-700 /root above /root/.pyenv),
    the child of the deepest such ancestor on the way (below it, everything is searchable)."""
    found: dict[str, None] = {}
    for path in paths:
        parts = Path(path).parts
        deepest = None
        for depth in range(1, len(parts)):
            try:
                info = Path(*parts[:depth]).stat()
            except OSError:
                break
            if not (info.st_mode & 0o001 or (info.st_uid == uid and info.st_mode & 0o100)):
                deepest = depth
        if deepest is not None:
            found[str(Path(*parts[:deepest + 1]))] = None
    return sorted(found, key=len, reverse=True)
