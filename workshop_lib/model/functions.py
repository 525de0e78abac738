"""Which implementation of the exercise functions to run: the student's, the solution's,
or any module file (a submission being graded), and :func:`call_exercise`, the one way the
chain calls one of them. Which functions there are is the specs'
(:data:`~workshop_lib.model.exercise_spec.SPECS`): four graded, one optional.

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

import importlib
import importlib.util
import os
import sys
import types
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..data.places import student_exercises_path
from ..errors import ExerciseError
from .exercise_spec import GRADED_SPECS, SPEC, SPECS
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

#: The graded exercise functions, in the order of the workshop's sections.
EXERCISE_NAMES: tuple[str, ...] = tuple(spec.name for spec in GRADED_SPECS)
#: Section of the handout for each exercise function (graded and optional).
EXERCISE_SECTIONS: dict[str, str] = {spec.name: spec.section for spec in SPECS}
#: Optional exercises (notebook 08): not graded, not in :data:`EXERCISE_NAMES` (so no
#: gradebook column, visible check or release stub check iterates them); a module may lack
#: them, and then :class:`ModelFunctions` holds None.
OPTIONAL_EXERCISES: tuple[str, ...] = tuple(spec.name for spec in SPECS if spec.optional)
#: Environment variable that picks the model in notebooks: 'student' (default) or 'solution'.
MODEL_ENV_VAR = "WORKSHOP_MODEL"


class ModelFunctions:
    """The exercise functions of one implementation, and where they came from.

    One attribute per exercise of :data:`~workshop_lib.model.exercise_spec.SPECS`
    (``functions.activation_increment``); an optional exercise the module lacks is None.
    Immutable: :meth:`replaced` makes a copy with some functions swapped.
    """

    __slots__ = ("_functions", "origin")
    _functions: dict[str, Callable | None]
    origin: str

    def __init__(self, origin: str = "", **functions: Callable | None) -> None:
        unknown = sorted(set(functions) - set(SPEC))
        missing = [name for name in EXERCISE_NAMES if not callable(functions.get(name))]
        if unknown or missing:
            raise TypeError(f"ModelFunctions: unknown {unknown}, missing {missing}")
        object.__setattr__(self, "_functions", {name: functions.get(name) for name in SPEC})
        object.__setattr__(self, "origin", origin)

    def __getattr__(self, name: str) -> Any:
        if name in SPEC:
            return self._functions[name]
        raise AttributeError(f"ModelFunctions has no exercise {name!r}")

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("ModelFunctions is immutable: use replaced()")

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, ModelFunctions) and self.origin == other.origin
                and self._functions == other._functions)

    def __hash__(self) -> int:
        return hash((self.origin, tuple(self._functions.values())))

    def __repr__(self) -> str:
        return f"ModelFunctions(origin={self.origin!r})"

    def get(self, name: str) -> Callable:
        """The function called ``name`` (one of :data:`EXERCISE_NAMES`)."""
        return getattr(self, name)

    def replaced(self, **functions: Callable | None) -> ModelFunctions:
        """A copy with some functions swapped (an explorer's reshaped force-length curve)."""
        return ModelFunctions(origin=self.origin, **(self._functions | functions))


def functions_from_module(module: types.ModuleType, origin: str | None = None
                          ) -> ModelFunctions:
    """Collect the exercise functions of an imported module, each wrapped to receive private
    copies of its arrays (:func:`.student_code.protected`); a missing one is an ExerciseError
    (a missing optional one is None)."""
    found: dict[str, Callable | None] = {}
    for spec in SPECS:
        function = getattr(module, spec.name, None)
        if not callable(function) and not spec.optional:
            typo = closest_name(spec.name, [key for key, value in vars(module).items()
                                            if callable(value)])
            meant = f": is `{typo}` a typo of {spec.name}?" if typo else ""
            raise ExerciseError(f"{origin or module.__name__}: no function named {spec.name} "
                                f"(section {spec.section}){meant}")
        found[spec.name] = protected(function) if callable(function) else None
    return ModelFunctions(origin=origin or module.__name__, **found)


#: The imported package's own exercises.py (the student's file in an editable install; on a
#: shared install the stub, and the student's file is found from the working folder).
STUDENT_PATH = Path(__file__).resolve().parents[1] / "exercises.py"


class StudentModel:
    """The student's exercise functions, read from ``exercises.py`` as saved now.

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
        """The exercise functions of the file as it is now (a frozen ModelFunctions)."""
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

    def replaced(self, **functions: Callable | None) -> ModelFunctions:
        """The current functions with some swapped (an explorer's reshaped curve)."""
        return self.snapshot().replaced(**functions)

    def __getattr__(self, name: str) -> Any:
        """``model.activation_increment``: the exercise function of the file as saved now."""
        if name in SPEC:
            return self.snapshot().get(name)
        raise AttributeError(f"StudentModel has no exercise {name!r}")

    def __repr__(self) -> str:
        return f"StudentModel({self.path}, read at every use)"

    @property
    def path(self) -> Path:
        """The file read: the one given, else the student's (found now)."""
        return self._path if self._path is not None else student_exercises_path()


_STUDENT_MODEL = StudentModel()


#: Either kind of exercise functions the chain and the checks take: a fixed set, or the
#: student's file as saved at each access.
ExerciseFunctions = ModelFunctions | StudentModel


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
    """Import the exercise functions from any .py file (e.g. a student's submitted
    exercises.py)."""
    path = Path(path)
    if not path.is_file():
        raise ExerciseError(f"{path}: file not found (expected a Python module with the four "
                            f"exercise functions)")
    module_name = module_name or f"_submission_{abs(hash(str(path.resolve())))}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    if spec is None or spec.loader is None:
        raise ExerciseError(f"{path}: not a Python module (expected a .py file with the "
                            f"exercise functions)")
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
