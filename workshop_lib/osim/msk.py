"""Your own recording: rebuild a subject's Input_data from one recording and the OpenSim model.

The workshop ships one subject's pre-computed muscle geometry (lMT, L_flex, L_dev), made in
MATLAB with OpenSim from the flexion cue of ``Raw_EMG.mat``. This module does that step in
Python for any recording with cues (a Day-2 ``FlexExt_recK.mat`` or ``RadUl_recK.mat``):

1. the wrist angles come from the cue (:mod:`workshop_lib.data.kinematics`): flexion trials
   use ``Labels`` column 2 scaled so that its maximum is 1.2 rad, deviation trials column 1
   scaled so that its largest magnitude is 0.17 rad; the cue is resampled to the EMG's
   samples, and posed by the recording's convention by default (+ column 2 is extension,
   + column 1 radial, so both coordinates are minus the scaled cue; ``angle="workshop"``
   reproduces the workshop's Day-3 files, which flipped it);
2. the OpenSim wrist model is posed at those angles: ``flexion`` and ``deviation`` set, every
   other coordinate 0 except the ones the model couples to them (its
   CoordinateCouplerConstraints, e.g. ``wrist_hand_r3`` follows ``flexion``), which are set
   from their coupling functions;
3. per sample: the muscle-tendon length (``Muscle.getLength``, m) and the moment arms about
   flexion and deviation (``Muscle.computeMomentArm``, m; same signs as the workshop's
   L_flex.mat and L_dev.mat), for the 43 muscles in the workshop's alphabetical order, and
   their F0M, l0M, lsT;
4. the nine files are written with :func:`workshop_lib.matfiles.write_input_data`.

EMG normalisation: the teams recorded no MVC. With ``mvc_dir`` the MVC files are taken from
that folder; by default the recording itself is written as FlexionMVC.mat and
ExtensionMVC.mat, so the loader's usual normalisation (divide by the peak of the MVC
envelope, :func:`workshop_lib.emg.representative_emg`) divides by the recording's own peak
envelope: 1 is the strongest contraction of the trial, not a maximal voluntary one.

The OpenSim part (the model, its poses and the checked grid) is :mod:`.geometry`.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data import kinematics
from ..data.caches import write_atomically
from ..data.formats import PROVENANCE_FILE
from ..data.posing import recording_sha256
from ..data.reading import read_emg_recording
from ..data.writing import write_input_data
from ..errors import DataError, WorkshopError
from .geometry import (
    DEFAULT_TOLERANCE_M,
    METHODS,
    OPENSIM_MISSING,
    Geometry,
    WristModel,
    opensim_installed,
    trajectory_geometry,
)

#: The armband's sampling rate (Hz): the time base written to time.mat.
EMG_RATE_HZ = 1000.0
#: What a recording may be: its task read from the cues ("auto"), or named.
TASKS = kinematics.TASKS
#: The ``method`` of a geometry taken from the file shipped with the workbook (no OpenSim).
SHIPPED = "shipped"


# ---------------------------------------------------------------------------------------------
# The recording and its wrist angles

@dataclass(frozen=True)
class Recording:
    """One recording with cues: raw EMG (N x 12, 1 kHz), cues (K x 2, % of range), its task."""

    path: Path
    emg_raw: np.ndarray
    labels: np.ndarray
    task: str          # 'flexion' (Labels column 2) or 'deviation' (Labels column 1)


def read_recording(path, task="auto"):
    """Read a recording (``RecInfo`` with EMGraw and Labels) and decide its task.

    Parameters
    ----------
    path : str or Path
        MAT v7.3 (or v5) file with struct ``RecInfo``: ``EMGraw`` N x 12, ``Labels`` K x 2.
    task : {'auto', 'flexion', 'deviation'}
        Which cue drives the wrist: 'auto' takes the cue column that is not all zero.

    Raises
    ------
    DataError
        No cues, a cue column that is all zero, or both columns cued under 'auto'.
    """

    path = Path(path)
    emg, labels = read_emg_recording(path, "EMGraw")
    if labels is None:
        raise DataError(f"{path}: variable 'RecInfo.Labels' not found: a recording without "
                        f"cues gives no wrist angles (expected Kx2 cues, column 1 deviation, "
                        f"column 2 flexion)")
    task = kinematics.cued_task(path, labels, task)
    return Recording(path=path, emg_raw=emg, labels=labels, task=task)


def wrist_angles(recording, flexion_peak_rad=kinematics.PEAK_FLEXION_RAD,
                 deviation_peak_rad=kinematics.PEAK_DEVIATION_RAD,
                 angle=kinematics.DEFAULT_CONVENTION):
    """Flexion (+) and ulnar deviation (+) angles (rad), each shape (N,), for every EMG
    sample.

    The cued coordinate follows its cue under the ``angle`` convention
    (:data:`workshop_lib.data.kinematics.CONVENTIONS`: "recording", the default, "workshop"
    or "neutral"); the other is 0.
    """
    return kinematics.wrist_angles(recording.labels, recording.emg_raw.shape[0],
                                   recording.task, flexion_peak_rad,
                                   deviation_peak_rad, angle)


# ---------------------------------------------------------------------------------------------
# Input_data from a recording

@dataclass
class BuildReport:
    """What :func:`build_input_data` did, for the CLI and notebooks to print."""

    out: Path
    recording: Path
    task: str
    n_samples: int
    angle_range_rad: tuple
    angle: str
    normalisation: str
    geometry: Geometry
    seconds: float
    files: list


def own_peak_note():
    return ("no MVC recordings: the EMG is normalised by the recording's own peak envelope "
            "(the recording is written as FlexionMVC.mat and ExtensionMVC.mat)")


def build_input_data(recording_path, model_path, out_dir, *, mvc_dir=None, task="auto",
                     flexion_peak_rad=kinematics.PEAK_FLEXION_RAD,
                     deviation_peak_rad=kinematics.PEAK_DEVIATION_RAD, method="grid",
                     grid_step_rad=None, tolerance_m=DEFAULT_TOLERANCE_M,
                     progress=False, model=None, angle=kinematics.DEFAULT_CONVENTION,
                     workers=None, cache=True):
    """Turn one recording into an Input_data folder that ``load_dataset`` and ``run`` accept.

    Parameters
    ----------
    recording_path : str or Path
        Recording with cues (``RecInfo`` with EMGraw N x 12 at 1 kHz and Labels K x 2).
    model_path : str or Path or None
        The OpenSim wrist model (.osim); None (and no ``model``): the wrist model's geometry
        shipped with the workbook (:mod:`workshop_lib.data.wrist_geometry`), no OpenSim.
    out_dir : str or Path
        Folder to write the nine files into (created when missing).
    mvc_dir : str or Path, optional
        Folder holding FlexionMVC.mat and ExtensionMVC.mat to normalise by. Default: the
        recording's own peak envelope (module docstring).
    task, flexion_peak_rad, deviation_peak_rad
        See :func:`read_recording` and :mod:`workshop_lib.kinematics`.
    method, grid_step_rad, tolerance_m, progress
        See :func:`trajectory_geometry`.
    model : WristModel, optional
        An already loaded model (saves the load when building several recordings).
    angle : {'recording', 'workshop', 'neutral'}
        How the cue becomes the angle (:data:`workshop_lib.data.kinematics.CONVENTIONS`;
        default the recording's); recorded in the provenance file, which the loader reads
        back.
    workers, cache
        Processes sharing the grid and whether its nodes are cached
        (:func:`trajectory_geometry`).

    Returns
    -------
    BuildReport
    """

    started = time.perf_counter()
    try:
        angle = kinematics.convention_name(angle)
    except ValueError:
        raise WorkshopError(f"--angle must be one of {', '.join(kinematics.CONVENTIONS)}, "
                            f"got {angle!r}") from None
    recording = read_recording(recording_path, task)
    if mvc_dir is not None:
        mvc_dir = Path(mvc_dir)
        if not mvc_dir.is_dir():
            raise DataError(f"{mvc_dir}: MVC folder not found (expected a folder holding "
                            f"FlexionMVC.mat and ExtensionMVC.mat)")
        mvc_flexion, _ = read_emg_recording(mvc_dir / "FlexionMVC.mat", "EMGraw")
        mvc_extension, _ = read_emg_recording(mvc_dir / "ExtensionMVC.mat", "EMGraw")
        normalisation = f"EMG normalised by the MVC recordings in {mvc_dir}"
    else:
        mvc_flexion = mvc_extension = recording.emg_raw
        normalisation = own_peak_note()
    flexion, deviation = wrist_angles(recording, flexion_peak_rad, deviation_peak_rad, angle)
    if model is None and model_path is None:
        model, geometry = shipped_geometry(flexion, deviation)
    else:
        model = model if model is not None else WristModel(model_path)
        geometry = trajectory_geometry(model, flexion, deviation, method, grid_step_rad,
                                       tolerance_m, progress, workers, cache)
    F0M, l0M, lsT = model.properties
    n = recording.emg_raw.shape[0]
    out_dir = Path(out_dir)
    files = write_input_data(
        out_dir, muscles=model.muscles, F0M=F0M, l0M=l0M, lsT=lsT,
        time=np.arange(n) / EMG_RATE_HZ, lMT=geometry.lMT, L_flex=geometry.L_flex,
        L_dev=geometry.L_dev, emg_raw=recording.emg_raw, labels=recording.labels,
        mvc_flexion_raw=mvc_flexion, mvc_extension_raw=mvc_extension)
    angles = flexion if recording.task == "flexion" else deviation
    report = BuildReport(out=out_dir, recording=recording.path, task=recording.task,
                         n_samples=n, angle_range_rad=(float(angles.min()), float(angles.max())),
                         angle=angle, normalisation=normalisation, geometry=geometry,
                         seconds=time.perf_counter() - started, files=files)
    _write_provenance(out_dir / PROVENANCE_FILE, report, model.path)
    return report


def shipped_geometry(flexion, deviation):
    """The wrist model's geometry shipped with the workbook (no OpenSim:
    :mod:`workshop_lib.data.wrist_geometry`) along a trajectory: (the surrogate, Geometry)."""
    from ..data.wrist_geometry import wrist_geometry

    surrogate = wrist_geometry()
    values = surrogate.evaluate(flexion, deviation)
    return surrogate, Geometry(values[:, 0], values[:, 1], values[:, 2], method=SHIPPED,
                               poses=0)


def _write_provenance(path, report, model_path):
    """A small JSON beside the nine files: source, task, normalisation, method (atomic)."""
    record = {
        "recording": str(report.recording), "model": str(model_path), "task": report.task,
        "samples": report.n_samples, "angle_range_rad": list(report.angle_range_rad),
        "angle_convention": report.angle,
        "recording_sha256": recording_sha256(report.recording),
        "normalisation": report.normalisation, "method": report.geometry.method,
        "opensim_poses": report.geometry.poses,
        "interpolation_error_estimate_m": report.geometry.error_estimate_m,
    }
    write_atomically(path, lambda handle: handle.write(
        (json.dumps(record, indent=2) + "\n").encode()))


def read_provenance(folder):
    """The provenance record of an Input_data folder made by ``msk``, or None."""
    path = Path(folder) / PROVENANCE_FILE
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


# ---------------------------------------------------------------------------------------------
# Command line

def register(subparsers):
    """Add ``msk``: ``python -m workshop_lib msk RECORDING.mat --model M.osim --out DIR``."""
    parser = subparsers.add_parser(
        "msk", help="rebuild Input_data from your own recording with the OpenSim wrist model",
        description="Reconstruct the wrist angles from a recording's cue, pose the OpenSim "
                    "wrist model at them and write the nine Input_data files (needs "
                    "'pip install -r requirements-msk.txt').")
    parser.add_argument("recording", metavar="RECORDING.mat",
                        help="recording with cues: RecInfo with EMGraw (Nx12, 1 kHz) and "
                             "Labels (Kx2)")
    parser.add_argument("--model", metavar="MODEL.osim",
                        help="the OpenSim wrist model (default: $WORKSHOP_OSIM_MODEL, else "
                             "MSK_modelling/Wrist_Model.osim beside the workbook)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="folder to write the nine files into (created when missing)")
    parser.add_argument("--mvc", metavar="DIR",
                        help="folder with FlexionMVC.mat and ExtensionMVC.mat to normalise "
                             "the EMG by (default: the recording's own peak envelope)")
    parser.add_argument("--task", choices=TASKS, default="auto",
                        help="which cue drives the wrist (default: the cued column)")
    parser.add_argument("--flexion-peak", type=float, default=kinematics.PEAK_FLEXION_RAD,
                        metavar="RAD", help="angle of the flexion cue's maximum (default 1.2)")
    parser.add_argument("--deviation-peak", type=float,
                        default=kinematics.PEAK_DEVIATION_RAD, metavar="RAD",
                        help="angle of the deviation cue's largest magnitude (default 0.17)")
    parser.add_argument("--angle", choices=kinematics.CONVENTIONS,
                        default=kinematics.DEFAULT_CONVENTION,
                        help="how the cue becomes the wrist angle (nothing measured it): "
                             "'recording' (default: the recording software's, + Labels "
                             "column 2 is extension, + column 1 radial), 'workshop' (the "
                             "workshop's flip, reproduces its Day-3 files) or 'neutral' "
                             "(wrist held at 0)")
    parser.add_argument("--method", choices=METHODS, default="grid",
                        help="grid (default, checked cubic interpolation), distinct (each "
                             "distinct angle) or per-sample (every sample, slowest)")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="processes that share the OpenSim grid (default: one per core)")
    parser.add_argument("--no-cache", action="store_true",
                        help="neither read nor keep the OpenSim grid in the cache folder "
                             "(also WORKSHOP_CACHE=0)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=command_msk)


def command_msk(args):
    model_path, why_shipped = args.model, None
    if not opensim_installed():
        if model_path is not None:
            raise WorkshopError(f"--model {model_path}: {OPENSIM_MISSING} (without --model, "
                                f"msk uses the wrist model's geometry shipped with the "
                                f"workbook)")
        why_shipped = "OpenSim is not installed"
    elif model_path is None:
        from ..data.places import opensim_model_file

        model_path, reason = opensim_model_file()
        why_shipped = None if model_path is not None else reason
    report = build_input_data(
        args.recording, model_path, args.out, mvc_dir=args.mvc, task=args.task,
        flexion_peak_rad=args.flexion_peak, deviation_peak_rad=args.deviation_peak,
        method=args.method, progress=not args.no_progress, angle=args.angle,
        workers=args.workers, cache=not args.no_cache)
    geometry = report.geometry
    low, high = report.angle_range_rad
    print(f"recording: {report.recording} ({report.task} trial, {report.n_samples} samples, "
          f"{report.n_samples / EMG_RATE_HZ:.3f} s)")
    print(f"angles:    {report.task} {low:+.3f} to {high:+.3f} rad ({report.angle} convention: "
          f"from the cue, not measured); other coordinate 0")
    print(f"emg:       {report.normalisation}")
    detail = (f" ({geometry.grid_nodes}; {geometry.workers} "
              f"process{'es' if geometry.workers > 1 else ''}), interpolation error estimate "
              f"{geometry.error_estimate_m:.1e} m, {geometry.refined_values} values at "
              f"refinement nodes, {geometry.direct_values} computed directly"
              if geometry.method == "grid" else "")
    if geometry.method == SHIPPED:
        print(f"geometry:  the ARMS wrist model's geometry shipped with the workbook, not "
              f"OpenSim ({why_shipped}): README, 'The wrist model's geometry without "
              f"OpenSim'")
    else:
        print(f"opensim:   {geometry.method}: {geometry.poses} poses{detail}")
    print(f"wrote:     {len(report.files)} files in {report.out} in {report.seconds:.1f} s")
    say_convention_check(report.out)
    print(f"next:      python -m workshop_lib run --data {report.out} --out results.npz")
    return 0


def say_convention_check(data_dir):
    """One line: does the written dataset's angle convention agree with its EMG? On stdout
    when it agrees or the EMG cannot tell, as a warning on stderr when it disagrees. A
    deviation trial or a neutral pose is not checked (``cue_check.convention_check``)."""
    from ..data import load_dataset
    from ..model.cue_check import convention_check

    agreement = convention_check(load_dataset(data_dir))
    if agreement is None:
        print("emg check: none (a deviation trial or a neutral pose: the two EMG groups "
              "cannot tell the angle's sign there)")
    elif agreement.disagrees:
        print(f"warning:   {agreement.line()}", file=sys.stderr)
    else:
        print(f"emg check: {agreement.line()}")


# ---------------------------------------------------------------------------------------------
# Notebook helpers: every team's recordings

#: The Day-2 recordings' file names (the workshop repository's ``SSNR2023_WS5_Day2/Data``
#: also holds other .mat files per team, e.g. ``CoefReg.mat``: not recordings).
RECORDING_PATTERNS = ("FlexExt_rec*.mat", "RadUl_rec*.mat")


def team_recordings(root):
    """{team: [recording paths]} for ``root/<team>/`` (Day-2 layout: the files named by
    :data:`RECORDING_PATTERNS`), sorted; {} if absent."""
    root = Path(root)
    if not root.is_dir():
        return {}
    teams = {folder.name: sorted({path for pattern in RECORDING_PATTERNS
                                  for path in folder.glob(pattern)})
             for folder in sorted(root.iterdir()) if folder.is_dir()}
    return {team: paths for team, paths in teams.items() if paths}


def skipped_files_line(root):
    """One line naming the .mat files of ``root/<team>/`` that are not recordings (skipped),
    or None when there are none."""
    root = Path(root)
    taken = {path for paths in team_recordings(root).values() for path in paths}
    skipped = sorted(path for path in root.glob("*/*.mat") if path not in taken) \
        if root.is_dir() else []
    if not skipped:
        return None
    names = ", ".join(path.relative_to(root).as_posix() for path in skipped[:4])
    more = f" and {len(skipped) - 4} more" if len(skipped) > 4 else ""
    return (f"skipped {len(skipped)} file{'s' if len(skipped) > 1 else ''} that "
            f"{'are' if len(skipped) > 1 else 'is'} not a recording "
            f"({' or '.join(RECORDING_PATTERNS)}): {names}{more}")
