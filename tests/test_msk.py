"""The msk step: a recording and the OpenSim wrist model -> an Input_data folder.

Needs ``opensim`` (requirements-msk.txt) and the OpenSim wrist model where a user puts it
(tests/optional_files.py); the checks against the workshop's files need its Input_data, the
end-to-end run a Day-2 team recording. Each test says why it skips.

Tolerances reached (measured with OpenSim 4.6 against the workshop's files, made with an
earlier OpenSim from MATLAB): lMT within 3e-6 m, L_flex within 4e-5 m, L_dev within 3e-4 m
(the largest gaps are at wrapping-surface transitions); the checked grid reproduces
per-sample OpenSim 4.6 within 2e-9 m (twice its 1e-9 m tolerance).
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io
from optional_files import MODEL as FOUND_MODEL
from optional_files import (
    MODEL_REASON,
    RECORDINGS_REASON,
    needs_model,
    needs_opensim,
    team_recording,
)
from optional_files import RECORDINGS as FOUND_RECORDINGS

# Not imported from conftest: notebooks/conftest.py shares that module name in one session.
REPO_ROOT = Path(__file__).resolve().parents[1]
# Where a user puts them (tests/optional_files.py, through workshop_lib.data.places:
# $WORKSHOP_OSIM_MODEL, $WORKSHOP_RECORDINGS, else the project's own folders); the dataset as
# the root conftest found and exported it. A test that needs a missing one skips, saying the
# line places gives a user; the paths below are used only by tests that run.
MODEL = FOUND_MODEL or Path("MSK_modelling/Wrist_Model.osim")
MOTION = MODEL.parent / "wrist_motion.csv"
INPUT_DATA = Path(os.environ.get("WORKSHOP_DATA") or REPO_ROOT / "Input_data")
_TEAM, TEAM_REASON = team_recording("t4", "FlexExt_rec1.mat")
_DEVIATION, DEVIATION_REASON = team_recording("t4", "RadUl_rec1.mat")
TEAM_RECORDING = _TEAM or Path("Day2_recordings/t4/FlexExt_rec1.mat")
DEVIATION_RECORDING = _DEVIATION or Path("Day2_recordings/t4/RadUl_rec1.mat")
FLEXION_RECORDINGS = sorted(FOUND_RECORDINGS.glob("*/FlexExt_*.mat")) if FOUND_RECORDINGS else []

#: Rebuilt vs the workshop's files (m): see the module docstring.
LMT_TOLERANCE_M = 5e-6
L_FLEX_TOLERANCE_M = 5e-5
L_DEV_TOLERANCE_M = 5e-4
#: Checked grid vs per-sample OpenSim (m).
GRID_TOLERANCE_M = 2e-9

needs_workshop_data = pytest.mark.skipif(
    not (INPUT_DATA / "Raw_EMG.mat").is_file() or not MOTION.is_file(),
    reason=(f"the workshop's Input_data ({INPUT_DATA}) or wrist_motion.csv ({MOTION}) is absent"
            if FOUND_MODEL else f"wrist_motion.csv sits beside the model: {MODEL_REASON}"))
needs_team = pytest.mark.skipif(_TEAM is None, reason=TEAM_REASON)


def cli(*args, cwd=None, env=None):
    return subprocess.run([sys.executable, "-m", "workshop_lib", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=600)


@pytest.fixture(scope="module")
def wrist_model():
    from workshop_lib.osim import msk

    return msk.WristModel(MODEL)


@pytest.fixture(scope="module")
def workshop_geometry(wrist_model):
    from workshop_lib.osim import msk

    recording = msk.read_recording(INPUT_DATA / "Raw_EMG.mat")
    # The workshop's flip: what its Day-3 files were posed by.
    flexion, deviation = msk.wrist_angles(recording, angle="workshop")
    return flexion, deviation, msk.trajectory_geometry(wrist_model, flexion, deviation)


# --- angles (no OpenSim needed) ---------------------------------------------------------------

@needs_workshop_data
def test_angles_from_raw_emg_match_wrist_motion_csv():
    from workshop_lib.osim import msk

    recording = msk.read_recording(INPUT_DATA / "Raw_EMG.mat")
    assert recording.task == "flexion"
    flexion, deviation = msk.wrist_angles(recording, angle="workshop")
    motion = np.loadtxt(MOTION, delimiter=",", skiprows=1)
    assert flexion.shape == (motion.shape[0],)
    # wrist_motion.csv holds 10 decimals; MATLAB's resample vs resample_poly: ~5e-10 rad.
    np.testing.assert_allclose(flexion, motion[:, 2], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(deviation, motion[:, 1])
    # By default the recording's convention: + Labels column 2 is extension, so the mirror.
    default_flexion, _ = msk.wrist_angles(recording)
    np.testing.assert_array_equal(default_flexion, -flexion)


@pytest.mark.skipif(_DEVIATION is None, reason=DEVIATION_REASON)
def test_deviation_trial_angles_follow_column_1_scaled_to_0_17_rad():
    from workshop_lib.data import kinematics
    from workshop_lib.osim import msk

    recording = msk.read_recording(DEVIATION_RECORDING)
    assert recording.task == "deviation"
    flexion, deviation = msk.wrist_angles(recording)
    assert np.all(flexion == 0)
    cue = kinematics.resample_cue(recording.labels[:, 0], deviation.shape[0])
    # + column 1 is radial (the recording's convention), the model's + deviation ulnar.
    np.testing.assert_allclose(deviation, -cue / np.abs(recording.labels[:, 0]).max() * 0.17,
                               atol=1e-12)
    # both directions are visited
    assert deviation.max() > 0.16 and deviation.min() < -0.16


# --- OpenSim against the workshop's files -----------------------------------------------------

@pytest.mark.slow
@needs_opensim
@needs_model
@needs_workshop_data
def test_rebuilt_geometry_matches_the_workshops_files(workshop_geometry, wrist_model):
    _, _, geometry = workshop_geometry
    for attribute, file_name, variable, tolerance in (
            ("lMT", "lMT.mat", "LMT_lengths", LMT_TOLERANCE_M),
            ("L_flex", "L_flex.mat", "L_flex", L_FLEX_TOLERANCE_M),
            ("L_dev", "L_dev.mat", "L_dev", L_DEV_TOLERANCE_M)):
        expected = scipy.io.loadmat(INPUT_DATA / file_name)[variable]
        got = getattr(geometry, attribute)
        assert got.shape == expected.shape
        error = np.abs(got - expected).max()
        assert error < tolerance, f"{attribute}: max error {error:.2e} m > {tolerance:g} m"
    properties = scipy.io.loadmat(INPUT_DATA / "Muscle_properties.mat")["Muscle_properties"]
    np.testing.assert_allclose(np.vstack(wrist_model.properties), properties, rtol=1e-12)


def _opensim_per_sample(model, flexion, deviation):
    """lMT, L_flex, L_dev at one pose straight from OpenSim: getLength and computeMomentArm
    (not the shared moment-arm solve that the grid uses)."""
    model.set_pose(flexion, deviation)
    state, muscles = model._state, model._muscles
    return np.array([[m.getLength(state) for m in muscles],
                     [m.computeMomentArm(state, model._flexion) for m in muscles],
                     [m.computeMomentArm(state, model._deviation) for m in muscles]])


@pytest.mark.slow
@needs_opensim
@needs_model
@needs_workshop_data
def test_checked_grid_matches_per_sample_opensim(workshop_geometry, wrist_model):
    flexion, deviation, geometry = workshop_geometry
    assert geometry.method == "grid" and geometry.error_estimate_m <= 1e-9
    # Samples spread over the whole trial, and the two extreme angles.
    samples = np.unique(np.r_[np.linspace(0, flexion.shape[0] - 1, 120).astype(int),
                              np.argmax(flexion), np.argmin(flexion)])
    direct = np.array([_opensim_per_sample(wrist_model, flexion[i], deviation[i])
                       for i in samples])
    for k, attribute in enumerate(("lMT", "L_flex", "L_dev")):
        error = np.abs(getattr(geometry, attribute)[samples] - direct[:, k]).max()
        assert error <= GRID_TOLERANCE_M, f"{attribute}: grid vs OpenSim {error:.2e} m"


# --- a team recording end to end, through the real CLI ----------------------------------------

@pytest.mark.slow
@needs_opensim
@needs_model
@needs_team
def test_team_recording_through_msk_then_run(tmp_path):
    from workshop_lib import load_dataset
    from workshop_lib.model.emg import representative_emg

    out = tmp_path / "t4_FlexExt_rec1"
    built = cli("msk", TEAM_RECORDING, "--model", MODEL, "--out", out, "--no-progress")
    assert built.returncode == 0, built.stderr
    assert "own peak envelope" in built.stdout and "flexion trial" in built.stdout

    dataset = load_dataset(out)
    assert dataset.n_samples == 8280 and dataset.muscles[0] == "1stDI_MC1"
    # own-peak normalisation: each group's envelope peaks at exactly 1
    np.testing.assert_allclose(representative_emg(dataset).max(axis=0), 1.0, rtol=1e-12)

    ran = cli("run", "--data", out, "--out", tmp_path / "results.npz")
    assert ran.returncode == 0, ran.stderr
    results = np.load(tmp_path / "results.npz")
    torque = results["torque_flexion"]
    assert torque.shape == (8280,) and np.all(np.isfinite(torque))
    assert torque.max() > 1.0 and torque.min() < -1.0     # flexes and extends, N·m
    # The recording's convention: the cue's maximum (extension) is -1.2 rad of flexion.
    np.testing.assert_allclose(results["wrist_angle"].min(), -1.2, atol=0.01)


@pytest.mark.slow
@needs_opensim
@needs_model
@needs_workshop_data
def test_mvc_folder_is_used_and_named(tmp_path, wrist_model):
    from workshop_lib import load_dataset
    from workshop_lib.osim import msk

    # The geometry is not under test here: a loose tolerance keeps to the (cached) grid nodes.
    report = msk.build_input_data(INPUT_DATA / "Raw_EMG.mat", MODEL, tmp_path / "out",
                                  mvc_dir=INPUT_DATA, model=wrist_model, tolerance_m=1.0)
    assert str(INPUT_DATA) in report.normalisation
    rebuilt, workshop = load_dataset(tmp_path / "out"), load_dataset(INPUT_DATA)
    np.testing.assert_array_equal(rebuilt.mvc_flexion_raw, workshop.mvc_flexion_raw)
    np.testing.assert_array_equal(rebuilt.mvc_extension_raw, workshop.mvc_extension_raw)
    np.testing.assert_array_equal(rebuilt.time, workshop.time)
    assert msk.read_provenance(tmp_path / "out")["normalisation"] == report.normalisation


# --- clean errors -----------------------------------------------------------------------------

def _write_recording_without_labels(path):
    with h5py.File(path, "w") as handle:
        handle.create_group("RecInfo").create_dataset("EMGraw", data=np.ones((12, 500)))


@needs_team
@pytest.mark.parametrize("case", ["missing model", "no cues", "zero cue column",
                                  "all-zero cues"])
def test_bad_input_gives_one_line_and_no_output(tmp_path, case, capsys):
    from workshop_lib.cli import main
    from workshop_lib.data.writing import write_recording

    recording, extra = TEAM_RECORDING, []
    model = MODEL
    if case == "missing model":
        model, expected = tmp_path / "nowhere.osim", "model file not found"
    elif case == "no cues":
        recording = tmp_path / "no_cues.mat"
        _write_recording_without_labels(recording)
        expected = "'RecInfo.Labels' not found"
    elif case == "zero cue column":
        extra, expected = ["--task", "deviation"], "column 1 (deviation cue) is all zero"
    else:
        recording = tmp_path / "zero.mat"
        write_recording(recording, np.ones((500, 12)), np.zeros((208, 2)))
        expected = "all zero in both columns"
    out = tmp_path / "out"
    # In this process, as the command line calls it (the end-to-end test above runs the
    # real command).
    code = main(["msk", str(recording), "--model", str(model), "--out", str(out),
                 "--no-progress", *extra])
    stderr = capsys.readouterr().err
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and "Traceback" not in stderr
    assert not out.exists()


@pytest.mark.slow
@needs_team
@needs_model
def test_without_opensim_the_library_imports_and_msk_says_what_to_install(tmp_path):
    # A real interpreter in which 'import opensim' fails, as on a machine without it.
    code = ("import sys; sys.modules['opensim'] = None\n"
            "import workshop_lib, workshop_lib.osim.msk\n"
            "from workshop_lib.cli import main\n"
            f"sys.exit(main(['msk', {str(TEAM_RECORDING)!r}, '--model', {str(MODEL)!r}, "
            f"'--out', {str(tmp_path / 'out')!r}]))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120, env={**os.environ, "PYTHONPATH": str(REPO_ROOT)})
    assert result.returncode == 2
    assert "pip install -r requirements-msk.txt" in result.stderr
    assert not (tmp_path / "out").exists()


@needs_team
def test_without_opensim_msk_builds_with_the_shipped_geometry_and_says_so(tmp_path):
    """Issue 32: no OpenSim and no --model: msk poses the recording with the wrist model's
    geometry shipped with the workbook, its geometry: line says so, and the folder loads."""
    code = ("import sys; sys.modules['opensim'] = None\n"
            "from workshop_lib.cli import main\n"
            f"sys.exit(main(['msk', {str(TEAM_RECORDING)!r}, "
            f"'--out', {str(tmp_path / 'out')!r}, '--no-progress']))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=300, env={**os.environ, "PYTHONPATH": str(REPO_ROOT)})
    assert result.returncode == 0, result.stderr
    line = next(x for x in result.stdout.splitlines() if x.startswith("geometry:"))
    assert "shipped with the workbook" in line and "OpenSim is not installed" in line
    from workshop_lib import load_dataset

    dataset = load_dataset(tmp_path / "out", cache=False)
    assert dataset.angle_convention == "recording"
    assert np.isfinite(dataset.lMT).all() and dataset.lMT.shape == (dataset.n_samples, 43)


@needs_team
def test_the_workshop_repositorys_layout_takes_the_recordings_and_skips_the_rest(tmp_path):
    """Issue 32: SSNR2023_WS5_Day2/Data holds other .mat files per team (CoefReg.mat, no
    RecInfo): the recordings are taken, the rest named in one line, never read."""
    import scipy.io

    from workshop_lib.osim import msk

    team = tmp_path / "Data" / "T1"
    team.mkdir(parents=True)
    shutil.copy(TEAM_RECORDING, team / TEAM_RECORDING.name)
    scipy.io.savemat(team / "CoefReg.mat", {"Coef": np.eye(3)})
    assert msk.team_recordings(tmp_path / "Data") == {"T1": [team / TEAM_RECORDING.name]}
    line = msk.skipped_files_line(tmp_path / "Data")
    assert line == ("skipped 1 file that is not a recording (FlexExt_rec*.mat or "
                    "RadUl_rec*.mat): T1/CoefReg.mat")
    (team / "CoefReg.mat").unlink()
    assert msk.skipped_files_line(tmp_path / "Data") is None


# --- the recording's convention by default (issue 22) ------------------------------------------

def _flexion_recordings():
    recordings = list(FLEXION_RECORDINGS)
    if (INPUT_DATA / "Raw_EMG.mat").is_file():
        recordings.append(INPUT_DATA / "Raw_EMG.mat")        # the workshop subject's Day-2 one
    return recordings


@pytest.mark.slow
@needs_opensim
@needs_model
@pytest.mark.skipif(not FLEXION_RECORDINGS, reason=f"no FlexExt recording: {RECORDINGS_REASON}")
def test_every_flexext_recording_built_with_the_defaults_flexes_where_the_flexors_work(
        tmp_path, wrist_model):
    """msk with its defaults: the flexion angle rises where the flexor envelope exceeds the
    extensor's, in every team's FlexExt recording and the workshop subject's."""
    from workshop_lib import load_dataset
    from workshop_lib.model.chain import dataset_geometry
    from workshop_lib.model.cue_check import convention_check
    from workshop_lib.osim import msk

    correlations = {}
    for number, recording in enumerate(_flexion_recordings()):
        out = tmp_path / f"built{number}"
        msk.build_input_data(recording, MODEL, out, model=wrist_model)
        dataset = load_dataset(out)
        assert dataset.angle_convention == "recording"
        assert msk.read_provenance(out)["angle_convention"] == "recording"
        geometry = dataset_geometry(dataset)
        theta, emg = geometry["wrist_angle"], geometry["emg"]
        correlations[recording] = np.corrcoef(theta, emg[:, 0] - emg[:, 1])[0, 1]
        assert convention_check(dataset).agrees
        # The geometry follows the pose: the flexors are short where theta says flexion.
        fcr = dataset.muscle_index("FCR")
        assert dataset.lMT[theta > 1.0, fcr].mean() < dataset.lMT[theta < -1.0, fcr].mean()
    assert all(value > 0.7 for value in correlations.values()), correlations


@pytest.mark.slow
@needs_opensim
@needs_model
@needs_workshop_data
def test_the_workshops_flip_reproduces_its_files_and_the_emg_check_says_it_disagrees(
        tmp_path):
    out = tmp_path / "workshop_flip"
    built = cli("msk", INPUT_DATA / "Raw_EMG.mat", "--model", MODEL, "--mvc", INPUT_DATA,
                "--out", out, "--angle", "workshop", "--no-progress")
    assert built.returncode == 0, built.stderr
    assert "(workshop convention: from the cue, not measured)" in built.stdout
    warning = [line for line in built.stderr.splitlines() if line.startswith("warning:")]
    assert len(warning) == 1 and "the workshop convention disagrees with the EMG" in warning[0]
    assert "corr(theta, e_flex - e_ext) = -0.90" in warning[0]
    expected = scipy.io.loadmat(INPUT_DATA / "lMT.mat")["LMT_lengths"]
    from workshop_lib import load_dataset

    assert np.abs(load_dataset(out).lMT - expected).max() < LMT_TOLERANCE_M


@pytest.mark.slow
@needs_opensim
@needs_model
@needs_workshop_data
def test_the_readme_command_builds_the_posed_subject_and_setup_uses_it(tmp_path):
    """A read-only workshop folder: build into a folder of one's own, name it, and the
    notebooks' setup takes it, saying so; a posed dataset of another recording is refused."""
    out = tmp_path / "posed"
    built = cli("msk", INPUT_DATA / "Raw_EMG.mat", "--mvc", INPUT_DATA, "--out", out,
                "--no-progress")                     # --model from $WORKSHOP_OSIM_MODEL
    assert built.returncode == 0, built.stderr
    assert "emg check: the recording convention agrees with the EMG" in built.stdout
    code = ("from workshop_lib.teaching.notebook import setup\n"
            "dataset, _ = setup()\nprint('source', dataset.source, dataset.angle_convention)")
    env = {**os.environ, "WORKSHOP_DATA": str(INPUT_DATA), "WORKSHOP_POSED_DATA": str(out),
           "WORKSHOP_MODEL": "solution", "PYTHONPATH": str(REPO_ROOT)}
    ran = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=300)
    assert ran.returncode == 0, ran.stderr
    data_line = ran.stdout.splitlines()[0]
    assert "the workshop subject posed by the recording's convention" in data_line
    assert f"source {out} recording" in ran.stdout
    # Built from another recording: not taken for the workshop subject's.
    other = tmp_path / "other"
    team = cli("msk", TEAM_RECORDING, "--out", other, "--no-progress")
    assert team.returncode == 0, team.stderr
    ran = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**env, "WORKSHOP_POSED_DATA": str(other)}, timeout=300)
    assert ran.returncode == 0, ran.stderr
    assert "built from another recording" in ran.stdout.splitlines()[0]
    assert f"source {INPUT_DATA} recording" in ran.stdout      # posed by the shipped geometry
