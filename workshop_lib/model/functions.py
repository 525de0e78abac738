"""Which implementation of the four exercise functions to run: the student's, the solution's,
or any module file (a submission being graded), and :func:`call_exercise`, the one way the
chain calls one of them.

The student's functions are *live* (:class:`StudentModel`): every access reads
``workshop_lib/exercises.py`` as saved at that moment (re-executed only when its bytes
changed), so a check, a run, a plot or a slider never uses a stale copy, and nothing needs
``%autoreload`` or a restarted kernel.

Which ``exercises.py`` is the student's: the one of the project folder the kernel works in
(:func:`workshop_lib.data.places.student_exercises_path`), not necessarily the imported
package's. On a shared install (a JupyterHub) the package is the student release installed
read-only into site-packages and each student edits the copy of the release in their home:
their notebooks run in that copy's ``notebooks/``, so their own file counts.

Everything downstream (pipeline, checks, notebooks, grader, CLI) takes a :class:`ModelFunctions`,
so one code path serves whichever implementation is plugged in.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..data.places import student_exercises_path
from ..errors import ExerciseError
from .student_code import (
    STUDENT_FILE,
    CallTimeout,
    call_on_copies,
    closest_name,
    describe_exception,
    not_implemented_message,
    protected,
    returned_none,
)

#: The four functions students write, in the order of the workshop's sections.
EXERCISE_NAMES = (
    "activation_increment",
    "normalized_fibre_length",
    "force_length_factor",
    "muscle_torques",
)
#: Section of the handout for each exercise function.
EXERCISE_SECTIONS = {
    "activation_increment": "1.2",
    "normalized_fibre_length": "2",
    "force_length_factor": "3",
    "muscle_torques": "5",
    "excitation_from_emg": "8 (optional)",
}
#: Optional exercises (notebook 08): not graded, not in :data:`EXERCISE_NAMES` (so no
#: gradebook column, visible check or release stub check iterates them); a module may lack
#: them, and then :class:`ModelFunctions` holds None.
OPTIONAL_EXERCISES = ("excitation_from_emg",)
#: Environment variable that picks the model in notebooks: 'student' (default) or 'solution'.
MODEL_ENV_VAR = "WORKSHOP_MODEL"


@dataclass(frozen=True)
class ModelFunctions:
    """The four exercise functions of one implementation, and where they came from."""

    activation_increment: Callable
    normalized_fibre_length: Callable
    force_length_factor: Callable
    muscle_torques: Callable
    origin: str = ""
    #: The optional exercise, or None when the module has none (:data:`OPTIONAL_EXERCISES`).
    excitation_from_emg: Callable | None = None

    def get(self, name: str) -> Callable:
        """The function called ``name`` (one of :data:`EXERCISE_NAMES`)."""
        return getattr(self, name)

    def replaced(self, **functions: Callable) -> ModelFunctions:
        """A copy with some functions swapped (an explorer's reshaped force-length curve)."""
        return dataclasses.replace(self, **functions)


def functions_from_module(module, origin=None):
    """Collect the four functions of an imported module; a missing one is an ExerciseError."""
    found = {}
    for name in EXERCISE_NAMES:
        function = getattr(module, name, None)
        if not callable(function):
            typo = closest_name(name, [key for key, value in vars(module).items()
                                       if callable(value)])
            meant = f": is `{typo}` a typo of {name}?" if typo else ""
            raise ExerciseError(f"{origin or module.__name__}: no function named {name} "
                                f"(section {EXERCISE_SECTIONS[name]}){meant}")
        found[name] = protected(function)
    for name in OPTIONAL_EXERCISES:
        function = getattr(module, name, None)
        found[name] = protected(function) if callable(function) else None
    return ModelFunctions(origin=origin or module.__name__, **found)


#: The imported package's own exercises.py (the student's file in an editable install; on a
#: shared install the stub, and the student's file is found from the working folder).
STUDENT_PATH = Path(__file__).resolve().parents[1] / "exercises.py"


class StudentModel:
    """The student's four functions, read from ``exercises.py`` as saved now.

    Each attribute access (``model.activation_increment``) returns the function of the file's
    current contents: the file is read on every access and executed again only when its
    bytes changed (a few milliseconds). A syntax error, an exception at import or a missing
    function becomes a one-line :class:`~workshop_lib.errors.ExerciseError` at that access,
    never a traceback.
    """

    origin = STUDENT_FILE

    def __init__(self, path: str | os.PathLike | None = None) -> None:
        #: None: found at every access by :func:`student_exercises_path` (the working
        #: folder's project, so a shared install reads the student's own copy).
        self._path = Path(path) if path is not None else None
        self._source: bytes | None = None
        self._functions: ModelFunctions | None = None

    def snapshot(self) -> ModelFunctions:
        """The four functions of the file as it is now (a frozen ModelFunctions)."""
        path = self.path
        try:
            source = path.read_bytes()
        except OSError as error:
            raise ExerciseError(f"{STUDENT_FILE}: cannot be read ({error.strerror or error})"
                                ) from None
        if source != self._source or self._functions is None:
            self._functions = self._execute(source, path)
            self._source = source
        return self._functions

    def _execute(self, source: bytes, path: Path) -> ModelFunctions:
        import types

        try:
            code = compile(source, str(path), "exec")
        except SyntaxError as error:
            line = f" line {error.lineno}" if error.lineno else ""
            raise ExerciseError(f"{STUDENT_FILE} has a syntax error on{line}: {error.msg}"
                                ) from None
        except (ValueError, RecursionError, MemoryError) as error:  # null bytes, deep nesting
            raise ExerciseError(f"{STUDENT_FILE} cannot be compiled: {error}") from None
        module = types.ModuleType("workshop_lib.exercises")
        module.__file__ = str(path)
        try:
            exec(code, module.__dict__)
        except (KeyboardInterrupt, CallTimeout):
            raise
        except BaseException as error:  # noqa: BLE001  (student code may raise anything)
            problem, _ = describe_exception(lambda: None, error)
            raise ExerciseError(f"{STUDENT_FILE} fails on import: {problem}") from None
        return functions_from_module(module, STUDENT_FILE)

    def get(self, name: str) -> Callable:
        """The current function called ``name``."""
        return self.snapshot().get(name)

    def replaced(self, **functions: Callable) -> ModelFunctions:
        """The current functions with some swapped (an explorer's reshaped curve)."""
        return self.snapshot().replaced(**functions)

    activation_increment = property(lambda self: self.snapshot().activation_increment)
    normalized_fibre_length = property(lambda self: self.snapshot().normalized_fibre_length)
    force_length_factor = property(lambda self: self.snapshot().force_length_factor)
    muscle_torques = property(lambda self: self.snapshot().muscle_torques)
    excitation_from_emg = property(lambda self: self.snapshot().excitation_from_emg)

    def __repr__(self) -> str:
        return f"StudentModel({self.path}, read at every use)"

    @property
    def path(self) -> Path:
        """The file read: the one given, else the student's (found now)."""
        return self._path if self._path is not None else student_exercises_path()


_STUDENT_MODEL = StudentModel()


def student_functions() -> ModelFunctions:
    """The student's functions from their workshop_lib/exercises.py as saved now (a
    snapshot)."""
    return _STUDENT_MODEL.snapshot()


def solution_functions():
    """The reference functions from solutions/exercises.py (absent from the student release)."""
    try:
        module = importlib.import_module("solutions.exercises")
    except ModuleNotFoundError:
        raise ExerciseError("the solutions package is not available here (it is left out of "
                            "the student release): use the student model") from None
    return functions_from_module(module, "solutions/exercises.py")


def functions_from_file(path, module_name=None):
    """Import the four functions from any .py file (e.g. a student's submitted exercises.py)."""
    path = Path(path)
    if not path.is_file():
        raise ExerciseError(f"{path}: file not found (expected a Python module with the four "
                            f"exercise functions)")
    module_name = module_name or f"_submission_{abs(hash(str(path.resolve())))}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    spec.loader.exec_module(module)
    return functions_from_module(module, str(path))


def get_model_functions(kind: str | None = None) -> ModelFunctions | StudentModel:
    """Model functions by name: 'student' (live: :class:`StudentModel`), 'solution', or a
    path to a .py file.

    Default: $WORKSHOP_MODEL, else 'student'.
    """
    kind = kind or os.environ.get(MODEL_ENV_VAR) or "student"
    if kind == "student":
        return _STUDENT_MODEL
    if kind == "solution":
        return solution_functions()
    if kind.endswith(".py"):
        return functions_from_file(kind)
    raise ExerciseError(f"unknown model {kind!r}: expected 'student', 'solution' or a path "
                        f"to a .py file")


def exercise_error(name: str, problem: str) -> ExerciseError:
    """An ExerciseError that names the function, its section and the file to edit."""
    return ExerciseError(f"{name} (section {EXERCISE_SECTIONS[name]}, {STUDENT_FILE}): "
                         f"{problem}")


def call_exercise(name: str, function: Callable, *args: Any,
                  expected_shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Call an exercise function; turn its failures into one-line ExerciseErrors.

    A stub's NotImplementedError becomes "not implemented yet: edit ..."; any other exception
    is described by :func:`describe_exception`; a wrong shape or a non-numeric result is named
    with what was expected. Returns the result as a float64 array.
    """
    try:
        result, _ = call_on_copies(function, args)
    except NotImplementedError:
        raise ExerciseError(f"{not_implemented_message(name)} "
                            f"(section {EXERCISE_SECTIONS[name]})") from None
    except (KeyboardInterrupt, CallTimeout):
        raise
    except Exception as error:  # noqa: BLE001  (student code may raise anything)
        raise exercise_error(name, describe_exception(function, error)[0]) from None
    if result is None:
        raise exercise_error(name, returned_none(name, function)[0])
    try:
        result = np.asarray(result, dtype=np.float64)
    except (TypeError, ValueError):
        raise exercise_error(name, f"returned {type(result).__name__}, expected numbers") \
            from None
    if expected_shape is not None and result.shape != tuple(expected_shape):
        raise exercise_error(name, f"returned shape {result.shape}, expected "
                                   f"{tuple(expected_shape)}")
    return result
