"""wrist-torque workbook: an EMG-driven model of 43 forearm and hand muscles.

Load a subject's data, plug in the four exercise functions (yours, or the solution's), and
get the wrist torques and stiffness::

    from workshop_lib import load_dataset, get_model_functions, simulate
    results = simulate(load_dataset(), get_model_functions("solution"))

The package by audience: ``exercises.py`` is the student's; ``data/`` reads and writes files;
``model/`` is the physics (one chain); ``checks/`` turns a function into a verdict;
``teaching/`` holds the notebooks' helpers, plots and explorers; ``grading/`` is the
instructor's.

The names below are imported on first use (PEP 562), not with the package: ``python -m
workshop_lib`` can then set up the process (one BLAS thread, see ``__main__.py``) before
numpy is loaded, and a command imports only what it runs.
"""

import importlib

#: Where each public name lives.
_EXPORTS = {
    "Dataset": "data", "load_dataset": "data",
    "DataError": "errors", "ExerciseError": "errors", "WorkshopError": "errors",
    "EXERCISE_NAMES": "model", "STAGES": "model", "ModelFunctions": "model",
    "Results": "model", "get_model_functions": "model", "simulate": "model",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'workshop_lib' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value            # the next look-up is an ordinary attribute
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
