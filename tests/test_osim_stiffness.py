"""`run --osim`'s stiffness at every sample (issue 22): the chain-rule form from OpenSim's slopes
against OpenSim's own -dT/dθ, the samples where a muscle path is not smooth flagged (and
really not smooth), and robust peaks printed beside the flagged count.

The reference is the model's torque T(θ) = Σ L(θ)·F^M(l^MT(θ)) with both l^MT and L from
OpenSim posed at θ ± h, at fixed activation, through the chain's own stage functions: no
project code between OpenSim and the number but those stages. The slow tests need OpenSim,
the wrist model and the workshop's data, and say which is missing.
"""

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from optional_files import MODEL as FOUND_MODEL
from optional_files import needs_model

REPO_ROOT = Path(__file__).resolve().parents[1]
# Where a user puts it (tests/optional_files.py, through workshop_lib.data.places).
MODEL = FOUND_MODEL or Path("MSK_modelling/Wrist_Model.osim")     # used only when found
#: Every 40th sample (206 of the workshop's 8240) for the reference.
EVERY = 40

needs_opensim = pytest.mark.skipif(
    importlib.util.find_spec("opensim") is None,
    reason="opensim is not installed (pip install -r requirements-msk.txt): the stiffness is "
           "compared with OpenSim's own -dT/dtheta")


# --- the logic, on arrays made to have a jump (no OpenSim needed) ----------------------------

def _slopes_with_a_jump(n=50, muscles=3, jump_at=20):
    """Smooth slopes, equal for both steps, but one sample where the step-h slope of one
    muscle's moment arm sees a jump the step-2h slope halves (as across a wrapping edge)."""
    rng = np.random.default_rng(0)
    base = {name: rng.normal(0, 0.01, (n, muscles)) for name in
            ("dlMT_dflexion", "dL_flex_dflexion", "dlMT_ddeviation", "dL_dev_ddeviation")}
    slopes = dict(base)
    slopes.update({name + "_2h": value.copy() for name, value in base.items()})
    slopes["dL_flex_dflexion"] = slopes["dL_flex_dflexion"].copy()
    slopes["dL_flex_dflexion"][jump_at, 1] += 0.3              # m/rad: a 0.6 mm jump / 2h
    slopes["dL_flex_dflexion_2h"][jump_at, 1] += 0.15
    return slopes


def test_a_jump_between_the_two_steps_is_flagged_and_left_out_of_the_peak():
    from workshop_lib.model import stiffness as stiff

    n, muscles = 50, 3
    slopes = _slopes_with_a_jump(n, muscles)
    L = np.full((n, muscles), 0.01)
    k = np.full((n, muscles), 2e4)
    F = np.full((n, muscles), 100.0)
    K, flagged = stiff.opensim_joint_stiffness(L, k, F, slopes, "flexion")
    assert np.flatnonzero(flagged).tolist() == [20]
    assert abs(K[20]) > 3 * np.max(np.abs(K[~flagged]))       # the jump dominates max |K|
    assert stiff.robust_peak(K, flagged) <= np.max(np.abs(K[~flagged]))
    _, deviation_flagged = stiff.opensim_joint_stiffness(L, k, F, slopes, "deviation")
    assert not deviation_flagged.any()                          # the jump is about flexion


def test_the_active_term_is_the_fibres_own_length_change():
    """Σ (-dlMT/dθ)·L·k is Σ L²·k only where L = -dlMT/dθ."""
    from workshop_lib.model import stiffness as stiff

    L = np.array([[0.01, 0.02]])
    k = np.array([[1e4, 1e4]])
    F = np.zeros((1, 2))
    dlMT = -L.copy()
    np.testing.assert_allclose(stiff.chain_rule_joint_stiffness(L, dlMT, k, F, F),
                               stiff.joint_stiffness(L, k))
    dlMT[0, 1] = -0.0006                      # FPL-like: the path's length barely changes
    assert stiff.chain_rule_joint_stiffness(L, dlMT, k, F, F)[0] < 0.5 * stiff.joint_stiffness(
        L, k)[0]


# --- against OpenSim --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def osim(real_data_dir, solution_functions):
    """The workshop's subject as the notebooks pose it (the recording's convention) run with
    OpenSim's slopes, and the OpenSim model for references."""
    from workshop_lib import simulate
    from workshop_lib.data.posing import load_posed_dataset
    from workshop_lib.model.chain import use_moment_arm_slopes, wrist_pose
    from workshop_lib.osim.geometry import WristModel
    from workshop_lib.osim.slopes import moment_arm_slopes

    dataset, _ = load_posed_dataset(real_data_dir)
    slopes = moment_arm_slopes(MODEL, *wrist_pose(dataset))
    use_moment_arm_slopes(dataset, slopes.slopes, source=str(MODEL))
    return dataset, simulate(dataset, solution_functions), WristModel(MODEL), slopes


def _reference_stiffness(model, dataset, results, functions, i, axis, h):
    """OpenSim's own -dT/dθ (N·m/rad) at sample ``i`` about ``axis``, step h, fixed a."""
    from workshop_lib.model.chain import floor_moment_arms, muscle_forces, wrist_pose

    a = results.muscle_activation[i]
    flexion, deviation = (angles[i] for angles in wrist_pose(dataset))
    kind = 1 if axis == "flexion" else 2

    def torque(offset):
        pose = (flexion + offset, deviation) if axis == "flexion" else (flexion,
                                                                        deviation + offset)
        lMT, L_flex, L_dev = model.geometry(*pose, cache=False)
        L = floor_moment_arms((L_flex, L_dev)[kind - 1])
        l_bar = functions.normalized_fibre_length(lMT, dataset.lsT, dataset.l0M)
        F = muscle_forces(dataset.F0M, a, functions.force_length_factor(l_bar, a))
        return float(np.sum(functions.muscle_torques(L, F)))

    return -(torque(h) - torque(-h)) / (2 * h)


@pytest.mark.slow
@needs_opensim
@needs_model
@pytest.mark.parametrize("axis", ["flexion", "deviation"])
def test_chain_rule_equals_opensims_own_stiffness_where_the_paths_are_smooth(
        osim, solution_functions, axis):
    from workshop_lib.model import stiffness as stiff

    dataset, results, model, slopes = osim
    K = getattr(results, f"stiffness_{axis}_analytic")
    flagged = getattr(results, f"stiffness_{axis}_flagged")
    samples = [i for i in range(0, dataset.n_samples, EVERY) if not flagged[i]]
    reference = np.array([_reference_stiffness(model, dataset, results, solution_functions,
                                               i, axis, slopes.step_rad) for i in samples])
    error = np.max(np.abs(K[samples] - reference)) / stiff.robust_peak(K, flagged)
    assert 100 * error < stiff.OPENSIM_AGREEMENT_PERCENT, f"{axis}: {100 * error:.3f} %"
    # Few samples are flagged (29 flexion, 83 deviation of 8240 with the steps h/10, h, 2h):
    # the flag marks a path's jump, not the data.
    assert np.count_nonzero(flagged) < 0.02 * dataset.n_samples


@pytest.mark.slow
@needs_opensim
@needs_model
@pytest.mark.parametrize("axis", ["flexion", "deviation"])
def test_a_flagged_sample_is_one_where_opensims_own_slope_changes_with_the_step(
        osim, solution_functions, axis):
    """At the flagged samples with the largest disagreement OpenSim's own -dT/dθ also
    changes between the step h and one of the checks' steps (2h, h/10) by more than the
    tolerance: the path, not the grid."""
    from workshop_lib.model import stiffness as stiff
    from workshop_lib.osim.slopes import CHECK_STEPS

    dataset, results, model, slopes = osim
    flagged = np.flatnonzero(getattr(results, f"stiffness_{axis}_flagged"))
    assert flagged.size, f"{axis}: no sample flagged (the model's paths have known jumps)"
    K = getattr(results, f"stiffness_{axis}_analytic")
    worst = flagged[np.argsort(-np.abs(K[flagged]))[:3]]
    h = slopes.step_rad
    for i in worst:
        at_h, *at_checks = (_reference_stiffness(model, dataset, results, solution_functions,
                                                 i, axis, multiple * h)
                            for multiple in (1.0, *CHECK_STEPS.values()))
        assert max(abs(at_h - other) for other in at_checks) \
            > stiff.SMOOTHNESS_TOLERANCE_NM_PER_RAD, (i, at_h, at_checks)


@pytest.mark.slow
@needs_opensim
@needs_model
@pytest.mark.parametrize("axis", ["flexion", "deviation"])
def test_no_sample_left_unflagged_changes_its_stiffness_across_a_decade_of_steps(
        osim, solution_functions, axis):
    """Issue 32: at every sampled point that is not flagged, OpenSim's own -dT/dθ with the
    steps h/10 and h agree within the tolerance (sample 1520 about deviation was 0.42
    N·m/rad apart and unflagged when the flag compared h with 2h only)."""
    from workshop_lib.model import stiffness as stiff

    dataset, results, model, slopes = osim
    flagged = getattr(results, f"stiffness_{axis}_flagged")
    h = slopes.step_rad
    for i in range(0, dataset.n_samples, EVERY):
        if flagged[i]:
            continue
        at_h, at_tenth = (_reference_stiffness(model, dataset, results, solution_functions,
                                               i, axis, step) for step in (h, h / 10))
        assert abs(at_h - at_tenth) <= stiff.SMOOTHNESS_TOLERANCE_NM_PER_RAD, (i, at_h, at_tenth)


@pytest.mark.slow
@needs_opensim
@needs_model
def test_fpls_moment_arm_is_not_its_length_change(osim):
    """Why the chain-rule form: OpenSim's moment arm of FPL differs from -dlMT/dθ."""
    dataset, _, _, slopes = osim
    column = dataset.muscles.index("FPL")
    difference = np.abs(dataset.L_flex[:, column] + slopes.slopes["dlMT_dflexion"][:, column])
    assert difference.max() > 5e-3                      # m: more than 5 mm somewhere


@pytest.mark.slow
@needs_opensim
@needs_model
def test_run_osim_prints_robust_peaks_and_the_flagged_count(osim, real_data_dir, tmp_path):
    """`run --osim` (slopes from the cache the fixture filled) prints the 99th percentiles
    and the flagged count, and writes the flags; no flagged sample is the printed peak."""
    from workshop_lib.model import stiffness as stiff

    out = tmp_path / "osim.npz"
    completed = subprocess.run(
        [sys.executable, "-m", "workshop_lib", "run", "--data", str(real_data_dir),
         "--osim", str(MODEL), "--out", str(out)], capture_output=True, text=True,
        timeout=1800)
    assert completed.returncode == 0, completed.stderr
    assert "99th percentile of |K|" in completed.stdout
    assert "samples where a muscle path is not smooth" in completed.stdout
    assert "chain-rule form" in completed.stdout
    with np.load(out) as saved:
        for axis in ("flexion", "deviation"):
            K, flagged = saved[f"stiffness_{axis}_analytic"], saved[f"stiffness_{axis}_flagged"]
            printed = f"stiffness ({axis}, N·m/rad, 99th percentile of |K|): analytic " \
                      f"{stiff.robust_peak(K, flagged):.3f}"
            assert printed in completed.stdout
            assert stiff.robust_peak(K, flagged) < np.max(np.abs(K))
