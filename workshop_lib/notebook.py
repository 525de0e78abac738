"""Notebook helpers: the one-line setup of every notebook and a clean stop at an exercise.

The first code cell of each notebook is::

    from workshop_lib.notebook import setup, run
    dataset, model = setup()

``setup`` picks the model from $WORKSHOP_MODEL ('solution' for instructors and CI, default
'student'), loads the dataset with the loader's own search (``load_dataset()``), and prints
one plain line with the data source and the mode, then every note of the dataset (e.g. that
the synthetic demo subject is in use).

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
from dataclasses import dataclass

import numpy as np

from .data import load_dataset
from .errors import WorkshopError
from .model import MODEL_ENV_VAR, get_model_functions
from .pipeline import (call_exercise, dataset_geometry, integrate_activation,
                       map_activations_to_muscles, simulate)

#: Modes a notebook can run in.
MODES = ("student", "solution")


class ExerciseNotReady(Exception):
    """Stops a notebook at a cell whose exercise (or data) is not ready, with one line.

    IPython shows exceptions that define ``_render_traceback_`` with the lines it returns,
    so the student sees the message, not the frames of the pipeline.
    """

    def _render_traceback_(self):
        return [f"✗ {self}",
                "(fix it, then run this cell again: edits to exercises.py are picked up "
                "automatically)"]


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


def setup(data=None):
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
    # The loader announces the demo subject on stderr; here it is printed with the notes.
    announced = io.StringIO()
    with guard(), contextlib.redirect_stderr(announced):
        dataset = load_dataset(data)
        model = get_model_functions(mode)
    for line in announced.getvalue().splitlines():
        if line.strip() and line not in dataset.notes:
            print(line, file=sys.stderr)
    duration = dataset.time[-1] - dataset.time[0]
    print(f"data: {dataset.source} ({len(dataset.muscles)} muscles, {dataset.n_samples} "
          f"samples, {duration:.1f} s) | model: {mode} ({model.origin})")
    for note in dataset.notes:
        print(note)
    return dataset, model


#: Stages a notebook can stop the model after, in the order of the chain.
STAGES = ("activation", "fibre_length", "force_length", "muscle_force")


@dataclass
class PartialResults:
    """The first stages of the model, for a section whose later exercises are not done yet.

    Same names and units as :class:`~workshop_lib.pipeline.Results`; stages not computed are
    None.
    """

    time: np.ndarray
    muscles: tuple
    emg: np.ndarray
    activation: np.ndarray | None = None
    muscle_activation: np.ndarray | None = None
    l_norm: np.ndarray | None = None
    force_length: np.ndarray | None = None
    muscle_force: np.ndarray | None = None

    def muscle(self, name):
        return self.muscles.index(name)


def run(dataset, model, until=None, **options):
    """Run the model, stopping cleanly (one line) at an exercise that is not ready.

    Parameters
    ----------
    until : {'activation', 'fibre_length', 'force_length', 'muscle_force'}, optional
        Stop after this stage, so a section needs only the exercises before it:
        'fibre_length' needs exercise 2 alone; the others need exercise 1 and those up to
        the stage. Default: the whole model, ``simulate(dataset, model, **options)``.

    Returns
    -------
    Results, or PartialResults when ``until`` is given.
    """
    with guard():
        if until is None:
            return simulate(dataset, model, **options)
        if until not in STAGES:
            raise ValueError(f"until={until!r}: expected one of {', '.join(STAGES)}")
        n, m = dataset.n_samples, len(dataset.muscles)
        partial = PartialResults(time=dataset.time, muscles=dataset.muscles,
                                 emg=dataset_geometry(dataset)["emg"])
        if until != "fibre_length":
            partial.activation = integrate_activation(model.activation_increment, partial.emg,
                                                      dataset.time, **options)
            partial.muscle_activation = map_activations_to_muscles(partial.activation,
                                                                   dataset.muscles)
        if until == "activation":
            return partial
        partial.l_norm = call_exercise("normalized_fibre_length", model.normalized_fibre_length,
                                       dataset.lMT, dataset.lsT, dataset.l0M,
                                       expected_shape=(n, m))
        if until == "fibre_length":
            return partial
        partial.force_length = call_exercise("force_length_factor", model.force_length_factor,
                                             partial.l_norm, partial.muscle_activation,
                                             expected_shape=(n, m))
        if until == "muscle_force":
            partial.muscle_force = dataset.F0M * partial.muscle_activation * partial.force_length
        return partial


def exercise(model, name):
    """The model's function ``name``, called through the pipeline's checks, for a demo cell.

    A stub or a broken result stops the cell with one line (ExerciseNotReady), like ``run``.
    """
    function = model.get(name)

    def guarded(*args):
        with guard():
            return call_exercise(name, function, *args)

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


# --------------------------------------------------------------------------------------------
# Keeping the committed notebooks clean: outputs only in the cells that nbval checks.

#: Comment that marks a cell whose output nbval compares with the stored one.
CHECKED_MARKER = "# NBVAL_CHECK_OUTPUT"


def is_checked_cell(cell):
    return cell.cell_type == "code" and any(
        line.strip() == CHECKED_MARKER for line in cell.source.splitlines())


def clean_outputs(notebook, keep_checked=True):
    """Drop outputs and execution counts, except (optionally) the checked cells' outputs.

    A checked cell keeps an execution count of 1: nbval treats a cell without one as never
    run and refuses stored outputs on it; a constant keeps the diffs quiet.
    """
    for cell in notebook.cells:
        if cell.cell_type != "code":
            continue
        cell.metadata.pop("execution", None)
        keep = keep_checked and is_checked_cell(cell) and bool(cell.outputs)
        cell.execution_count = 1 if keep else None
        if not keep:
            cell.outputs = []
        for output in cell.outputs:
            output.pop("execution_count", None)
    notebook.metadata.pop("widgets", None)
    return notebook


def store_checked_outputs(path, timeout_s=600):
    """Run a notebook in solution mode on the real data; keep only the checked cells' outputs.

    The expected outputs that nbval compares come from here. Refuses to store outputs
    computed on the synthetic demo subject. Writes through a temporary file.
    """
    import nbformat
    from nbclient import NotebookClient

    from .demo import DEMO_NOTE

    path = os.fspath(path)
    notebook = nbformat.read(path, as_version=4)
    NotebookClient(notebook, timeout=timeout_s, kernel_name="python3",
                   resources={"metadata": {"path": os.path.dirname(os.path.abspath(path))}}
                   ).execute(env=dict(os.environ, **{MODEL_ENV_VAR: "solution"}))
    printed = "".join(output.get("text", "") for cell in notebook.cells
                      for output in cell.get("outputs", []))
    if DEMO_NOTE in printed:
        raise WorkshopError(f"{path}: ran on the synthetic demo subject; set WORKSHOP_DATA to "
                            f"the real Input_data folder before storing expected outputs")
    clean_outputs(notebook)
    temporary = path + ".tmp"
    nbformat.write(notebook, temporary)
    os.replace(temporary, path)


def main(argv=None):
    """``python -m workshop_lib.notebook store-outputs|strip NOTEBOOK...``"""
    import argparse

    import nbformat

    parser = argparse.ArgumentParser(prog="python -m workshop_lib.notebook",
                                     description=main.__doc__)
    parser.add_argument("action", choices=("store-outputs", "strip"),
                        help="store-outputs: rerun and keep the checked cells' outputs; "
                             "strip: remove every output (the student release)")
    parser.add_argument("notebooks", nargs="+")
    options = parser.parse_args(argv)
    for path in options.notebooks:
        if options.action == "store-outputs":
            store_checked_outputs(path)
        else:
            notebook = clean_outputs(nbformat.read(path, as_version=4), keep_checked=False)
            nbformat.write(notebook, path + ".tmp")
            os.replace(path + ".tmp", path)
        print(f"{options.action}: {path}")


if __name__ == "__main__":
    main()
