"""`python -m workshop_lib run` as a user runs it: a real subprocess on the real dataset
(the demo subject when it is absent)."""

import subprocess
import sys

import numpy as np
import pytest

from workshop_lib.cli import CSV_COLUMNS, RUN_ARRAYS


def run_cli(*args, timeout=180):
    return subprocess.run([sys.executable, "-m", "workshop_lib", *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def npz_run(data_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "r.npz"
    completed = run_cli("run", "--data", str(data_dir), "--model", "solution",
                        "--out", str(out))
    return completed, out


def test_run_writes_every_array(npz_run, results):
    completed, out = npz_run
    assert completed.returncode == 0, completed.stderr
    with np.load(out) as saved:
        for name, (attribute, _) in RUN_ARRAYS.items():
            np.testing.assert_allclose(saved[name], getattr(results, attribute),
                                       rtol=1e-12, atol=1e-15, err_msg=name)
        assert saved["emg"].shape == (8240, 2) and saved["activation"].shape == (8240, 2)
        assert saved["muscle_force"].shape == (8240, 43)
        assert saved["stiffness_flexion_fd"].shape == (8239,)
        assert tuple(saved["muscles"]) == results.muscles
        np.testing.assert_allclose(saved["wrist_angle"], results.wrist_angle)


def test_run_prints_a_summary(npz_run, results):
    completed, out = npz_run
    text = completed.stdout
    assert "data:" in text and "8240 samples" in text
    assert f"flexion peak {results.torque_flexion.max():+.3f} N·m" in text
    assert f"wrote:   {out}" in text


def test_run_csv(data_dir, tmp_path, results):
    out = tmp_path / "r.csv"
    completed = run_cli("run", "--data", str(data_dir), "--out", str(out))
    assert completed.returncode == 0, completed.stderr
    header = out.read_text().splitlines()[0]
    assert header == ",".join(CSV_COLUMNS)
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert table.shape == (8240, len(CSV_COLUMNS))
    np.testing.assert_allclose(table[:, 1], results.torque_flexion, rtol=1e-9, atol=1e-9)
    assert np.isnan(table[-1, CSV_COLUMNS.index("stiffness_flexion_fd")])


def test_matlab_compatible_flag_changes_the_flexion_torque(data_dir, tmp_path, npz_run):
    out = tmp_path / "m.npz"
    completed = run_cli("run", "--data", str(data_dir), "--matlab-compatible",
                        "--out", str(out))
    assert completed.returncode == 0, completed.stderr
    assert "MATLAB-compatible" in completed.stdout
    with np.load(out) as matlab, np.load(npz_run[1]) as default:
        assert not np.allclose(matlab["torque_flexion"], default["torque_flexion"])
        np.testing.assert_allclose(matlab["l_norm"], default["l_norm"])


def test_student_stubs_give_the_friendly_line(data_dir, tmp_path):
    out = tmp_path / "s.npz"
    completed = run_cli("run", "--data", str(data_dir), "--model", "student",
                        "--out", str(out))
    assert completed.returncode == 2
    assert completed.stderr.strip() == (
        "error: not implemented yet: edit workshop_lib/exercises.py, function "
        "activation_increment (section 1.2)")
    assert not out.exists()


@pytest.mark.parametrize("out_name, phrase", [
    ("results.txt", "--out must end in .npz or .csv"),
    ("no/such/folder/r.npz", "does not exist"),
])
def test_bad_output_paths(data_dir, tmp_path, out_name, phrase):
    completed = run_cli("run", "--data", str(data_dir), "--out", str(tmp_path / out_name))
    assert completed.returncode == 2
    assert phrase in completed.stderr and "Traceback" not in completed.stderr


def test_unknown_model_is_one_line(data_dir, tmp_path):
    completed = run_cli("run", "--data", str(data_dir), "--model", "mine",
                        "--out", str(tmp_path / "r.npz"))
    assert completed.returncode == 2
    assert completed.stderr.strip().startswith("error: unknown model 'mine'")


def test_existing_output_survives_a_failed_run(data_dir, tmp_path):
    out = tmp_path / "r.npz"
    out.write_bytes(b"previous results")
    completed = run_cli("run", "--data", str(tmp_path / "missing"), "--out", str(out))
    assert completed.returncode == 2
    assert out.read_bytes() == b"previous results"


def test_help_explains_every_option():
    completed = run_cli("run", "--help")
    assert completed.returncode == 0
    for option in ("--data", "--model", "--matlab-compatible", "--out"):
        assert option in completed.stdout
    for name in RUN_ARRAYS:
        assert name in completed.stdout
