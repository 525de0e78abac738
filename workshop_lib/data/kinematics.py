"""The wrist angles of a task, reconstructed from the cue the subject followed, and the one
definition of how a cue becomes an angle (its *convention*).

It is the cue, not a measurement: nothing in the workshop's data or the Day-2 recordings
measures the wrist's angle, torque or force (``RecInfo`` holds EMGraw, EMGRMS and Labels
only).

Which way the cue points is the recording software's definition (the workshop's Day-2 code,
``SSNR2023_WS5_Day2/OfflineAnalysis.m`` in LauFe/SSNR2023_WS5: "Positive side represents
Radio/Extension ... Negative side represents Ulnar/Flexion"): ``Labels`` column 2 > 0 is
**extension**, column 1 > 0 is **radial** deviation. The model's coordinates are + flexion and
+ ulnar deviation (adduction), so under :data:`RECORDING` both angles are minus the scaled cue.
The EMG agrees (:mod:`workshop_lib.model.cue_check`; normalised envelopes as the loader
makes them, own-peak for the teams, who recorded no MVC): corr(Labels(:,2), e_ext - e_flex)
is +0.90 in the workshop subject's recording and +0.81 to +0.93 in all five FlexExt
recordings of Day2_recordings (+0.77 to +0.97 in all 18 of the original repository). For
deviation the sign rests on the software's definition. The two EMG groups cannot check it
(each holds radial and ulnar deviators: FCR, ECRL, ECRB radial; FCU, ECU ulnar):
corr(Labels(:,1), e_ext - e_flex) is +0.08 to +0.23 in the five RadUl recordings here, and an
independent review (issue 32) found -0.15 to +0.61 over the workshop repository's 13, negative
in two. The armband's channels 1-3 against 6-8 (own-peak envelopes,
:func:`workshop_lib.model.cue_check.deviation_channel_contrast`) follow the cue: +0.74 to
+0.93 in all five here (+0.74 to +0.96 in the 13, by the review), a radial effort where
column 1 is + if channels 1-3 lie over the radial side of the forearm and 6-8 over the ulnar
side, which the armband's undocumented placement leaves an assumption. The software's own
words decide; the EMG is the check.

:data:`CONVENTIONS`, what ``msk --angle`` offers and the provenance file records:

* ``recording`` (the default): the recording software's cue, + column 2 extension and
  + column 1 radial: flexion = -cue, deviation = -cue (each scaled as below);
* ``workshop``: the workshop's Day-3 mapping, flexion = +cue (deviation = +cue), the mirror
  image of what the subject did; ``msk --angle workshop`` reproduces the workshop's
  ``lMT.mat``, ``L_flex.mat`` and ``L_dev.mat`` to within 2.8e-6 m (lMT), 3.4e-5 m (L_flex)
  and 2.6e-4 m (L_dev, EDCI), not bit for bit (which OpenSim version and settings the MATLAB
  run used is not recorded; tests/test_msk.py holds the bounds), and it is what a folder
  without a provenance file (the workshop's own files, which reproduce last year's figures
  with ``run --matlab-compatible``) was posed by;
* ``neutral``: the wrist held at 0 (an isometric task).

The workshop has no angle file: its OpenSim inputs were made from the flexion cue divided by
its maximum, times 1.2 rad, resampled from the cue's samples to the EMG's.
``scipy.signal.resample_poly`` with up/down = N/K reduced by their gcd reproduces MATLAB's
``resample`` here to about 5e-10 rad (an FFT resample does not). Deviation trials (the Day-2
``RadUl`` recordings) cue the deviation in column 1; :func:`deviation_angle_from_cue` scales
it so that the cue's largest magnitude maps to :data:`PEAK_DEVIATION_RAD`.
"""

from math import gcd

import numpy as np

from ..errors import DataError, WorkshopError

#: The recording software's convention: + Labels column 2 is extension, + column 1 radial.
RECORDING = "recording"
#: The workshop's Day-3 files: flexion = +cue, the mirror image of the recording's.
WORKSHOP = "workshop"
#: The wrist held at 0 rad whatever the cue (an isometric task).
NEUTRAL = "neutral"
#: Every convention, the default first.
CONVENTIONS = (RECORDING, WORKSHOP, NEUTRAL)
ANGLE_CONVENTIONS = CONVENTIONS
DEFAULT_CONVENTION = RECORDING
#: The names an older ``msk`` wrote into msk_provenance.json, read as what they did:
#: "cue" posed at +cue (the workshop's), "mirrored" at -cue (the recording's).
LEGACY_NAMES = {"cue": WORKSHOP, "mirrored": RECORDING}
#: Sign of the model's coordinates per unit of scaled cue, under each convention.
_SIGN = {RECORDING: -1.0, WORKSHOP: 1.0, NEUTRAL: 0.0}
#: One phrase per convention, for the one line that the loader, ``msk``, ``run`` and the
#: notebooks print.
DESCRIPTIONS = {
    RECORDING: "the recording's convention (Labels column 2 > 0 is extension: flexion = -cue)",
    WORKSHOP: "the workshop's flip (flexion = +cue, the mirror image of the recording's)",
    NEUTRAL: "a neutral wrist (held at 0 rad whatever the cue)",
}

#: Peak flexion angle (rad) that the cue's maximum maps to.
PEAK_FLEXION_RAD = 1.2
#: Column of the flexion/extension cue in the K x 2 Labels array (0-based).
FLEXION_CUE_COLUMN = 1
#: Peak deviation angle (rad, about 10 degrees) that the deviation cue's largest magnitude
#: maps to. The workshop gives no figure for deviation trials. The model's ``deviation``
#: range is -0.1745 rad (radial) to +0.4363 rad (ulnar): 0.17 rad is 97 % of the radial
#: limit, so a radial phase of the cue reaches the end of the model's range, while the ulnar
#: phase uses 39 % of its side.
PEAK_DEVIATION_RAD = 0.17
#: The model's deviation limits (rad): - radial deviation (abduction), + ulnar (adduction).
RADIAL_LIMIT_RAD = 0.17453293
ULNAR_LIMIT_RAD = 0.43633231
#: Column of the deviation cue in the K x 2 Labels array (0-based).
DEVIATION_CUE_COLUMN = 0


def convention_name(name):
    """The convention ``name`` stands for (a legacy name read as what it did).

    Raises
    ------
    ValueError
        ``name`` is no convention.
    """
    name = LEGACY_NAMES.get(name, name)
    if name not in CONVENTIONS:
        raise ValueError(f"angle convention must be one of {', '.join(CONVENTIONS)}, "
                         f"got {name!r}")
    return name


def describe(convention):
    """One phrase: which convention posed a dataset, and what it means (for a ``data:``
    line), e.g. "posed by the workshop's flip (flexion = +cue, ...)"."""
    return f"posed by {DESCRIPTIONS[convention_name(convention)]}"


def resample_cue(cue, n_samples):
    """Resample a cue of K samples to ``n_samples`` like MATLAB's resample(cue, N, K)."""
    import scipy.signal  # here, not at import: it costs ~0.8 s

    cue = np.asarray(cue, dtype=np.float64).reshape(-1)
    k = cue.shape[0]
    divisor = gcd(int(n_samples), k)
    up, down = int(n_samples) // divisor, k // divisor
    out = scipy.signal.resample_poly(cue, up, down)
    return out[:n_samples]


def flexion_angle_from_cue(labels, n_samples, peak_rad=PEAK_FLEXION_RAD):
    """The flexion/extension cue scaled to radians, + where the cue is + (extension by the
    recording's definition), for each of ``n_samples`` EMG samples: :func:`apply_convention`
    turns it into the model's flexion angle.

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


def apply_convention(cue_angle, convention):
    """The model's angle (rad, + flexion or + ulnar) from a scaled cue under a convention.

    Parameters
    ----------
    cue_angle : ndarray or None
        The cue scaled to radians with its own sign (:func:`flexion_angle_from_cue`,
        :func:`deviation_angle_from_cue`): + where the cue is + (extension, radial).
    convention : str
        One of :data:`CONVENTIONS` (or a :data:`LEGACY_NAMES` name).
    """
    sign = _SIGN[convention_name(convention)]
    if cue_angle is None or sign == 1.0:
        return cue_angle
    return -cue_angle if sign == -1.0 else np.zeros_like(cue_angle)


def deviation_angle_from_cue(labels, n_samples, peak_rad=PEAK_DEVIATION_RAD):
    """The deviation cue scaled to radians, + where the cue is + (radial by the recording's
    definition), for each of ``n_samples`` EMG samples: :func:`apply_convention` turns it
    into the model's deviation angle (+ ulnar).

    The deviation cue (``labels[:, 0]``) divided by its largest magnitude, times
    ``peak_rad``, resampled like :func:`resample_cue`. Returns None when there is no
    deviation cue (no labels, or a column that is all zero).
    """
    if labels is None or labels.ndim != 2 or labels.shape[1] <= DEVIATION_CUE_COLUMN:
        return None
    cue = labels[:, DEVIATION_CUE_COLUMN]
    peak = float(np.max(np.abs(cue)))
    if not np.isfinite(peak) or peak <= 0:
        return None
    return resample_cue(cue / peak * peak_rad, n_samples)


#: What a recording's task may be: read from its cues ("auto"), or named.
TASKS = ("auto", "flexion", "deviation")


def cued_task(path, labels, task="auto"):
    """The task a recording's cues drive: 'flexion' (Labels column 2) or 'deviation'
    (column 1); 'auto' takes the column that is not all zero.

    Raises
    ------
    DataError
        Both columns all zero, both cued under 'auto', the named task's column all zero, or a
        flexion cue with no positive value (one line naming ``path``).
    """
    cued = {"flexion": bool(np.any(labels[:, FLEXION_CUE_COLUMN] != 0)),
            "deviation": bool(np.any(labels[:, DEVIATION_CUE_COLUMN] != 0))}
    if task == "auto":
        if not any(cued.values()):
            raise DataError(f"{path}: variable 'RecInfo.Labels' is all zero in both columns, "
                            f"expected the cue of a flexion (column 2) or deviation "
                            f"(column 1) trial")
        if all(cued.values()):
            raise DataError(f"{path}: variable 'RecInfo.Labels' cues both flexion and "
                            f"deviation; say which drives the wrist with --task")
        task = "flexion" if cued["flexion"] else "deviation"
    elif task not in cued:
        raise WorkshopError(f"task must be one of {', '.join(TASKS)}, got {task!r}")
    if not cued[task]:
        column = (FLEXION_CUE_COLUMN if task == "flexion" else DEVIATION_CUE_COLUMN) + 1
        raise DataError(f"{path}: variable 'RecInfo.Labels' column {column} ({task} cue) is "
                        f"all zero, expected the cue of a {task} trial")
    if task == "flexion" and np.max(labels[:, FLEXION_CUE_COLUMN]) <= 0:
        raise DataError(f"{path}: variable 'RecInfo.Labels' column 2 (flexion/extension "
                        f"cue) has no positive value, expected an extension (+) phase whose "
                        f"peak scales to 1.2 rad")
    return task


def wrist_angles(labels, n_samples, task, flexion_peak_rad=PEAK_FLEXION_RAD,
                 deviation_peak_rad=PEAK_DEVIATION_RAD, angle=DEFAULT_CONVENTION):
    """Flexion (+) and ulnar deviation (+) angles (rad), each shape (N,), for every EMG
    sample of a ``task`` (:func:`cued_task`) cued by ``labels``.

    The cued coordinate follows its cue under the ``angle`` convention (:data:`CONVENTIONS`);
    the other is 0.
    """
    flexion, deviation = np.zeros(n_samples), np.zeros(n_samples)
    if task == "flexion":
        flexion = flexion_angle_from_cue(labels, n_samples, flexion_peak_rad)
    else:
        deviation = deviation_angle_from_cue(labels, n_samples, deviation_peak_rad)
    return apply_convention(flexion, angle), apply_convention(deviation, angle)
