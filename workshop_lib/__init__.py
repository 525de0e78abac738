"""wrist-torque workbook: an EMG-driven model of 43 forearm and hand muscles.

Load a subject's data, plug in the four exercise functions (yours, or the solution's), and
get the wrist torques and stiffness::

    from workshop_lib import load_dataset, get_model_functions, simulate
    results = simulate(load_dataset(), get_model_functions("solution"))
"""

from .data import Dataset, load_dataset
from .errors import DataError, ExerciseError, WorkshopError
from .model import EXERCISE_NAMES, ModelFunctions, get_model_functions
from .pipeline import Results, simulate

__all__ = [
    "DataError", "Dataset", "EXERCISE_NAMES", "ExerciseError", "ModelFunctions", "Results",
    "WorkshopError", "get_model_functions", "load_dataset", "simulate",
]
