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
from ..model.functions import EXERCISE_NAMES
from .plots import GROUP_COLOURS, LENGTH_MUSCLE, _group_legend, _time_axis, new_figure

#: What each graded exercise's expected figure shows: (title, y-axis label), in the specs'
#: order (model.exercise_spec: the exercises' names are declared there only).
SHOWN = dict(zip(EXERCISE_NAMES, (
    ("activation a of the two EMG groups", "active state a (–)"),
    (f"normalised fibre length of {LENGTH_MUSCLE}", r"$\bar l$ of " + LENGTH_MUSCLE + " (–)"),
    (f"force-length factor of {LENGTH_MUSCLE} over the task",
     r"$F_{FL}$ of " + LENGTH_MUSCLE + " (–)"),
    ("net wrist torques (sum over the 43 muscles)", "torque (N·m)"),
), strict=True))
#: The legend right of the axes, off the curves.
OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0}


def _reference_case(dataset):
    try:
        return load_reference().for_dataset(dataset), None
    except ReferenceUnavailable as error:
        return None, str(error)


def expected_output(dataset, function_name):
    """The expected-output figure of one exercise on ``dataset``, or None after printing one
    line saying why there is none.

    Parameters
    ----------
    dataset : Dataset
        The notebook's dataset (the figure is of the same samples the student's run uses).
    function_name : str
        One of :data:`SHOWN`.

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
    expected = case.expected
    title, ylabel = SHOWN[function_name]
    figure, axes = new_figure(width=7.0, height=2.3)
    axis = axes[0, 0]
    time = np.asarray(dataset.time)
    if function_name == "activation_increment":
        for column, group in enumerate(("flexor", "extensor")):
            axis.plot(time, expected["activation"][:, column], color=GROUP_COLOURS[group],
                      lw=1)
        _group_legend(axis, fontsize=8, **OUTSIDE)
    elif function_name == "muscle_torques":
        axis.plot(time, expected["torque_flexion"].sum(axis=1), color="k", lw=1,
                  label="flexion (+)\n/ extension (−)")
        axis.plot(time, expected["torque_deviation"].sum(axis=1), color="tab:green", lw=1,
                  label="ulnar (+)\n/ radial (−)")
        axis.axhline(0, color="0.7", lw=0.6)
        axis.legend(fontsize=8, **OUTSIDE)
    else:
        name = "l_norm" if function_name == "normalized_fibre_length" else "force_length"
        column = list(dataset.muscles).index(LENGTH_MUSCLE)
        axis.plot(time, expected[name][:, column], color=GROUP_COLOURS["extensor"], lw=1)
    axis.set_title(f"Expected ({function_name} right): {title}", fontsize=10)
    axis.set_ylabel(ylabel)
    _time_axis(axis)
    return figure
