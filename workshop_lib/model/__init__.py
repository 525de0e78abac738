"""The physics: the exercise functions plugged into one staged chain.

:mod:`.exercise_spec` declares each exercise once (:data:`~.exercise_spec.SPECS`) and
:mod:`.handout` the handout's constants; :mod:`.functions` says which implementation runs
(student's, solution's, a submission's) and turns a student's exception into one line;
:mod:`.emg` makes the two normalised envelopes; :mod:`.chain` runs the model stage by stage
(:func:`simulate`); :mod:`.stiffness` holds the three stiffness estimates; :mod:`.memory` is
the allocator tuning the entry points apply.
"""

from .chain import STAGES, Results, simulate
from .functions import EXERCISE_NAMES, EXERCISE_SECTIONS, ModelFunctions, get_model_functions

__all__ = ["EXERCISE_NAMES", "EXERCISE_SECTIONS", "STAGES", "ModelFunctions", "Results",
           "get_model_functions", "simulate"]
