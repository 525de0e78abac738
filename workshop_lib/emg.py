"""EMG envelopes: from the armband's raw EMG to one normalised envelope per muscle group.

Per channel: 2nd-order Butterworth high-pass at 10 Hz, 2nd-order low-pass at 450 Hz, subtract
the channel mean and rectify, then a 2nd-order low-pass at 6 Hz. Every filter runs
zero-phase (forward-backward) and pads like MATLAB's ``filtfilt``: an odd reflection of
3 * (filter length - 1) samples, so the envelopes match the original MATLAB code.
"""

import numpy as np
import scipy.signal

from .muscles import EXTENSOR_GROUP, FLEXOR_GROUP

#: Armband channels (0-based) averaged into each group's representative EMG; channel 7 (1-based)
#: is unused.
FLEXOR_CHANNELS = (2, 3, 4, 5)
EXTENSOR_CHANNELS = (0, 1, 7, 8, 9, 10, 11)

HIGHPASS_HZ = 10.0
BANDLIMIT_HZ = 450.0
ENVELOPE_LOWPASS_HZ = 6.0
FILTER_ORDER = 2


def _filtfilt_matlab(b, a, signal):
    """Zero-phase filter along the last axis with MATLAB filtfilt's padding (3 * (nfilt - 1))."""
    padlen = 3 * (max(len(a), len(b)) - 1)
    return scipy.signal.filtfilt(b, a, signal, axis=-1, padtype="odd", padlen=padlen)


def envelope(raw, fs_hz, highpass_hz=HIGHPASS_HZ, bandlimit_hz=BANDLIMIT_HZ,
             lowpass_hz=ENVELOPE_LOWPASS_HZ, order=FILTER_ORDER):
    """Linear envelope of each EMG channel.

    Parameters
    ----------
    raw : ndarray, shape (N, C)
        Raw EMG (armband units, any scale), one column per channel.
    fs_hz : float
        Sampling rate (Hz).
    highpass_hz, bandlimit_hz, lowpass_hz : float
        Cut-offs (Hz) of the high-pass, the band-limiting low-pass and the envelope low-pass.
    order : int
        Butterworth order of each filter.

    Returns
    -------
    ndarray, shape (N, C)
        The envelope of each channel (same units as ``raw``).
    """
    # Filter channel by channel along contiguous rows (C x N): several times faster than
    # filtering down the columns of the N x C array.
    x = np.ascontiguousarray(np.asarray(raw, dtype=np.float64).T)
    b, a = scipy.signal.butter(order, highpass_hz, btype="highpass", fs=fs_hz)
    x = _filtfilt_matlab(b, a, x)
    if bandlimit_hz < fs_hz / 2:
        b, a = scipy.signal.butter(order, bandlimit_hz, btype="lowpass", fs=fs_hz)
        x = _filtfilt_matlab(b, a, x)
    x = np.abs(x - x.mean(axis=1, keepdims=True))
    b, a = scipy.signal.butter(order, lowpass_hz, btype="lowpass", fs=fs_hz)
    return _filtfilt_matlab(b, a, x).T


def group_envelopes(raw, fs_hz):
    """Mean envelope of the flexor channels and of the extensor channels, shape (N, 2)."""
    env = envelope(raw, fs_hz)
    out = np.empty((env.shape[0], 2))
    out[:, FLEXOR_GROUP] = env[:, FLEXOR_CHANNELS].mean(axis=1)
    out[:, EXTENSOR_GROUP] = env[:, EXTENSOR_CHANNELS].mean(axis=1)
    return out


def representative_emg(dataset):
    """The two normalised EMG envelopes of the task, shape (N, 2): flexor, extensor.

    Each group's channel-mean envelope is divided by the peak of the same channel-mean
    envelope of its MVC recording (flexion MVC for flexors, extension MVC for extensors).
    Dimensionless; 1 is the subject's maximal voluntary contraction.
    """
    fs_hz = dataset.sampling_rate_hz
    task = group_envelopes(dataset.emg_raw, fs_hz)
    peak_flexion = group_envelopes(dataset.mvc_flexion_raw, fs_hz)[:, FLEXOR_GROUP].max()
    peak_extension = group_envelopes(dataset.mvc_extension_raw, fs_hz)[:, EXTENSOR_GROUP].max()
    task[:, FLEXOR_GROUP] /= peak_flexion
    task[:, EXTENSOR_GROUP] /= peak_extension
    return task
