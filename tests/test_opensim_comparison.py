"""compare-opensim: the simple model's torque against OpenSim's Millard muscles on the same
activations (issue 14). The simple column is run's torque, the Millard columns respond to
activation (zero activation leaves the passive part alone), the rigid-tendon variant differs
from the compliant one, and every error is one line with nothing written."""

import sys
from pathlib import Path

import numpy as np
import pytest
from optional_files import MODEL as FOUND_MODEL
from optional_files import needs_model, needs_opensim

REPO_ROOT = Path(__file__).resolve().parents[1]
# Where a user puts it (tests/optional_files.py, through workshop_lib.data.places).
MODEL = FOUND_MODEL or Path("MSK_modelling/Wrist_Model.osim")     # used only when found
# slow: each builds and solves OpenSim models (Millard muscles over the trial).
pytestmark = [pytest.mark.slow, needs_opensim, needs_model]


@pytest.fixture(scope="module")
def comparison(real_dataset, solution_functions):
    from workshop_lib.teaching.opensim_comparison import compare_opensim

    return compare_opensim(real_dataset, solution_functions, MODEL, every=40)


def test_the_simple_column_is_runs_torque(comparison, real_results, tmp_path, real_data_dir):
    from workshop_lib.cli import main

    samples = np.arange(0, real_results.time.shape[0], 40)
    assert len(samples) == 206
    for axis in ("flexion", "deviation"):
        np.testing.assert_allclose(comparison.columns[f"torque_{axis}_simple"],
                                   getattr(real_results, f"torque_{axis}")[samples],
                                   rtol=0, atol=1e-9)
    out = tmp_path / "cmp.csv"
    assert main(["compare-opensim", "--data", str(real_data_dir), "--model", str(MODEL),
                 "--out", str(out), "--no-progress"]) == 0
    table = np.genfromtxt(out, delimiter=",", names=True)
    np.testing.assert_allclose(table["time"], real_results.time[samples], atol=1e-12)
    for axis in ("flexion", "deviation"):
        np.testing.assert_allclose(table[f"torque_{axis}_simple"],
                                   getattr(real_results, f"torque_{axis}")[samples],
                                   rtol=0, atol=1e-9)


def test_the_posed_model_is_the_datasets_geometry(comparison):
    assert comparison.lMT_error_m < 1e-5


def test_millard_responds_to_activation_and_zero_leaves_the_passive_part(real_dataset):
    from workshop_lib.osim.muscles import MillardWrist

    model = MillardWrist(MODEL, real_dataset.muscles)
    n = len(real_dataset.muscles)
    for flexion in (-0.8, 0.0, 0.9):
        zero = model.equilibrium(flexion, 0.0, np.zeros(n))
        np.testing.assert_allclose(zero[0], zero[1], rtol=0, atol=1e-9)   # tendon = passive
        half = model.equilibrium(flexion, 0.0, np.full(n, 0.5))
        full = model.equilibrium(flexion, 0.0, np.ones(n))
        # A muscle shorter than its tendon's slack length is slack at any activation (FCU
        # at 0.9 rad flexion); every other one pulls harder the more it is activated.
        taut = full[0] > 0
        assert taut.sum() >= n - 2
        assert np.all(half[0][taut] > zero[0][taut]) and np.all(full[0][taut] > half[0][taut])


def test_the_rigid_variant_differs_from_the_compliant_one(comparison):
    for axis in ("flexion", "deviation"):
        compliant = comparison.columns[f"torque_{axis}_millard"]
        rigid = comparison.columns[f"torque_{axis}_millard_rigid"]
        assert np.max(np.abs(rigid - compliant)) > 0.05
    # ... and both differ from the simple model by less than its peak.
    simple = comparison.columns["torque_flexion_simple"]
    delta = comparison.columns["torque_flexion_millard"] - simple
    assert 0.1 < np.max(np.abs(delta)) < 0.2 * np.max(np.abs(simple))


def _run_failing(args, capsys):
    from workshop_lib.cli import main

    status = main(args)
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert err.startswith("error: ") and "\n" not in err, err
    return err


def _modified_model(tmp_path, old, new):
    text = MODEL.read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "modified.osim"
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


@pytest.mark.parametrize("problem", ["model missing", "muscle missing", "angle outside",
                                     "no opensim"])
def test_errors_are_one_line_and_write_nothing(problem, tmp_path, real_data_dir, capsys,
                                               monkeypatch):
    model, expected = MODEL, ""
    if problem == "model missing":
        model, expected = tmp_path / "nowhere.osim", "model file not found"
    elif problem == "muscle missing":
        model = _modified_model(tmp_path, '<Millard2012EquilibriumMuscle name="ECU">',
                                '<Millard2012EquilibriumMuscle name="ECU_renamed">')
        expected = "'ECU'"
    elif problem == "angle outside":
        model = _modified_model(tmp_path, "<range>-1.22173048 1.22173048</range>",
                                "<range>-1 1</range>")
        expected = "outside the model's 'flexion' range"
    else:
        monkeypatch.setitem(sys.modules, "opensim", None)
        expected = "pip install -r requirements-msk.txt"
    out = tmp_path / "cmp.csv"
    err = _run_failing(["compare-opensim", "--data", str(real_data_dir), "--model", str(model),
                        "--out", str(out), "--no-progress"], capsys)
    assert expected in err, err
    assert not out.exists() and not list(tmp_path.glob(".cmp.csv*"))


def test_the_differences_table_names_every_simplification(comparison):
    from workshop_lib.teaching.opensim_comparison import differences, differences_text

    rows = differences(comparison)
    assert len(rows) == 8
    text = differences_text(comparison)
    for words in ("compliant tendon", "rigid tendons", "passive", "force-velocity"):
        assert words in text
