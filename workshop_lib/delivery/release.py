"""Build the student release: what students download, and nothing they must not see.

Contents: ``notebooks/`` (every output, execution count and widget state stripped),
``workshop_lib/`` with the exercise stubs and the baked check reference
(``workshop_lib/_reference.npz``, numbers only, from :func:`workshop_lib.checks.reference.
build_reference_bundle`), ``README.md`` for students, ``requirements.txt``, ``pyproject.toml``,
``.gitignore`` and ``Input_data/README.md``.

Left out: ``solutions/``, ``tests/`` (with the hidden checks), ``benchmarks/``, ``.ci/`` and
``workshop_lib/grading/`` (the grader: it needs solutions/ and the hidden checks anyway, and
leaving it out keeps the sandbox's rules out of students' hands); the bundled ``cli.py`` drops
its sub-commands. The build is verified before it is published: the stubs are the ones
generated from ``solutions/exercises.py`` (:mod:`workshop_lib.delivery.stubs`) and still raise
NotImplementedError, no line of a solution function's body occurs in any file, and no file
holds a solution region's marker line.

Two ways to install it: one student, one copy (its ``requirements.txt``: ``pip install -e .``
of the copy); or one shared environment for a class (``pip install DIR`` of a copy of the
release, non-editable: site-packages then holds ``workshop_lib`` alone, with the reference as
package data, since the release's ``pyproject.toml`` packages nothing else), each student
working in their own copy, whose ``exercises.py`` the notebooks read
(:mod:`workshop_lib.data.places`). Every file is 0644 and every folder 0755 whatever the umask.

Atomic: built in a temporary folder beside ``--out``, then renamed into place.
"""

from __future__ import annotations

import argparse
import ast
import os
import re
import shutil
import tempfile
import time
from pathlib import Path

from ..grading.hidden import GradingError
from ..grading.private_files import refuse_if_private_files_are_readable
from ..model.exercise_spec import SPEC
from ..model.functions import EXERCISE_NAMES
from ..teaching.notebook_files import strip_notebook
from .stubs import MARKERS, stale_stubs

PROJECT_ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "workshop_lib"
#: Files copied as they are, relative to the project root (pyproject.toml with its package
#: list narrowed: :func:`_narrow_packages`).
COPIED_FILES = ("pyproject.toml", ".gitignore", "Input_data/README.md",
                "jupyterlab_settings/pyproject.toml",
                "jupyterlab_settings/wrist-torque-workbook.json",
                "jupyterlab_settings/ipython_kernel_config.json",
                "jupyterlab_settings/jupyter_server_config.json",
                # the optional OpenSim install the notebooks' one-line messages name
                "requirements-msk.txt")
#: The packages a non-editable install of the release holds (``pip install DIR``).
RELEASED_PACKAGES = f'include = ["{PACKAGE}*"]'
#: The student README and requirements (what the notebooks need, none of the instructor's
#: test tools), templates beside this module.
STUDENT_README = Path(__file__).resolve().parent / "README_students.md"
STUDENT_REQUIREMENTS = Path(__file__).resolve().parent / "requirements_students.txt"
#: Modes of the released files and folders: readable by every user of a shared install.
FILE_MODE, FOLDER_MODE = 0o644, 0o755
#: Parts of workshop_lib that stay with the instructor.
EXCLUDED_FROM_PACKAGE = {"grading", "delivery", "__pycache__", "_reference.npz",
                         ".ipynb_checkpoints"}
#: Solution lines shorter than this (e.g. ``rising = emg > a``) are too generic to prove a
#: leak, unless they are the function's ``return`` expression.
MIN_LEAK_CHARACTERS = 20
#: A file listing the release's contents, written into it.
MANIFEST_NAME = "MANIFEST.txt"


def solution_body_lines(path=None):
    """The code lines of the solution functions' bodies that must never be released.

    Docstrings, comments and short generic lines are left out; every ``return`` line and
    every line of at least MIN_LEAK_CHARACTERS characters is kept.
    """
    path = Path(path or PROJECT_ROOT / "solutions" / "exercises.py")
    source = path.read_text(encoding="utf-8")
    tree = ast.parse(source)
    lines = source.splitlines()
    found = []
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name in EXERCISE_NAMES:
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(
                    getattr(body[0], "value", None), ast.Constant):
                body = body[1:]                       # the docstring
            for statement in body:
                last = statement.end_lineno or statement.lineno   # None only for made-up nodes
                for number in range(statement.lineno, last + 1):
                    text = lines[number - 1].split("#", 1)[0].strip()
                    if text.startswith("return ") or len(text) >= MIN_LEAK_CHARACTERS:
                        found.append(text)
    return found


def find_leaks(folder, body_lines):
    """(file, line) pairs where a file of ``folder`` has a solution body line as a line, or a
    solution region's marker (``### BEGIN SOLUTION``) as a line.

    Like ``grep -x``: each line of each file, stripped of indentation and comments, is
    compared with the solution's lines (a notebook's JSON source lines included).
    """
    wanted = set(body_lines)
    leaks = []
    for path in sorted(Path(folder).rglob("*")):
        if not path.is_file():
            continue
        text = path.read_bytes().decode("utf-8", "ignore")
        if path.suffix == ".ipynb":
            text = text.replace("\\n", "\n").replace('\\"', '"')
        for line in text.splitlines():
            code = line.split("#", 1)[0].strip().strip('",').strip()
            marker = line.strip().strip('",').strip()
            if code in wanted or marker in MARKERS:
                leaks.append((str(path.relative_to(folder)), code or marker))
    return leaks


def _make_readable_by_all(folder):
    """0644 for files, 0755 for folders (mkstemp and a strict umask give 0600 otherwise)."""
    os.chmod(folder, FOLDER_MODE)
    for path in folder.rglob("*"):
        os.chmod(path, FOLDER_MODE if path.is_dir() else FILE_MODE)


def _copy_package(source, target):
    def ignore(folder, names):
        return {n for n in names if n in EXCLUDED_FROM_PACKAGE or n.endswith(".pyc")}
    shutil.copytree(source, target, ignore=ignore)


def _narrow_packages(pyproject_path):
    """The release's pyproject.toml packages workshop_lib alone (never solutions/)."""
    text = pyproject_path.read_text(encoding="utf-8")
    narrowed, count = re.subn(r"^include\s*=\s*\[[^\]]*\]", RELEASED_PACKAGES, text,
                              flags=re.M)
    if count != 1:
        raise GradingError(f"{pyproject_path.name}: expected one `include = [...]` line in "
                           f"[tool.setuptools.packages.find], found {count}: not releasing")
    pyproject_path.write_text(narrowed, encoding="utf-8")


def _check_stubs(exercises_path):
    """Each exercise function of the bundled exercises.py (graded and optional) must still
    raise NotImplementedError."""
    tree = ast.parse(exercises_path.read_text(encoding="utf-8"))
    functions = {node.name: node for node in tree.body if isinstance(node, ast.FunctionDef)}
    for name in SPEC:
        node = functions.get(name)
        raises = node is not None and any(
            isinstance(statement, ast.Raise) and "NotImplementedError" in ast.dump(statement)
            for statement in node.body)
        if not raises:
            raise GradingError(f"{PACKAGE}/exercises.py: {name} is not the stub (it must "
                               f"raise NotImplementedError in the student release): restore "
                               f"the stub before releasing")


def build_release(out, data_dir=None, project_root=None):
    """Build the student bundle in ``out`` (replacing a previous release there).

    Parameters
    ----------
    out : str or Path
        Folder to create. If it exists it must be a previous release (it holds the
        MANIFEST.txt this function writes) or empty.
    data_dir : str or Path, optional
        Dataset whose full-dataset reference is baked (default: load_dataset's default).
    project_root : Path, optional
        The instructor's tree (default: the one this module belongs to).

    Returns
    -------
    (Path, list of str)
        The release folder and the files in it (relative paths, sorted).
    """
    from ..checks.reference import build_reference_bundle
    from ..data.reading import load_dataset

    root = Path(project_root or PROJECT_ROOT)
    out = Path(out).resolve()
    if out.exists() and (not out.is_dir() or (any(out.iterdir())
                                              and not (out / MANIFEST_NAME).is_file())):
        raise GradingError(f"{out}: exists and is not a previous release (no "
                           f"{MANIFEST_NAME}): choose another --out or remove it")
    if not (root / "solutions" / "exercises.py").is_file():
        raise GradingError(f"{root / 'solutions'}: not found: the release is built from the "
                           f"instructor's copy")
    stale = stale_stubs(root / "solutions" / "exercises.py", root / PACKAGE / "exercises.py")
    if stale:
        raise GradingError(f"{stale}: not releasing")
    out.parent.mkdir(parents=True, exist_ok=True)
    dataset = load_dataset(data_dir)
    staging = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.building-"))
    try:
        bundle = staging / out.name
        bundle.mkdir()
        _copy_package(root / PACKAGE, bundle / PACKAGE)
        _check_stubs(bundle / PACKAGE / "exercises.py")
        build_reference_bundle(bundle / PACKAGE / "_reference.npz", datasets=[dataset])
        (bundle / "notebooks").mkdir()
        for notebook in sorted((root / "notebooks").glob("*.ipynb")):
            strip_notebook(notebook, bundle / "notebooks" / notebook.name, for_students=True)
        for relative in COPIED_FILES:
            if (root / relative).is_file():
                (bundle / relative).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(root / relative, bundle / relative)
        _narrow_packages(bundle / "pyproject.toml")
        shutil.copyfile(STUDENT_README, bundle / "README.md")
        shutil.copyfile(STUDENT_REQUIREMENTS, bundle / "requirements.txt")
        with open(bundle / ".gitignore", "a", encoding="utf-8") as handle:
            # The project ignores *.npz; a release kept in git must keep its reference.
            handle.write(f"\n!{PACKAGE}/_reference.npz\n")
        leaks = find_leaks(bundle, solution_body_lines(root / "solutions" / "exercises.py"))
        if leaks:
            where, line = leaks[0]
            raise GradingError(f"{where}: holds solution code ({line!r}): not releasing")
        contents = sorted(p.relative_to(bundle).as_posix() for p in bundle.rglob("*")
                          if p.is_file())
        contents.append(MANIFEST_NAME)
        (bundle / MANIFEST_NAME).write_text("\n".join(sorted(contents)) + "\n",
                                            encoding="utf-8")
        _make_readable_by_all(bundle)
        if out.exists():
            old = staging / "previous"
            os.replace(out, old)
        os.replace(bundle, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out, sorted(contents)


# ---------------------------------------------------------------------------------------------
# Command line

def register(subparsers):
    """Add ``release``: ``python -m workshop_lib release --out DIR [--data DIR]``."""
    release = subparsers.add_parser(
        "release", help="build the student release (instructor)",
        description="Build the student bundle: notebooks without outputs, workshop_lib with "
                    "the exercise stubs and the baked check reference, README, requirements; "
                    "without solutions/, the hidden checks or the grader.")
    release.add_argument("--out", required=True, metavar="DIR",
                         help="folder to create (replaced if it holds a previous release)")
    release.add_argument("--data", metavar="DIR",
                         help="dataset whose full-dataset reference is baked in (default: "
                              "$WORKSHOP_DATA, else ./Input_data)")
    release.set_defaults(handler=command_release)


def command_release(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    refuse_if_private_files_are_readable(PROJECT_ROOT, command="release")
    out, contents = build_release(args.out, data_dir=args.data)
    print(f"wrote:  student release in {out} ({len(contents)} files) in "
          f"{time.perf_counter() - started:.1f} s")
    return 0
