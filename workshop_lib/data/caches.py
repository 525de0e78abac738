"""Where the workbook keeps what it computes once (the parsed dataset, the demo subject,
OpenSim's geometry and moment-arm slopes): the user's own cache folder, never the package,
which a class may share read-only.

Every cache here is content-addressed: an entry's name is a digest of the bytes it was computed
from (plus a version string that changes whenever the computation does), so an edited input
gets a new key and a stale entry cannot be read. Entries are written to a temporary file in the
same folder and renamed into place, so two processes writing the same entry at once both
succeed and a reader never sees half a file. ``WORKSHOP_CACHE=0`` (or a command's
``--no-cache``) turns every cache off.

The class cache (:data:`CLASS_CACHE_FOLDER`, inside a data folder) holds the dataset's and the
signals' entries for a whole class: the instructor builds it once (``python -m workshop_lib
class-cache --data DIR``) and every student's kernel reads it before its own cache. What a
reader trusts there is decided in one place, :func:`trusted_folder`: an entry is read only
from a folder that no other user can change (owned by root or by the reader, writable by its
owner alone, no link on the way; or on a read-only file system), and only under the key the
reader computed itself, so a stale or planted entry is never served. Anything else is a miss,
and the user's own cache serves as before.
"""

from __future__ import annotations

import hashlib
import os
import stat
import tempfile
from pathlib import Path

import numpy as np

#: The folder under the user's cache folder that holds every cache of the workbook.
CACHE_FOLDER_NAME = "wrist-torque-workbook"
#: The environment variable that turns the caches off ("0", "no", "off", "false").
CACHE_SWITCH = "WORKSHOP_CACHE"


#: The class cache's folder inside a data folder (see the module docstring).
CLASS_CACHE_FOLDER = "class-cache"


def user_cache_dir(kind: str) -> Path:
    """``$XDG_CACHE_HOME`` (else ``~/.cache``)``/wrist-torque-workbook/<kind>`` (not created)."""
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return root / CACHE_FOLDER_NAME / kind


def class_cache_dir(data_folder, kind: str) -> Path | None:
    """``<data_folder>/class-cache/<kind>`` when caches are on and that folder is trusted
    (:func:`trusted_folder`), else None (no class cache: the user's own cache serves)."""
    if data_folder is None or not caches_enabled():
        return None
    root = Path(data_folder) / CLASS_CACHE_FOLDER
    folder = root / kind
    return folder if trusted_folder(root) and trusted_folder(folder) else None


def trusted_folder(path) -> bool:
    """True when no user but root and the caller can change what ``path`` (a folder) holds:
    a real folder (not a link) that :func:`unchangeable_by_others` says so of. Its parents
    need no check: a folder only its owner can write cannot be swapped by another user."""
    try:
        status = os.lstat(path)
        return stat.S_ISDIR(status.st_mode) and unchangeable_by_others(status, path)
    except OSError:
        return False


def unchangeable_by_others(status: os.stat_result, path) -> bool:
    """The one rule of trust of the class cache, for a folder or an entry: owned by root or
    by the calling user and writable by its owner alone, or on a read-only file system (a
    Kubernetes volume mounted ``readOnly``)."""
    if status.st_uid in (0, os.getuid()) and not status.st_mode & 0o022:
        return True
    try:
        return bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except (OSError, AttributeError):     # no statvfs (the browser's Pyodide): not read-only
        return False


def caches_enabled() -> bool:
    """False when ``WORKSHOP_CACHE`` says no (``0``, ``no``, ``off`` or ``false``)."""
    return os.environ.get(CACHE_SWITCH, "1").strip().lower() not in {"0", "no", "off", "false"}


def turn_caches_off() -> None:
    """Every cache off for this process and the processes it starts (``--no-cache``, grade)."""
    os.environ[CACHE_SWITCH] = "0"


def content_key(paths=(), *extra) -> str:
    """A hex digest (24 characters) of the files' names and bytes, in order, and of ``extra``
    (strings or bytes: versions, options)."""
    digest = hashlib.sha256()
    for path in paths:
        path = Path(path)
        digest.update(path.name.encode() + b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    for item in extra:
        digest.update(item if isinstance(item, bytes) else str(item).encode())
        digest.update(b"\0")
    return digest.hexdigest()[:24]


def write_atomically(path, write) -> None:
    """Call ``write(file_object)`` on a temporary file beside ``path``, then rename it over.

    An error or an interruption leaves ``path`` as it was (absent, or the previous file) and
    no temporary file behind; the error is raised.
    """
    path = Path(path)
    handle = tempfile.NamedTemporaryFile("wb", dir=path.parent, prefix=f".{path.name}.",
                                         suffix=".tmp", delete=False)
    try:
        with handle:
            write(handle)
        os.replace(handle.name, path)
    except BaseException:
        Path(handle.name).unlink(missing_ok=True)
        raise


#: Entries kept per cache folder: the least recently used beyond these are removed when a new
#: one is written. A dataset's entry is 11 MB and notebook 07 rebuilds a team's recordings:
#: 8 keep a student's cache under 100 MB (on a hub, in every student's home).
MAX_ENTRIES = 8


def keep_in_cache(path, write) -> bool:
    """:func:`write_atomically` into a cache folder (created), or False when it cannot be
    written (a read-only or full disk): a cache that cannot be kept is not an error, the
    caller has its result anyway. The folder keeps its :data:`MAX_ENTRIES` most recently
    used entries."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomically(path, write)
    except OSError:
        return False
    _remove_least_recently_used(path.parent, path.suffix)
    return True


def mark_used(path) -> None:
    """Note that an entry was just read (its modification time), for the pruning."""
    try:
        os.utime(path)
    except OSError:                  # a read-only cache: nothing is pruned there either
        pass


def _remove_least_recently_used(folder, suffix):
    try:
        entries = [(entry.stat().st_mtime_ns, entry) for entry in folder.iterdir()
                   if entry.suffix == suffix and not entry.name.startswith(".")]
    except OSError:
        return
    for _, entry in sorted(entries, reverse=True)[MAX_ENTRIES:]:
        # Another process may have removed it first, or be reading it: a reader that
        # loses its entry simply computes it again.
        entry.unlink(missing_ok=True)


#: The suffix of an entry of named arrays (:func:`keep_arrays`).
ARRAYS_SUFFIX = ".npy"


def arrays_writer(arrays: dict):
    """A ``write(file_object)`` for :func:`write_atomically` that stores named arrays as one
    entry: numpy's own .npy format, one array after another in one file (the names first).
    Writing 11 MB takes about 3 ms and reading it 5 ms, against 7 and 9 ms for an .npz, whose
    zip layer and CRCs a cache does not need."""
    def write(handle):
        np.save(handle, np.array(list(arrays)), allow_pickle=False)
        for value in arrays.values():
            np.save(handle, np.asarray(value), allow_pickle=False)
    return write


def keep_arrays(path, arrays: dict) -> bool:
    """Store named arrays as one cache entry (:func:`arrays_writer`, :func:`keep_in_cache`)."""
    return keep_in_cache(path, arrays_writer(arrays))


def read_cached_arrays(path, *, shared: bool = False) -> dict | None:
    """The named arrays of an entry written by :func:`keep_arrays`, or None when it is absent
    or unreadable (a truncated or foreign file is a miss, never an error: the entry is simply
    made again). ``shared``: an entry of the class cache, read only when
    :func:`unchangeable_by_others` (checked on the open file) and not marked as used."""
    try:
        with open(path, "rb") as handle:
            if shared and not unchangeable_by_others(os.fstat(handle.fileno()), path):
                return None
            names = np.load(handle, allow_pickle=False)
            arrays = {str(name): np.load(handle, allow_pickle=False) for name in names}
            if handle.read(1):                 # more than was written: not our entry
                return None
        if not shared:
            mark_used(path)
        return arrays
    except (OSError, ValueError, EOFError, TypeError):
        return None


def source_stamp(*files) -> bytes:
    """The bytes of the workbook's own source files that compute a cached value: any edit of
    the code makes a new key."""
    return b"".join(Path(name).read_bytes() for name in files)


def library_stamp(*packages) -> str:
    """Which version of each installed package is there, cheaply: the path, size and
    modification time of its ``__init__.py`` (an upgrade rewrites it). importlib.metadata
    would take about 90 ms; ``find_spec`` of a top-level package imports nothing."""
    from importlib.util import find_spec

    parts = []
    for package in packages:
        spec = find_spec(package)
        origin = spec.origin if spec is not None else None
        if origin is None:
            parts.append(f"{package}:absent")
            continue
        status = os.stat(origin)
        parts.append(f"{package}:{origin}:{status.st_size}:{status.st_mtime_ns}")
    return ";".join(parts)
