"""What the figures show a student, drawn and measured (issue 24 item 12): no literal carets
(mathtext instead), no text overlapping other text or an axis label, legible box text and
legend colours told apart, and the expected-output figure of every check."""

import re

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb
from matplotlib.text import Text

from workshop_lib import simulate
from workshop_lib.model.functions import ModelFunctions, student_functions
from workshop_lib.teaching import explorers, plots


@pytest.fixture(scope="module")
def results(dataset, solution_functions):
    return simulate(dataset, solution_functions)


def drawn_texts(figure):
    """Every visible, non-empty Text of a drawn figure, with its box in pixels."""
    FigureCanvasAgg(figure).draw()
    renderer = figure.canvas.get_renderer()
    texts = [t for t in figure.findobj(Text) if t.get_visible() and t.get_text().strip()]
    return [(t, t.get_window_extent(renderer)) for t in texts]


def outside_mathtext(text):
    return re.sub(r"\$[^$]*\$", "", text)


def test_no_literal_caret_in_any_figure(dataset, results, solution_functions):
    figures = [plots.physiology_chain(), plots.pipeline_diagram(),
               plots.normalised_length(results), plots.muscle_force(results),
               plots.chain(results)]
    for figure in figures:
        for text, _ in drawn_texts(figure):
            assert "^" not in outside_mathtext(text.get_text()), text.get_text()


def test_the_physiology_chain_is_legible_and_its_two_colours_differ():
    figure = plots.physiology_chain()
    texts = drawn_texts(figure)
    boxes = [t for t, _ in texts if "\n" in t.get_text()]
    assert len(boxes) == len(plots.PHYSIOLOGY_CHAIN)
    assert min(t.get_fontsize() for t in boxes) >= 9
    legend = figure.axes[0].get_legend()
    colours = [np.array(to_rgb(patch.get_facecolor())) for patch in legend.get_patches()]
    # Two pastel colours 0.04 apart in RGB looked the same; blue and orange differ clearly.
    assert np.abs(colours[0] - colours[1]).max() >= 0.2, colours
    # No box's text runs out of its box (into the arrows or the next box).
    renderer = figure.canvas.get_renderer()
    for patch in figure.axes[0].patches:
        if not hasattr(patch, "get_boxstyle"):
            continue
        inside = [extent for _, extent in texts
                  if patch.get_window_extent(renderer).contains(*extent.p0)]
        for extent in inside:
            assert patch.get_window_extent(renderer).width >= extent.width


def overlapping(extents):
    return [(a, b) for i, a in enumerate(extents) for b in extents[i + 1:]
            if a.overlaps(b)]


def test_the_tornado_labels_do_not_overlap(dataset, solution_functions):
    from workshop_lib.teaching.sensitivity import sensitivity_study, tornado_figure

    figure = tornado_figure(sensitivity_study(dataset, solution_functions))
    texts = drawn_texts(figure)
    for axis in figure.axes:
        labels = [extent for text, extent in texts
                  if text.axes is axis and text not in axis.get_yticklabels()
                  and text not in axis.get_xticklabels() and text is not axis.title
                  and text is not axis.xaxis.label]
        assert len(labels) >= 10
        assert not overlapping(labels), "two value labels of the tornado overlap"


def test_the_explorers_placeholder_stays_off_the_axis_labels(dataset, solution_functions):
    stubs = student_functions()
    three = ModelFunctions(activation_increment=solution_functions.activation_increment,
                           normalized_fibre_length=solution_functions.normalized_fibre_length,
                           force_length_factor=solution_functions.force_length_factor,
                           muscle_torques=stubs.muscle_torques, origin="mixed")
    explorer = explorers.ForceLengthExplorer(dataset, three)
    texts = drawn_texts(explorer.figure)
    (note,) = [extent for text, extent in texts
               if text.get_text().startswith("torque not available yet")]
    others = [extent for text, extent in texts if not text.get_text().startswith("torque")]
    assert not [other for other in others if note.overlaps(other)]
    panel = next(axis for axis in explorer.figure.axes if not axis.get_yticks().size)
    renderer = explorer.figure.canvas.get_renderer()
    box = panel.get_window_extent(renderer)
    assert box.x0 <= note.x0 and note.x1 <= box.x1, "the note runs out of its panel"


@pytest.mark.parametrize("function", ["activation_increment", "normalized_fibre_length",
                                      "force_length_factor", "muscle_torques"])
def test_what_right_looks_like_is_the_reference(dataset, results, function):
    """The expected-output figure draws the reference's numbers for this dataset (here equal
    to the solution's run) and says what it is."""
    from workshop_lib.teaching.expected import expected_output

    figure = expected_output(dataset, function)
    (axis,) = figure.axes
    assert axis.get_title().startswith(f"Expected ({function} right)")
    drawn = [line.get_ydata() for line in axis.get_lines() if len(line.get_ydata()) > 2]
    column = list(dataset.muscles).index("EDCL")
    wanted = {"activation_increment": [results.activation[:, 0], results.activation[:, 1]],
              "normalized_fibre_length": [results.l_norm[:, column]],
              "force_length_factor": [results.force_length[:, column]],
              "muscle_torques": [results.torque_flexion, results.torque_deviation]}[function]
    assert len(drawn) == len(wanted)
    for got, want in zip(drawn, wanted):
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
    ticks = set(axis.get_xticklabels()) | set(axis.get_yticklabels())
    assert not overlapping([extent for text, extent in drawn_texts(figure)
                            if text not in ticks])
