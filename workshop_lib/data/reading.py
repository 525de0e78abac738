"""Load and validate the workshop's nine input files.

Where the data is looked for, in order: the ``path`` argument, the environment variable
``WORKSHOP_DATA``, then ``./Input_data``. The files are read with libraries made for them:
scipy.io for MAT v5, h5py for MAT v7.3 (HDF5) and mat-io for the MATLAB ``string`` array of
Muscle_list.mat; h5py and mat-io are imported only for a file that needs them, so MAT v5
versions of every file (what ``python -m workshop_lib lite`` writes for the browser) load
without either. Every problem becomes a one-line :class:`DataError` that names the file, the
variable, what was expected and what was found.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from ..errors import DataError
from .caches import caches_enabled
from .dataset import Dataset
from .dataset_cache import load_through_cache
from .demo import DEMO_NOTE, demo_data_dir
from .formats import (
    ALL_MUSCLES,
    DATA_ENV_VAR,
    DEFAULT_DATA_DIR,
    EMG_FILES,
    MSK_FILES,
    N_EMG_CHANNELS,
    N_MUSCLES,
    PROVENANCE_FILE,
    REQUIRED_FILES,
)
from .places import project_dir

#: The project's own Input_data folder (beside workshop_lib/), for notebooks run from notebooks/.
PROJECT_DATA_DIR = Path(__file__).resolve().parents[2] / DEFAULT_DATA_DIR


def resolve_data_dir(path: str | os.PathLike | None = None) -> Path:
    """Return the folder to read: ``path``, else $WORKSHOP_DATA, else ./Input_data.

    When the current directory has no Input_data/ (a notebook runs in notebooks/), the
    Input_data/ of the project folder it works in (:func:`.places.project_dir`), else the one
    beside the imported workshop_lib/, is used.
    """
    if path is not None:
        return Path(path)
    env = os.environ.get(DATA_ENV_VAR)
    if env:
        return Path(env)
    local = Path(DEFAULT_DATA_DIR)
    project = project_dir()
    return local if local.is_dir() else (
        project / DEFAULT_DATA_DIR if project is not None else PROJECT_DATA_DIR)


def load_dataset(path: str | os.PathLike | None = None, *,
                 cache: bool | None = None) -> Dataset:
    """Load and validate the nine workshop files from a data folder.

    Parameters
    ----------
    path : str or Path, optional
        The data folder. Default: $WORKSHOP_DATA, else ``./Input_data``. When neither is
        given and that Input_data/ holds none of the nine files, the synthetic demo subject
        (workshop_lib.demo) is loaded instead, from its cached files and through this same
        code; that is said once per process on stderr and recorded in ``Dataset.notes``.
    cache : bool, optional
        Use the dataset cache (:mod:`workshop_lib.data.dataset_cache`): a folder whose files
        were read before loads from one file. Default: on unless ``WORKSHOP_CACHE=0``.

    Returns
    -------
    Dataset

    Raises
    ------
    DataError
        One line naming the file, the variable, what was expected and what was found. A
        folder holding some but not all of the files is an error, never a fallback.
    """
    folder = resolve_data_dir(path)
    if path is None and not os.environ.get(DATA_ENV_VAR) and not _holds_any_input_file(folder):
        return _load_demo_dataset(cache)
    if not folder.is_dir():
        raise DataError(f"{folder}: data folder not found (expected a folder holding "
                        f"{', '.join(REQUIRED_FILES)})")
    if caches_enabled() if cache is None else cache:
        return load_through_cache(folder, _read_dataset)
    return _read_dataset(folder)


def _read_dataset(folder: Path) -> Dataset:
    """Parse and validate the nine files of ``folder`` (the readers below)."""
    muscles = _read_muscle_list(folder / "Muscle_list.mat")
    properties = _read_v5_array(folder / "Muscle_properties.mat", "Muscle_properties")
    _expect_shape(folder / "Muscle_properties.mat", "Muscle_properties", properties,
                  (3, N_MUSCLES), "3x43 (rows F0M, l0M, lsT)")
    time = _read_v5_array(folder / "time.mat", "time")
    if time.ndim != 2 or 1 not in time.shape or time.size < 2:
        raise DataError(f"{folder / 'time.mat'}: variable 'time' has shape "
                        f"{_fmt_shape(time.shape)}, expected Nx1 with N >= 2")
    time = time.reshape(-1)
    n = time.shape[0]
    arrays = {}
    for file_name, variable in (("lMT.mat", "LMT_lengths"), ("L_flex.mat", "L_flex"),
                                ("L_dev.mat", "L_dev")):
        value = _read_v5_array(folder / file_name, variable)
        _expect_shape(folder / file_name, variable, value, (n, N_MUSCLES),
                      f"{n}x43 (N from time.mat)")
        arrays[variable] = value

    emg_raw, labels = read_emg_recording(folder / "Raw_EMG.mat", "EMGraw")
    if emg_raw.shape[0] != n:
        raise DataError(f"{folder / 'Raw_EMG.mat'}: variable 'RecInfo.EMGraw' has "
                        f"{emg_raw.shape[0]} samples, expected {n} (N from time.mat)")
    mvc_flexion, _ = read_emg_recording(folder / "FlexionMVC.mat", "EMGraw")
    mvc_extension, _ = read_emg_recording(folder / "ExtensionMVC.mat", "EMGraw")

    checks = [("Muscle_properties.mat", "Muscle_properties", properties),
              ("time.mat", "time", time),
              ("lMT.mat", "LMT_lengths", arrays["LMT_lengths"]),
              ("L_flex.mat", "L_flex", arrays["L_flex"]),
              ("L_dev.mat", "L_dev", arrays["L_dev"])]
    for file_name, variable, value in checks:
        _expect_finite(folder / file_name, variable, value)
    if np.any(properties <= 0):
        row, col = np.argwhere(properties <= 0)[0]
        raise DataError(f"{folder / 'Muscle_properties.mat'}: variable 'Muscle_properties' "
                        f"row {row + 1} ({('F0M', 'l0M', 'lsT')[row]}) of {muscles[col]} is "
                        f"{properties[row, col]!r}, expected a positive value")
    steps = np.diff(time)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise DataError(f"{folder / 'time.mat'}: variable 'time' is not strictly increasing: "
                        f"sample {i + 2} ({time[i + 1]!r} s) follows {time[i]!r} s")

    return Dataset(
        muscles=muscles,
        F0M=properties[0].copy(), l0M=properties[1].copy(), lsT=properties[2].copy(),
        time=time,
        lMT=arrays["LMT_lengths"], L_flex=arrays["L_flex"], L_dev=arrays["L_dev"],
        emg_raw=emg_raw, mvc_flexion_raw=mvc_flexion, mvc_extension_raw=mvc_extension,
        labels=labels, source=str(folder), angle_convention=_angle_convention(folder),
    )


def _angle_convention(folder):
    """The ``msk --angle`` convention recorded beside the files; "workshop" when none is
    (the workshop's own files were posed at flexion = +cue)."""
    import json

    from .kinematics import WORKSHOP, convention_name

    path = folder / PROVENANCE_FILE
    try:
        convention = json.loads(path.read_text()).get("angle_convention", WORKSHOP)
    except (OSError, ValueError, AttributeError):
        return WORKSHOP
    try:
        return convention_name(convention)
    except ValueError as error:
        raise DataError(f"{path}: 'angle_convention' is {convention!r}: {error}") from None


# ---------------------------------------------------------------------------------------------
# Fallback on the synthetic demo subject when no data is at hand.

_demo_announced = False


def _holds_any_input_file(folder):
    return folder.is_dir() and any((folder / name).exists() for name in REQUIRED_FILES)


def _load_demo_dataset(cache):
    """The demo subject's files (generated once, cached), read by load_dataset itself."""
    import dataclasses
    import sys


    global _demo_announced
    dataset = load_dataset(demo_data_dir(), cache=cache)
    if not _demo_announced:
        _demo_announced = True
        print(DEMO_NOTE, file=sys.stderr)
    return dataclasses.replace(dataset, notes=dataset.notes + (DEMO_NOTE,))


# ---------------------------------------------------------------------------------------------
# Readers: each turns every library failure into a DataError naming the file and variable.

def _fmt_shape(shape):
    return "x".join(str(s) for s in shape) if shape else "scalar"


def _expect_shape(path, variable, value, shape, description):
    if value.shape != shape:
        raise DataError(f"{path}: variable '{variable}' has shape {_fmt_shape(value.shape)}, "
                        f"expected {description}")


def _expect_finite(path, variable, value):
    bad = ~np.isfinite(value)
    if bad.any():
        where = tuple(int(i) + 1 for i in np.argwhere(bad)[0])
        raise DataError(f"{path}: variable '{variable}' holds a non-finite value "
                        f"({value[tuple(i - 1 for i in where)]!r} at 1-based index {where}), "
                        f"expected finite numbers")


def _require_file(path, what):
    if not path.is_file():
        raise DataError(f"{path}: file not found (expected {what})")


def _read_v5_array(path, variable):
    """Read one numeric variable of a MAT v5 file as a float64 array."""
    import scipy.io

    description = MSK_FILES.get(path.name, (variable, "a numeric array"))[1]
    _require_file(path, f"variable '{variable}': {description}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            contents = scipy.io.loadmat(str(path), variable_names=[variable])
    except NotImplementedError:
        raise DataError(f"{path}: is a MAT v7.3 (HDF5) file, expected MAT v5 holding "
                        f"'{variable}' ({description})") from None
    except Exception as error:  # noqa: BLE001 - scipy raises ValueError, TypeError, OSError... on bad bytes
        raise DataError(f"{path}: not a readable MAT file or truncated "
                        f"({type(error).__name__}: {_first_line(error)}); expected variable "
                        f"'{variable}' ({description})") from None
    if variable not in contents:
        found = ", ".join(_v5_variable_names(path)) or "none"
        raise DataError(f"{path}: variable '{variable}' not found (found: {found}); "
                        f"expected {description}")
    value = contents[variable]
    if not isinstance(value, np.ndarray) or value.dtype.kind not in "fiub":
        raise DataError(f"{path}: variable '{variable}' is of type "
                        f"{getattr(value, 'dtype', type(value).__name__)}, expected a numeric "
                        f"array ({description})")
    # scipy returns MATLAB's column-major layout; C order keeps later ufuncs on one layout.
    return np.ascontiguousarray(value, dtype=np.float64)


def _v5_variable_names(path):
    import scipy.io

    try:
        return [name for name, _, _ in scipy.io.whosmat(str(path))]
    except Exception:  # noqa: BLE001  (an unreadable file simply lists no variables)
        return []


def _first_line(error):
    text = str(error).strip().splitlines()
    return text[0] if text else "no details"


def _read_muscle_list(path):
    """Read Muscle_list: a MATLAB string array (mat-io), a char matrix or a cellstr.

    A MAT v5 cell array of char is read with scipy.io, so mat-io is imported only for a
    file that needs it (a MATLAB ``string`` array; the browser's Python has no mat-io).
    """
    variable = "Muscle_list"
    _require_file(path, "variable 'Muscle_list': 1x43 MATLAB string array of muscle names")
    names = _names_from_v5_cellstr(path, variable)
    if names is not None:
        return _validated_muscle_names(path, names)
    try:
        import matio
    except ImportError:
        raise DataError(f"{path}: variable 'Muscle_list' is not a MAT v5 cell array of "
                        f"names, and reading it needs the mat-io package, which is not "
                        f"installed here (in the browser: convert the data with "
                        f"'python -m workshop_lib lite')") from None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            contents = matio.load_from_mat(str(path), variable_names=[variable])
    except Exception as error:  # noqa: BLE001  (mat-io raises many types on bad bytes)
        raise DataError(f"{path}: not a readable MAT file or truncated "
                        f"({type(error).__name__}: {_first_line(error)}); expected variable "
                        f"'Muscle_list' (1x43 string array of muscle names)") from None
    if not contents or variable not in contents:
        raise DataError(f"{path}: variable 'Muscle_list' not found; expected a 1x43 string "
                        f"array of muscle names")
    names = _names_from_matlab(contents[variable])
    if names is None:
        raise DataError(f"{path}: variable 'Muscle_list' is of type "
                        f"{type(contents[variable]).__name__}, expected a 1x43 string array "
                        f"of muscle names")
    return _validated_muscle_names(path, names)


def _names_from_v5_cellstr(path, variable):
    """The names of a MAT v5 cell array of char, else None (scipy.io only; any other
    content, including a char matrix, is left to mat-io's reader as before)."""
    import scipy.io

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            value = scipy.io.loadmat(str(path), variable_names=[variable]).get(variable)
    except Exception:  # noqa: BLE001 - not a v5 file scipy can read: mat-io's reader decides
        return None
    if not isinstance(value, np.ndarray):
        return None
    if value.dtype == object and value.size and all(
            isinstance(item, np.ndarray) and item.dtype.kind == "U" and item.size == 1
            for item in value.reshape(-1)):                     # cellstr
        return [str(item.reshape(-1)[0]).strip() for item in value.reshape(-1)]
    return None


def _validated_muscle_names(path, names):
    if len(names) != N_MUSCLES:
        raise DataError(f"{path}: variable 'Muscle_list' holds {len(names)} names, "
                        f"expected 43")
    seen = set()
    for name in names:
        if name in seen:
            raise DataError(f"{path}: variable 'Muscle_list' names {name!r} twice, expected "
                            f"43 distinct muscle names")
        seen.add(name)
    unknown = [name for name in names if name not in ALL_MUSCLES]
    if unknown:
        raise DataError(f"{path}: variable 'Muscle_list' holds unknown muscle name "
                        f"{unknown[0]!r}, expected the 43 muscles of the wrist model "
                        f"({ALL_MUSCLES[0]} ... {ALL_MUSCLES[-1]})")
    return tuple(names)


def _names_from_matlab(value):
    """Turn a string array, char matrix or cell array from mat-io into a list of str."""
    array = np.asarray(value)
    if array.dtype.kind in "UT" or array.dtype == object or "StringDType" in str(array.dtype):
        names = []
        for item in array.reshape(-1):
            if isinstance(item, np.ndarray):
                if item.size != 1 and item.dtype.kind != "U":
                    return None
                item = "".join(str(x) for x in item.reshape(-1))
            if not isinstance(item, str):
                item = str(item)
            names.append(item.strip())
        return names
    return None


def read_emg_recording(path, variable):
    """Read ``RecInfo.<variable>`` and ``RecInfo.Labels`` of an EMG recording.

    MAT v7.3 files are HDF5 (h5py); MATLAB stores arrays column-major, so h5py sees them
    transposed. A MAT v5 file with the same struct is accepted too (scipy.io).
    Returns (samples x 12 array, labels K x 2 array or None).
    """
    what = ("MAT v7.3 struct RecInfo with EMGraw (Nx12) and Labels: "
            f"{EMG_FILES.get(path.name, 'an EMG recording')}")
    _require_file(path, what)
    h5py = _h5py_if_hdf5(path)
    if h5py is not None and h5py.is_hdf5(str(path)):
        try:
            with h5py.File(path, "r") as handle:
                if "RecInfo" not in handle:
                    found = ", ".join(k for k in handle if not k.startswith("#")) or "none"
                    raise DataError(f"{path}: variable 'RecInfo' not found (found: {found}); "
                                    f"expected {what}")
                rec = handle["RecInfo"]
                if not isinstance(rec, h5py.Group) or variable not in rec:
                    raise DataError(f"{path}: variable 'RecInfo.{variable}' not found; "
                                    f"expected {what}")
                emg = np.asarray(rec[variable][()], dtype=np.float64).T
                labels = (np.asarray(rec["Labels"][()], dtype=np.float64).T
                          if "Labels" in rec else None)
        except DataError:
            raise
        except Exception as error:  # noqa: BLE001 - h5py raises OSError/KeyError/TypeError on broken files
            raise DataError(f"{path}: not a readable MAT v7.3 file or truncated "
                            f"({type(error).__name__}: {_first_line(error)}); expected "
                            f"{what}") from None
    else:
        emg, labels = _read_recording_v5(path, variable, what)
    name = f"RecInfo.{variable}"
    if emg.ndim != 2 or emg.shape[1] != N_EMG_CHANNELS or emg.shape[0] < 16:
        raise DataError(f"{path}: variable '{name}' has shape {_fmt_shape(emg.shape)}, "
                        f"expected Nx12 (12 armband channels, N >= 16 samples)")
    _expect_finite(path, name, emg)
    if labels is not None:
        if labels.ndim != 2 or labels.shape[1] != 2:
            raise DataError(f"{path}: variable 'RecInfo.Labels' has shape "
                            f"{_fmt_shape(labels.shape)}, expected Kx2 (deviation, flexion cues)")
        _expect_finite(path, "RecInfo.Labels", labels)
    return emg, labels


#: HDF5's signature, found at byte 0, 512, 1024, 2048... of a file (a MAT v7.3 file: 512).
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _h5py_if_hdf5(path):
    """h5py, imported only when ``path`` carries the HDF5 signature; None for other files.

    The browser's Python has no h5py: a MAT v5 recording is read there without it.
    """
    with open(path, "rb") as handle:
        offset = 0
        while True:
            handle.seek(offset)
            head = handle.read(len(HDF5_SIGNATURE))
            if len(head) < len(HDF5_SIGNATURE):
                return None
            if head == HDF5_SIGNATURE:
                break
            offset = 512 if offset == 0 else offset * 2
    try:
        import h5py
    except ImportError:
        raise DataError(f"{path}: is a MAT v7.3 (HDF5) file, and reading it needs the h5py "
                        f"package, which is not installed here (in the browser: convert the "
                        f"data with 'python -m workshop_lib lite')") from None
    return h5py


def _read_recording_v5(path, variable, what):
    import scipy.io

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            contents = scipy.io.loadmat(str(path), squeeze_me=False, struct_as_record=True)
    except Exception as error:  # noqa: BLE001  (scipy raises many types on bad bytes)
        raise DataError(f"{path}: not a readable MAT file or truncated "
                        f"({type(error).__name__}: {_first_line(error)}); expected "
                        f"{what}") from None
    rec = contents.get("RecInfo")
    if rec is None:
        raise DataError(f"{path}: variable 'RecInfo' not found; expected {what}")
    if (not isinstance(rec, np.ndarray) or rec.dtype.names is None
            or variable not in rec.dtype.names):
        raise DataError(f"{path}: variable 'RecInfo.{variable}' not found; expected {what}")
    try:
        emg = np.asarray(rec[variable][0, 0], dtype=np.float64)
        labels = (np.asarray(rec["Labels"][0, 0], dtype=np.float64)
                  if "Labels" in rec.dtype.names else None)
    except (TypeError, ValueError):
        raise DataError(f"{path}: variable 'RecInfo.{variable}' is not numeric; "
                        f"expected {what}") from None
    return emg, labels
