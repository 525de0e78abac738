"""The one subject's inputs the model runs on, as validated named arrays (:class:`Dataset`):
made by :func:`workshop_lib.data.reading.load_dataset`, from the files or from the dataset
cache (:mod:`workshop_lib.data.dataset_cache`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Dataset:
    """One subject's validated inputs, as named arrays (N samples, 43 muscles, 12 channels).

    Attributes
    ----------
    muscles : tuple of str
        Muscle names, in the column order of every N x 43 array.
    F0M, l0M, lsT : ndarray, shape (43,)
        Maximal isometric force (N), optimal fibre length (m), tendon slack length (m).
    time : ndarray, shape (N,)
        Sample times (s), strictly increasing.
    lMT, L_flex, L_dev : ndarray, shape (N, 43)
        Muscle-tendon lengths (m); moment arms (m) about wrist flexion (+)/extension (-) and
        about deviation, + ulnar deviation (adduction) / - radial deviation (abduction).
    emg_raw : ndarray, shape (N, 12)
        Raw EMG of the task, one column per armband channel.
    mvc_flexion_raw, mvc_extension_raw : ndarray, shape (M, 12)
        Raw EMG of the flexion and extension maximal voluntary contractions.
    labels : ndarray, shape (K, 2), or None
        The cues the subject followed (column 0 deviation, column 1 flexion), in % of range;
        None for a recording without them.
    angle_convention : str
        How the cue became the wrist angle behind lMT and the moment arms
        (:data:`workshop_lib.data.kinematics.CONVENTIONS`): "workshop" for a folder without
        ``msk_provenance.json`` (the workshop's own files), else what ``msk --angle``
        recorded there.
    source : str
        Where the data was read from.
    """

    muscles: tuple
    F0M: np.ndarray
    l0M: np.ndarray
    lsT: np.ndarray
    time: np.ndarray
    lMT: np.ndarray
    L_flex: np.ndarray
    L_dev: np.ndarray
    emg_raw: np.ndarray
    mvc_flexion_raw: np.ndarray
    mvc_extension_raw: np.ndarray
    labels: np.ndarray | None
    source: str = ""
    angle_convention: str = "workshop"
    notes: tuple = field(default=())
    #: Quantities derived from the data alone (EMG envelopes, geometry), computed once by
    #: the pipeline and reused by every later run on this dataset (sliders, checks, grading).
    derived: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_samples(self):
        return self.time.shape[0]

    @property
    def dt(self):
        """Time steps between consecutive samples (s), shape (N-1,)."""
        return np.diff(self.time)

    @property
    def sampling_rate_hz(self):
        """Sampling rate (Hz) derived from ``time`` (the EMG shares the time base)."""
        return 1.0 / float(np.median(np.diff(self.time)))

    def muscle_index(self, name):
        """Column of muscle ``name`` in the N x 43 arrays."""
        try:
            return self.muscles.index(name)
        except ValueError:
            raise KeyError(f"no muscle named {name!r} in this dataset") from None
