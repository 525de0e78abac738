"""What right looks like: after each check, a small figure of the reference's result on the
notebook's own dataset, so a student can compare the figure their function makes with it.

The curves come from the checks' reference (:func:`workshop_lib.checks.reference.load_reference`:
live from ``solutions/`` in the instructor's tree, the baked numbers in the student release and
the JupyterLite site), never from a function a student could read: the figure shows the
result, not the code. Where there is no reference for the dataset (a team's own recording in
the release), one line says so instead of a figure.
"""

from __future__ import annotations

import numpy as np

from ..checks.reference import ReferenceUnavailable, load_reference
from ..data.formats import GROUP_NAMES, muscle_group
from ..model.exercise_spec import FIGURE_CURVES, SPECS, ExpectedFigure
from .plots import GROUP_COLOURS, LENGTH_MUSCLE, _group_legend, _time_axis, new_figure

#: What each graded exercise's expected figure shows: its spec's
#: :class:`~workshop_lib.model.exercise_spec.ExpectedFigure`, by function name.
SHOWN: dict[str, ExpectedFigure] = {spec.name: spec.expected_figure for spec in SPECS
                                    if spec.expected_figure is not None}
#: The colours of a ``"sum"`` figure's curves, in the order of its arrays (matplotlib's
#: cycle for any more).
SUM_COLOURS = ("k", "tab:green")
#: The legend right of the axes, off the curves.
OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0}


def _reference_case(dataset):
    try:
        return load_reference().for_dataset(dataset), None
    except ReferenceUnavailable as error:
        return None, str(error)


def _named(text: str) -> str:
    """A title or label with ``{muscle}`` named: a ``"muscle"`` figure follows the muscle of
    the notebooks' own figures of sections 2 and 3 (plots.LENGTH_MUSCLE)."""
    return text.replace("{muscle}", LENGTH_MUSCLE)


def _draw(axis, shown: ExpectedFigure, expected, dataset) -> None:
    """The curves of ``shown`` from the reference's arrays ``expected``."""
    time = np.asarray(dataset.time)
    if shown.curves == "groups":
        for name in shown.arrays:
            for column, group in enumerate(GROUP_NAMES):
                axis.plot(time, expected[name][:, column], color=GROUP_COLOURS[group], lw=1)
        _group_legend(axis, fontsize=8, **OUTSIDE)
    elif shown.curves == "sum":
        for index, (name, label) in enumerate(zip(shown.arrays, shown.labels, strict=True)):
            colour = SUM_COLOURS[index] if index < len(SUM_COLOURS) else None   # the cycle's
            axis.plot(time, expected[name].sum(axis=1), color=colour, lw=1, label=label)
        axis.axhline(0, color="0.7", lw=0.6)       # signed: + flexion / ulnar, − the others
        axis.legend(fontsize=8, **OUTSIDE)
    elif shown.curves == "muscle":
        column = list(dataset.muscles).index(LENGTH_MUSCLE)
        for name in shown.arrays:
            axis.plot(time, expected[name][:, column],
                      color=GROUP_COLOURS[muscle_group(LENGTH_MUSCLE)], lw=1)
    else:
        raise ValueError(f"ExpectedFigure.curves: {shown.curves!r}, expected one of "
                         f"{', '.join(FIGURE_CURVES)}")


def expected_output(dataset, function_name):
    """The expected-output figure of one exercise on ``dataset``, or None after printing one
    line saying why there is none.

    Parameters
    ----------
    dataset : Dataset
        The notebook's dataset (the figure is of the same samples the student's run uses).
    function_name : str
        One of :data:`SHOWN` (a graded exercise).

    Returns
    -------
    matplotlib.figure.Figure or None
    """
    if function_name not in SHOWN:
        raise ValueError(f"no expected-output figure for {function_name!r}: one of "
                         f"{', '.join(SHOWN)}")
    case, why = _reference_case(dataset)
    if case is None:
        print(f"no expected-output figure: {why or 'the reference does not know this dataset'}")
        return None
    shown = SHOWN[function_name]
    figure, axes = new_figure(width=7.0, height=2.3)
    axis = axes[0, 0]
    _draw(axis, shown, case.expected, dataset)
    axis.set_title(f"Expected ({function_name} right): {_named(shown.title)}", fontsize=10)
    axis.set_ylabel(_named(shown.ylabel))
    _time_axis(axis)
    return figure
