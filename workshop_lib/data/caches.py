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


def write_atomically(path, write) -> bool:
    """Call ``write(file_object)`` on a temporary file beside ``path``, then rename it there.

    Returns False (and leaves nothing behind) when the folder cannot be written: a cache that
    cannot be kept is not an error, the caller has its result anyway.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle = tempfile.NamedTemporaryFile("wb", dir=path.parent, prefix=f".{path.name}.",
                                             suffix=".tmp", delete=False)
    except OSError:
        return False
    try:
        with handle:
            write(handle)
        os.replace(handle.name, path)
        return True
    except OSError:
        Path(handle.name).unlink(missing_ok=True)
        return False
    except BaseException:
        Path(handle.name).unlink(missing_ok=True)
        raise
