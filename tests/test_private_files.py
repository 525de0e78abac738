"""The instructor's files are never readable by another user of the machine (issue 25, 5).

A copy of the project in a world-traversable temporary folder (as a checkout outside a
mode-700 home is): ``release``, ``grade`` and ``collect`` refuse with one line naming the open
folders and the chmod that closes them, and run once it is done; ``grade`` also refuses an
existing output folder that others can read.
"""

import os
import shutil
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from workshop_lib.grading.hidden import GradingError
from workshop_lib.grading.private_files import (
    make_private_folder,
    readable_by_others,
    refuse_if_private_files_are_readable,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def open_project():
    """A copy of the project (its package, solutions/ and hidden checks), modes as a checkout
    with umask 022 leaves them: every folder 755."""
    folder = Path(tempfile.mkdtemp(prefix="wtb-private-", dir="/tmp"))
    try:
        os.chmod(folder, 0o755)
        ignore = shutil.ignore_patterns("__pycache__")
        shutil.copytree(ROOT / "workshop_lib", folder / "workshop_lib", ignore=ignore)
        shutil.copytree(ROOT / "solutions", folder / "solutions", ignore=ignore)
        shutil.copytree(ROOT / "tests" / "hidden", folder / "tests" / "hidden", ignore=ignore)
        # Its history holds the answers too (git show HEAD:solutions/exercises.py).
        subprocess.run(["git", "init", "-q", str(folder)], check=True)
        subprocess.run(["git", "-C", str(folder), "add", "solutions"], check=True)
        subprocess.run(["git", "-C", str(folder), "-c", "user.name=t", "-c", "user.email=t@t",
                        "commit", "-qm", "answers"], check=True)
        for path in [folder, *folder.rglob("*")]:
            os.chmod(path, 0o755 if path.is_dir() else 0o644)
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def run(project, *args, cwd=None):
    return subprocess.run([sys.executable, "-m", "workshop_lib", *args], capture_output=True,
                          text=True, cwd=cwd or project, timeout=120,
                          env=dict(os.environ, PYTHONPATH=str(project)))


@pytest.mark.slow     # four commands, each in its own interpreter on the copy
def test_release_grade_and_collect_refuse_an_open_checkout_with_the_chmod(open_project,
                                                                         tmp_path):
    solutions, hidden = open_project / "solutions", open_project / "tests" / "hidden"
    history = open_project / ".git"
    assert readable_by_others(solutions) and readable_by_others(hidden)
    assert readable_by_others(history)
    (tmp_path / "homes" / "ada").mkdir(parents=True)
    (tmp_path / "class" / "ada").mkdir(parents=True)
    commands = {"release": ["release", "--out", str(tmp_path / "release")],
                "grade": ["grade", str(tmp_path / "class"), "--out", str(tmp_path / "graded"),
                          "--no-progress"],
                "collect": ["collect", "--homes", str(tmp_path / "homes"), "--out",
                            str(tmp_path / "collected")]}
    for command, args in commands.items():
        result = run(open_project, *args)
        assert result.returncode == 2, (command, result.stderr)
        assert result.stderr.strip().splitlines() == [
            f"error: {solutions}, {hidden} and {history} can be read by other users of this "
            f"machine (on a shared server, by students): {command} refuses to run until you "
            f"run  chmod -R go-rwx {solutions} {hidden} {history}"], command
        assert not any((tmp_path / name).exists() for name in ("release", "graded",
                                                                "collected"))
    # The chmod it names is enough.
    subprocess.run(["chmod", "-R", "go-rwx", str(solutions), str(hidden), str(history)],
                   check=True)
    result = run(open_project, *commands["collect"])
    assert result.returncode == 0, result.stderr
    assert stat.S_IMODE((tmp_path / "collected").stat().st_mode) == 0o700


def test_grade_refuses_an_output_folder_others_can_read(tmp_path):
    project = tmp_path / "project"
    for name in ("solutions", "tests/hidden"):
        make_private_folder(project / name)
    graded = Path(tempfile.mkdtemp(prefix="wtb-graded-", dir="/tmp"))
    try:
        os.chmod(graded, 0o755)
        refuse_if_private_files_are_readable(project, command="grade")      # private: fine
        with pytest.raises(GradingError, match=f"chmod -R go-rwx {graded}$"):
            refuse_if_private_files_are_readable(project, [graded], command="grade")
        assert stat.S_IMODE(make_private_folder(graded).stat().st_mode) == 0o700
        refuse_if_private_files_are_readable(project, [graded], command="grade")
    finally:
        shutil.rmtree(graded)


def test_a_worktrees_history_is_checked_where_its_git_file_points():
    """A checkout whose .git is a file (git worktree add): the folders it names hold the
    history, and they are what must be private."""
    tmp_path = Path(tempfile.mkdtemp(prefix="wtb-worktree-", dir="/tmp"))
    try:
        _worktree_history_checked(tmp_path)
    finally:
        shutil.rmtree(tmp_path)


def _worktree_history_checked(tmp_path):
    main = tmp_path / "main"
    subprocess.run(["git", "init", "-q", str(main)], check=True)
    subprocess.run(["git", "-C", str(main), "-c", "user.name=t", "-c", "user.email=t@t",
                    "commit", "-q", "--allow-empty", "-m", "start"], check=True)
    worktree = tmp_path / "worktree"
    subprocess.run(["git", "-C", str(main), "worktree", "add", "-q", str(worktree)],
                   check=True)
    for name in ("solutions", "tests/hidden"):
        make_private_folder(worktree / name)
    for path in [tmp_path, main, *(main / ".git").rglob("*"), main / ".git"]:
        if path.is_dir():
            os.chmod(path, 0o755)
    with pytest.raises(GradingError) as refused:
        refuse_if_private_files_are_readable(worktree, command="grade")
    assert str(main / ".git") in str(refused.value)
    os.chmod(main / ".git", 0o700)
    refuse_if_private_files_are_readable(worktree, command="grade")
