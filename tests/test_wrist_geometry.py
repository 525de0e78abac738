"""The wrist model's geometry shipped with the workbook (issue 32): numpy alone evaluates it,
the package and the model's licence notice ship it, and every notebook's setup() poses the
subject by the recording's convention with it on a fresh copy of the workshop's files; its
accuracy against OpenSim itself at poses the fit never saw (slow, needs OpenSim)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tomllib

from workshop_lib.data.wrist_geometry import (
    CITATION,
    GEOMETRY_FILE,
    LICENSE_FILE,
    PATHS,
    wrist_geometry,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
#: What the workbook promises (README, "The wrist model's geometry without OpenSim").
LMT_TOLERANCE_M = 2e-5
MOMENT_ARM_TOLERANCE_M = 5e-5
TORQUE_STIFFNESS_TOLERANCE = 0.005        # of max |T| and max |K| of the OpenSim-posed subject
UNSEEN_POSES = 600                        # per path, drawn fresh at every run


def test_numpy_alone_evaluates_it_in_a_python_without_scipy():
    """As Pyodide would: scipy made unimportable, the file read and a pose evaluated."""
    code = ("import sys; sys.modules['scipy'] = None\n"
            "from workshop_lib.data.wrist_geometry import wrist_geometry\n"
            "g = wrist_geometry()\n"
            "v = g.evaluate([0.3, 0.0, -1.2], [0.0, 0.1, 0.0])\n"
            "print(v.shape, 'scipy' in sys.modules and sys.modules['scipy'] is not None)")
    ran = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO_ROOT, timeout=120)
    assert ran.returncode == 0, ran.stderr
    assert ran.stdout.split() == ["(3,", "3,", "43)", "False"]


def test_the_package_data_and_the_models_notice_ship_with_it():
    """pyproject.toml's package-data names both files; the notice is the model file's own
    (its BSD-3-Clause terms and the citation it asks for), in the file and beside it."""
    package_data = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["tool"][
        "setuptools"]["package-data"]["workshop_lib.data"]
    assert {GEOMETRY_FILE.name, LICENSE_FILE.name} <= set(package_data)
    notice = wrist_geometry().notice
    assert "ARMS hand and wrist model" in notice and "BSD 3-Clause" in notice
    assert "10.1101/2021.12.28.474357" in notice
    assert notice in LICENSE_FILE.read_text()
    assert "doi:10.1101/2021.12.28.474357" in CITATION
    ignored = subprocess.run(["git", "check-ignore", "-q", str(GEOMETRY_FILE)], cwd=REPO_ROOT)
    assert ignored.returncode == 1, f"{GEOMETRY_FILE} is ignored by git"


def test_poses_off_its_paths_or_range_are_refused_in_one_line():
    from workshop_lib.errors import DataError

    geometry = wrist_geometry()
    with pytest.raises(DataError, match=r"^pose 1 has flexion \+0.2000 and deviation "):
        geometry.evaluate([0.0, 0.2], [0.0, 0.05])
    with pytest.raises(DataError, match=r"^flexion angle \+1.5000 rad is outside"):
        geometry.evaluate([1.5], [0.0])


def test_a_fresh_copy_of_the_workshop_files_is_posed_as_recorded_in_setup(
        real_data_dir, tmp_path, monkeypatch):
    """No OpenSim-posed copy anywhere: setup() still poses the subject by the recording's
    convention from its own Raw_EMG.mat cue, says so, and its flexion-phase moment arms are
    those of the cue's own sign (extension where Labels column 2 > 0)."""
    from workshop_lib.data import REQUIRED_FILES
    from workshop_lib.data.posing import load_posed_dataset
    from workshop_lib.data.reading import load_dataset

    monkeypatch.delenv("WORKSHOP_POSED_DATA", raising=False)
    folder = tmp_path / "Input_data"
    folder.mkdir()
    for name in REQUIRED_FILES:
        shutil.copy(Path(real_data_dir) / name, folder / name)
    as_found = load_dataset(folder)
    dataset, line = load_posed_dataset(folder)
    assert dataset.angle_convention == "recording" and dataset.source == str(folder)
    assert line.startswith("posed by the recording's convention")
    assert "shipped with the workbook" in line and "McFarland" in line
    # The workshop's own files are the mirror image: its lMT at +cue is the posed one at -cue.
    lmt = dataset.lMT[:, dataset.muscle_index("FCR")]
    assert np.corrcoef(lmt, as_found.lMT[:, as_found.muscle_index("FCR")])[0, 1] < -0.9
    # Every notebook's own setup cell, in an interpreter where OpenSim cannot be imported.
    import nbformat

    cells = {path.name: next(cell.source for cell in nbformat.read(path, as_version=4).cells
                             if cell.cell_type == "code" and "setup()" in cell.source)
             for path in sorted((REPO_ROOT / "notebooks").glob("*.ipynb"))}
    code = ("import sys; sys.modules['opensim'] = None\n"
            "import matplotlib; matplotlib.use('Agg')\n"
            f"for name, source in {cells!r}.items():\n"
            "    print('notebook', name)\n"
            "    exec(source, {})\n")
    env = {**os.environ, "WORKSHOP_DATA": str(folder), "WORKSHOP_MODEL": "solution",
           "WORKSHOP_CACHE": "0"}
    env.pop("WORKSHOP_POSED_DATA", None)
    ran = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, cwd=REPO_ROOT / "notebooks", timeout=600)
    assert ran.returncode == 0, ran.stderr
    lines = [line for line in ran.stdout.splitlines() if line.startswith("data: ")]
    assert len(lines) == len(cells) >= 9, ran.stdout
    assert all("posed by the recording's convention" in line for line in lines), lines


# --- against OpenSim itself ------------------------------------------------------------------

def _opensim_model():
    from workshop_lib.data.places import opensim_model_file
    from workshop_lib.osim.geometry import WristModel, opensim_installed

    if not opensim_installed():
        pytest.skip("OpenSim is not installed (pip install -r requirements-msk.txt)")
    path, reason = opensim_model_file()
    if path is None:
        pytest.skip(f"no OpenSim wrist model: {reason}")
    return WristModel(path)


@pytest.mark.slow
def test_within_the_promised_error_of_opensim_at_poses_the_fit_never_saw():
    """UNSEEN_POSES fresh random poses per path over the model's whole range (flexion at
    deviation 0, deviation at flexion 0), against OpenSim's own values."""
    from workshop_lib.osim.surrogate_fit import largest_errors

    model = _opensim_model()
    geometry = wrist_geometry()
    rng = np.random.default_rng()
    for path in PATHS:
        errors = largest_errors(model, geometry, path,
                                rng.uniform(*geometry.ranges[path], UNSEEN_POSES))
        assert errors["lMT"] < LMT_TOLERANCE_M, (path, errors)
        assert max(errors["L_flex"], errors["L_dev"]) < MOMENT_ARM_TOLERANCE_M, (path, errors)


@pytest.mark.slow
def test_the_workshop_subjects_torques_and_stiffness_match_the_opensim_posed_ones(
        real_data_dir, tmp_path):
    """msk with OpenSim against setup()'s posing with the shipped geometry: torques about
    both axes and the default stiffness estimates within 0.5 % of their largest magnitude."""
    from workshop_lib.osim.surrogate_fit import subject_differences

    differences = subject_differences(_opensim_model(), Path(real_data_dir), tmp_path / "posed")
    assert max(differences.values()) <= TORQUE_STIFFNESS_TOLERANCE, differences
