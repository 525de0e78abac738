"""The optional OpenSim install, model and teams' recordings, found where a user puts them
(``workshop_lib/data/places.py``: ``$WORKSHOP_OSIM_MODEL``, ``$WORKSHOP_RECORDINGS``, else
``MSK_modelling/`` and ``Day2_recordings/`` in the project), for the tests that need them.

Each marker skips with the one line ``places`` gives a user: where the file was looked for
and how to point the workbook at it.
"""

import importlib.util
from pathlib import Path

import pytest

from workshop_lib.data import places

#: The OpenSim wrist model, or None; and where it was found or where to put it.
MODEL, MODEL_REASON = places.opensim_model_file()
#: The teams' Day-2 recordings folder, or None; and the line saying so.
RECORDINGS, RECORDINGS_REASON = places.recordings_dir()

needs_opensim = pytest.mark.skipif(
    importlib.util.find_spec("opensim") is None,
    reason="opensim is not installed (pip install -r requirements-msk.txt)")
needs_model = pytest.mark.skipif(MODEL is None,
                                 reason=f"the OpenSim wrist model: {MODEL_REASON}")


def team_recording(team: str, name: str) -> tuple[Path | None, str]:
    """A team's recording ``<recordings>/<team>/<name>``, or None, and why it is absent."""
    if RECORDINGS is None:
        return None, f"the teams' recordings: {RECORDINGS_REASON}"
    path = RECORDINGS / team / name
    if path.is_file():
        return path, str(path)
    return None, f"no Day-2 team recording at {path}"
