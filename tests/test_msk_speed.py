"""The msk step's speed-ups (issue 16) keep its results: the moment arms' shared solve against
OpenSim's computeMomentArm, the worker processes against one process, and the grid cache
(reused, invalidated by one byte of the model, switched off).

Needs ``opensim`` (requirements-msk.txt) and the OpenSim wrist model where a user puts it
(tests/optional_files.py); each test says why it
skips. The trajectories are short sweeps (a few hundred samples over part of the range), so
that the grid has refined intervals but takes seconds.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from optional_files import MODEL as FOUND_MODEL
from optional_files import needs_model, needs_opensim, team_recording

REPO_ROOT = Path(__file__).resolve().parents[1]
# Where a user puts them (tests/optional_files.py, through workshop_lib.data.places).
MODEL = FOUND_MODEL or Path("MSK_modelling/Wrist_Model.osim")     # used only when found
_TEAM_FILE, TEAM_REASON = team_recording("t4", "FlexExt_rec1.mat")
TEAM = _TEAM_FILE.parent if _TEAM_FILE else Path("Day2_recordings/t4")

pytestmark = [
    pytest.mark.slow,       # each solves the OpenSim model, some in worker processes
    needs_opensim,
    needs_model,
]


@pytest.fixture(scope="module")
def wrist_model():
    from workshop_lib.osim.geometry import WristModel

    return WristModel(MODEL)


@pytest.fixture
def cache_home(monkeypatch, tmp_path):
    """A private cache folder (XDG_CACHE_HOME), with the caches switched on."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv("WORKSHOP_CACHE", raising=False)
    from workshop_lib.osim.grid import cache_root

    return cache_root()


def sweep(low, high, n=400):
    """Flexion going from ``low`` to ``high`` and back (rad), deviation 0."""
    flexion = (low + high) / 2 + (high - low) / 2 * np.sin(np.linspace(0, 2 * np.pi, n))
    return flexion, np.zeros(n)


#: The cache tests are about the nodes: a coarse grid, checked loosely (few refinements).
COARSE = dict(grid_step_rad=0.02, tolerance_m=1e-6)


def geometry(model, flexion, deviation, **options):
    from workshop_lib.osim.geometry import trajectory_geometry

    return trajectory_geometry(model, flexion, deviation, **options)


# --- the moment arms ---------------------------------------------------------------------------

def test_shared_solve_is_opensims_moment_arm_for_every_muscle(wrist_model):
    arms = wrist_model.moment_arms()
    # Checked against computeMomentArm when made: no muscle of this model needs the solver.
    assert arms.solver_muscles == set()
    rng = np.random.default_rng(16)
    for flexion, deviation in zip(rng.uniform(-1.2, 1.2, 6), rng.uniform(-0.17, 0.17, 6)):
        wrist_model.set_pose(flexion, deviation)
        shared = arms.of_muscles(range(43))
        solver = np.array([[m.computeMomentArm(wrist_model._state, c) for m in wrist_model._muscles]
                           for c in (wrist_model._flexion, wrist_model._deviation)])
        assert np.abs(shared - solver).max() <= 1e-12


def test_length_derivative_is_not_the_moment_arm_of_fpl_or_of_wrapping_muscles(wrist_model):
    # Why the moment arms are not -dlMT/dθ of the length grid: OpenSim's moment arm differs
    # from it by centimetres for FPL (a MovingPathPoint) and by up to a millimetre for the
    # muscles that wrap, at some angles only; for a muscle that does not cross the wrist both
    # are 0. The shared solve follows computeMomentArm there too.
    h = 1e-5
    index = {name: i for i, name in enumerate(wrist_model.muscles)}

    def lengths(flexion):
        wrist_model.set_pose(flexion, 0.0)
        return np.array([m.getLength(wrist_model._state) for m in wrist_model._muscles])

    gaps = []
    for flexion in (-0.6, 0.6):
        derivative = -(lengths(flexion + h) - lengths(flexion - h)) / (2 * h)
        wrist_model.set_pose(flexion, 0.0)
        arms = wrist_model.moment_arms().of_muscles(range(43))[0]
        gaps.append(np.abs(derivative - arms))
    gaps = np.max(gaps, axis=0)
    assert gaps[index["FPL"]] > 5e-3
    assert gaps[index["ECU"]] > 1e-5 and gaps[index["FCU"]] > 1e-5
    assert gaps[index["LUMI"]] < 1e-10 and gaps[index["1stDI_MC1"]] < 1e-10


def test_a_muscle_whose_shared_solve_differs_keeps_compute_moment_arm():
    from workshop_lib.osim.geometry import WristModel

    model = WristModel(MODEL)
    # Without the couplers, the shared solve cannot know that wrist_hand_r3 follows flexion
    # (and wrist_hand_r1 deviation): the muscles crossing those joints differ from OpenSim's
    # moment arm and the check must hand them back to computeMomentArm.
    model._couplers = []
    arms = model.moment_arms()
    crossing = {model.muscles[i] for i in arms.solver_muscles}
    assert {"FPL", "FCU", "ECU", "ECRL", "EDCM"} <= crossing
    assert not crossing & {"LUMI", "1stDI_MC1", "ADM"}          # they cross no wrist joint
    model.set_pose(0.5, 0.05)
    solver = np.array([[m.computeMomentArm(model._state, c) for m in model._muscles]
                       for c in (model._flexion, model._deviation)])
    np.testing.assert_allclose(arms.of_muscles(range(43)), solver, rtol=0, atol=1e-12)


# --- worker processes ---------------------------------------------------------------------------

def test_grid_in_two_processes_equals_the_grid_in_one(wrist_model):
    flexion, deviation = sweep(-0.25, 0.35)
    one = geometry(wrist_model, flexion, deviation, workers=1, cache=False)
    # A fresh memory of poses, so the workers compute every node themselves.
    wrist_model.geometry_cache.clear()
    two = geometry(wrist_model, flexion, deviation, workers=2, cache=False)
    assert one.workers == 1 and two.workers == 2
    assert two.refined_values > 0 and two.direct_values > 0     # refinement was shared too
    for name in ("lMT", "L_flex", "L_dev"):
        np.testing.assert_array_equal(getattr(two, name), getattr(one, name))
    assert (one.refined_values, one.direct_values) == (two.refined_values, two.direct_values)


# --- the grid cache -------------------------------------------------------------------------------

def test_grid_cache_is_reused_by_another_recording_of_the_same_model(cache_home, wrist_model):
    from workshop_lib.osim.geometry import WristModel

    first = geometry(WristModel(MODEL), *sweep(-0.2, 0.3), **COARSE)
    assert first.grid_nodes.endswith("computed") and "cache" not in first.grid_nodes
    assert len(list(cache_home.glob("*.npz"))) == 1
    # Another recording, a fresh model (no poses in memory): the shared nodes come from the
    # cache, the ones beyond its range are computed and kept.
    flexion, deviation = sweep(-0.3, 0.25)
    second = geometry(WristModel(MODEL), flexion, deviation, **COARSE)
    assert "from the cache" in second.grid_nodes and "computed" in second.grid_nodes
    reference = geometry(WristModel(MODEL), flexion, deviation, **COARSE, cache=False)
    assert reference.grid_nodes == f"{reference.poses} computed"
    for name in ("lMT", "L_flex", "L_dev"):
        np.testing.assert_array_equal(getattr(second, name), getattr(reference, name))
    # The same recording again: the refined intervals' tables come from the cache too, only
    # the values computed directly at its sample angles are computed again.
    third = geometry(WristModel(MODEL), flexion, deviation, **COARSE)
    assert third.grid_nodes == f"{third.poses} from the cache"
    assert reference.refined_values > 0 and third.refined_values == 0
    assert third.direct_values == reference.direct_values
    for name in ("lMT", "L_flex", "L_dev"):
        np.testing.assert_array_equal(getattr(third, name), getattr(reference, name))


def test_one_changed_byte_of_the_model_is_another_grid(cache_home, tmp_path):
    from workshop_lib.osim.geometry import WristModel

    copy = tmp_path / "Wrist_Model.osim"
    shutil.copy(MODEL, copy)
    trajectory = sweep(-0.1, 0.2, 200)
    assert geometry(WristModel(copy), *trajectory, **COARSE).grid_nodes.endswith(
        "computed")
    assert "from the cache" in geometry(WristModel(copy), *trajectory,
                                        **COARSE).grid_nodes
    # One digit of one path point's location: a different model, a different grid.
    text = copy.read_text()
    start = text.index("<location>", text.index('name="FCR-P1"')) + len("<location>")
    number = text[start:].split()[0]
    edited = number[:-1] + ("1" if number[-1] != "1" else "2")
    copy.write_text(text[:start] + text[start:].replace(number, edited, 1))
    again = geometry(WristModel(copy), *trajectory, **COARSE)
    assert "cache" not in again.grid_nodes
    assert len(list(cache_home.glob("*.npz"))) == 2


def test_workshop_cache_0_neither_reads_nor_writes_the_grid(cache_home, monkeypatch):
    from workshop_lib.osim.geometry import WristModel

    trajectory = sweep(-0.1, 0.2, 200)
    monkeypatch.setenv("WORKSHOP_CACHE", "0")
    geometry(WristModel(MODEL), *trajectory, **COARSE)
    assert not cache_home.exists() or not list(cache_home.glob("*.npz"))
    monkeypatch.delenv("WORKSHOP_CACHE")
    geometry(WristModel(MODEL), *trajectory, **COARSE)         # now kept
    monkeypatch.setenv("WORKSHOP_CACHE", "0")
    assert "cache" not in geometry(WristModel(MODEL), *trajectory, **COARSE).grid_nodes


@pytest.mark.slow
@pytest.mark.skipif(_TEAM_FILE is None, reason=TEAM_REASON)
def test_msk_says_where_the_grid_came_from_and_no_cache_skips_it(tmp_path):
    env = {**__import__("os").environ, "XDG_CACHE_HOME": str(tmp_path / "cache"),
           "PYTHONPATH": str(REPO_ROOT)}
    env.pop("WORKSHOP_CACHE", None)

    def msk(recording, *extra):
        result = subprocess.run(
            [sys.executable, "-m", "workshop_lib", "msk", str(TEAM / recording), "--model",
             str(MODEL), "--out", str(tmp_path / recording), "--no-progress", *extra],
            capture_output=True, text=True, env=env, timeout=600)
        assert result.returncode == 0, result.stderr
        return next(line for line in result.stdout.splitlines() if line.startswith("opensim:"))

    assert "computed; 2 processes" in msk("FlexExt_rec1.mat", "--workers", "2")
    assert "from the cache" in msk("FlexExt_rec2.mat")
    assert "from the cache" not in msk("FlexExt_rec2.mat", "--no-cache", "--workers", "1")
