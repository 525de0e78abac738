"""The sensitivity study and its explorer (notebook 08) run the model's own functions; the
shape factor A needs the optional exercise and is skipped, saying so, without it."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture(scope="module")
def study(dataset, solution_functions):
    from workshop_lib.teaching.sensitivity import sensitivity_study

    return sensitivity_study(dataset, solution_functions)


def test_every_parameter_at_both_ends(study):
    from workshop_lib.teaching.sensitivity import PARAMETERS

    assert {row[0].name for row in study.rows} == {p.name for p in PARAMETERS}
    assert len(study.rows) == 2 * len(PARAMETERS) and not study.skipped
    for parameter, value, peak, rms in study.rows:
        assert np.isfinite(peak) and rms >= 0
        if value == parameter.handout:         # the delay's and A's low ends are the handout
            assert peak == 0 and rms == 0


def test_without_the_optional_exercise_A_is_skipped_saying_so(dataset, solution_functions):
    from workshop_lib.teaching.sensitivity import sensitivity_study, sensitivity_text

    without = dataclasses.replace(solution_functions, excitation_from_emg=None)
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
