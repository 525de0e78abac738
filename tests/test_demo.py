"""The synthetic demo subject: physically consistent, deterministic, and loaded like real data."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from workshop_lib import cli, load_dataset, simulate
from workshop_lib.data import REQUIRED_FILES, demo
from workshop_lib.data.formats import EXTENSOR_MUSCLES, FLEXOR_MUSCLES, INTRINSIC_MUSCLES
from workshop_lib.data.kinematics import flexion_angle_from_cue
from workshop_lib.errors import DataError

REPO_ROOT = Path(__file__).resolve().parents[1]
#: Extensor-group muscles that flex the wrist a little (they pass palmar to the flexion axis).
THUMB_MUSCLES_PALMAR_TO_AXIS = ("APL", "EPB")


@pytest.fixture(scope="module")
def demo_results(demo_dataset, solution_functions):
    return simulate(demo_dataset, solution_functions)


def _env_without_data():
    env = dict(os.environ)
    env.pop("WORKSHOP_DATA", None)
    return env


# --- geometry ---------------------------------------------------------------------------------

def test_moment_arms_are_minus_the_derivative_of_lMT_on_a_grid():
    theta = np.linspace(-1.3, 1.3, 261)
    step = 1e-6
    derivative = (demo.muscle_tendon_lengths(theta + step)
                  - demo.muscle_tendon_lengths(theta - step)) / (2 * step)
    np.testing.assert_allclose(demo.flexion_moment_arms(theta), -derivative, atol=1e-9)


def test_virtual_work_holds_in_the_written_files(demo_dataset):
    """L = -dlMT/dθ on the files themselves, with θ reconstructed from the cue."""
    ds = demo_dataset
    theta = flexion_angle_from_cue(ds.labels, ds.n_samples)
    dtheta = theta[2:] - theta[:-2]
    moving = np.abs(dtheta) > 1e-3            # where the angle changes enough to differentiate
    assert moving.sum() > 1000
    dlMT_dtheta = (ds.lMT[2:] - ds.lMT[:-2])[moving] / dtheta[moving, None]
    np.testing.assert_allclose(ds.L_flex[1:-1][moving], -dlMT_dtheta, atol=2e-6)
    # Integrated along the whole trajectory, rest phases included.
    steps = np.diff(theta)[:, None] * (ds.L_flex[1:] + ds.L_flex[:-1]) / 2
    integral = np.vstack([np.zeros((1, 43)), np.cumsum(steps, axis=0)])
    np.testing.assert_allclose(ds.lMT - ds.lMT[0], -integral, atol=1e-7)


def test_moment_arm_signs_by_muscle_name(demo_dataset):
    ds = demo_dataset
    for name in FLEXOR_MUSCLES:
        assert np.all(ds.L_flex[:, ds.muscle_index(name)] > 0.002), name
    for name in EXTENSOR_MUSCLES:
        column = ds.L_flex[:, ds.muscle_index(name)]
        if name in THUMB_MUSCLES_PALMAR_TO_AXIS:
            assert np.all(column > 0), name
        else:
            assert np.all(column < 0), name
    for name in INTRINSIC_MUSCLES:
        i = ds.muscle_index(name)
        assert np.all(np.abs(ds.L_flex[:, i]) < 1e-15), name      # below the pipeline's floor
        assert np.all(np.abs(ds.L_dev[:, i]) < 1e-15), name
        assert np.ptp(ds.lMT[:, i]) == 0.0, name                   # they do not cross the wrist
    # Deviation signs as in the workshop's files: ulnar-side muscles +, radial-side -.
    for name, sign in (("FCU", 1), ("ECU", 1), ("ECRL", -1), ("APL", -1)):
        assert np.all(np.sign(ds.L_dev[:, ds.muscle_index(name)]) == sign), name


def test_muscle_properties_are_plausible(demo_dataset):
    ds = demo_dataset
    assert np.all((ds.F0M >= 1) & (ds.F0M <= 1000))             # N
    assert np.all((ds.l0M >= 0.02) & (ds.l0M <= 0.1))           # m
    assert np.all((ds.lsT > 0) & (ds.lsT <= 0.4))               # m
    assert np.all(np.abs(ds.L_flex) < 0.03) and np.all(np.abs(ds.L_dev) < 0.03)  # m


# --- the task ---------------------------------------------------------------------------------

def test_task_shape_and_trajectory(demo_dataset):
    ds = demo_dataset
    assert ds.n_samples == 8240 and ds.labels.shape == (208, 2)
    np.testing.assert_allclose(np.diff(ds.time), 1e-3, rtol=1e-9)
    assert np.all(ds.labels[:, 0] == 0)                            # deviation held at 0
    theta = flexion_angle_from_cue(ds.labels, ds.n_samples)
    np.testing.assert_array_equal(theta, demo.wrist_angle())      # reconstruction is exact
    assert theta.max() == pytest.approx(1.2, abs=0.01)
    assert theta.min() == pytest.approx(-1.2, abs=0.01)
    rest = (ds.time < 0.9) | (ds.time > 7.0)
    assert np.all(np.abs(theta[rest]) < 0.01)
    assert ds.time[np.argmax(theta)] < ds.time[np.argmin(theta)]   # flexion, then extension


def test_emg_follows_the_motion(demo_results):
    r = demo_results
    flexed, extended = r.wrist_angle > 1.1, r.wrist_angle < -1.1
    flexor, extensor = r.emg[:, 0], r.emg[:, 1]
    assert flexor[flexed].mean() > 3 * flexor[extended].mean()
    assert extensor[extended].mean() > 3 * extensor[flexed].mean()
    assert 0.05 < r.emg.max() < 1.0          # below the MVC, which is at full drive


def test_physical_ranges_like_the_real_subject(demo_results):
    r = demo_results
    assert 0.5 <= r.l_norm.min() and r.l_norm.max() <= 1.5
    flexion_peak, extension_peak = r.torque_flexion.max(), r.torque_flexion.min()
    assert 1.0 < flexion_peak < 10.0, flexion_peak                 # a few N·m
    assert -10.0 < extension_peak < -1.0, extension_peak
    assert r.wrist_angle[np.argmax(r.torque_flexion)] > 0.5        # flexion torque while flexed
    assert r.wrist_angle[np.argmin(r.torque_flexion)] < -0.5
    assert np.max(np.abs(r.torque_deviation)) < 5.0
    assert np.all(np.isfinite(r.stiffness_flexion_analytic))


# --- determinism and the cache ----------------------------------------------------------------

def test_generation_is_deterministic():
    # The files follow: write_demo_subject is write_input_data of these arrays, and the same
    # arrays give the same bytes (tests/test_matfiles.py).
    first, second = demo.demo_arrays(), demo.demo_arrays()
    assert first.keys() == second.keys()
    for name, value in first.items():
        np.testing.assert_array_equal(np.asarray(value), np.asarray(second[name]), err_msg=name)


def test_cache_is_reused_and_a_stale_one_regenerated(tmp_path):
    folder = demo.demo_data_dir(tmp_path)
    assert folder == tmp_path / f"v{demo.GENERATOR_VERSION}"
    assert sorted(p.name for p in folder.iterdir()) == sorted(REQUIRED_FILES + (demo.CACHE_STAMP,))
    stamp_time = (folder / demo.CACHE_STAMP).stat().st_mtime_ns
    assert demo.demo_data_dir(tmp_path) == folder
    assert (folder / demo.CACHE_STAMP).stat().st_mtime_ns == stamp_time      # not rewritten

    # A cache from another generator version is stale: files regenerated, old folder removed.
    (tmp_path / "v0").mkdir()
    (folder / demo.CACHE_STAMP).write_text("0\n")
    (folder / "lMT.mat").write_bytes(b"stale")
    demo.demo_data_dir(tmp_path)
    assert not (tmp_path / "v0").exists()
    assert (folder / demo.CACHE_STAMP).read_text().strip() == str(demo.GENERATOR_VERSION)
    load_dataset(folder)                                                     # readable again


# --- the fallback -----------------------------------------------------------------------------

def test_fallback_when_no_data_goes_through_the_same_loader(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("WORKSHOP_DATA", raising=False)
    (tmp_path / "Input_data").mkdir()
    monkeypatch.chdir(tmp_path)
    dataset = load_dataset()
    assert demo.DEMO_NOTE in dataset.notes
    assert dataset.source == str(demo.demo_data_dir())
    direct = load_dataset(demo.demo_data_dir())      # the loader's ordinary path argument
    assert direct.notes == ()
    for name in ("F0M", "l0M", "lsT", "time", "lMT", "L_flex", "L_dev", "emg_raw",
                 "mvc_flexion_raw", "mvc_extension_raw", "labels"):
        np.testing.assert_array_equal(getattr(dataset, name), getattr(direct, name))
    assert dataset.muscles == direct.muscles


@pytest.mark.slow
def test_fallback_says_so_once_per_process(tmp_path):
    (tmp_path / "Input_data").mkdir()
    script = ("from workshop_lib import load_dataset\n"
              "first, second = load_dataset(), load_dataset()\n"
              "print(first.notes[-1]); print(second.notes[-1])\n")
    completed = subprocess.run([sys.executable, "-c", script], cwd=tmp_path,
                               env=_env_without_data(), capture_output=True, text=True,
                               timeout=120)
    assert completed.returncode == 0, completed.stderr
    assert completed.stderr.count(demo.DEMO_NOTE) == 1, completed.stderr
    assert completed.stdout.splitlines() == [demo.DEMO_NOTE, demo.DEMO_NOTE]


def test_some_files_is_an_error_not_a_fallback(tmp_path, monkeypatch):
    monkeypatch.delenv("WORKSHOP_DATA", raising=False)
    folder = tmp_path / "Input_data"
    folder.mkdir()
    (folder / "time.mat").write_bytes((demo.demo_data_dir() / "time.mat").read_bytes())
    monkeypatch.chdir(tmp_path)
    with pytest.raises(DataError, match=r"Muscle_list\.mat: file not found"):
        load_dataset()


def test_an_explicit_empty_folder_is_an_error_not_a_fallback(tmp_path, monkeypatch):
    monkeypatch.setenv("WORKSHOP_DATA", str(tmp_path))
    with pytest.raises(DataError, match="file not found"):
        load_dataset()
    monkeypatch.delenv("WORKSHOP_DATA")
    with pytest.raises(DataError, match="file not found"):
        load_dataset(tmp_path)


@pytest.mark.slow
def test_run_on_a_machine_without_data_uses_the_demo(tmp_path):
    (tmp_path / "Input_data").mkdir()
    completed = subprocess.run(
        [sys.executable, "-m", "workshop_lib", "run", "--model", "solution", "--out", "x.npz"],
        cwd=tmp_path, env=_env_without_data(), capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr
    assert f"note:    {demo.DEMO_NOTE}" in completed.stdout
    with np.load(tmp_path / "x.npz") as results:
        assert results["torque_flexion"].shape == (8240,)


# --- demo-data command ------------------------------------------------------------------------

@pytest.fixture
def demo_data(monkeypatch, capsys):
    """``demo-data ARGS`` through the command line's own code (cli.main), in ``cwd``:
    (exit code, stderr)."""
    def run(*args, cwd):
        monkeypatch.chdir(cwd)
        code = cli.main(["demo-data", *args])
        return code, capsys.readouterr().err
    return run


def test_demo_data_command_writes_the_cached_files(tmp_path, demo_data):
    code, stderr = demo_data("--out", "demo", cwd=tmp_path)
    assert code == 0, stderr
    cached = demo.demo_data_dir()
    for name in REQUIRED_FILES:
        assert (tmp_path / "demo" / name).read_bytes() == (cached / name).read_bytes(), name
    assert load_dataset(tmp_path / "demo").n_samples == 8240


@pytest.mark.parametrize("setup, out, phrase", [
    ("files", "demo", "Muscle_list.mat: already exists"),
    ("none", "missing/demo", "parent folder missing does not exist"),
    ("file", "afile", "--out exists and is not a folder"),
])
def test_demo_data_command_errors_are_one_line(tmp_path, setup, out, phrase, demo_data):
    if setup == "files":
        demo.write_demo_subject(tmp_path / "demo")
    elif setup == "file":
        (tmp_path / "afile").write_text("x")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    code, stderr = demo_data("--out", out, cwd=tmp_path)
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and phrase in lines[0], lines
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_the_cache_lives_in_the_users_cache_folder_not_the_package(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    root = demo.cache_root()
    assert root == tmp_path / "wrist-torque-workbook" / "demo_subject"
    package = Path(demo.__file__).resolve().parents[1]
    assert package not in root.resolve().parents
