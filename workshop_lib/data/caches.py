"""Where the workbook keeps what it computes once (the parsed dataset, the demo subject,
OpenSim's geometry and moment-arm slopes): the user's own cache folder, never the package,
which a class may share read-only.

Every cache here is content-addressed: an entry's name is a digest of the bytes it was computed
from (plus a version string that changes whenever the computation does), so an edited input
gets a new key and a stale entry cannot be read. Entries are written to a temporary file in the
same folder and renamed into place, so two processes writing the same entry at once both
succeed and a reader never sees half a file. ``WORKSHOP_CACHE=0`` (or a command's
``--no-cache``) turns every cache off.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

#: The folder under the user's cache folder that holds every cache of the workbook.
CACHE_FOLDER_NAME = "wrist-torque-workbook"
#: The environment variable that turns the caches off ("0", "no", "off", "false").
CACHE_SWITCH = "WORKSHOP_CACHE"


def user_cache_dir(kind: str) -> Path:
    """``$XDG_CACHE_HOME`` (else ``~/.cache``)``/wrist-torque-workbook/<kind>`` (not created)."""
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return root / CACHE_FOLDER_NAME / kind


def caches_enabled() -> bool:
    """False when ``WORKSHOP_CACHE`` says no (``0``, ``no``, ``off`` or ``false``)."""
    return os.environ.get(CACHE_SWITCH, "1").strip().lower() not in {"0", "no", "off", "false"}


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


def keep_in_cache(path, write) -> bool:
    """:func:`write_atomically` into a cache folder (created), or False when it cannot be
    written (a read-only or full disk): a cache that cannot be kept is not an error, the
    caller has its result anyway."""
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        write_atomically(path, write)
    except OSError:
        return False
    return True


def read_cached_arrays(path) -> dict | None:
    """The arrays of a cache entry (.npz), or None when it is absent or unreadable (a
    truncated or foreign file is a miss, never an error: the entry is simply made again)."""
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as stored:
            return {name: stored[name] for name in stored.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        return None


def keep_arrays(path, arrays: dict) -> bool:
    """Store ``arrays`` as an uncompressed .npz cache entry (see :func:`keep_in_cache`)."""
    return keep_in_cache(path, lambda handle: np.savez(handle, **arrays))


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
