"""The science of the workbook, checked against the data and the OpenSim model (issue 13).

Signs: the model's + deviation is ulnar deviation (adduction), and every label says so.
The wrist angle is the cue; posed by the recording's convention (the default) it agrees with
the EMG, posed by the workshop's flip it runs opposite to it (issue 22). The analytic
stiffness with the fit of dL/dθ is as far from the model's own -dT/dθ (OpenSim posed at
θ ± h, fixed activation) as the notes say; with OpenSim's slopes see
tests/test_osim_stiffness.py.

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
from workshop_lib.data import places

REPO_ROOT = Path(__file__).resolve().parents[1]
# Where a user puts them (workshop_lib.data.places): $WORKSHOP_OSIM_MODEL, $WORKSHOP_RECORDINGS.
_MODEL, MODEL_REASON = places.opensim_model_file()
MODEL = _MODEL or Path("/nonexistent/Wrist_Model.osim")
_RECORDINGS, RECORDINGS_REASON = places.recordings_dir()
RECORDINGS = _RECORDINGS or Path("/nonexistent/Day2_recordings")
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
    not MODEL.is_file(), reason=f"the OpenSim wrist model: {MODEL_REASON}")


# --- signs ------------------------------------------------------------------------------------

@pytest.mark.slow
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


# --- the angle is the cue; the workshop's flip runs opposite to the EMG ------------------------

def test_the_workshops_flip_disagrees_with_the_emg_in_one_line(real_dataset, real_results):
    from workshop_lib.model.cue_check import convention_check

    assert real_dataset.angle_convention == "workshop"      # no provenance file
    agreement = convention_check(real_dataset)
    assert agreement.correlation == pytest.approx(-0.90, abs=0.005)
    assert agreement.extensor_over_flexor_when_flexed == pytest.approx(2.55, abs=0.05)
    assert agreement.flexor_over_extensor_when_extended == pytest.approx(7.1, abs=0.1)
    assert agreement.disagrees and not agreement.agrees
    line = agreement.line()
    assert "\n" not in line and line.startswith("the workshop convention disagrees with the EMG")
    assert "corr(theta, e_flex - e_ext) = -0.90" in line


def test_peak_flexion_torque_of_the_workshops_flip_is_in_full_extension(real_results):
    peak = int(np.argmax(real_results.torque_flexion))
    assert real_results.torque_flexion[peak] == pytest.approx(12.9, abs=0.05)
    assert real_results.wrist_angle[peak] == pytest.approx(-1.2, abs=0.01)
    # ...where the flexors are stretched, not short (notebook 00 said "short").
    for name, stretched in (("FCR", 1.06), ("PL", 1.16)):
        assert real_results.l_norm[peak, real_results.muscle(name)] == pytest.approx(
            stretched, abs=0.01)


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
@pytest.mark.parametrize("angle", ["recording", "neutral"])
def test_msk_angle_conventions_and_the_emg_check(real_data_dir, real_results, tmp_path, angle):
    from workshop_lib import load_dataset
    from workshop_lib.model.chain import dataset_geometry

    out = tmp_path / angle
    completed = subprocess.run(
        [sys.executable, "-m", "workshop_lib", "msk", str(real_data_dir / "Raw_EMG.mat"),
         "--model", str(MODEL), "--mvc", str(real_data_dir), "--out", str(out),
         "--angle", angle, "--no-progress"], capture_output=True, text=True, timeout=900)
    assert completed.returncode == 0, completed.stderr
    assert f"({angle} convention: from the cue, not measured)" in completed.stdout
    if angle == "recording":
        assert "emg check: the recording convention agrees with the EMG (corr(theta, " \
               "e_flex - e_ext) = +0.90" in completed.stdout
    else:
        assert "emg check: none" in completed.stdout
    assert "warning:" not in completed.stderr
    built = load_dataset(out)
    assert built.angle_convention == angle
    theta = dataset_geometry(built)["wrist_angle"]
    expected = -real_results.wrist_angle if angle == "recording" else 0 * real_results.wrist_angle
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


# --- one convention, the recording's (issue 22) ---------------------------------------------

def test_the_recordings_convention_is_the_default_and_flips_both_coordinates():
    from workshop_lib.data import kinematics
    from workshop_lib.osim import msk

    assert kinematics.DEFAULT_CONVENTION == "recording"
    cue = np.array([0.0, 0.5, 1.0])
    np.testing.assert_array_equal(kinematics.apply_convention(cue, "recording"), -cue)
    np.testing.assert_array_equal(kinematics.apply_convention(cue, "workshop"), cue)
    # An older msk's provenance names, read as what they did.
    assert kinematics.convention_name("cue") == "workshop"
    assert kinematics.convention_name("mirrored") == "recording"
    for function in (msk.wrist_angles, msk.build_input_data):
        import inspect

        assert inspect.signature(function).parameters["angle"].default == "recording"


@pytest.mark.skipif(not list(RECORDINGS.glob("*/RadUl_*.mat")),
                    reason=f"no RadUl recording: {RECORDINGS_REASON}")
def test_the_deviation_sign_is_the_recordings_and_the_emg_agrees(dataset):
    """+ Labels column 1 is radial (the software's definition). The EMG, if anything: the
    radial-side channels 1-3 against the ulnar-side 6-8 (own-peak; issue 32, finding 2: the
    two groups' contrast was -0.15 to +0.61 over the workshop repository's 13 RadUl
    recordings, each group holding radial and ulnar deviators) follow the cue in every RadUl
    recording; the model's extensors pull radially."""
    from workshop_lib.data import kinematics
    from workshop_lib.data.formats import EXTENSOR_MUSCLES, FLEXOR_MUSCLES
    from workshop_lib.data.reading import read_emg_recording
    from workshop_lib.model.cue_check import deviation_channel_contrast

    for path in sorted(RECORDINGS.glob("*/RadUl_*.mat")):
        emg_raw, labels = read_emg_recording(path, "EMGraw")
        cue = kinematics.resample_cue(labels[:, 0], emg_raw.shape[0])
        assert deviation_channel_contrast(emg_raw, labels) > 0.5, path
        angle = kinematics.apply_convention(
            kinematics.deviation_angle_from_cue(labels, emg_raw.shape[0]), "recording")
        assert np.all(np.sign(angle[np.abs(cue) > 1]) == -np.sign(cue[np.abs(cue) > 1]))
    pull = {group: sum(dataset.F0M[dataset.muscle_index(m)]
                       * dataset.L_dev[0, dataset.muscle_index(m)] for m in muscles)
            for group, muscles in (("flexor", FLEXOR_MUSCLES), ("extensor", EXTENSOR_MUSCLES))}
    assert pull["extensor"] < 0 < pull["flexor"]       # - is radial


def _workshop_copy(real_data_dir, folder):
    import shutil

    from workshop_lib.data.formats import REQUIRED_FILES

    folder.mkdir(parents=True)
    for name in REQUIRED_FILES:
        shutil.copy(real_data_dir / name, folder / name)
    return folder


def test_setup_takes_the_posed_subject_only_when_it_was_built_from_this_recording(
        real_data_dir, tmp_path, monkeypatch):
    """The choice, on real folders: a recording_pose/ inside the workshop's folder whose
    provenance names the recording's convention and this Raw_EMG.mat's digest is taken; one
    of another recording or convention is not (the shipped geometry poses it instead), and
    a named one that does not fit is said why."""
    import json

    from workshop_lib.data.posing import load_posed_dataset, recording_sha256

    monkeypatch.delenv("WORKSHOP_POSED_DATA", raising=False)
    workshop = _workshop_copy(real_data_dir, tmp_path / "Input_data")
    dataset, line = load_posed_dataset(workshop)
    assert dataset.source == str(workshop) and dataset.angle_convention == "recording"
    assert "shipped with the workbook" in line
    posed = _workshop_copy(real_data_dir, workshop / "recording_pose")
    record = {"angle_convention": "recording",
              "recording_sha256": recording_sha256(workshop / "Raw_EMG.mat")}
    (posed / "msk_provenance.json").write_text(json.dumps(record))
    dataset, line = load_posed_dataset(workshop)
    assert dataset.source == str(posed) and dataset.angle_convention == "recording"
    assert line.startswith("the workshop subject posed by the recording's convention")
    for wrong in ({**record, "recording_sha256": "0" * 64},
                  {**record, "angle_convention": "workshop"}):
        (posed / "msk_provenance.json").write_text(json.dumps(wrong))
        dataset, line = load_posed_dataset(workshop)
        assert dataset.source == str(workshop) and "shipped with the workbook" in line
    monkeypatch.setenv("WORKSHOP_POSED_DATA", str(tmp_path / "elsewhere"))
    assert "(" + str(tmp_path / "elsewhere") in load_posed_dataset(workshop)[1]


# --- every sentence true (issue 22) ----------------------------------------------------------

def _text(relative):
    import nbformat

    path = REPO_ROOT / relative
    if path.suffix == ".ipynb":
        return "\n".join(cell.source for cell in nbformat.read(path, as_version=4).cells)
    return path.read_text(encoding="utf-8")


@pytest.mark.parametrize("relative, wrong", [
    ("notebooks/00_introduction.ipynb", "full extension,\nwhere the flexors are short"),
    ("notebooks/00_introduction.ipynb", "low activations overestimated"),
    ("notebooks/05_joint_torque.ipynb", "FPL negative on 16 %"),
    ("README.md", "FPL negative on 16 %"),
    ("workshop_lib/exercises.py", "a few motor units firing fast"),
    ("notebooks/03_force_length.ipynb", "a known effect of calcium sensitivity"),
    ("notebooks/08_how_good_is_the_model.ipynb", "upper bound"),
    ("notebooks/08_how_good_is_the_model.ipynb", "shifts the torque later without changing"),
    ("workshop_lib/teaching/opensim_comparison.py", "what the muscles give at a = 0"),
    ("workshop_lib/teaching/sensitivity.py", "values reported for forearm muscles"),
    ("workshop_lib/teaching/plots.py", "descending limb"),
    ("README.md", "Negative stiffness\n  comes from the geometric term"),
    ("notebooks/06_stiffness.ipynb", "**Negative stiffness comes from the geometric term**"),
    # issue 32, finding 1: the workshop's flip's numbers, and claims the posed run disproves
    ("notebooks/06_stiffness.ipynb", "−13.9 to +5.1"),
    ("README.md", "−13.9 to +5.1"),
    ("notebooks/06_stiffness.ipynb", "within 2 % of OpenSim"),
    ("notebooks/06_stiffness.ipynb", "dips just below zero"),
    ("notebooks/06_stiffness.ipynb", "it dips below 0 only near neutral"),
    # finding 4: the grouping is the original code's assumption, not the armband's placement
    ("notebooks/00_introduction.ipynb", "Channels 3–6 sit over the flexors"),
    # finding 7: EDM peaks at 33.7 N, FCU at 48.8 N (during extension): not "small"
    ("notebooks/04_muscle_force.ipynb", "EDM's force is small compared with FCU's"),
    # the posed subject is no longer an extra step
    ("notebooks/00_introduction.ipynb", "convention when it has been built"),
])
def test_the_sentences_the_review_found_untrue_are_gone(relative, wrong):
    assert wrong not in _text(relative)


def test_activation_is_never_labelled_a_fraction_of_mvc():
    """Only the EMG is normalised by the MVC; a (and u) are dimensionless model states."""
    wrong = re.compile(r"\b(a|u|activation a?)\s*\(fraction of MVC\)|e, [au] \(fraction of MVC")
    found = [f"{path.relative_to(REPO_ROOT)}: {match.group(0)!r}"
             for path in sorted((REPO_ROOT / "workshop_lib").rglob("*.py"))
             for match in wrong.finditer(path.read_text(encoding="utf-8"))]
    assert not found, found


def test_cuis_gamma_and_where_lloyd_and_besier_apply_a_are_said():
    assert "23.4" in _text("README.md")
    lesson = _text("notebooks/08_how_good_is_the_model.ipynb")
    assert "*after* their activation dynamics" in lesson and "*before* the handout's" in lesson
    assert "after their activation dynamics" in _text("notebooks/00_introduction.ipynb")


def test_a_below_zero_lifts_low_activations(solution_functions):
    """Notebook 00's row on A: the linear map underestimates low activations, A < 0 lifts
    them (Lloyd & Besier 2003's curve is above the line)."""
    e = np.linspace(0.05, 0.95, 10)
    for A in (-1.0, -3.0):
        assert np.all(solution_functions.excitation_from_emg(e, A) > e)


def test_curving_before_and_after_the_activation_dynamics_differ(real_dataset,
                                                                  solution_functions):
    """Why the order of A and the activation dynamics must be said: they do not commute."""
    from workshop_lib import simulate
    from workshop_lib.model.chain import dataset_geometry

    emg = dataset_geometry(real_dataset)["emg"]
    curve = lambda x: solution_functions.excitation_from_emg(x, -3.0)  # noqa: E731
    before = simulate(real_dataset, solution_functions, "activation",
                      emg=curve(emg)).activation
    after = curve(simulate(real_dataset, solution_functions, "activation").activation)
    assert np.max(np.abs(before - after)) > 0.01


def test_fpl_flexes_throughout_by_its_length(real_dataset, real_results):
    """FPL's OpenSim moment arm < 0 on 16 % of samples is its path's artefact: -dlMT/dθ > 0."""
    theta = real_results.wrist_angle
    keep = [int(i) for i in np.argsort(theta, kind="stable")[:1]]
    for i in np.argsort(theta, kind="stable")[1:]:        # distinct angles >= 2 mrad apart
        if theta[i] - theta[keep[-1]] >= 2e-3:
            keep.append(int(i))
    fpl = real_dataset.muscle_index("FPL")
    derivative = -np.gradient(real_dataset.lMT[keep, fpl], theta[keep])
    assert derivative.min() > 0.010                    # m: +10.8 mm at least
    assert np.mean(real_results.L_flex[:, fpl] < 0) == pytest.approx(0.16, abs=0.01)


def test_a_delay_keeps_the_torques_size_only_where_the_angle_is_on_a_plateau(
        real_dataset, solution_functions, real_results):
    from workshop_lib import simulate
    from workshop_lib.model.chain import dataset_geometry
    from workshop_lib.teaching.sensitivity import delayed

    delay = 0.1
    steps = int(round(delay * real_dataset.sampling_rate_hz))
    emg = delayed(dataset_geometry(real_dataset)["emg"], delay, real_dataset.time)
    late = simulate(real_dataset, solution_functions, "torque", emg=emg).torque_flexion
    shifted = np.r_[np.full(steps, np.nan), real_results.torque_flexion[:-steps]]
    theta = real_results.wrist_angle
    moved = np.r_[np.full(steps, np.nan), np.abs(theta[steps:] - theta[:-steps])]
    plateau, moving = moved < 1e-3, moved > 0.05          # rad moved within the delay
    gap = np.abs(late - shifted)                          # N·m
    assert np.median(gap[plateau]) < 1e-3
    assert np.median(gap[moving]) > 0.03 and gap[moving].max() > 0.2


@pytest.mark.slow
@needs_opensim
@needs_model
def test_the_passive_part_is_the_active_equilibriums_not_the_relaxed_wrists(real_dataset,
                                                                             solution_functions):
    from workshop_lib.teaching import opensim_comparison as compare

    comparison = compare.compare_opensim(real_dataset, solution_functions, MODEL, every=40)
    relaxed = compare.relaxed_passive_torque(real_dataset, comparison, MODEL)
    at_active = comparison.columns["torque_flexion_millard_passive"]
    assert np.abs(relaxed).max() - np.abs(at_active).max() > 0.1         # N·m: 2.00 vs 1.79
    # ~2 N·m at ±1.2 rad (69°), inside the central 150° of Delp et al. 1996's near-zero moments.
    assert np.abs(relaxed).max() > 1.5


def test_kinematics_states_how_closely_msk_reproduces_the_workshops_files():
    """Issue 32, finding 8: 'bit for bit' was false; the figures it states are within the
    bounds tests/test_msk.py enforces on msk --angle workshop against the Day-3 files."""
    import re

    from workshop_lib.data import kinematics

    text = " ".join(kinematics.__doc__.split())
    assert "reproduces" in text and "not bit for bit" in text
    stated = [float(x) for x in re.findall(r"within ([0-9.]+e-\d+) m \(lMT\), ([0-9.]+e-\d+) "
                                           r"m \(L_flex\) and ([0-9.]+e-\d+) m", text)[0]]
    bounds = {}
    for line in (Path(__file__).with_name("test_msk.py")).read_text().splitlines():
        found = re.match(r"(LMT|L_FLEX|L_DEV)_TOLERANCE_M = ([0-9.e-]+)", line)
        if found:
            bounds[found.group(1)] = float(found.group(2))
    assert all(value <= bounds[name] for value, name in zip(stated, ("LMT", "L_FLEX", "L_DEV")))


def test_notebook_05_says_which_moment_arm_the_workshop_used_and_what_it_costs(real_data_dir):
    """Issue 32, finding 5: the text names OpenSim's computeMomentArm as the files' L, and the
    checked cell prints the torque that -dlMT/dθ would add at the flexion peak, as a share of
    T there computed from the same run."""
    import contextlib
    import io

    from workshop_lib.data.posing import load_posed_dataset
    from workshop_lib.model import simulate
    from workshop_lib.model.functions import solution_functions
    from workshop_lib.teaching import science

    assert "`computeMomentArm`" in _text("notebooks/05_joint_torque.ipynb")
    dataset, _ = load_posed_dataset(real_data_dir)
    results = simulate(dataset, solution_functions())
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        science.print_moment_arm_check(dataset, results)
    found = re.search(r"T would be ([+-][0-9.]+) N·m \(([+-][0-9]+) % of T there\)",
                      printed.getvalue())
    assert found, printed.getvalue()
    peak = float(np.max(results.torque_flexion))
    assert abs(100 * float(found.group(1)) / peak - float(found.group(2))) <= 0.5


def test_notebook_05_says_why_extension_is_weak_where_the_torque_is_plotted():
    """Issue 32, finding 6: right after the torques, the text compares extension with Delp et
    al.'s measured moment and a checked cell prints the two groups' share at the extensor
    EMG's peak."""
    import nbformat

    cells = nbformat.read(REPO_ROOT / "notebooks" / "05_joint_torque.ipynb", as_version=4).cells
    plotted = next(i for i, cell in enumerate(cells) if "plots.total_torques" in cell.source)
    after = "\n".join(cell.source for cell in cells[plotted:plotted + 6])
    assert "How strong is extension here?" in after and "Delp" in after
    assert "# NBVAL_CHECK_OUTPUT\nscience.print_extension_balance(results)" in after


def test_notebook_07_asks_whose_torque_the_deviation_torque_is_before_the_questions():
    """Issue 32, finding 3: the per-team deviation torques oppose the posed deviation (corr
    -0.43 to -0.86): a checked cell prints that per trial, and the text says what a negative
    correlation means, before question 2 asks which muscles produce it."""
    import nbformat

    cells = nbformat.read(REPO_ROOT / "notebooks" / "07_own_recording.ipynb", as_version=4).cells
    printed = next(i for i, cell in enumerate(cells)
                   if "science.print_deviation_restoring(" in cell.source)
    questions = next(i for i, cell in enumerate(cells) if "## Questions" in cell.source)
    assert cells[printed].source.startswith("# NBVAL_CHECK_OUTPUT") and printed < questions
    assert any("restoring torque" in cell.source for cell in cells[printed - 3:printed])
