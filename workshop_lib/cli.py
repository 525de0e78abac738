"""Command line: ``python -m workshop_lib COMMAND ...``.

Every user-facing failure is a WorkshopError: it is printed as one line on stderr and the
command exits with code 2, leaving no output file behind.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

import numpy as np

from .data.caches import turn_caches_off, write_atomically
from .errors import WorkshopError
from .model.memory import keep_freed_memory

#: Every command but ``run``, and the module where its code lives (its subject): each module
#: defines ``register(subparsers)``, which adds its commands. This list is the one place a
#: command is registered (CONTRIBUTING, "Adding a command").
COMMANDS = {
    "demo-data": "workshop_lib.data.demo",
    "class-cache": "workshop_lib.model.class_cache",
    "msk": "workshop_lib.osim.msk",
    "grade": "workshop_lib.grading.cli",
    "collect": "workshop_lib.grading.collect",
    "compare-opensim": "workshop_lib.teaching.opensim_comparison",
    "release": "workshop_lib.delivery.release",
    "lite": "workshop_lib.delivery.lite",
    "stubs": "workshop_lib.delivery.stubs",
}

#: npz array name -> (Results attribute, description with units), in the order written.
RUN_ARRAYS = {
    "time": ("time", "s, shape (N,)"),
    "emg": ("emg", "normalised EMG envelopes, flexor and extensor, (N, 2)"),
    "activation": ("activation", "active state of the flexor and extensor groups, (N, 2)"),
    "muscle_activation": ("muscle_activation", "activation of each muscle, (N, 43)"),
    "l_norm": ("l_norm", "normalised fibre length, (N, 43)"),
    "force_length": ("force_length", "force-length factor, (N, 43)"),
    "muscle_force": ("muscle_force", "N, (N, 43)"),
    "torque_flexion_muscles": ("torque_flexion_muscles", "N·m per muscle, + flexion, (N, 43)"),
    "torque_deviation_muscles": ("torque_deviation_muscles",
                                 "N·m per muscle, + ulnar deviation (adduction), (N, 43)"),
    "torque_flexion": ("torque_flexion", "N·m, + flexion, (N,)"),
    "torque_deviation": ("torque_deviation",
                         "N·m, + ulnar deviation (adduction), − radial, (N,)"),
    "stiffness_flexion_fd": ("stiffness_flexion_fd",
                             "original finite-difference estimate, N·m² per unit l̄, (N-1,)"),
    "stiffness_deviation_fd": ("stiffness_deviation_fd", "same, about deviation, (N-1,)"),
    "stiffness_flexion_analytic": ("stiffness_flexion_analytic",
                                   "Σ L²·∂F/∂l − Σ F·dL/dθ (with --osim Σ (−dlMT/dθ)·L·∂F/∂l "
                                   "− Σ F·dL/dθ), N·m/rad, (N,)"),
    "stiffness_deviation_analytic": ("stiffness_deviation_analytic",
                                     "Σ L²·∂F/∂l, the active part only; with --osim as "
                                     "flexion's, about deviation, N·m/rad, (N,)"),
    "stiffness_flexion_short_range": ("stiffness_flexion_short_range",
                                      "Σ L²·23·F/l0M, N·m/rad, (N,)"),
    "stiffness_deviation_short_range": ("stiffness_deviation_short_range",
                                        "Σ L²·23·F/l0M, N·m/rad, (N,)"),
}
#: CSV columns: one row per sample; the N-1 finite-difference values fill rows 1..N-1
#: (the value between samples i and i+1 sits on row i, as the original plotted it) and the
#: last row is empty.
CSV_COLUMNS = (
    "time", "torque_flexion", "torque_deviation", "stiffness_flexion_fd",
    "stiffness_deviation_fd", "stiffness_flexion_analytic", "stiffness_deviation_analytic",
    "stiffness_flexion_short_range", "stiffness_deviation_short_range",
)


def build_parser(with_command_modules: bool = True):
    """The command line's parser; ``with_command_modules=False`` leaves out the commands of
    :data:`COMMANDS` (``run`` alone, without importing the grader, msk and lite)."""
    parser = argparse.ArgumentParser(
        prog="python -m workshop_lib",
        description="wrist-torque workbook: an EMG-driven model of 43 forearm and hand "
                    "muscles that predicts wrist torques and stiffness.")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True

    run = subparsers.add_parser(
        "run", help="run the whole model on a dataset and save every result",
        description="Run the model (EMG envelopes, activation, fibre length, force-length, "
                    "force, torques, stiffness) on one subject's data and save the results.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="arrays in the .npz file:\n" + "\n".join(
            f"  {name:34s} {description}" for name, (_, description) in RUN_ARRAYS.items())
        + "\n  muscles                            the 43 muscle names, column order"
        + "\n  wrist_angle                        rad, + flexion, (N,) (absent without a cue)"
        + "\n  stiffness_*_flagged                with --osim: True where a muscle path is not "
          "smooth, (N,)"
        + "\n\ncolumns of the .csv file: " + ", ".join(CSV_COLUMNS))
    run.add_argument("--data", metavar="DIR",
                     help="folder with the nine input files (default: $WORKSHOP_DATA, "
                          "else ./Input_data)")
    run.add_argument("--model", default="solution",
                     help="which exercise functions to run: 'solution' (default), "
                          "'student' (workshop_lib/exercises.py) or a path to a .py file")
    run.add_argument("--matlab-compatible", action="store_true",
                     help="reproduce the original MATLAB activation quirk (activation branch "
                          "only when both groups rise) to match last year's figures")
    run.add_argument("--osim", metavar="MODEL.osim",
                     help="take dlMT/dθ and dL/dθ about flexion and deviation from this "
                          "OpenSim model at the samples' angles (needs requirements-msk.txt; "
                          "minutes the first time, then cached): the analytic stiffness in "
                          "its chain-rule form, geometric terms included, the samples where "
                          "a muscle path is not smooth flagged. Without it dL/dθ about "
                          "flexion comes from a fit and the deviation estimate is the active "
                          "part only")
    run.add_argument("--no-cache", action="store_true",
                     help="read the nine files and filter the EMG again instead of using the "
                          "cache of a dataset seen before (same as WORKSHOP_CACHE=0)")
    run.add_argument("--out", required=True, metavar="FILE",
                     help="output file: .npz (every array) or .csv (time, torques, "
                          "stiffness)")
    run.set_defaults(handler=command_run)

    if not with_command_modules:
        return parser
    for module_name in dict.fromkeys(COMMANDS.values()):
        if is_shipped(module_name):
            importlib.import_module(module_name).register(subparsers)
    return parser


def is_shipped(module_name: str) -> bool:
    """True when ``module_name`` (``workshop_lib.x.y``) is in this copy of the package: the
    student release and the JupyterLite site leave out ``grading/`` and ``delivery/``, whose
    commands then do not exist (rather than fail on import)."""
    relative = Path(*module_name.split(".")[1:])
    return (Path(__file__).resolve().parent / relative).with_suffix(".py").is_file()


def main(argv: list[str] | None = None) -> int:
    """``python -m workshop_lib COMMAND ...``: run one command, return the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    # `run` is the command people wait for: the other commands' modules (the grader, msk,
    # lite: ~60 ms of imports) are loaded only when one of them, or the overall --help, is
    # asked for.
    command = next((word for word in argv if not word.startswith("-")), None)
    parser = build_parser(with_command_modules=command != "run")
    args = parser.parse_args(argv)
    # An entry point, so the process's allocator is tuned here, not at import (see memory.py).
    keep_freed_memory()
    try:
        return args.handler(args) or 0
    except WorkshopError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


def _output_path(path_text):
    path = Path(path_text)
    if path.suffix.lower() not in (".npz", ".csv"):
        raise WorkshopError(f"{path}: --out must end in .npz or .csv, got "
                            f"'{path.suffix or 'no extension'}'")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise WorkshopError(f"{path}: output folder {folder} does not exist")
    return path


def results_arrays(results):
    """The .npz arrays of :data:`RUN_ARRAYS` for one Results."""
    arrays = {name: np.asarray(getattr(results, attribute))
              for name, (attribute, _) in RUN_ARRAYS.items()}
    arrays["muscles"] = np.array(results.muscles)
    if results.wrist_angle is not None:
        arrays["wrist_angle"] = results.wrist_angle
    for axis in ("flexion", "deviation"):
        flagged = getattr(results, f"stiffness_{axis}_flagged")
        if flagged is not None:
            arrays[f"stiffness_{axis}_flagged"] = flagged
    return arrays


def results_table(results):
    """N x len(CSV_COLUMNS) table of the CSV columns (NaN pads the N-1 series)."""
    n = results.time.shape[0]
    table = np.full((n, len(CSV_COLUMNS)), np.nan)
    for column, name in enumerate(CSV_COLUMNS):
        values = np.asarray(getattr(results, RUN_ARRAYS[name][0]))
        table[: values.shape[0], column] = values
    return table


def stiffness_summary(results) -> list[str]:
    """The run's stiffness lines: robust peaks (the 99th percentile of |K|: one sample across
    a jump of a muscle path is not the wrist's peak), and with OpenSim's slopes how many
    samples were flagged and left out of them."""
    from .model.stiffness import (
        ROBUST_PEAK_PERCENTILE,
        SMOOTHNESS_TOLERANCE_NM_PER_RAD,
        robust_peak,
    )

    lines = []
    flagged_counts = []
    for axis in ("flexion", "deviation"):
        flagged = getattr(results, f"stiffness_{axis}_flagged")
        analytic = robust_peak(getattr(results, f"stiffness_{axis}_analytic"), flagged)
        short = robust_peak(getattr(results, f"stiffness_{axis}_short_range"))
        lines.append(f"stiffness ({axis}, N·m/rad, {ROBUST_PEAK_PERCENTILE}th percentile of "
                     f"|K|): analytic {analytic:.3f}, short-range {short:.3f}")
        if flagged is not None:
            flagged_counts.append(f"{int(np.count_nonzero(flagged))} {axis}")
    if flagged_counts:
        lines.append(f"flagged: {' and '.join(flagged_counts)} samples where a muscle path is "
                     f"not smooth (K from the steps h and 2h differs by more than "
                     f"{SMOOTHNESS_TOLERANCE_NM_PER_RAD:g} N·m/rad), left out of the peaks "
                     f"(stiffness_*_flagged in the .npz)")
    return lines


def _exact_slopes(dataset, model_path):
    """OpenSim's dL/dθ at the dataset's angles, attached to the dataset for the chain."""
    from .model.chain import use_moment_arm_slopes, wrist_pose
    from .osim.slopes import moment_arm_slopes

    pose = wrist_pose(dataset)
    if pose is None:
        raise WorkshopError(f"{dataset.source}/Raw_EMG.mat: variable 'RecInfo.Labels' has no "
                            f"flexion cue, so --osim has no wrist angles to pose the model at "
                            f"(expected column 2 with a positive maximum)")
    slopes = moment_arm_slopes(model_path, *pose)
    use_moment_arm_slopes(dataset, slopes.slopes, source=model_path)
    return slopes


def command_run(args):
    from .data import load_dataset, resolve_data_dir
    from .data.posing import convention_note
    from .model import get_model_functions, simulate

    out = _output_path(args.out)
    if args.no_cache:         # for this process: the dataset and the EMG envelopes' caches
        turn_caches_off()
    started = time.perf_counter()
    dataset = load_dataset(args.data)
    functions = get_model_functions(args.model)
    slopes = _exact_slopes(dataset, args.osim) if args.osim else None
    results = simulate(dataset, functions, matlab_compatible=args.matlab_compatible)

    if out.suffix.lower() == ".npz":
        arrays = results_arrays(results)
        write_atomically(out, lambda handle: np.savez(handle, **arrays))
    else:
        table = results_table(results)
        write_atomically(out, lambda handle: np.savetxt(
            handle, table, delimiter=",", header=",".join(CSV_COLUMNS), comments="",
            fmt="%.10g"))
    elapsed = time.perf_counter() - started

    flex, dev = results.torque_flexion, results.torque_deviation
    assert flex is not None and dev is not None       # simulate ran every stage
    print(f"data:    {dataset.source or resolve_data_dir(args.data)} "
          f"({dataset.n_samples} samples, {dataset.time[-1] - dataset.time[0]:.3f} s)")
    print(f"angle:   {convention_note(dataset)}")
    for note in dataset.notes:
        print(f"note:    {note}")
    print(f"model:   {functions.origin}"
          f"{' (MATLAB-compatible activation)' if args.matlab_compatible else ''}")
    print(f"torque:  flexion peak {flex.max():+.3f} N·m at {results.time[flex.argmax()]:.3f} s, "
          f"extension peak {flex.min():+.3f} N·m at {results.time[flex.argmin()]:.3f} s")
    print(f"         deviation range {dev.min():+.3f} to {dev.max():+.3f} N·m")
    for line in stiffness_summary(results):
        print(line)
    if slopes is not None:
        print(f"opensim: slopes of lMT and L, h = {slopes.step_rad:g} and "
              f"{2 * slopes.step_rad:g} rad, {slopes.method} ({slopes.poses} poses, grid "
              f"error estimate {slopes.error_estimate:.1e} m/rad), "
              f"{'from the cache' if slopes.from_cache else 'computed'} in "
              f"{slopes.seconds:.1f} s")
    for note in results.notes:
        print(f"note:    {note}")
    print(f"wrote:   {out} in {elapsed:.2f} s")
    return 0
