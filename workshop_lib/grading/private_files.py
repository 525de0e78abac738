"""The instructor's private files (the answers, the hidden checks, the repository's history
that holds both, the graded and collected work) and the one rule about them: no other user
of this machine may read them.

On a class hub the students are users of the instructor's machine, so a world-readable
checkout hands them ``solutions/``, and a world-readable ``graded/`` their classmates' marks.
``release``, ``grade`` and ``collect`` call :func:`refuse_if_private_files_are_readable`
before they do anything, and it stops them with one line naming the folders and the ``chmod``
that closes them; :func:`make_private_folder` is how ``grade`` and ``collect`` create their
outputs (mode 0700: nothing inside is reachable by another user, whatever its own mode).
"""

from __future__ import annotations

import os
import shlex
from pathlib import Path

from .hidden import GradingError

#: The instructor's secrets, relative to the project: the answers, the hidden checks, and
#: the repository's history, which holds both (``git show HEAD:solutions/exercises.py``
#: reads the answers from a world-readable .git as well as from the folder).
PRIVATE_FOLDERS = ("solutions", "tests/hidden", ".git")
#: The mode of every output folder of grade and collect.
PRIVATE_FOLDER_MODE = 0o700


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


def _git_folders(dot_git: Path) -> list[Path]:
    """The folders that hold a checkout's history: ``.git`` itself, or, where ``.git`` is a
    file (a worktree: ``gitdir: ...``), the folder it names and that folder's common one."""
    if not dot_git.is_file():
        return [dot_git]
    try:
        named = dot_git.read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError):
        return []
    if not named.startswith("gitdir:"):
        return []
    gitdir = (dot_git.parent / named[len("gitdir:"):].strip()).resolve()
    folders = [gitdir]
    try:
        common = (gitdir / (gitdir / "commondir").read_text(encoding="utf-8").strip()).resolve()
        folders.append(common)
    except (OSError, UnicodeDecodeError):
        pass
    return folders


def open_private_folders(project: Path, outputs=()) -> list[str]:
    """The project's private folders (its history's too) and the given existing ``outputs``
    that other users of this machine can read."""
    candidates: list[Path] = []
    for name in PRIVATE_FOLDERS:
        path = Path(project) / name
        candidates.extend(_git_folders(path) if name == ".git" else [path])
    candidates += [Path(o) for o in outputs]
    return [str(path) for path in candidates if path.is_dir() and readable_by_others(path)]


def refuse_if_private_files_are_readable(project: Path, outputs=(), command="this") -> None:
    """Stop (GradingError, one line) when solutions/, the hidden checks or an existing output
    folder are open to other users of this machine (students on a shared server)."""
    found = open_private_folders(project, outputs)
    if found:
        folders = " ".join(shlex.quote(folder) for folder in found)
        named = found[0] if len(found) == 1 else f"{', '.join(found[:-1])} and {found[-1]}"
        raise GradingError(f"{named} can be read by other users of this machine "
                           f"(on a shared server, by students): {command} refuses to run until "
                           f"you run  chmod -R go-rwx {folders}")


def make_private_folder(path: Path) -> Path:
    """Create ``path`` (and its parents) if needed and make it 0700, the owner's only."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    os.chmod(path, PRIVATE_FOLDER_MODE)
    return path
