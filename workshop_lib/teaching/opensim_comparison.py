"""How good is the simple model? The workbook's torque against OpenSim's own muscles.

At every N-th sample the wrist model's 43 Millard muscles get the workbook's per-muscle
activation (``simulate(..., until="torque")``'s ``muscle_activation``), the model is posed at
the sample's angles and equilibrated (:mod:`workshop_lib.osim.muscles`); their tendon
forces times **the workbook's own moment arms** (the dataset's, after the 1e-15 m floor) give
the torques, so every difference is the muscle model's, not the geometry's. The columns, all
in N·m with the workbook's signs (+ flexion; + ulnar deviation):

* ``torque_*_simple``: the workbook's total, ``simulate``'s (``run``'s) at those samples;
* ``torque_*_millard``: the Millard muscles as in the file (compliant tendon, passive force,
  pennation; static pose, so no force-velocity);
* ``torque_*_millard_passive``: its passive-fibre part at the active equilibrium (the fibre
  length the active, compliant muscle settles at, not the relaxed muscle's: at a = 0 the
  fibres sit elsewhere, :func:`relaxed_passive_torque`);
* ``torque_*_millard_rigid``: the same muscles with rigid tendons.

:attr:`Comparison.force_velocity_*` adds an estimate of what a force-velocity relation would
change: the simple model's forces times Millard's force-velocity factor at the fibre velocity
a rigid tendon gives, v = dlMT/dt = −(L_flex·dθ/dt + L_dev·dψ/dt), from the angle's rate.

``python -m workshop_lib compare-opensim`` writes the table as CSV.
"""

from __future__ import annotations

import sys
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data.caches import write_atomically
from ..data.kinematics import (
    CONVENTIONS,
    apply_convention,
    convention_name,
    deviation_angle_from_cue,
    flexion_angle_from_cue,
)
from ..errors import DataError, WorkshopError
from ..model.chain import dataset_geometry, simulate

#: Every how many samples the model is posed by default (206 poses on the workshop's data).
DEFAULT_EVERY = 40
AXES = ("flexion", "deviation")
VARIANTS = ("simple", "millard", "millard_passive", "millard_rigid")
#: The CSV's columns, in order.
COLUMNS = ("time",) + tuple(f"torque_{axis}_{variant}" for axis in AXES for variant in VARIANTS)


@dataclass
class Comparison:
    """The comparison's columns (N·m, (K,) each, :data:`COLUMNS`) and what it took."""

    columns: dict
    samples: np.ndarray            # indices of the compared samples in the dataset
    force_velocity_flexion: np.ndarray      # N·m: simple model times f_v(v), (K,)
    force_velocity_deviation: np.ndarray
    lMT_error_m: float             # largest |lMT of the posed model − the dataset's lMT|
    angle: str
    seconds: float
    poses: int

    def table(self):
        """(K, len(COLUMNS)) array of the columns."""
        return np.column_stack([self.columns[name] for name in COLUMNS])


def comparison_angles(dataset, angle=None):
    """Flexion and deviation (rad), each (N,), from the dataset's cue under ``angle``.

    ``angle`` is one of :data:`~workshop_lib.data.kinematics.CONVENTIONS`; None takes the
    dataset's own convention (the one its lMT and moment arms were made with).
    """
    try:
        convention = convention_name(angle or dataset.angle_convention)
    except ValueError:
        raise WorkshopError(f"--angle must be one of {', '.join(CONVENTIONS)}, got "
                            f"{angle or dataset.angle_convention!r}") from None
    n = dataset.n_samples
    flexion = flexion_angle_from_cue(dataset.labels, n)
    deviation = None if flexion is not None else deviation_angle_from_cue(dataset.labels, n)
    if flexion is None and deviation is None:
        raise DataError(f"{dataset.source}/Raw_EMG.mat: variable 'RecInfo.Labels' has no cue, "
                        f"so there are no wrist angles to pose the model at (expected a "
                        f"flexion cue in column 2 or a deviation cue in column 1)")
    zeros = np.zeros(n)
    flexion = zeros if flexion is None else apply_convention(flexion, convention)
    deviation = zeros if deviation is None else apply_convention(deviation, convention)
    return flexion, deviation, convention


def compare_opensim(dataset, functions, model_path, every=DEFAULT_EVERY, angle=None,
                    progress=False):
    """The simple model against OpenSim's Millard muscles on the same activations.

    Parameters
    ----------
    dataset : Dataset
    functions : ModelFunctions
        The four exercise functions (the student's, the solution's).
    model_path : str or Path
        The ``.osim`` wrist model (e.g. ../shared/MSK_modelling/Wrist_Model.osim).
    every : int
        Compare every ``every``-th sample (0, every, 2·every, ...).
    angle : {'recording', 'workshop', 'neutral'} or None
        How the cue becomes the angle; None: the dataset's own convention.
    progress : bool
        Show a progress bar.

    Returns
    -------
    Comparison
    """
    from ..osim.muscles import millard_forces

    started = _time.perf_counter()
    if int(every) < 1:
        raise WorkshopError(f"--every must be a positive whole number of samples, got {every}")
    model_path = Path(model_path)
    if not model_path.is_file():
        raise DataError(f"{model_path}: model file not found (expected the OpenSim wrist "
                        f"model, e.g. ../shared/MSK_modelling/Wrist_Model.osim)")
    flexion, deviation, convention = comparison_angles(dataset, angle)
    results = simulate(dataset, functions, "torque")
    samples = np.arange(0, dataset.n_samples, int(every))
    time = dataset.time
    # Fibre velocity with a rigid tendon, from the angle's rate: dlMT/dt = -L·dθ/dt.
    rate_flexion = np.gradient(flexion, time)[samples, None]
    rate_deviation = np.gradient(deviation, time)[samples, None]
    # simulate(..., "torque") ran every stage these come from
    assert (results.L_flex is not None and results.L_dev is not None
            and results.muscle_activation is not None and results.muscle_force is not None)
    L_flex, L_dev = results.L_flex[samples], results.L_dev[samples]
    velocity = -(L_flex * rate_flexion + L_dev * rate_deviation)
    forces = millard_forces(model_path, dataset.muscles, flexion[samples], deviation[samples],
                            results.muscle_activation[samples], time[samples],
                            fibre_velocity=velocity, progress=progress)
    columns = {"time": time[samples]}
    with_fv = results.muscle_force[samples] * forces.force_velocity
    fv = {}
    for axis, arms in (("flexion", L_flex), ("deviation", L_dev)):
        columns[f"torque_{axis}_simple"] = getattr(results, f"torque_{axis}")[samples]
        columns[f"torque_{axis}_millard"] = (arms * forces.tendon).sum(axis=1)
        columns[f"torque_{axis}_millard_passive"] = (arms * forces.passive).sum(axis=1)
        columns[f"torque_{axis}_millard_rigid"] = (arms * forces.tendon_rigid).sum(axis=1)
        fv[axis] = (arms * with_fv).sum(axis=1)
    return Comparison(columns=columns, samples=samples, force_velocity_flexion=fv["flexion"],
                      force_velocity_deviation=fv["deviation"],
                      lMT_error_m=float(np.max(np.abs(forces.lMT - dataset.lMT[samples]))),
                      angle=convention, seconds=_time.perf_counter() - started,
                      poses=forces.poses)


#: What each difference in :func:`differences` measures, in words a student can repeat.
DIFFERENCES = (
    ("millard", "the full Millard muscle (compliant tendon, passive force, pennation)"),
    ("millard_rigid", "Millard with rigid tendons (passive force, pennation, its curves)"),
    ("millard_passive", "the passive fibre force alone (Millard at the same poses)"),
    ("force_velocity", "a force-velocity relation (estimate from the angle's rate)"),
)


def differences(comparison):
    """Rows (what, axis, peak |Δ| N·m, RMS Δ N·m, peak of the variant, peak of simple).

    Δ is the variant minus the simple model, pointwise; the passive row is the passive torque
    itself (what the simple model leaves out entirely).
    """
    rows = []
    for key, words in DIFFERENCES:
        for axis in AXES:
            simple = comparison.columns[f"torque_{axis}_simple"]
            if key == "force_velocity":
                variant = getattr(comparison, f"force_velocity_{axis}")
            else:
                variant = comparison.columns[f"torque_{axis}_{key}"]
            delta = variant if key == "millard_passive" else variant - simple
            rows.append((words, axis, float(np.max(np.abs(delta))),
                         float(np.sqrt(np.mean(delta ** 2))),
                         float(variant[np.argmax(np.abs(variant))]),
                         float(simple[np.argmax(np.abs(simple))])))
    return rows


def differences_text(comparison):
    """The differences as an aligned plain-text table (for the notebook's checked cell)."""
    lines = [f"{'what the simple model leaves out':68s} {'axis':9s} {'peak |Δ|':>9s} "
             f"{'RMS Δ':>7s}  (N·m)"]
    for words, axis, peak, rms, _, _ in differences(comparison):
        lines.append(f"{words:68s} {axis:9s} {peak:9.2f} {rms:7.2f}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# The command line


def register(subparsers):
    """Add ``compare-opensim`` to the command line."""
    parser = subparsers.add_parser(
        "compare-opensim",
        help="the workbook's torque against OpenSim's own Millard muscles on the same "
             "activations",
        description="At every N-th sample, give each of the wrist model's Millard muscles the "
                    "workbook's activation, pose the model at the sample's angles, "
                    "equilibrate, and write the torques (N·m, + flexion, + ulnar deviation): "
                    + ", ".join(COLUMNS) + ".")
    parser.add_argument("--data", metavar="DIR",
                        help="folder with the nine input files (default: $WORKSHOP_DATA, "
                             "else ./Input_data)")
    parser.add_argument("--model", dest="osim", required=True, metavar="MODEL.osim",
                        help="the OpenSim wrist model (e.g. Wrist_Model.osim)")
    parser.add_argument("--functions", default="solution",
                        help="which exercise functions give the activations and the simple "
                             "torque: 'solution' (default), 'student' or a path to a .py file")
    parser.add_argument("--every", type=int, default=DEFAULT_EVERY, metavar="N",
                        help=f"compare every N-th sample (default {DEFAULT_EVERY})")
    parser.add_argument("--angle", choices=CONVENTIONS,
                        help="how the cue becomes the wrist angle (default: the dataset's "
                             "own, the one its lMT was made with)")
    parser.add_argument("--out", required=True, metavar="FILE.csv", help="output CSV file")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=command_compare_opensim)


def _write_csv(path, table):
    """Write the table beside ``path`` and rename it over: an error leaves nothing behind."""
    write_atomically(path, lambda handle: np.savetxt(
        handle, table, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.12g"))


def command_compare_opensim(args):
    from ..data import load_dataset
    from ..model import get_model_functions

    out = Path(args.out)
    if out.suffix.lower() != ".csv":
        raise WorkshopError(f"{out}: --out must end in .csv, got "
                            f"'{out.suffix or 'no extension'}'")
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise WorkshopError(f"{out}: output folder {out.parent} does not exist")
    dataset = load_dataset(args.data)
    comparison = compare_opensim(dataset, get_model_functions(args.functions), args.osim,
                                 args.every, args.angle, progress=not args.no_progress)
    table = comparison.table()
    _write_csv(out, table)
    print(f"data:    {dataset.source} ({len(comparison.samples)} of {dataset.n_samples} "
          f"samples, every {args.every}; angle: {comparison.angle})")
    print(f"opensim: {comparison.poses} equilibria of {len(dataset.muscles)} muscles; lMT of "
          f"the posed model within {comparison.lMT_error_m:.1e} m of the dataset's")
    if comparison.lMT_error_m > 1e-4:
        print("warning: the posed model's lMT differs from the dataset's: the angles are not "
              "the ones its geometry was made with (--angle?)", file=sys.stderr)
    for words, axis, peak, rms, _, _ in differences(comparison):
        print(f"         {axis:9s} {words}: peak |Δ| {peak:.2f} N·m, RMS {rms:.2f} N·m")
    print(f"wrote:   {out} in {comparison.seconds:.1f} s")
    return 0


# ---------------------------------------------------------------------------------------------
# For notebook 08


def relaxed_passive_torque(dataset, comparison, model_path):
    """The Millard muscles' passive torque about flexion (N·m, (K,)) at the comparison's
    poses with every activation 0: the relaxed wrist's, to set beside the passive part at the
    active equilibrium and beside measured passive moments."""
    from ..osim.muscles import millard_forces

    flexion, deviation, _ = comparison_angles(dataset, comparison.angle)
    samples = comparison.samples
    relaxed = millard_forces(model_path, dataset.muscles, flexion[samples], deviation[samples],
                             np.zeros((samples.size, len(dataset.muscles))),
                             dataset.time[samples])
    # The moment arms the comparison uses: the dataset's, after the 1e-15 m floor.
    return (dataset_geometry(dataset)["L_flex"][samples] * relaxed.passive).sum(axis=1)


def costs_in_words(comparison):
    """One sentence per simplification: what it costs about flexion, in N·m."""
    rows = {(words, axis): (peak, rms, variant, simple)
            for words, axis, peak, rms, variant, simple in differences(comparison)}
    text = dict(DIFFERENCES)
    simple_peak = float(np.max(comparison.columns["torque_flexion_simple"]))
    lines = [f"The simple model's peak flexion torque on these samples is {simple_peak:.2f} N·m."]
    peak, rms, *_ = rows[(text["millard"], "flexion")]
    lines.append(f"All simplifications together (Millard's full muscle, same activations and "
                 f"moment arms): up to {peak:.2f} N·m apart, {rms:.2f} N·m RMS.")
    peak, rms, *_ = rows[(text["millard_passive"], "flexion")]
    lines.append(f"No passive fibre force: up to {peak:.2f} N·m left out ({rms:.2f} N·m RMS), "
                 f"largest where the wrist is far from neutral and the muscles it stretches "
                 f"pull back.")
    compliant = comparison.columns["torque_flexion_millard"]
    rigid = comparison.columns["torque_flexion_millard_rigid"]
    tendon = np.abs(compliant - rigid)
    lines.append(f"A rigid tendon instead of a compliant one (both Millard): up to "
                 f"{tendon.max():.2f} N·m, {np.sqrt(np.mean(tendon ** 2)):.2f} N·m RMS.")
    peak, rms, *_ = rows[(text["force_velocity"], "flexion")]
    lines.append(f"No force-velocity relation: up to {peak:.2f} N·m ({rms:.2f} N·m RMS) at the "
                 f"cue's speeds, if the fibres moved with the angle.")
    return "\n".join(lines)


def comparison_figure(comparison):
    """Flexion and deviation torque: simple, Millard, rigid-tendon Millard, passive, f-v."""
    from .plots import new_figure

    figure, axes = new_figure(2, 1, sharex=True, height=2.8)
    time = comparison.columns["time"]
    for axis, name in zip(axes[:, 0], AXES):
        c = comparison.columns
        axis.plot(time, c[f"torque_{name}_simple"], color="k", lw=1.6, label="simple (workbook)")
        axis.plot(time, c[f"torque_{name}_millard"], color="tab:red", lw=1.2,
                  label="Millard (OpenSim)")
        axis.plot(time, c[f"torque_{name}_millard_rigid"], color="tab:orange", lw=1, ls="--",
                  label="Millard, rigid tendon")
        axis.plot(time, c[f"torque_{name}_millard_passive"], color="tab:green", lw=1,
                  label="Millard, passive part")
        axis.plot(time, getattr(comparison, f"force_velocity_{name}"), color="tab:purple",
                  lw=0.8, ls=":", label="simple × force-velocity")
        sign = "+ flexion" if name == "flexion" else "+ ulnar"
        axis.set_ylabel(f"{name} torque (N·m, {sign})")
        axis.axhline(0, color="0.7", lw=0.6)
    axes[0, 0].legend(fontsize=7, ncol=3, loc="upper right")
    axes[0, 0].set_title("Same activations, same moment arms: the muscle model is the only "
                         "difference", fontsize=10)
    axes[1, 0].set_xlabel("time (s)")
    return figure
