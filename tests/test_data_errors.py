"""Every bad input gives a one-line DataError naming the file, the variable and what was
expected, through load_dataset and through the CLI (exit code 2, no traceback, no output).

Each case copies the dataset (the real one when it is at hand, else the demo subject, which
is written in the same formats) into a temporary folder and breaks one thing.
"""

import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest
import scipy.io

from workshop_lib import DataError, cli, load_dataset
from workshop_lib.data import REQUIRED_FILES
from workshop_lib.data.formats import ALL_MUSCLES


@pytest.fixture
def data_copy(data_dir, tmp_path):
    folder = tmp_path / "Input_data"
    folder.mkdir()
    for name in REQUIRED_FILES:
        shutil.copy(data_dir / name, folder / name)
    return folder


def save_v5(path, variable, value):
    scipy.io.savemat(str(path), {variable: value})


def muscle_cell(names):
    cell = np.empty((1, len(names)), dtype=object)
    cell[0, :] = list(names)
    return cell


def replace_emg(path, new_emg):
    """Rewrite RecInfo/EMGraw of a v7.3 recording (HDF5 stores it transposed)."""
    with h5py.File(path, "r+") as handle:
        del handle["RecInfo/EMGraw"]
        handle["RecInfo"].create_dataset("EMGraw", data=np.asarray(new_emg).T)


def load_v5(path, variable):
    return scipy.io.loadmat(str(path))[variable]


# Each case: (id, function that breaks the copy, file name and variable the message must name,
# a phrase that says what was wrong)
def _missing_file(folder):
    (folder / "lMT.mat").unlink()


def _not_a_mat_file(folder):
    (folder / "L_flex.mat").write_text("these are not the moment arms you are looking for\n")


def _truncated_v5(folder):
    data = (folder / "L_dev.mat").read_bytes()
    (folder / "L_dev.mat").write_bytes(data[:5000])


def _truncated_v73(folder):
    data = (folder / "Raw_EMG.mat").read_bytes()
    (folder / "Raw_EMG.mat").write_bytes(data[:3000])


def _missing_variable(folder):
    save_v5(folder / "lMT.mat", "lengths", load_v5(folder / "lMT.mat", "LMT_lengths"))


def _wrong_columns(folder):
    save_v5(folder / "lMT.mat", "LMT_lengths", load_v5(folder / "lMT.mat", "LMT_lengths")[:, :42])


def _wrong_properties(folder):
    value = load_v5(folder / "Muscle_properties.mat", "Muscle_properties")
    save_v5(folder / "Muscle_properties.mat", "Muscle_properties", value[:2])


def _time_length_mismatch(folder):
    save_v5(folder / "time.mat", "time", load_v5(folder / "time.mat", "time")[:-10])


def _emg_length_mismatch(folder):
    with h5py.File(folder / "Raw_EMG.mat", "r") as handle:
        emg = handle["RecInfo/EMGraw"][()].T
    replace_emg(folder / "Raw_EMG.mat", emg[:-5])


def _emg_wrong_channels(folder):
    with h5py.File(folder / "FlexionMVC.mat", "r") as handle:
        emg = handle["RecInfo/EMGraw"][()].T
    replace_emg(folder / "FlexionMVC.mat", emg[:, :8])


def _unknown_muscle(folder):
    names = list(ALL_MUSCLES)
    names[5] = "BICEPS"
    save_v5(folder / "Muscle_list.mat", "Muscle_list", muscle_cell(names))


def _duplicate_muscle(folder):
    names = list(ALL_MUSCLES)
    names[7] = names[6]
    save_v5(folder / "Muscle_list.mat", "Muscle_list", muscle_cell(names))


def _too_few_muscles(folder):
    save_v5(folder / "Muscle_list.mat", "Muscle_list", muscle_cell(ALL_MUSCLES[:40]))


def _non_finite(folder):
    value = load_v5(folder / "L_flex.mat", "L_flex")
    value[100, 3] = np.nan
    save_v5(folder / "L_flex.mat", "L_flex", value)


def _non_finite_emg(folder):
    with h5py.File(folder / "ExtensionMVC.mat", "r") as handle:
        emg = handle["RecInfo/EMGraw"][()].T
    emg[10, 2] = np.inf
    replace_emg(folder / "ExtensionMVC.mat", emg)


def _time_not_increasing(folder):
    time = load_v5(folder / "time.mat", "time")
    time[50] = time[49]
    save_v5(folder / "time.mat", "time", time)


def _negative_property(folder):
    value = load_v5(folder / "Muscle_properties.mat", "Muscle_properties")
    value[1, 10] = -0.01
    save_v5(folder / "Muscle_properties.mat", "Muscle_properties", value)


def _recording_without_recinfo(folder):
    with h5py.File(folder / "ExtensionMVC.mat", "r+") as handle:
        handle.move("RecInfo", "Something")


CASES = [
    ("missing-file", _missing_file, "lMT.mat", "LMT_lengths", "file not found"),
    ("not-a-mat-file", _not_a_mat_file, "L_flex.mat", "L_flex", "not a readable MAT file"),
    ("truncated-v5", _truncated_v5, "L_dev.mat", "L_dev", "truncated"),
    ("truncated-v7.3", _truncated_v73, "Raw_EMG.mat", "RecInfo", "truncated"),
    ("missing-variable", _missing_variable, "lMT.mat", "LMT_lengths", "not found"),
    ("wrong-columns", _wrong_columns, "lMT.mat", "LMT_lengths", "expected 8240x43"),
    ("wrong-properties", _wrong_properties, "Muscle_properties.mat", "Muscle_properties",
     "expected 3x43"),
    ("time-length-mismatch", _time_length_mismatch, "lMT.mat", "LMT_lengths",
     "N from time.mat"),
    ("emg-length-mismatch", _emg_length_mismatch, "Raw_EMG.mat", "RecInfo.EMGraw",
     "expected 8240"),
    ("emg-wrong-channels", _emg_wrong_channels, "FlexionMVC.mat", "RecInfo.EMGraw",
     "expected Nx12"),
    ("unknown-muscle", _unknown_muscle, "Muscle_list.mat", "Muscle_list", "'BICEPS'"),
    ("duplicate-muscle", _duplicate_muscle, "Muscle_list.mat", "Muscle_list", "twice"),
    ("too-few-muscles", _too_few_muscles, "Muscle_list.mat", "Muscle_list", "expected 43"),
    ("non-finite", _non_finite, "L_flex.mat", "L_flex", "non-finite"),
    ("non-finite-emg", _non_finite_emg, "ExtensionMVC.mat", "RecInfo.EMGraw", "non-finite"),
    ("time-not-increasing", _time_not_increasing, "time.mat", "time", "strictly increasing"),
    ("negative-property", _negative_property, "Muscle_properties.mat", "Muscle_properties",
     "positive"),
    ("no-recinfo", _recording_without_recinfo, "ExtensionMVC.mat", "RecInfo", "not found"),
]


each_case = pytest.mark.parametrize("case_id, break_it, file_name, variable, phrase", CASES,
                                    ids=[case[0] for case in CASES])


@each_case
def test_load_dataset_reports_one_line(data_copy, case_id, break_it, file_name, variable,
                                       phrase):
    break_it(data_copy)
    with pytest.raises(DataError) as raised:
        load_dataset(data_copy)
    message = str(raised.value)
    assert "\n" not in message
    assert file_name in message and variable in message and phrase in message, message
    assert raised.value.__cause__ is None or isinstance(raised.value.__cause__, DataError)
    assert raised.value.__suppress_context__ or raised.value.__context__ is None


def _assert_one_line_and_nothing_written(code, stderr, out, file_name, variable):
    assert code == 2, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    assert file_name in lines[0] and variable in lines[0]
    assert "Traceback" not in stderr
    assert not out.exists()
    assert not list(out.parent.glob(f".{out.name}.*"))


@each_case
def test_cli_exits_2_with_the_line_and_writes_nothing(data_copy, tmp_path, capsys, case_id,
                                                      break_it, file_name, variable, phrase):
    """The command line's own code path (cli.main), in this process."""
    break_it(data_copy)
    out = tmp_path / "results.npz"
    code = cli.main(["run", "--data", str(data_copy), "--model", "solution", "--out",
                     str(out)])
    _assert_one_line_and_nothing_written(code, capsys.readouterr().err, out, file_name,
                                         variable)


def test_the_command_exits_2_with_the_line_and_writes_nothing(data_copy, tmp_path):
    """The same as a user runs it: `python -m workshop_lib run` in its own process."""
    _missing_variable(data_copy)
    out = tmp_path / "results.npz"
    completed = subprocess.run(
        [sys.executable, "-m", "workshop_lib", "run", "--data", str(data_copy), "--model",
         "solution", "--out", str(out)], capture_output=True, text=True, timeout=120)
    _assert_one_line_and_nothing_written(completed.returncode, completed.stderr, out,
                                         "lMT.mat", "LMT_lengths")


def test_missing_data_folder(tmp_path):
    with pytest.raises(DataError, match="data folder not found"):
        load_dataset(tmp_path / "nowhere")


def test_real_dataset_loads_with_named_arrays(real_dataset):
    ds = real_dataset
    assert ds.muscles == ALL_MUSCLES
    assert ds.F0M.shape == ds.l0M.shape == ds.lsT.shape == (43,)
    assert ds.time.shape == (8240,)
    assert ds.lMT.shape == ds.L_flex.shape == ds.L_dev.shape == (8240, 43)
    assert ds.emg_raw.shape == (8240, 12)
    assert ds.mvc_flexion_raw.shape == (8560, 12)
    assert ds.mvc_extension_raw.shape == (8440, 12)
    assert ds.labels.shape == (208, 2)
    assert ds.sampling_rate_hz == pytest.approx(1000.0)
    assert ds.F0M.max() == pytest.approx(479.8)
