"""Figures and slider explorers on the real dataset (the demo subject when it is absent).

The explorers must reproduce the pipeline at the handout's values, follow the handout's
equations with other constants (checked against an independent transcription here), run the
model's own functions (stubs stop them with the one-line message) and redraw on a slider move.
"""

from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from workshop_lib import simulate
from workshop_lib.model.chain import dataset_geometry, integrate_activation
from workshop_lib.model.functions import ModelFunctions, student_functions
from workshop_lib.teaching import explorers, plots
from workshop_lib.teaching.notebook import ExerciseNotReady


@pytest.fixture(scope="module")
def results(dataset, solution_functions):
    return simulate(dataset, solution_functions)


def handout_increment(tau_act, tau_deact, gain):
    """The handout's activation increment with other constants (for comparison only)."""
    def increment(e, a, dt):
        shape = 0.5 + gain * a
        tau = np.where(e > a, tau_act * shape, tau_deact / shape)
        return (e - a) / tau * dt
    return increment


def handout_force_length(l_bar, a, width, shift):
    return np.exp(-(((l_bar - (1 + shift * (1 - a))) / width) ** 2))


def labelled(figure):
    """Every axis has a y label and a title (its own or the figure's); the last an x label."""
    for axis in figure.axes:
        assert axis.get_ylabel(), f"axis without y label in {figure}"
        assert axis.get_title() or figure.get_suptitle() or axis.get_title(loc="left")
    assert figure.axes[-1].get_xlabel(), "bottom axis without x label"
    return True


def series(axis):
    """Every (x, y) an axis draws: its lines and its scatter points."""
    drawn = [(np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float))
             for line in axis.get_lines()]
    drawn += [(c.get_offsets()[:, 0], c.get_offsets()[:, 1]) for c in axis.collections
              if len(c.get_offsets())]
    return drawn


def draws(axis, x, y, rtol=0.0):
    """True when the axis draws y against x (bit for bit, or within rtol)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    return any(dx.shape == x.shape and dy.shape == y.shape and np.array_equal(dx, x)
               and (np.array_equal(dy, y, equal_nan=True) if not rtol else
                    np.allclose(dy, y, rtol=rtol, atol=0))
               for dx, dy in series(axis))


def test_every_figure_of_the_original_and_the_summary(dataset, results, solution_functions):
    """Each figure is labelled, renders, and plots the data its title names (and, where the
    figure shows a step of the model, values that obey that step's equation)."""
    from workshop_lib.data.formats import EXTENSOR_GROUP, FLEXOR_GROUP, muscle_group
    from workshop_lib.model import handout

    t = results.time
    column = {name: results.muscle(name) for name in ("EDCL", "EDM", "FCU")}
    driven = [i for i, name in enumerate(results.muscles) if muscle_group(name) != "intrinsic"]
    figures = {
        "muscle_properties": plots.muscle_properties(dataset),
        "raw_and_envelope_emg": plots.raw_and_envelope_emg(dataset),
        "emg_envelopes": plots.emg_envelopes(results),
        "activations": plots.activations(results),
        "normalised_length (EDCL)": plots.normalised_length(results, "EDCL"),
        "force_length_curves": plots.force_length_curves(solution_functions.force_length_factor,
                                                         results=results),
        "muscle_force (EDM)": plots.muscle_force(results, "EDM"),
        "muscle_torques": plots.muscle_torques(results),
        "total_torques": plots.total_torques(results),
        "stiffness flexion": plots.stiffness(results, "flexion"),
        "stiffness deviation": plots.stiffness(results, "deviation"),
        "chain": plots.chain(results, "FCU"),
    }
    for name, figure in figures.items():
        assert isinstance(figure, Figure), name
        assert labelled(figure), name
        figure.canvas.draw()  # renders headless without error
    axes = {name: figure.axes for name, figure in figures.items()}

    left, right = axes["muscle_properties"]
    assert draws(left, np.arange(43), dataset.F0M)
    assert draws(right, dataset.l0M * 100, dataset.lsT * 100)
    for panel in axes["raw_and_envelope_emg"]:      # each raw channel, centred, in grey
        raw = [(x, y) for x, y in series(panel) if np.array_equal(x, dataset.time)]
        assert len(raw) >= 4 and not any(np.allclose(y, 0) for _, y in raw)
    for group in (FLEXOR_GROUP, EXTENSOR_GROUP):
        assert draws(axes["emg_envelopes"][0], t, results.emg[:, group])
        assert draws(axes["activations"][0], t, results.activation[:, group])
    assert draws(axes["normalised_length (EDCL)"][0], t, results.l_norm[:, column["EDCL"]])

    curves, over_time = axes["force_length_curves"]
    l_bar = np.linspace(0.3, 1.8, 301)
    for a in (0.0, 0.5, 1.0):                        # the handout's Gaussian, transcribed here
        assert draws(curves, l_bar, handout_force_length(l_bar, a, handout.FL_WIDTH,
                                                         handout.FL_OPTIMUM_SHIFT), rtol=1e-12)
    assert draws(curves, results.l_norm[:, column["EDCL"]],
                 results.force_length[:, column["EDCL"]])
    assert draws(over_time, t, results.force_length[:, column["EDCL"]])

    top, bottom = axes["muscle_force (EDM)"]
    edm = column["EDM"]
    assert draws(top, t, results.muscle_activation[:, edm])
    assert draws(top, t, results.force_length[:, edm])
    # F^M = F0M·a·F_FL: the force drawn is the product of the two curves above it.
    assert draws(bottom, t, dataset.F0M[edm] * results.muscle_activation[:, edm]
                 * results.force_length[:, edm], rtol=1e-12)

    for panel, torques in zip(axes["muscle_torques"], (results.torque_flexion_muscles,
                                                       results.torque_deviation_muscles)):
        lines = panel.get_lines()
        for i in driven:
            assert draws(panel, t, torques[:, i]), results.muscles[i]
        coloured = {line.get_color() for line in lines}
        assert {plots.GROUP_COLOURS["flexor"], plots.GROUP_COLOURS["extensor"]} <= coloured

    total = axes["total_torques"][0]
    assert "N·m" in total.get_ylabel()
    # The net torques are the sums of the per-muscle torques over the 43 muscles.
    assert draws(total, t, results.torque_flexion_muscles.sum(axis=1), rtol=1e-12)
    assert draws(total, t, results.torque_deviation_muscles.sum(axis=1), rtol=1e-12)

    for axis_name in ("flexion", "deviation"):
        fd, analytic, short_range = axes[f"stiffness {axis_name}"]
        assert draws(fd, t[1:], getattr(results, f"stiffness_{axis_name}_fd"))
        assert draws(analytic, t, getattr(results, f"stiffness_{axis_name}_analytic"))
        assert draws(short_range, t, getattr(results, f"stiffness_{axis_name}_short_range"))
        assert np.all(getattr(results, f"stiffness_{axis_name}_short_range") >= 0)

    fcu = column["FCU"]
    e, a, l_norm, force_length, force, torque = axes["chain"]
    assert draws(e, t, results.emg[:, FLEXOR_GROUP])     # FCU is a flexor
    assert draws(a, t, results.muscle_activation[:, fcu])
    assert draws(l_norm, t, results.l_norm[:, fcu])
    assert draws(force_length, t, results.force_length[:, fcu])
    assert draws(force, t, results.muscle_force[:, fcu])
    # T = L·F^M for that muscle.
    assert draws(torque, t, results.L_flex[:, fcu] * results.muscle_force[:, fcu], rtol=1e-12)


def test_pipeline_diagram_names_the_four_exercises():
    figure = plots.pipeline_diagram()
    text = " ".join(t.get_text() for t in figure.axes[0].texts)
    for name in ("activation_increment", "normalized_fibre_length", "force_length_factor",
                 "muscle_torques"):
        assert name in text


def test_activation_explorer_reproduces_the_pipeline_at_handout_values(dataset, results,
                                                                       solution_functions):
    explorer = explorers.ActivationExplorer(dataset, solution_functions)
    activation, torque = explorer.update(**explorer.defaults)
    np.testing.assert_array_equal(activation, results.activation)
    np.testing.assert_allclose(torque, results.torque_flexion, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("tau_act, tau_deact, gain", [(0.02, 0.03, 2.0), (0.005, 0.1, 0.0),
                                                      (0.01, 0.04, 3.0)])
def test_activation_explorer_follows_the_equation_with_other_constants(
        dataset, solution_functions, tau_act, tau_deact, gain):
    explorer = explorers.ActivationExplorer(dataset, solution_functions)
    activation, _ = explorer.compute(tau_act, tau_deact, gain)
    expected = integrate_activation(handout_increment(tau_act, tau_deact, gain),
                                    dataset_geometry(dataset)["emg"], dataset.time)
    np.testing.assert_allclose(activation, expected, rtol=1e-9, atol=1e-12)


def test_force_length_explorer_follows_the_equation(dataset, results, solution_functions):
    explorer = explorers.ForceLengthExplorer(dataset, solution_functions)
    curve, torque = explorer.update(**explorer.defaults)
    np.testing.assert_allclose(torque, results.torque_flexion, rtol=1e-12, atol=1e-12)
    for width, shift, a in [(0.3, 0.3, 0.7), (0.6, 0.0, 0.0), (0.45, 0.15, 1.0)]:
        curve, torque = explorer.update(width, shift, a)
        np.testing.assert_allclose(
            curve, handout_force_length(explorer.curve_l_norm, a, width, shift), rtol=1e-12)
        # The torque with the reshaped curve, recomputed from the pipeline's own arrays.
        force_length = handout_force_length(results.l_norm, results.muscle_activation, width,
                                            shift)
        expected = np.sum(results.L_flex * dataset.F0M * results.muscle_activation
                          * force_length, axis=1)
        np.testing.assert_allclose(torque, expected, rtol=1e-9, atol=1e-9)


def test_slider_moves_redraw_and_reset_restores(dataset, solution_functions):
    explorer = explorers.ActivationExplorer(dataset, solution_functions)
    initial = explorer.image.value
    assert initial[:8] == b"\x89PNG\r\n\x1a\n"
    explorer.sliders["tau_deact"].value = 0.12       # as the browser does: through the widget
    moved = explorer.image.value
    assert moved != initial
    explorer.reset()
    assert explorer.values() == explorer.defaults
    assert explorer.image.value == initial

    fl = explorers.ForceLengthExplorer(dataset, solution_functions)
    before = fl.image.value
    fl.sliders["width"].value = 0.3
    assert fl.image.value != before
    fl.reset()
    assert fl.image.value == before


def test_explorers_stop_with_the_stub_message(dataset):
    stubs = student_functions()
    with pytest.raises(ExerciseNotReady, match="not implemented yet: edit workshop_lib/"
                                               "exercises.py, function activation_increment"):
        explorers.ActivationExplorer(dataset, stubs)
    with pytest.raises(ExerciseNotReady, match="function normalized_fibre_length"):
        explorers.ForceLengthExplorer(dataset, stubs)


def test_torque_panel_says_which_exercise_is_missing(dataset, solution_functions):
    """After exercise 1 only, the activation explorer works and names the missing function."""
    stubs = student_functions()
    only_first = ModelFunctions(activation_increment=solution_functions.activation_increment,
                                normalized_fibre_length=stubs.normalized_fibre_length,
                                force_length_factor=stubs.force_length_factor,
                                muscle_torques=stubs.muscle_torques, origin="mixed")
    explorer = explorers.ActivationExplorer(dataset, only_first)
    assert explorer.torque_line is None
    assert "function normalized_fibre_length" in explorer.torque_note
    activation, torque = explorer.update(0.02, 0.04, 1.5)
    assert torque is None and activation.shape == (dataset.n_samples, 2)


def test_explorer_uses_the_model_it_is_given(dataset, solution_functions):
    """A (buggy) student function is explored as it is: the explorer holds no reference."""
    doubled = ModelFunctions(
        activation_increment=lambda e, a, dt: 2 * solution_functions.activation_increment(
            e, a, dt),
        normalized_fibre_length=solution_functions.normalized_fibre_length,
        force_length_factor=solution_functions.force_length_factor,
        muscle_torques=solution_functions.muscle_torques, origin="doubled")
    explorer = explorers.ActivationExplorer(dataset, doubled)
    activation, _ = explorer.update(**explorer.defaults)
    expected = integrate_activation(doubled.activation_increment,
                                    dataset_geometry(dataset)["emg"], dataset.time)
    np.testing.assert_array_equal(activation, expected)


def test_the_fibre_length_figure_does_not_answer_its_question(results):
    """Notebook 02 asks whether EDCL lengthens or shortens: the title must not say."""
    title = plots.normalised_length(results, "EDCL").axes[0].get_title()
    assert "EDCL" in title and "extensor" in title
    assert not any(word in title for word in ("lengthens", "shortens", "flexes", "extends"))


def test_the_physiology_chain_names_what_is_measured():
    figure = plots.physiology_chain()
    texts = [text.get_text() for text in figure.axes[0].texts]
    assert len(texts) == 7 and "recorded" in texts[1] and "motion" in texts[-1]


def test_an_explorer_follows_the_saved_file_and_says_why_it_cannot_draw(dataset, tmp_path):
    """Built on the student's live file: a slider move uses the file as saved; a file saved
    with a mistake gives one line under the sliders, not a callback traceback."""
    from workshop_lib.model.functions import StudentModel

    solution = (Path(__file__).resolve().parents[1] / "solutions" / "exercises.py").read_text()
    student_file = tmp_path / "exercises.py"
    student_file.write_text(solution)
    explorer = explorers.ActivationExplorer(dataset, StudentModel(student_file))
    before = explorer.image.value
    student_file.write_text(solution.replace("return (emg - a) / tau * dt",
                                             "return 2 * (emg - a) / tau * dt"))
    explorer.sliders["tau_act"].value = 0.02
    assert explorer.status.value == "" and explorer.image.value != before
    moved = explorer.image.value
    student_file.write_text(solution.replace("def activation_increment(emg, a, dt):",
                                             "def activation_increment(emg, a, dt)"))
    explorer.sliders["tau_act"].value = 0.03
    assert "has a syntax error on line" in explorer.status.value
    assert explorer.image.value == moved


def test_the_explorers_legends_cover_no_curve(dataset, solution_functions):
    """Issue 35, item 8: each legend sits where no curve is drawn (the flexor peak was under
    the activation panel's legend), at the handout's values and after a slider move."""
    def covered(explorer):
        explorer.figure.canvas.draw()
        found = []
        for axis in explorer.figure.axes:
            legend = axis.get_legend()
            if legend is None:
                continue
            box = legend.get_window_extent()
            for line in axis.get_lines():
                points = line.get_transform().transform(line.get_xydata())
                inside = ((points[:, 0] > box.x0) & (points[:, 0] < box.x1)
                          & (points[:, 1] > box.y0) & (points[:, 1] < box.y1))
                if inside.any() and line.get_label() != "_nolegend_":
                    found.append(f"{axis.get_title()[:30]}: {line.get_label()}")
        return found

    for explorer in (explorers.ActivationExplorer(dataset, solution_functions),
                     explorers.ForceLengthExplorer(dataset, solution_functions)):
        assert not covered(explorer), covered(explorer)
        first = next(iter(explorer.sliders.values()))
        first.value = first.max
        assert not covered(explorer), covered(explorer)
