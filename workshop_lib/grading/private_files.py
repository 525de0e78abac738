"""The instructor's private files (the answers and the hidden checks) and whether other users
of this machine can read them."""

from __future__ import annotations

import sys
from pathlib import Path

#: The instructor's secrets, relative to the project: the answers and the hidden checks.
PRIVATE_FOLDERS = ("solutions", "tests/hidden")


def readable_by_others(path: Path) -> bool:
    """True when a user other than the owner (and not in its group) can read a file in
    ``path``: every folder above it lets others through and ``path`` lets them list or enter
    it (a file inside that others may read is then open to them by name)."""
    path = Path(path).resolve()
    try:
        if not all(parent.stat().st_mode & 0o001 for parent in path.parents):
            return False
        return bool(path.stat().st_mode & 0o005)
    except OSError:
        return False


def warn_if_private_folders_are_readable(project: Path) -> list[str]:
    """One line on stderr when solutions/ or the hidden checks are open to other users of
    this machine (students on a shared server); returns the folders named."""
    open_folders = [str(Path(project) / name) for name in PRIVATE_FOLDERS
                    if (Path(project) / name).is_dir()
                    and readable_by_others(Path(project) / name)]
    if open_folders:
        print(f"warning: {' and '.join(open_folders)} can be read by other users of this "
              f"machine (on a shared server, by students): run  chmod -R go-rwx "
              f"{' '.join(open_folders)}", file=sys.stderr)
    return open_folders
