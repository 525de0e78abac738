"""Reading and writing the workshop's files: formats and constants (:mod:`.formats`), the
loader (:mod:`.reading`), the writer (:mod:`.writing`), the synthetic demo subject
(:mod:`.demo`) and the wrist angle from the task's cue (:mod:`.kinematics`). The OpenSim
rebuild of a team's recording is :mod:`workshop_lib.osim.msk`.

Nothing here imports the model: data flows one way, data → model → osim → checks /
teaching → grading → delivery.
"""

from .formats import REQUIRED_FILES
from .reading import PROJECT_DATA_DIR, Dataset, load_dataset, resolve_data_dir

__all__ = ["PROJECT_DATA_DIR", "REQUIRED_FILES", "Dataset", "load_dataset", "resolve_data_dir"]
