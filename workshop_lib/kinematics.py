"""The wrist angle of the task, reconstructed from the cue the subject followed.

The workshop has no angle file: the OpenSim inputs were made from the flexion cue
(``RecInfo.Labels`` column 2) divided by its maximum, times 1.2 rad, resampled from the cue's
samples to the EMG's. ``scipy.signal.resample_poly`` with up/down = N/K reduced by their gcd
reproduces MATLAB's ``resample`` here to about 5e-10 rad (an FFT resample does not).
"""

from math import gcd

import numpy as np
import scipy.signal

#: Peak flexion angle (rad) that the cue's maximum maps to.
PEAK_FLEXION_RAD = 1.2
#: Column of the flexion cue in the K x 2 Labels array (0-based).
FLEXION_CUE_COLUMN = 1


def resample_cue(cue, n_samples):
    """Resample a cue of K samples to ``n_samples`` like MATLAB's resample(cue, N, K)."""
    cue = np.asarray(cue, dtype=np.float64).reshape(-1)
    k = cue.shape[0]
    divisor = gcd(int(n_samples), k)
    up, down = int(n_samples) // divisor, k // divisor
    out = scipy.signal.resample_poly(cue, up, down)
    return out[:n_samples]


def flexion_angle_from_cue(labels, n_samples, peak_rad=PEAK_FLEXION_RAD):
    """Wrist flexion angle (rad, flexion +) for each of ``n_samples`` EMG samples.

    Returns None when the cue cannot give an angle (no labels, or a flexion cue with no
    positive maximum), so callers can leave out what depends on it and say so.
    """
    if labels is None or labels.ndim != 2 or labels.shape[1] <= FLEXION_CUE_COLUMN:
        return None
    cue = labels[:, FLEXION_CUE_COLUMN]
    peak = float(np.max(cue))
    if not np.isfinite(peak) or peak <= 0:
        return None
    return resample_cue(cue / peak * peak_rad, n_samples)
