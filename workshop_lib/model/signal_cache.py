"""The two data-only signals that need scipy.signal, kept once per content: the task's
normalised EMG envelopes (:func:`workshop_lib.model.emg.representative_emg`) and the flexion
angle resampled from the cue (:func:`workshop_lib.data.kinematics.flexion_angle_from_cue`).

Computing them costs the import of scipy.signal (about 0.7 s) plus ~10 ms; reading them back
costs one small file. The key is a digest of the very arrays they are computed from (the raw
EMG of the task and of both MVCs, the time base, the cue), of the source of the code that
computes them and of numpy's and scipy's versions, so a dataset changed in memory, an edited
filter or an upgraded scipy makes a new key: a stale entry is never read. Entries are read
from the class cache of the dataset's folder when the instructor built one
(``class-cache/signals``, never written by a student's kernel), then from the user's cache
folder (``signals``; :mod:`workshop_lib.data.caches` for both), are written atomically, and
are skipped with ``WORKSHOP_CACHE=0``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data import kinematics
from ..data.caches import (
    ARRAYS_SUFFIX,
    caches_enabled,
    class_cache_dir,
    content_key,
    keep_arrays,
    library_stamp,
    read_cached_arrays,
    source_stamp,
    user_cache_dir,
)
from ..data.dataset import Dataset
from . import emg as emg_module

#: Bumped when an entry's layout changes (edits of the code change the key anyway).
CACHE_VERSION = "signals-1"
#: The source files whose code computes the signals.
SIGNAL_SOURCES = (Path(emg_module.__file__), Path(kinematics.__file__),
                  Path(kinematics.__file__).with_name("formats.py"), Path(__file__))


def cache_root() -> Path:
    """The signals' cache folder (see :mod:`workshop_lib.data.caches`)."""
    return user_cache_dir("signals")


def signals_key(dataset: Dataset) -> str:
    """A digest of everything the two signals are computed from."""
    arrays = (dataset.time, dataset.emg_raw, dataset.mvc_flexion_raw,
              dataset.mvc_extension_raw,
              np.zeros(0) if dataset.labels is None else dataset.labels)
    shapes = " ".join(str(np.shape(array)) for array in arrays)
    return content_key((), CACHE_VERSION, shapes, *(np.ascontiguousarray(array).tobytes()
                                                    for array in arrays),
                       source_stamp(*SIGNAL_SOURCES), library_stamp("numpy", "scipy"))


def emg_and_cue_angle(dataset: Dataset) -> tuple[np.ndarray, np.ndarray | None]:
    """(normalised envelopes (N, 2), flexion angle from the cue (N,) rad or None)."""
    if not caches_enabled():
        return _from(compute_signals(dataset))
    name = f"{signals_key(dataset)}{ARRAYS_SUFFIX}"
    shared = class_cache_dir(dataset.source, "signals")
    stored = read_cached_arrays(shared / name, shared=True) if shared is not None else None
    if stored is None or "emg" not in stored:
        stored = read_cached_arrays(cache_root() / name)
    if stored is not None and "emg" in stored:
        return _from(stored)
    arrays = compute_signals(dataset)
    keep_arrays(cache_root() / name, arrays)
    return _from(arrays)


def compute_signals(dataset: Dataset) -> dict:
    """The entry's arrays, computed: ``emg`` (N, 2) and, with a cue, ``cue_angle`` (N,) rad."""
    emg = emg_module.representative_emg(dataset)
    angle = kinematics.flexion_angle_from_cue(dataset.labels, dataset.n_samples)
    return {"emg": emg} if angle is None else {"emg": emg, "cue_angle": angle}


def _from(arrays):
    return arrays["emg"], arrays.get("cue_angle")
