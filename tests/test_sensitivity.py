"""The sensitivity study and its explorer (notebook 08) run the model's own functions; the
shape factor A needs the optional exercise and is skipped, saying so, without it."""

from pathlib import Path

import numpy as np
import pytest


@pytest.fixture(scope="module")
def study(dataset, solution_functions):
    from workshop_lib.teaching.sensitivity import sensitivity_study

    return sensitivity_study(dataset, solution_functions)


@pytest.fixture(scope="module")
def runs(dataset, solution_functions):
    from workshop_lib.teaching.sensitivity import SensitivityRuns

    return SensitivityRuns(dataset, solution_functions)


def _at_least(a, b):
    """a ≥ b everywhere (to rounding) and above it somewhere."""
    return bool(np.all(a >= b - 1e-12) and np.any(a > b + 1e-6))


def _direction_from_the_physics(parameter, value, base, varied):
    """Which way the model's equations move the chain when this parameter moves to ``value``.

    - τ_act (da/dt = (e − a)/τ while e > a): a smaller τ_act lets a(t) climb closer to the
      EMG during each burst, so each group's peak activation is higher (and lower for a
      larger τ_act); not a(t) everywhere: τ_deact/(0.5 + 1.5a) makes a higher a fall faster;
    - τ_deact: a larger τ_deact slows every fall, so the activation is higher on average
      (and lower for a smaller one);
    - A < 0 bends u = (e^(A·e) − 1)/(e^A − 1) above e for every e in [0, 1], so the
      activation is higher on average;
    - the width w of exp(−((l̄ − l0)/w)²): a wider curve gives every muscle more force
      (F_FL higher wherever l̄ ≠ l0), so the muscles with a flexion moment arm (L > 0) give
      more flexion torque and those with an extension arm more extension torque;
    - the shift s of l0(a) = 1 + s·(1 − a) moves the optimum longer (s up) or shorter: F_FL
      rises where l̄ is beyond both optima and falls where it is short of both;
    - the delay moves the excitation later and leaves its values: the activation's range is
      the same within the integration's error.
    """
    name, up = parameter.name, value > parameter.handout
    if name == "tau_act":
        faster, slower = (base, varied) if up else (varied, base)
        assert np.all(faster.activation.max(axis=0) > slower.activation.max(axis=0))
    elif name == "tau_deact":
        slower, faster = (varied, base) if up else (base, varied)
        assert np.all(slower.activation.mean(axis=0) > faster.activation.mean(axis=0))
    elif name == "A":
        inside = (base.emg >= 0) & (base.emg <= 1)   # the envelope dips below 0 at times
        assert _at_least(varied.emg[inside], base.emg[inside])
        assert np.all(varied.activation.mean(axis=0) > base.activation.mean(axis=0))
    elif name == "width":
        more, less = (varied, base) if up else (base, varied)
        assert _at_least(more.muscle_force, less.muscle_force)
        flexing = more.L_flex > 0
        assert np.all((more.torque_flexion_muscles - less.torque_flexion_muscles)[flexing]
                      >= -1e-9)
        assert np.all((more.torque_flexion_muscles - less.torque_flexion_muscles)[~flexing]
                      <= 1e-9)
    elif name == "shift":
        a = base.muscle_activation
        optimum_base = 1 + parameter.handout * (1 - a)
        optimum_varied = 1 + value * (1 - a)
        long = base.l_norm >= np.maximum(optimum_base, optimum_varied)
        short = base.l_norm <= np.minimum(optimum_base, optimum_varied)
        rises = varied.force_length >= base.force_length - 1e-12
        assert np.all(rises[long] == up) and np.all(rises[short] != up) \
            or np.all(a == 1)
        assert long.any() and short.any()
    elif name == "delay":
        assert np.max(varied.activation) == pytest.approx(np.max(base.activation), rel=0.02)
    else:
        raise AssertionError(f"no physics stated for {name}: add it here")


def test_every_parameter_at_both_ends(study, runs):
    """Each parameter at each end of its range moves the chain the way the equations say,
    and the study reports the peak and RMS change of the torques it ran."""
    from workshop_lib.teaching.sensitivity import PARAMETERS

    assert {row[0].name for row in study.rows} == {p.name for p in PARAMETERS}
    assert len(study.rows) == 2 * len(PARAMETERS) and not study.skipped
    base = runs.results()
    assert study.baseline_peak == base.torque_flexion.max()
    for parameter, value, peak, rms in study.rows:
        if value == parameter.handout:         # the delay's and A's low ends are the handout
            assert peak == 0 and rms == 0
            continue
        varied = runs.results(**{parameter.name: value})
        change = varied.torque_flexion - base.torque_flexion
        assert peak == pytest.approx(varied.torque_flexion.max() - study.baseline_peak)
        assert rms == pytest.approx(np.sqrt(np.mean(change ** 2))) and rms > 0.01
        _direction_from_the_physics(parameter, value, base, varied)


def test_without_the_optional_exercise_A_is_skipped_saying_so(dataset, solution_functions):
    from workshop_lib.teaching.sensitivity import sensitivity_study, sensitivity_text

    without = solution_functions.replaced(excitation_from_emg=None)
    study = sensitivity_study(dataset, without)
    assert [p.name for p, _ in study.skipped] == ["A"]
    assert "excitation_from_emg" in sensitivity_text(study)


def test_the_delay_shifts_the_excitation_later(dataset, solution_functions):
    from workshop_lib.teaching.sensitivity import SensitivityRuns

    runs = SensitivityRuns(dataset, solution_functions)
    steps = int(round(0.05 / np.median(np.diff(dataset.time))))
    u = runs.excitation(delay=0.05)
    np.testing.assert_array_equal(u[steps:], runs.emg[:-steps])
    np.testing.assert_array_equal(u[:steps], np.repeat(runs.emg[:1], steps, axis=0))
    # The geometry is not delayed, so the torque is not simply shifted: it changes.
    assert np.max(np.abs(runs.flexion_torque(delay=0.05) - runs.flexion_torque())) > 0.1


def test_the_explorer_updates_and_reset(dataset, solution_functions):
    from workshop_lib.teaching.sensitivity import DelayShapeExplorer

    explorer = DelayShapeExplorer(dataset, solution_functions)
    png = explorer.image.value
    u, torque = explorer.update(50.0, -2.0)
    assert explorer.image.value != png and u.shape == (dataset.n_samples, 2)
    explorer.reset()
    assert explorer.values() == {"delay_ms": 0.0, "A": 0.0}


def test_the_study_catches_up_once_the_optional_exercise_passes(dataset, tmp_path,
                                                               monkeypatch):
    """Notebook 08 says the check is enough: after the student writes excitation_from_emg and
    saves, the study's text and figure (not the study cell, run earlier) include A."""
    from workshop_lib.data.places import EXERCISES_ENV_VAR
    from workshop_lib.model.functions import get_model_functions
    from workshop_lib.teaching.sensitivity import (
        sensitivity_study,
        sensitivity_text,
        tornado_figure,
    )

    solved = (Path(__file__).resolve().parents[1] / "solutions" / "exercises.py").read_text()
    head, _, _ = solved.partition("def excitation_from_emg(emg, A):")
    file = tmp_path / "exercises.py"
    file.write_text(head + "def excitation_from_emg(emg, A):\n    raise NotImplementedError\n")
    monkeypatch.setenv(EXERCISES_ENV_VAR, str(file))
    student = get_model_functions("student")
    study = sensitivity_study(dataset, student)
    assert [p.name for p, _ in study.skipped] == ["A"]

    file.write_text(solved)           # the student saves the finished function
    text = sensitivity_text(study)
    assert "skipped" not in text and text.count("EMG shape factor A") == 2
    figure = tornado_figure(study)
    assert figure._suptitle is None                   # no "skipped: ..." line any more
