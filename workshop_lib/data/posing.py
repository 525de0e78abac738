"""Which dataset the notebooks use: the subject posed by the recording's convention, always
(issues 22 and 32).

The workshop's own files (``lMT.mat``, ``L_flex.mat``, ``L_dev.mat``) were posed by its flip
(flexion = +cue, :mod:`.kinematics`). ``Raw_EMG.mat`` is the subject's Day-2 recording, so
the subject is posed again as the recording says: by ``msk`` with OpenSim where someone built
that folder (README, "The workshop's subject, posed right"; it must have been built from this
very recording), else here, from the folder's own ``Raw_EMG.mat`` cue and the wrist model's
geometry that ships with the workbook (:mod:`.wrist_geometry`, checked against OpenSim), with
no OpenSim and no extra step. It costs about 25 ms (the cue's resampling and the table's
interpolation) and imports scipy.signal, so the posed dataset is kept as a dataset entry
(:func:`.dataset_cache.posed_key`), which the class cache builds for a hub's kernels. One
phrase says which dataset is used and why.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from ..errors import DataError
from .dataset import Dataset
from .formats import PROVENANCE_FILE
from .reading import load_dataset


def convention_note(dataset: Dataset) -> str:
    """The one line that says which angle convention posed ``dataset``'s geometry."""
    from .kinematics import describe

    return describe(dataset.angle_convention)


# ---------------------------------------------------------------------------------------------
# The workshop subject's dataset posed by the recording's convention (issue 22)

#: Names the folder of the workshop subject's dataset posed by the recording's convention
#: when it cannot live inside the workshop's folder (a read-only one).
POSED_DATA_ENV_VAR = "WORKSHOP_POSED_DATA"
#: Its folder inside the workshop's folder, where ``msk`` puts it by the README's command.
POSED_SUBDIR = "recording_pose"


def recording_sha256(path) -> str:
    """Digest of a recording's bytes: which recording a posed dataset was built from."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def posed_dataset_dir(folder) -> tuple[Path | None, str]:
    """The dataset ``msk`` built with the recording's convention from ``folder``'s own
    Raw_EMG.mat, and one line saying where it was found or why none is used.

    Looked for at $WORKSHOP_POSED_DATA, then ``folder/recording_pose/``; a candidate counts
    only when its provenance file records the recording's convention and the digest of this
    very Raw_EMG.mat (a posed dataset of another recording is never taken for this one).
    """
    import json

    from .kinematics import RECORDING, convention_name

    folder = Path(folder)
    candidates = [Path(os.environ[POSED_DATA_ENV_VAR])] if os.environ.get(
        POSED_DATA_ENV_VAR) else []
    candidates.append(folder / POSED_SUBDIR)
    try:
        digest = recording_sha256(folder / "Raw_EMG.mat")
    except OSError:
        return None, f"{folder / 'Raw_EMG.mat'}: unreadable, so no posed dataset is matched"
    reasons = []
    for candidate in candidates:
        provenance = candidate / PROVENANCE_FILE
        try:
            record = json.loads(provenance.read_text())
            convention = convention_name(record.get("angle_convention", ""))
        except (OSError, ValueError, AttributeError):
            reasons.append(f"{candidate}: no readable {PROVENANCE_FILE}")
            continue
        if convention != RECORDING:
            reasons.append(f"{candidate}: posed by the {convention} convention")
        elif record.get("recording_sha256") != digest:
            reasons.append(f"{candidate}: built from another recording than "
                           f"{folder / 'Raw_EMG.mat'}")
        else:
            return candidate, f"built by msk from {folder / 'Raw_EMG.mat'}"
    return None, "; ".join(reasons)


def load_posed_dataset(path: str | os.PathLike | None = None, *,
                       cache: bool | None = None) -> tuple[Dataset, str]:
    """The dataset the notebooks use, and one phrase saying which it is.

    :func:`load_dataset` of ``path``; when that is the workshop's own files (no provenance
    file: the workshop's flip) and the same subject's dataset posed by the recording's
    convention has been built (:func:`posed_dataset_dir`), that one instead. Any other
    folder (a team's ``msk`` output, the demo subject) is used as it is.
    """
    from .kinematics import WORKSHOP

    dataset = load_dataset(path, cache=cache)
    folder = Path(dataset.source)
    if dataset.angle_convention != WORKSHOP or (folder / PROVENANCE_FILE).exists() \
            or dataset.notes:
        return dataset, convention_note(dataset)
    posed, reason = posed_dataset_dir(folder)
    if posed is not None:
        posed_dataset = load_dataset(posed, cache=cache)
        return posed_dataset, (f"the workshop subject {convention_note(posed_dataset)}, "
                               f"{reason}")
    # A posed folder that the user named but that does not fit is worth its reason.
    why = f" ({reason.split('; ')[0]}: not used)" if os.environ.get(POSED_DATA_ENV_VAR) else ""
    from .dataset_cache import cached_posed_dataset, keep_dataset

    # Posed before (the class cache on a hub, the user's cache): the cue's resampling needs
    # scipy.signal, which a kernel with the class cache never imports.
    seen, entry = cached_posed_dataset(folder) if cache is not False else (None, None)
    if seen is not None:
        return seen, shipped_geometry_line(seen) + why
    try:
        posed_dataset, line = pose_by_recording(dataset)
    except DataError as error:
        return dataset, f"{convention_note(dataset)}; not posed as recorded: {error}{why}"
    if entry is not None and cache is not False:
        keep_dataset(posed_dataset, entry)
    return posed_dataset, line + why


#: The phrase naming the geometry a dataset posed here has (the model's citation in short).
SHIPPED_GEOMETRY = ("the ARMS wrist model's geometry shipped with the workbook (fitted from "
                    "OpenSim; McFarland et al. 2021)")


def pose_by_recording(dataset: Dataset) -> tuple[Dataset, str]:
    """``dataset`` posed by the recording's convention from its own cue, with the shipped
    geometry (:mod:`.wrist_geometry`), and the phrase that says so.

    Raises
    ------
    DataError
        The recording has no cue to pose by, or one that gives no angle.
    """
    from .kinematics import RECORDING, cued_task, wrist_angles
    from .wrist_geometry import wrist_geometry

    recording = Path(dataset.source) / "Raw_EMG.mat"
    if dataset.labels is None:
        raise DataError(f"{recording}: variable 'RecInfo.Labels' not found, expected the Kx2 "
                        f"cues that give the wrist's angle")
    flexion, deviation = wrist_angles(dataset.labels, dataset.n_samples,
                                      cued_task(recording, dataset.labels))
    geometry = wrist_geometry()
    values = geometry.evaluate(flexion, deviation)[:, :, geometry.columns(dataset.muscles)]
    posed = dataclasses.replace(dataset, lMT=values[:, 0], L_flex=values[:, 1],
                                L_dev=values[:, 2], angle_convention=RECORDING, derived={})
    return posed, shipped_geometry_line(posed)


def shipped_geometry_line(posed: Dataset) -> str:
    """The phrase of a dataset posed here (:func:`pose_by_recording`)."""
    return f"{convention_note(posed)} from its cue, with {SHIPPED_GEOMETRY}"
