"""The reference values the instant checks compare with, live or baked.

In the instructor's tree the reference is computed live from ``solutions/``. The student
release has no ``solutions/``: there the checks read a *baked bundle* instead,
``workshop_lib/_reference.npz``, written by :func:`build_reference_bundle` (the release step
calls it). The bundle holds numbers only, never solution source:

- ``hand/<function>/<case>``: the expected output of every hand-made case of
  :mod:`workshop_lib.checks`, with ``handkey/<function>/<case>``, a hash of the case's inputs,
  so a bundle baked for other cases is refused instead of silently wrong;
- ``data/<fingerprint>/<name>``: for each baked dataset, keyed by :func:`dataset_fingerprint`
  (sha256 of its input arrays), the reference intermediates of the whole model on all N
  samples: ``emg`` and ``activation`` (N x 2, float64), ``increment`` (N-1 x 2, float64),
  ``l_norm``, ``force_length``, ``torque_flexion``, ``torque_deviation`` (N x 43, stored as
  float32 to keep the bundle small), each pre-filtered losslessly by :func:`_pack`: about
  1.4 MB per dataset of 8240 samples).
  By default the bundle holds the workshop's subject and the synthetic demo subject.

The float32 rounding is part of the reference itself, live or baked: each exercise's
full-dataset inputs are the *rounded* outputs of the exercise before it, and its expected
output is computed from exactly those inputs, so both paths give the same verdicts.

A reference saved with ``include_inputs=True`` also carries the dataset's input arrays, so a
process that cannot (or should not) read the .mat files, such as a grader's sandboxed
submission, can run the full-dataset checks from the reference file alone.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import io
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..data.demo import demo_data_dir
from ..data.reading import load_dataset
from ..model.chain import dataset_geometry, simulate
from ..model.functions import EXERCISE_NAMES, functions_from_module
from .cases import HAND_CASES

#: Where the release puts the baked reference (gitignored: it is written only into a release).
BUNDLE_PATH = Path(__file__).resolve().parents[1] / "_reference.npz"
#: Environment variable that points the checks at another baked bundle.
BUNDLE_ENV_VAR = "WORKSHOP_REFERENCE"
#: Format version of the bundle; a bundle of another version is refused.
BUNDLE_VERSION = 2

#: Reference intermediates on the dataset stored as float32 (see the module docstring).
ROUNDED_ARRAYS = ("l_norm", "force_length", "torque_flexion", "torque_deviation")
#: The exercises whose outputs are those rounded arrays (rounded as the chain runs).
ROUNDED_OUTPUTS = ("normalized_fibre_length", "force_length_factor", "muscle_torques")
#: Reference intermediates stored exactly (float64).
EXACT_ARRAYS = ("emg", "activation", "increment")
#: Every expected array of a dataset and the dtype a bundle packs it as (:func:`_pack`).
PACKED_DTYPES = dict.fromkeys(EXACT_ARRAYS, "<f8") | dict.fromkeys(ROUNDED_ARRAYS, "<f4")
#: The dataset's own arrays the full-dataset checks read (carried with include_inputs=True).
INPUT_ARRAYS = ("time", "lMT", "lsT", "l0M", "F0M", "L_flex", "L_dev")
#: Arrays hashed by :func:`dataset_fingerprint`: everything the model reads from the files.
FINGERPRINT_ARRAYS = ("time", "lMT", "lsT", "l0M", "F0M", "L_flex", "L_dev", "emg_raw",
                      "mvc_flexion_raw", "mvc_extension_raw")


class ReferenceUnavailable(Exception):
    """Neither solutions/ nor a usable baked bundle: the message says which and why."""


def dataset_fingerprint(dataset):
    """sha256 (hex, first 16 digits) of the muscle names and every input array of a dataset.

    Computed from the arrays as loaded (not from derived envelopes), so the same files give
    the same fingerprint on every machine. Cached on ``dataset.derived``.
    """
    cache = getattr(dataset, "derived", None)
    if cache is not None and "fingerprint" in cache:
        return cache["fingerprint"]
    digest = hashlib.sha256("\n".join(dataset.muscles).encode())
    for name in FINGERPRINT_ARRAYS:
        value = np.ascontiguousarray(getattr(dataset, name), dtype=np.float64)
        digest.update(f"{name}{value.shape}".encode())
        digest.update(value.tobytes())
    fingerprint = digest.hexdigest()[:16]
    if cache is not None:
        cache["fingerprint"] = fingerprint
    return fingerprint


def hand_case_key(args):
    """Hash of a hand-made case's inputs (values and shapes), to detect a stale bundle."""
    digest = hashlib.sha256()
    for value in args:
        value = np.ascontiguousarray(value, dtype=np.float64)
        digest.update(str(value.shape).encode())
        digest.update(value.tobytes())
    return digest.hexdigest()[:16]


def _rounded(value):
    return np.asarray(value, dtype=np.float64).astype(np.float32).astype(np.float64)


def _pack(array, dtype):
    """Losslessly pre-filter a 2-D time series for zlib: integer delta along time (axis 0)
    of the values' bit patterns, columns contiguous, bytes shuffled. Smooth signals then share
    their high bytes, and the bundle shrinks to less than half of plain compression."""
    values = np.ascontiguousarray(np.asarray(array, dtype=dtype))
    ints = values.view(f"<u{values.itemsize}")
    delta = np.diff(ints, axis=0, prepend=np.zeros_like(ints[:1]))  # wraps: exact
    columns = np.ascontiguousarray(delta.T)
    packed = columns.view(np.uint8).reshape(-1, values.itemsize).T.copy()
    return packed, np.array(values.shape)


def _unpack(packed, shape, dtype):
    """Inverse of :func:`_pack`: the array as float64."""
    itemsize = np.dtype(dtype).itemsize
    shape = tuple(int(n) for n in shape)
    columns = np.ascontiguousarray(packed.T).view(f"<u{itemsize}").reshape(shape[::-1])
    ints = np.cumsum(columns.T, axis=0, dtype=f"<u{itemsize}")
    return ints.view(dtype).astype(np.float64)


def _unreadable(path, why):
    """The error of a bundle that cannot be read (``why``: what was wrong)."""
    return ReferenceUnavailable(f"{path}: not a readable reference bundle ({why})")


class PackedArrays(Mapping):
    """One dataset's expected arrays in a baked bundle, each decompressed and unpacked on
    first use (then kept).

    A check reads only its own exercise's arrays: reading the student release's whole bundle
    cost a kernel 0.16 s of CPU at its first ``check()``, which every student's kernel pays
    at once when a class starts; read this way, 0.02 s for notebook 01's check. ``names``
    maps each array's name to the dtype it was packed as (:data:`PACKED_DTYPES`);
    :meth:`Reference.load` has checked that each is in ``bundle``.
    """

    def __init__(self, bundle, prefix, names, path):
        self._bundle, self._prefix, self._names, self._path = bundle, prefix, names, path
        self._unpacked: dict[str, np.ndarray] = {}

    def __getitem__(self, name):
        if name not in self._unpacked:
            dtype, key = self._names[name], self._prefix + name
            try:
                self._unpacked[name] = _unpack(self._bundle[key], self._bundle[key + "__shape"],
                                               dtype)
            except Exception as error:  # noqa: BLE001  (a damaged entry: np.load raises many)
                raise ReferenceUnavailable(f"{self._path}: entry {key} is not readable "
                                           f"({type(error).__name__}: {error})") from None
        return self._unpacked[name]

    def __iter__(self):
        return iter(self._names)

    def __len__(self):
        return len(self._names)


@dataclass
class DatasetCase:
    """Everything the full-dataset checks need for one dataset.

    ``inputs``: the dataset's arrays (``INPUT_ARRAYS``, ``muscles`` as a tuple) or None when
    the checks take them from a loaded Dataset; ``expected``: the reference intermediates
    (``EXACT_ARRAYS`` and ``ROUNDED_ARRAYS``); ``label``: where the data came from.
    """

    fingerprint: str
    expected: Mapping[str, np.ndarray]
    inputs: dict | None = None
    label: str = ""
    #: True when read from a file saved with include_inputs=True: such a case stands for its
    #: dataset when none is given (a live reference's cases do not: they need the dataset).
    self_contained: bool = False

    @property
    def n_samples(self):
        return self.expected["activation"].shape[0]

    def with_inputs_from(self, dataset):
        """This case with the input arrays taken from ``dataset`` (kept as they are)."""
        geometry = dataset_geometry(dataset)
        inputs = {name: getattr(dataset, name) for name in ("time", "lMT", "lsT", "l0M", "F0M")}
        inputs.update(L_flex=geometry["L_flex"], L_dev=geometry["L_dev"],
                      muscles=tuple(dataset.muscles))
        return DatasetCase(self.fingerprint, self.expected, inputs,
                           self.label or Path(str(getattr(dataset, "source", ""))).name)


def compute_dataset_case(dataset, solution):
    """Run the reference model on a dataset and keep what the full-dataset checks compare.

    Parameters
    ----------
    dataset : Dataset
    solution : ModelFunctions
        The reference functions (solutions/exercises.py).

    Returns
    -------
    DatasetCase
        With the dataset's inputs attached.
    """
    rounded = set(ROUNDED_OUTPUTS)
    results = simulate(dataset, solution, "torque",
                       after_exercise=lambda name, value: _rounded(value) if name in rounded
                       else value)
    emg, activation = results.emg, results.computed("activation")
    dt = np.diff(dataset.time)[:, None]
    increment = np.asarray(solution.activation_increment(emg[:-1], activation[:-1], dt),
                           dtype=np.float64)
    expected: dict[str, Any] = dict(
        emg=emg, activation=activation, increment=increment, l_norm=results.l_norm,
        force_length=results.force_length, torque_flexion=results.torque_flexion_muscles,
        torque_deviation=results.torque_deviation_muscles,
    )
    # Only the folder's name: the bundle must not carry the instructor's paths.
    case = DatasetCase(dataset_fingerprint(dataset), expected, label=Path(dataset.source).name)
    return case.with_inputs_from(dataset)


class Reference:
    """Expected values for the hand-made cases and for known datasets.

    Build one with :meth:`from_solution` (needs solutions/) or :meth:`load` (a baked file).
    A live reference (``solution`` set) computes a dataset it has not seen on demand.
    """

    def __init__(self, hand, hand_keys, cases, source, solution=None):
        self.hand = hand              # {function: {case_id: expected ndarray}}
        self.hand_keys = hand_keys    # {function: {case_id: input hash}}
        self.cases = cases            # {fingerprint: DatasetCase}
        self.source = source          # "solutions/exercises.py" or the bundle's path
        self.solution = solution

    # -- building ---------------------------------------------------------------------------
    @classmethod
    def from_solution(cls, solution=None, datasets=()):
        """Compute the reference with the solution functions (instructor's tree only).

        Parameters
        ----------
        solution : ModelFunctions, optional
            Default: :func:`workshop_lib.model.solution_functions`.
        datasets : iterable of Dataset
            Datasets to compute now (others are computed when first asked for).
        """
        if solution is None:
            solution = _import_solution()
        hand: dict[str, dict[str, np.ndarray]] = {}
        hand_keys: dict[str, dict[str, str]] = {}
        for name in EXERCISE_NAMES:
            function = solution.get(name)
            hand[name], hand_keys[name] = {}, {}
            with np.errstate(all="ignore"):
                for case in HAND_CASES[name]:
                    hand[name][case.case_id] = np.asarray(function(*case.args),
                                                          dtype=np.float64)
                    hand_keys[name][case.case_id] = hand_case_key(case.args)
        reference = cls(hand, hand_keys, {}, solution.origin or "solutions/exercises.py",
                        solution)
        for dataset in datasets:
            reference.for_dataset(dataset)
        return reference

    def for_dataset(self, dataset):
        """The DatasetCase of ``dataset`` (inputs from the dataset), or None if unknown."""
        fingerprint = dataset_fingerprint(dataset)
        case = self.cases.get(fingerprint)
        if case is None and self.solution is not None:
            case = self.cases[fingerprint] = compute_dataset_case(dataset, self.solution)
        if case is None:
            return None
        return case if case.inputs is not None else case.with_inputs_from(dataset)

    def self_contained_case(self):
        """The first dataset case that carries its own inputs, or None."""
        return next((case for case in self.cases.values() if case.self_contained), None)

    # -- files ------------------------------------------------------------------------------
    def save(self, path, include_inputs=False, compress=True):
        """Write the reference to an .npz file atomically (temp file + os.replace).

        Parameters
        ----------
        path : str or Path
        include_inputs : bool
            Also store each dataset's input arrays, so the file alone runs the full-dataset
            checks (for a grader's sandbox). Leave False for the student release.
        compress : bool
            zlib-compress (smaller; False loads faster).
        """
        arrays = {"version": np.array(BUNDLE_VERSION),
                  "source": np.array(str(self.source))}
        for name, cases in self.hand.items():
            for case_id, value in cases.items():
                arrays[f"hand/{name}/{case_id}"] = value
                arrays[f"handkey/{name}/{case_id}"] = np.array(self.hand_keys[name][case_id])
        for fingerprint, case in self.cases.items():
            prefix = f"data/{fingerprint}/"
            arrays[prefix + "label"] = np.array(case.label)
            for name, dtype in PACKED_DTYPES.items():
                arrays[prefix + name], arrays[prefix + name + "__shape"] = \
                    _pack(case.expected[name], dtype)
            if include_inputs and case.inputs is not None:
                for name in INPUT_ARRAYS:
                    arrays[prefix + "input/" + name] = np.asarray(case.inputs[name])
                arrays[prefix + "input/muscles"] = np.array(case.inputs["muscles"])
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        try:
            with os.fdopen(handle, "wb") as stream:
                save: Any = np.savez_compressed if compress else np.savez
                save(stream, **arrays)
            os.replace(temp, path)
        except BaseException:
            Path(temp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path):
        """Read a reference written by :meth:`save`; ReferenceUnavailable if unusable."""
        path = Path(path)
        try:
            # The bytes in memory, the entries read from them when used (PackedArrays): the
            # bundle's file is not held open, and may be replaced by a new release meanwhile.
            bundle = np.load(io.BytesIO(path.read_bytes()), allow_pickle=False)
            names = set(bundle.files)
            version = int(bundle["version"]) if "version" in names else -1
        except FileNotFoundError:
            raise ReferenceUnavailable(f"{path}: baked reference not found") from None
        except Exception as error:  # noqa: BLE001  (np.load raises many types on a broken file)
            raise _unreadable(path, f"{type(error).__name__}: {error}") from None
        if version != BUNDLE_VERSION:
            raise ReferenceUnavailable(f"{path}: reference bundle version {version}, expected "
                                       f"{BUNDLE_VERSION}: rebuild it")
        small = [key for key in names if not (key.startswith("data/")
                                              and key.split("/", 2)[2] in PACKED_DTYPES)]
        try:
            arrays = {key: bundle[key] for key in small}
        except Exception as error:  # noqa: BLE001  (a damaged entry)
            raise _unreadable(path, f"{type(error).__name__}: {error}") from None
        hand: dict[str, dict[str, np.ndarray]] = {}
        hand_keys: dict[str, dict[str, str]] = {}
        grouped: dict[str, dict[str, np.ndarray]] = {}
        for key, value in arrays.items():
            parts = key.split("/")
            if parts[0] == "hand":
                hand.setdefault(parts[1], {})[parts[2]] = value.astype(np.float64)
            elif parts[0] == "handkey":
                hand_keys.setdefault(parts[1], {})[parts[2]] = str(value)
            elif parts[0] == "data":
                grouped.setdefault(parts[1], {})["/".join(parts[2:])] = value
        cases = {}
        for fingerprint, stored in grouped.items():
            prefix = f"data/{fingerprint}/"
            missing = [prefix + name for name in PACKED_DTYPES
                       if prefix + name not in names or name + "__shape" not in stored]
            if missing:
                raise _unreadable(path, f"{missing[0]} is missing")
            expected = PackedArrays(bundle, prefix, PACKED_DTYPES, path)
            inputs: dict[str, Any] | None = None
            if "input/time" in stored:
                inputs = {name: stored["input/" + name].astype(np.float64)
                          for name in INPUT_ARRAYS}
                inputs["muscles"] = tuple(str(name) for name in stored["input/muscles"])
            cases[fingerprint] = DatasetCase(fingerprint, expected, inputs,
                                             str(stored.get("label", "")),
                                             self_contained=inputs is not None)
        return cls(hand, hand_keys, cases, str(path))


def _import_solution():
    module = importlib.import_module("solutions.exercises")
    return functions_from_module(module, "solutions/exercises.py")


def solutions_available():
    """True when the solutions package can be imported (the instructor's tree)."""
    try:
        return importlib.util.find_spec("solutions.exercises") is not None
    except (ImportError, ValueError):
        return False


_DEFAULT: dict[str, Reference] = {}


def load_reference(refresh=False):
    """The default reference: live from solutions/ when importable, else the baked bundle.

    The bundle is ``$WORKSHOP_REFERENCE`` if set, else ``workshop_lib/_reference.npz``.
    Cached for the session (``refresh=True`` rebuilds).

    Raises
    ------
    ReferenceUnavailable
        With a message that says what was looked for.
    """
    if _DEFAULT and not refresh:
        return _DEFAULT["reference"]
    if solutions_available():
        reference = Reference.from_solution()
    else:
        path = Path(os.environ.get(BUNDLE_ENV_VAR) or BUNDLE_PATH)
        try:
            reference = Reference.load(path)
        except ReferenceUnavailable as error:
            raise ReferenceUnavailable(
                f"no reference to check against: solutions/ is not importable and {error} "
                f"(the student release bakes it in; reinstall the release)") from None
    _DEFAULT["reference"] = reference
    return reference


def demo_dataset():
    """The synthetic demo subject (load_dataset's fallback), or None if it cannot be made."""
    try:
        return load_dataset(demo_data_dir())
    except Exception:  # noqa: BLE001  (the bundle then simply lacks the demo)
        return None


def build_reference_bundle(path=BUNDLE_PATH, datasets=None, include_demo=True,
                           include_inputs=False):
    """Bake what the visible checks need into an .npz (run with solutions/ present).

    Parameters
    ----------
    path : str or Path
        Where to write; default ``workshop_lib/_reference.npz`` (the release writes it into
        its own copy of workshop_lib).
    datasets : iterable of Dataset, optional
        The datasets whose full-dataset reference to bake. Default: :func:`load_dataset`'s
        default dataset. A student whose dataset is not baked gets the hand-made cases only.
    include_demo : bool
        Also bake the synthetic demo subject, which load_dataset falls back on when a
        student has no data (skipped if it cannot be generated).
    include_inputs : bool
        Also store the datasets' input arrays (see :meth:`Reference.save`).

    Returns
    -------
    Path
        The file written.
    """
    if datasets is None:
        datasets = [load_dataset()]
    datasets = list(datasets)
    if include_demo:
        demo = demo_dataset()
        if demo is not None:
            datasets.append(demo)
    unique = {dataset_fingerprint(dataset): dataset for dataset in datasets}
    reference = Reference.from_solution(datasets=list(unique.values()))
    return reference.save(path, include_inputs=include_inputs)
