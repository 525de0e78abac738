"""Does the chosen angle convention agree with the EMG? The wrist angle is the cue, not a
measurement.

No wrist angle, torque or force was measured in the workshop's data or the Day-2 recordings:
the angle that drives the OpenSim geometry is the cue the subject was shown (``Labels``),
scaled to 1.2 rad, under a convention (:mod:`workshop_lib.data.kinematics`). If the subject
followed the cue with the muscles it names, the flexor EMG dominates where the model's θ says
flexion (θ > 0). Under the recording's convention it does in every recording
(corr(θ, e_flex − e_ext) = +0.90 for the workshop subject); under the workshop's flip it is
−0.90, and the model's largest flexion torque falls at θ = −1.2 rad, full extension, where
the flexors are stretched. :func:`convention_check` measures that agreement for a dataset,
so that ``msk``, the loader's users and the notebooks can say it in one line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..data.formats import EXTENSOR_GROUP, FLEXOR_GROUP

#: Samples counted as "flexed" (resp. "extended"): θ above 40 % of its maximum (below 40 %
#: of its minimum), the cue's plateaus rather than its transitions.
PLATEAU_FRACTION = 0.4
#: A correlation above this between θ and flexor minus extensor EMG: the convention agrees
#: with the EMG; below its negative: it disagrees; between, the EMG does not say.
AGREEMENT_CORRELATION = 0.3
DISAGREEMENT_CORRELATION = -AGREEMENT_CORRELATION


@dataclass(frozen=True)
class CueAgreement:
    """How a flexion angle θ (rad, + flexion) relates to the two EMG groups."""

    correlation: float                        # corr(θ, flexor − extensor), dimensionless
    extensor_over_flexor_when_flexed: float   # mean extensor / mean flexor where θ is high
    flexor_over_extensor_when_extended: float  # mean flexor / mean extensor where θ is low
    convention: str = ""                      # the angle convention θ was made with

    @property
    def disagrees(self) -> bool:
        return self.correlation < DISAGREEMENT_CORRELATION

    @property
    def agrees(self) -> bool:
        return self.correlation > AGREEMENT_CORRELATION

    def evidence(self) -> str:
        """The numbers behind the verdict, in one phrase."""
        return (f"corr(theta, e_flex - e_ext) = {self.correlation:+.2f}; flexor EMG "
                f"{1 / self.extensor_over_flexor_when_flexed:.1f}x the extensor's where theta "
                f"says flexion, extensor EMG {1 / self.flexor_over_extensor_when_extended:.1f}x "
                f"the flexor's where it says extension")

    def line(self) -> str:
        """One line: does the convention agree with the EMG, and the evidence."""
        name = f"the {self.convention} convention" if self.convention else "the angle"
        if self.agrees:
            verdict = f"{name} agrees with the EMG"
        elif self.disagrees:
            verdict = (f"{name} disagrees with the EMG (the flexors work where it says "
                       f"extension: --angle recording poses the model as the subject moved)")
        else:
            verdict = f"the EMG does not tell whether {name} is right"
        return f"{verdict} ({self.evidence()})"

    warning = line


def cue_emg_agreement(theta: np.ndarray, groups: np.ndarray,
                      convention: str = "") -> CueAgreement:
    """Agreement of a flexion angle (N,) with the groups' EMG or activation (N, 2).

    Parameters
    ----------
    theta : ndarray, shape (N,)
        Flexion angle (rad, + flexion), e.g. ``Results.wrist_angle``.
    groups : ndarray, shape (N, 2)
        Flexor and extensor normalised envelopes (``Results.emg``) or activations.
    convention : str, optional
        The angle convention θ was made with, named in :meth:`CueAgreement.line`.
    """
    theta = np.asarray(theta, dtype=np.float64)
    flexor = np.asarray(groups)[:, FLEXOR_GROUP]
    extensor = np.asarray(groups)[:, EXTENSOR_GROUP]
    flexed = theta > PLATEAU_FRACTION * theta.max()
    extended = theta < PLATEAU_FRACTION * theta.min()
    return CueAgreement(
        correlation=float(np.corrcoef(theta, flexor - extensor)[0, 1]),
        extensor_over_flexor_when_flexed=float(extensor[flexed].mean() / flexor[flexed].mean()),
        flexor_over_extensor_when_extended=float(flexor[extended].mean()
                                                 / extensor[extended].mean()),
        convention=convention,
    )


def convention_check(dataset) -> CueAgreement | None:
    """Does the dataset's angle convention agree with its EMG? None when the EMG cannot
    tell: no flexion cue (a deviation trial: two EMG groups cannot tell radial from ulnar
    well) or a neutral pose (θ constant)."""
    from .chain import dataset_geometry

    geometry = dataset_geometry(dataset)
    theta = geometry["wrist_angle"]
    if theta is None or np.ptp(theta) == 0:
        return None
    return cue_emg_agreement(theta, geometry["emg"], dataset.angle_convention)


#: The armband's channels (0-based) taken as the radial and the ulnar side of the forearm for
#: the deviation contrast (:func:`deviation_channel_contrast`): channels 1-3 and 6-8. An
#: assumption: the armband's placement is not documented.
RADIAL_SIDE_CHANNELS = (0, 1, 2)
ULNAR_SIDE_CHANNELS = (5, 6, 7)


def deviation_channel_contrast(emg_raw: np.ndarray, labels: np.ndarray,
                               fs_hz: float = 1000.0) -> float:
    """corr(Labels(:,1), radial-side minus ulnar-side EMG): each channel's envelope divided by
    its own peak, channels 1-3 against 6-8 (:data:`RADIAL_SIDE_CHANNELS`). Positive when the
    radial side works where the cue says radial (+), the software's definition; the two EMG
    groups cannot show it (each holds radial and ulnar deviators)."""
    from ..data.kinematics import DEVIATION_CUE_COLUMN, resample_cue
    from .emg import envelope

    envelopes = envelope(emg_raw, fs_hz)
    envelopes = envelopes / envelopes.max(axis=0)
    contrast = (envelopes[:, list(RADIAL_SIDE_CHANNELS)].mean(axis=1)
                - envelopes[:, list(ULNAR_SIDE_CHANNELS)].mean(axis=1))
    cue = resample_cue(labels[:, DEVIATION_CUE_COLUMN], emg_raw.shape[0])
    return float(np.corrcoef(cue, contrast)[0, 1])
