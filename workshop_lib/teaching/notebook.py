"""Notebook helpers: the one-line setup of every notebook and a clean stop at an exercise.

The first code cell of each notebook is::

    from workshop_lib.teaching.notebook import setup, run
    dataset, model = setup()

``setup`` picks the model from $WORKSHOP_MODEL ('solution' for instructors and CI, default
'student'), loads the dataset with the loader's own search (``load_posed_dataset()``: the
workshop subject posed by the recording's convention when it has been built beside the
workshop's files, else the folder as found), and prints one plain line with the data source,
its angle convention (and why that dataset) and the mode, then every note of the dataset (e.g. that
the synthetic demo subject is in use), and a note when the kernel runs outside any copy of the
workbook (no ``workshop_lib/exercises.py`` in its folder or the parent: on a shared install
the student's file is found from there, see :mod:`workshop_lib.data.places`).

Driver cells run the model with :func:`run` (or any code inside ``with guard():``). A
:class:`~workshop_lib.errors.WorkshopError`, e.g. a stub's "not implemented yet: edit
workshop_lib/exercises.py, function X", becomes :class:`ExerciseNotReady`, which Jupyter shows
as that one line instead of a traceback through the pipeline, and which stops a run-all (and
nbclient/nbval) at that cell.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys

import numpy as np

from ..checks.progress import RunningNotice
from ..data.places import EXERCISES_ENV_VAR, project_dir
from ..data.posing import load_posed_dataset
from ..data.reading import Dataset
from ..errors import WorkshopError
from ..model.chain import Results, simulate
from ..model.functions import (
    MODEL_ENV_VAR,
    ModelFunctions,
    StudentModel,
    call_exercise,
    get_model_functions,
)
from ..model.memory import keep_freed_memory
from ..model.student_code import PrintCounter, count_prints
from .cell_messages import install_cell_messages

#: Modes a notebook can run in.
MODES = ("student", "solution")


class ExerciseNotReady(Exception):
    """Stops a notebook at a cell whose exercise (or data) is not ready, with one line.

    IPython shows exceptions that define ``_render_traceback_`` with the lines it returns,
    so the student sees the message, not the frames of the pipeline.
    """

    def _render_traceback_(self):
        return [f"✗ {self}",
                "(fix it, save the file, then run this cell again: every cell reads "
                "exercises.py as saved)"]


@contextlib.contextmanager
def guard():
    """Turn a WorkshopError raised inside the block into a one-line ExerciseNotReady."""
    try:
        yield
    except WorkshopError as error:
        raise ExerciseNotReady(str(error)) from None


def model_mode():
    """The notebook mode from $WORKSHOP_MODEL: 'student' (default) or 'solution'."""
    mode = (os.environ.get(MODEL_ENV_VAR) or "student").strip()
    if mode not in MODES:
        raise ExerciseNotReady(f"{MODEL_ENV_VAR}={mode!r}: expected 'student' or 'solution'")
    return mode


def setup(data: str | os.PathLike | None = None
          ) -> tuple[Dataset, ModelFunctions | StudentModel]:
    """Load the dataset and the model for this notebook; print where they come from.

    Parameters
    ----------
    data : str or Path, optional
        Data folder; default: the loader's own search ($WORKSHOP_DATA, Input_data/, ...).

    Returns
    -------
    (Dataset, ModelFunctions)
    """
    mode = model_mode()
    keep_freed_memory()
    install_cell_messages()
    # The loader announces the demo subject on stderr; here it is printed with the notes.
    announced = io.StringIO()
    with guard(), contextlib.redirect_stderr(announced):
        dataset, pose = load_posed_dataset(data)
        model = get_model_functions(mode)
    for line in announced.getvalue().splitlines():
        if line.strip() and line not in dataset.notes:
            print(line, file=sys.stderr)
    duration = dataset.time[-1] - dataset.time[0]
    print(f"data: {dataset.source} ({len(dataset.muscles)} muscles, {dataset.n_samples} "
          f"samples, {duration:.1f} s; {pose}) | model: {mode} ({model.origin})")
    for note in dataset.notes:
        print(note)
    if isinstance(model, StudentModel) and project_dir() is None \
            and not os.environ.get(EXERCISES_ENV_VAR):
        print(f"note: no workshop_lib/exercises.py in this folder or its parent, so these "
              f"cells use {model.path}: to use yours, open the notebooks of your own copy")
    return dataset, model


def run(dataset: Dataset, model: ModelFunctions, until: str = "stiffness",
        **options) -> Results:
    """Run the model up to a stage, stopping cleanly (one line) at an exercise not ready.

    Parameters
    ----------
    until : str
        The last stage, one of :data:`workshop_lib.model.STAGES`: a section needs only the
        exercises before its stage ("fibre_length" needs exercise 2 alone). Default: all.
    **options
        Passed to :func:`workshop_lib.model.simulate` (e.g. ``matlab_compatible=True``).

    Returns
    -------
    Results
        With the stages after ``until`` left None.
    """
    printed = PrintCounter(keep=PRINTED_SHOWN_CHARACTERS)
    try:
        with RunningNotice("running the model with your functions"), guard(), \
                count_prints(printed):
            return simulate(dataset, model, until, **options)
    except KeyboardInterrupt:
        raise ExerciseNotReady("interrupted (Kernel > Interrupt): did one of your functions "
                               "loop without end? check(...) names it") from None
    finally:
        _summarise_prints(printed)


#: How much of what the student's functions print while ``run`` runs is shown (characters).
PRINTED_SHOWN_CHARACTERS = 600
PRINTED_SHOWN_LINES = 10


def _summarise_prints(printed: PrintCounter) -> None:
    """Show the first lines the functions printed and one line that says how much in all
    (a print inside activation_increment runs 16 000 times)."""
    if not printed.characters:
        return
    head = printed.head
    if printed.characters <= PRINTED_SHOWN_CHARACTERS:
        print(head, end="" if head.endswith("\n") else "\n")
        return
    shown = "".join(head[:head.rfind("\n") + 1].splitlines(keepends=True)[:PRINTED_SHOWN_LINES])
    shown = shown or head + "\n"
    print(shown, end="")
    print(f"… your functions printed {printed.lines} lines ({printed.characters} characters) "
          f"while the model ran: only the first {shown.count(chr(10))} are shown (a print in "
          f"an exercise function runs once per call, 16 000 times in the activation's loop)")


def exercise(model, name):
    """The model's function ``name``, called through the pipeline's checks, for a demo cell.

    A stub or a broken result stops the cell with one line (ExerciseNotReady), like ``run``.
    """

    def guarded(*args):
        with guard():
            # Looked up at each call: the student's file as saved now, not when the cell ran.
            return call_exercise(name, model.get(name), *args)

    guarded.__name__ = name
    return guarded


def _unit(name):
    if name.endswith("_fd"):
        return "N·m² per unit l̄"
    for prefix, unit in (("torque", "N·m"), ("stiffness", "N·m/rad"), ("muscle_force", "N")):
        if name.startswith(prefix):
            return unit
    return ""


def _extremes(label, values, time, unit):
    """One line: largest and smallest value with their times (4 significant digits)."""
    high, low = int(np.nanargmax(values)), int(np.nanargmin(values))
    unit = f" {unit}" if unit else ""
    return (f"{label}: max {values[high]:.4g}{unit} at t = {time[high]:.3f} s, "
            f"min {values[low]:.4g}{unit} at t = {time[low]:.3f} s")


def print_peaks(results, names=("torque_flexion", "torque_deviation")):
    """Print the extremes of one-value-per-sample Results arrays (e.g. the torques).

    Four significant digits: enough to catch a regression, few enough to be stable.
    """
    for name in names:
        values = np.asarray(getattr(results, name))
        # The finite-difference stiffness has N-1 values, between samples 1..N-1.
        print(_extremes(name, values, results.time[-values.shape[0]:], _unit(name)))


def print_group_peaks(results, attribute):
    """Print the extremes of an (N, 2) array (emg, activation) for the flexor and extensor."""
    values = getattr(results, attribute)
    for column, group in enumerate(("flexor", "extensor")):
        print(_extremes(f"{group} {attribute}", values[:, column], results.time, ""))


def print_muscle_peaks(results, attribute, muscles):
    """Print the extremes of an (N, 43) array for the named muscles."""
    values = getattr(results, attribute)
    for name in muscles:
        print(_extremes(f"{name} {attribute}", values[:, results.muscle(name)], results.time,
                        _unit(attribute)))
