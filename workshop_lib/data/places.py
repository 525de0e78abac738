"""Where the student's own files are: the project folder a notebook works in, and its
``workshop_lib/exercises.py``.

Two ways to install the workbook, one rule to find the student's file:

- *One student, one copy* (a laptop): ``pip install -e .`` in the copy; the package imported
  is the copy itself, so its ``exercises.py`` is the student's.
- *A class on one shared environment* (a JupyterHub): the student release is installed
  non-editably (``pip install DIR``) into site-packages, read-only, and each student has their
  own copy of the release in their home. The package imported is site-packages' copy, whose
  ``exercises.py`` is the untouched stub; the student's file is the one in their copy.

So the student's file is found from the working folder, not from the imported package:
``$WORKSHOP_EXERCISES`` when set, else ``workshop_lib/exercises.py`` of the working folder or
of its parent (a notebook's kernel runs in ``notebooks/``, a command in the project folder),
else the imported package's own ``exercises.py``. In the instructor's tree and in a student's
editable copy all three are the same file. Everything else (the checks' baked reference, the
physics) comes from the imported package, which is the same release.
"""

from __future__ import annotations

import os
from pathlib import Path

#: Environment variable naming the student's exercises.py explicitly (a hub may set it).
EXERCISES_ENV_VAR = "WORKSHOP_EXERCISES"
#: The student's file, relative to a project folder.
EXERCISES_RELATIVE = Path("workshop_lib") / "exercises.py"
#: The folder that holds the imported package (a project folder, or site-packages).
PACKAGE_PARENT = Path(__file__).resolve().parents[2]


def project_dir(start: str | os.PathLike | None = None) -> Path | None:
    """The project folder ``start`` (default: the working folder) belongs to: ``start`` or its
    parent, whichever first holds ``workshop_lib/exercises.py``; None when neither does."""
    try:
        here = Path(start) if start is not None else Path.cwd()
    except OSError:                  # the working folder was removed
        return None
    for folder in (here, here.parent):
        if (folder / EXERCISES_RELATIVE).is_file():
            return folder.resolve()
    return None


def student_exercises_path() -> Path:
    """The student's ``exercises.py``: ``$WORKSHOP_EXERCISES``, else the working project
    folder's, else the imported package's (see the module docstring)."""
    explicit = os.environ.get(EXERCISES_ENV_VAR)
    if explicit:
        return Path(explicit).expanduser()
    folder = project_dir()
    return (folder or PACKAGE_PARENT) / EXERCISES_RELATIVE


# ---------------------------------------------------------------------------------------------
# The optional files: the OpenSim wrist model and the teams' Day-2 recordings.
# The workbook finds them where a user puts them, never in a folder of the developers'
# (../shared): an environment variable, else a documented folder of the project.

#: Environment variable naming the OpenSim wrist model file (.osim).
OSIM_MODEL_ENV_VAR = "WORKSHOP_OSIM_MODEL"
#: The wrist model, relative to a project folder (the workshop repository's MSK_modelling/).
OSIM_MODEL_RELATIVE = Path("MSK_modelling") / "Wrist_Model.osim"
#: Environment variable naming the folder of the teams' recordings (<team>/*.mat).
RECORDINGS_ENV_VAR = "WORKSHOP_RECORDINGS"
#: The teams' recordings, relative to a project folder (the workshop repository's Day-2 data).
RECORDINGS_RELATIVE = Path("Day2_recordings")


def _optional_place(env_var: str, relative: Path, want_dir: bool) -> tuple[Path | None, str]:
    explicit = os.environ.get(env_var)
    if explicit:
        path = Path(explicit).expanduser()
        exists = path.is_dir() if want_dir else path.is_file()
        if exists:
            return path, f"{path} (from ${env_var})"
        kind = "a folder" if want_dir else "a file"
        return None, f"${env_var} is {path}, which is not {kind}"
    folder = project_dir() or PACKAGE_PARENT
    path = folder / relative
    exists = path.is_dir() if want_dir else path.is_file()
    if exists:
        return path, str(path)
    return None, (f"not found: put it at {path}, or set ${env_var} to where it is (README, "
                  f"'Optional: OpenSim and the teams' recordings')")


def opensim_model_file() -> tuple[Path | None, str]:
    """The OpenSim wrist model: ``$WORKSHOP_OSIM_MODEL``, else
    ``<project>/MSK_modelling/Wrist_Model.osim``. Returns (path or None, one line saying where
    it was found or where to put it)."""
    return _optional_place(OSIM_MODEL_ENV_VAR, OSIM_MODEL_RELATIVE, want_dir=False)


def recordings_dir() -> tuple[Path | None, str]:
    """The teams' Day-2 recordings (``<team>/*.mat``): ``$WORKSHOP_RECORDINGS``, else
    ``<project>/Day2_recordings/``. Returns (folder or None, one line as
    :func:`opensim_model_file`)."""
    return _optional_place(RECORDINGS_ENV_VAR, RECORDINGS_RELATIVE, want_dir=True)


#: What a cell that needs OpenSim says where it cannot have it.
OPENSIM_NOT_INSTALLED = "opensim is not installed: pip install -r requirements-msk.txt"
OPENSIM_NOT_IN_BROWSER = ("OpenSim is not available in the browser (JupyterLite): run this "
                          "part in JupyterLab on your own computer")


def opensim_missing() -> str | None:
    """None when OpenSim's Python package imports here, else the one line saying why not (the
    JupyterLite site, where no OpenSim build exists, or no install). It is imported, not just
    looked up: an install that is there but cannot load is as missing as none."""
    import sys

    if sys.platform == "emscripten":
        return OPENSIM_NOT_IN_BROWSER
    try:
        import opensim  # noqa: F401
    except ImportError:
        return OPENSIM_NOT_INSTALLED
    return None


def missing(*, opensim: bool = False, model: bool = False,
            recordings: bool = False) -> str | None:
    """What a notebook cell needs and does not have, as one line; None when all is there.

    ``opensim``: the package; ``model``: the wrist model file (:func:`opensim_model_file`);
    ``recordings``: the teams' recordings (:func:`recordings_dir`). The first missing one is
    named, in that order (installing OpenSim comes before fetching its model).
    """
    if opensim and (reason := opensim_missing()) is not None:
        return reason
    if model:
        path, where = opensim_model_file()
        if path is None:
            return f"the OpenSim wrist model is missing: {where}"
    if recordings:
        path, where = recordings_dir()
        if path is None:
            return f"the teams' recordings are missing: {where}"
    return None
