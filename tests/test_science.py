"""The science of the workbook, checked against the data and the OpenSim model (issue 13).

Signs: the model's + deviation is ulnar deviation (adduction), and every label says so.
The wrist angle is the cue, and it runs opposite to the EMG. The analytic stiffness with
the fit of dL/dθ is as far from the model's own -dT/dθ (OpenSim posed at θ ± h, fixed
activation) as the notes say; with OpenSim's slopes see tests/test_osim_stiffness.py.

Tests that need OpenSim or the workshop's data say why they skip.
"""

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from workshop_lib import cli

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = REPO_ROOT.parent / "shared"
MODEL = SHARED / "MSK_modelling" / "Wrist_Model.osim"
#: Every 40th sample, as in the review (206 poses of the workshop's 8240 samples).
EVERY = 40
#: Half-step of the reference central difference (rad); 1e-3 gives the same there.
REFERENCE_STEP_RAD = 1e-4
#: The issue's bar for the exact-geometry estimate, as a fraction of max |K|.
STIFFNESS_TOLERANCE = 0.02

needs_opensim = pytest.mark.skipif(
    importlib.util.find_spec("opensim") is None,
    reason="opensim is not installed (pip install -r requirements-msk.txt): the stiffness is "
           "compared with OpenSim's own -dT/dtheta")
needs_model = pytest.mark.skipif(
    not MODEL.is_file(), reason=f"the OpenSim wrist model is not at {MODEL}")


# --- signs ------------------------------------------------------------------------------------

@needs_opensim
@needs_model
def test_plus_deviation_is_ulnar_deviation_in_the_model():
    """+0.1 rad of `deviation` shortens the ulnar-side muscles and lengthens the radial ones."""
    from workshop_lib.osim.geometry import WristModel

    model = WristModel(MODEL)
    rest, deviated = model.geometry(0.0, 0.0)[0], model.geometry(0.0, 0.1)[0]
    change = dict(zip(model.muscles, deviated - rest))
    assert change["ECU"] < -2e-3 and change["FCU"] < 0            # ulnar side shortens
    for name in ("ECRL", "APL", "EPB", "FCR"):                      # radial side lengthens
        assert change[name] > 0, name
    coordinate = model._deviation
    assert coordinate.getRangeMin() == pytest.approx(-0.1745, abs=1e-4)   # radial limit
    assert coordinate.getRangeMax() == pytest.approx(0.4363, abs=1e-4)    # ulnar limit


def test_deviation_moment_arms_of_the_data_put_the_ulnar_muscles_positive(dataset):
    """L_dev = -dlMT/dθ_dev: ECU and FCU (ulnar side) > 0, ECRL and APL (radial side) < 0."""
    median = dict(zip(dataset.muscles, np.median(dataset.L_dev, axis=0)))
    assert median["ECU"] > 0 and median["FCU"] > 0
    assert median["ECRL"] < 0 and median["APL"] < 0


#: Sign words that would say + deviation is abduction (radial): all wrong for this model.
WRONG_SIGN = re.compile(r"\+\s*abduction|abduction\s*\(?\+|abduction\s*\(\+\)|"
                        r"radial muscles of both groups push \+")


def _texts():
    files = [REPO_ROOT / "README.md", *sorted((REPO_ROOT / "workshop_lib").rglob("*.py")),
             *sorted((REPO_ROOT / "solutions").rglob("*.py")),
             *sorted((REPO_ROOT / "notebooks").glob("*.ipynb"))]
    return {path: path.read_text(encoding="utf-8") for path in files if path.is_file()}


def test_no_label_says_plus_deviation_is_abduction():
    wrong = [f"{path.relative_to(REPO_ROOT)}: {match.group(0)!r}"
             for path, text in _texts().items() for match in WRONG_SIGN.finditer(text)]
    assert not wrong, "labels that call + deviation abduction: " + "; ".join(wrong)


def test_run_help_and_results_say_ulnar():
    from workshop_lib.cli import RUN_ARRAYS
    from workshop_lib.model.chain import Results

    assert "ulnar" in RUN_ARRAYS["torque_deviation"][1]
    assert "ulnar" in RUN_ARRAYS["torque_deviation_muscles"][1]
    assert "active part" in RUN_ARRAYS["stiffness_deviation_analytic"][1]
    assert "ulnar deviation (adduction)" in Results.__doc__


def test_deviation_peak_is_not_called_well_inside_the_range():
    """0.17 rad is 97 % of the model's radial limit (0.1745 rad)."""
    from workshop_lib.data import kinematics

    source = Path(kinematics.__file__).read_text(encoding="utf-8")
    assert "well inside" not in source
    assert kinematics.PEAK_DEVIATION_RAD / kinematics.RADIAL_LIMIT_RAD == pytest.approx(
        0.974, abs=0.002)


# --- the angle is the cue, and it runs opposite to the EMG ------------------------------------

def test_cue_runs_opposite_to_the_emg_groups(real_results):
    from workshop_lib.model.cue_check import cue_emg_agreement

    agreement = cue_emg_agreement(real_results.wrist_angle, real_results.emg)
    assert agreement.correlation == pytest.approx(-0.90, abs=0.005)
    assert agreement.extensor_over_flexor_when_flexed == pytest.approx(2.55, abs=0.05)
    assert agreement.flexor_over_extensor_when_extended == pytest.approx(7.1, abs=0.1)
    assert agreement.disagrees
    assert "opposite" in agreement.warning()


def test_peak_flexion_torque_happens_in_full_extension(real_results):
    peak = int(np.argmax(real_results.torque_flexion))
    assert real_results.torque_flexion[peak] == pytest.approx(12.9, abs=0.05)
    assert real_results.wrist_angle[peak] == pytest.approx(-1.2, abs=0.01)


def test_run_says_how_far_the_fit_is_without_osim(real_data_dir, tmp_path, capsys):
    code = cli.main(["run", "--data", str(real_data_dir), "--out", str(tmp_path / "fit.npz")])
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert "up to 23 % of max |K|" in printed.out
    assert "the active part sum L^2*k only" in printed.out


# --- stiffness from exact geometry ------------------------------------------------------------

def _opensim_stiffness(model, results, functions, dataset, samples, h):
    """-dT/dθ (N·m/rad) of the model's own torque, OpenSim posed at θ ± h, fixed activation.

    T(θ) = Σ L(θ)·F^M(l^MT(θ)) with both l^MT and L from OpenSim, through the chain's own
    stage functions; about flexion (deviation 0 ± h for the deviation stiffness).
    """
    from workshop_lib.model.chain import floor_moment_arms, muscle_forces

    def torque(flexion, deviation, kind, a):
        model.set_pose(flexion, deviation)
        lMT = np.array([model.quantity(0, i) for i in range(len(model.muscles))])
        L = floor_moment_arms(np.array([model.quantity(kind, i)
                                        for i in range(len(model.muscles))]))
        l_bar = functions.normalized_fibre_length(lMT, dataset.lsT, dataset.l0M)
        F = muscle_forces(dataset.F0M, a, functions.force_length_factor(l_bar, a))
        return float(np.sum(functions.muscle_torques(L, F)))

    flexion_K, deviation_K = [], []
    for i in samples:
        theta, a = results.wrist_angle[i], results.muscle_activation[i]
        flexion_K.append(-(torque(theta + h, 0, 1, a) - torque(theta - h, 0, 1, a)) / (2 * h))
        deviation_K.append(-(torque(theta, h, 2, a) - torque(theta, -h, 2, a)) / (2 * h))
    return np.array(flexion_K), np.array(deviation_K)


@pytest.fixture(scope="module")
def opensim_reference(real_dataset, solution_functions, real_results):
    from workshop_lib.osim.geometry import WristModel

    model = WristModel(MODEL)
    samples = np.arange(0, real_dataset.n_samples, EVERY)
    flexion, deviation = _opensim_stiffness(model, real_results, solution_functions,
                                            real_dataset, samples, REFERENCE_STEP_RAD)
    return samples, flexion, deviation


@pytest.mark.slow
@needs_opensim
@needs_model
def test_fit_stiffness_is_as_far_off_as_the_notes_say(real_results, opensim_reference):
    """Without --osim: flexion up to FIT_FLEXION_ERROR_PERCENT % off, and the deviation
    estimate misses a geometric term of FIT_DEVIATION_GEOMETRIC_RANGE N·m/rad."""
    from workshop_lib.model.chain import FIT_DEVIATION_GEOMETRIC_RANGE, FIT_FLEXION_ERROR_PERCENT

    samples, flexion_K, deviation_K = opensim_reference
    assert real_results.stiffness_geometry == "fit"
    flexion_error = np.abs(real_results.stiffness_flexion_analytic[samples] - flexion_K)
    assert 100 * flexion_error.max() / np.abs(flexion_K).max() == pytest.approx(
        FIT_FLEXION_ERROR_PERCENT, abs=0.5)
    missing = deviation_K - real_results.stiffness_deviation_analytic[samples]
    np.testing.assert_allclose([missing.min(), missing.max()], FIT_DEVIATION_GEOMETRIC_RANGE,
                               atol=0.1)


# --- msk's angle conventions --------------------------------------------------------------

@pytest.mark.slow
@needs_opensim
@needs_model
@pytest.mark.parametrize("angle", ["mirrored", "neutral"])
def test_msk_angle_conventions_and_the_cue_warning(real_data_dir, real_results, tmp_path,
                                                   angle):
    from workshop_lib import load_dataset
    from workshop_lib.model.chain import dataset_geometry

    out = tmp_path / angle
    completed = subprocess.run(
        [sys.executable, "-m", "workshop_lib", "msk", str(real_data_dir / "Raw_EMG.mat"),
         "--model", str(MODEL), "--mvc", str(real_data_dir), "--out", str(out),
         "--angle", angle, "--no-progress"], capture_output=True, text=True, timeout=900)
    assert completed.returncode == 0, completed.stderr
    assert f"({angle} convention: from the cue, not measured)" in completed.stdout
    # The workshop's own recording: the cue runs opposite to the EMG, whatever --angle.
    assert "warning:   the cue runs opposite to the EMG" in completed.stderr
    built = load_dataset(out)
    assert built.angle_convention == angle
    theta = dataset_geometry(built)["wrist_angle"]
    expected = -real_results.wrist_angle if angle == "mirrored" else 0 * real_results.wrist_angle
    np.testing.assert_array_equal(theta, expected)
    if angle == "neutral":           # one pose: the geometry is the same at every sample
        assert np.ptp(built.lMT, axis=0).max() == 0
    else:                            # EDCL is long in flexion: now where the cue says extension
        edcl = built.muscle_index("EDCL")
        flexed = real_results.wrist_angle > 1.1
        assert built.lMT[flexed, edcl].mean() < real_data_lmt(real_data_dir, flexed, edcl)


def real_data_lmt(real_data_dir, samples, column):
    from workshop_lib import load_dataset

    return load_dataset(real_data_dir).lMT[samples, column].mean()
