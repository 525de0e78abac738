"""`python -m workshop_lib run` on the real dataset (the demo subject when it is absent): once
as a user runs it, a real subprocess (the smoke test every other test's fixture shares), and
its options and error cases through the command line's own code, ``cli.main(argv)``, in this
process."""

import re
import subprocess
import sys

import numpy as np
import pytest

from workshop_lib import cli
from workshop_lib.cli import CSV_COLUMNS, RUN_ARRAYS


@pytest.fixture(scope="module")
def npz_run(data_dir, tmp_path_factory):
    """The command in its own process, as a user types it."""
    out = tmp_path_factory.mktemp("run") / "r.npz"
    completed = subprocess.run([sys.executable, "-m", "workshop_lib", "run", "--data",
                                str(data_dir), "--model", "solution", "--out", str(out)],
                               capture_output=True, text=True, timeout=180)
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


def test_run_csv(data_dir, tmp_path, results, run_cli):
    out = tmp_path / "r.csv"
    completed = run_cli("run", "--data", str(data_dir), "--out", str(out))
    assert completed.returncode == 0, completed.stderr
    header = out.read_text().splitlines()[0]
    assert header == ",".join(CSV_COLUMNS)
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert table.shape == (8240, len(CSV_COLUMNS))
    np.testing.assert_allclose(table[:, 1], results.torque_flexion, rtol=1e-9, atol=1e-9)
    assert np.isnan(table[-1, CSV_COLUMNS.index("stiffness_flexion_fd")])


def test_matlab_compatible_flag_changes_the_flexion_torque(data_dir, tmp_path, npz_run,
                                                           run_cli):
    out = tmp_path / "m.npz"
    completed = run_cli("run", "--data", str(data_dir), "--matlab-compatible",
                        "--out", str(out))
    assert completed.returncode == 0, completed.stderr
    assert "MATLAB-compatible" in completed.stdout
    with np.load(out) as matlab, np.load(npz_run[1]) as default:
        assert not np.allclose(matlab["torque_flexion"], default["torque_flexion"])
        np.testing.assert_allclose(matlab["l_norm"], default["l_norm"])


def test_student_stubs_give_the_friendly_line(data_dir, tmp_path, run_cli):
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
def test_bad_output_paths(data_dir, tmp_path, out_name, phrase, run_cli):
    completed = run_cli("run", "--data", str(data_dir), "--out", str(tmp_path / out_name))
    assert completed.returncode == 2
    assert phrase in completed.stderr and "Traceback" not in completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1


def test_unknown_model_is_one_line(data_dir, tmp_path, run_cli):
    completed = run_cli("run", "--data", str(data_dir), "--model", "mine",
                        "--out", str(tmp_path / "r.npz"))
    assert completed.returncode == 2
    assert completed.stderr.strip().startswith("error: unknown model 'mine'")
    assert len(completed.stderr.strip().splitlines()) == 1


def test_existing_output_survives_a_failed_run(data_dir, tmp_path, run_cli):
    out = tmp_path / "r.npz"
    out.write_bytes(b"previous results")
    completed = run_cli("run", "--data", str(tmp_path / "missing"), "--out", str(out))
    assert completed.returncode == 2
    assert out.read_bytes() == b"previous results"


#: A shape as the help writes it: (N,), (N, 2), (N-1,), (N, 43).
HELP_SHAPE = re.compile(r"\((N(?:-1)?),(?: (\d+))?\)")


def test_help_explains_every_option(npz_run, capsys):
    """Every option of the usage line has a sentence; every array that `run` really writes
    (the smoke test's .npz) has a line in the help, with the shape it really has."""
    with pytest.raises(SystemExit) as exited:
        cli.main(["run", "--help"])
    assert exited.value.code == 0
    text = capsys.readouterr().out
    usage = text[:text.index("\n\n")]
    options = set(re.findall(r"(--[a-z][\w-]*)", usage))
    assert {"--data", "--model", "--matlab-compatible", "--out", "--no-cache"} <= options
    for option in options:
        described = re.search(rf"^  {option}(?: [A-Z.]+)? +(\S.+)$", text, re.M)
        assert described and len(described.group(1).split()) >= 3, option
    arrays = text[text.index("arrays in the .npz file:"):]
    with np.load(npz_run[1]) as saved:
        n = saved["time"].shape[0]
        for name in saved.files:
            line = re.search(rf"^  {name} +(\S.+)$", arrays, re.M)
            assert line, f"{name} is written but the help does not explain it"
            shape = HELP_SHAPE.search(line.group(1))
            if name == "muscles":
                assert f"the {saved[name].size} muscle names" in line.group(1)
                continue
            assert shape, line.group(0)
            rows = n - 1 if shape.group(1) == "N-1" else n
            said = (rows,) if shape.group(2) is None else (rows, int(shape.group(2)))
            assert saved[name].shape == said, (name, saved[name].shape, line.group(0))
