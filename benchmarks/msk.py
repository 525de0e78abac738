"""Seconds to rebuild the muscle geometry of one 8.5 s recording with OpenSim (issues 5, 16).

Figures (one 8.5 s Day-2 flexion recording, t2/FlexExt_rec1.mat, 8560 samples):
- the whole ``python -m workshop_lib msk`` command as a user runs it, a new process each run,
  with an empty grid cache (target of issue 16: 8 s on 2 cores), and again with the grid of
  another recording of the same model in the cache (t2/FlexExt_rec2.mat);
- checked grid (the default of ``msk``), with a fresh model each run (no cached poses), in one
  process and in one per core;
- every distinct angle (exact);
- per-sample OpenSim, measured on a spread subset of samples and scaled to the recording
  (the straightforward loop takes minutes);
- the whole ``msk`` step for all ten team recordings with one loaded model (poses shared
  between recordings of one task), as ``--all-teams`` (one run: it takes a few minutes).

Usage: python benchmarks/msk.py [--json] [--all-teams]
Needs opensim (requirements-msk.txt) and ../shared/MSK_modelling, ../shared/Day2_recordings.
"""

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Figure, figure, report  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared"
MODEL = SHARED / "MSK_modelling" / "Wrist_Model.osim"
TEAMS = SHARED / "Day2_recordings"
RECORDING = TEAMS / "t2" / "FlexExt_rec1.mat"
OTHER_RECORDING = TEAMS / "t2" / "FlexExt_rec2.mat"
PER_SAMPLE_SUBSET = 200
#: Issue 16: one 8.5 s recording through ``msk`` on 2 cores (s).
MSK_TARGET_S = 8.0
COMMAND_RUNS = 5


def msk_command(recording, out, cache_home, *extra):
    """Run ``python -m workshop_lib msk`` in a new process; its 'opensim:' line."""
    env = {**os.environ, "XDG_CACHE_HOME": str(cache_home)}
    env.pop("WORKSHOP_CACHE", None)
    result = subprocess.run([sys.executable, "-m", "workshop_lib", "msk", str(recording),
                             "--model", str(MODEL), "--out", str(out), "--no-progress", *extra],
                            capture_output=True, text=True, env=env, timeout=600,
                            cwd=Path(__file__).resolve().parents[1])
    if result.returncode != 0:
        raise SystemExit(f"benchmarks/msk.py: msk failed: {result.stderr.strip()[-300:]}")
    return next(line for line in result.stdout.splitlines() if line.startswith("opensim:"))


def command_figures():
    """The msk command, cold (empty grid cache) and with another recording's grid cached."""
    cold, warm = [], []
    line = {}
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        for run in range(COMMAND_RUNS):
            cache_home = scratch / f"cache{run}"
            started = time.perf_counter()
            line["cold"] = msk_command(RECORDING, scratch / "cold", cache_home)
            cold.append(time.perf_counter() - started)
            msk_command(OTHER_RECORDING, scratch / "other", cache_home)
            started = time.perf_counter()
            line["warm"] = msk_command(RECORDING, scratch / "warm", cache_home)
            warm.append(time.perf_counter() - started)
    note = line["cold"].split("grid: ", 1)[-1].split(")")[0] + ")"
    return [Figure("msk command, one recording, empty grid cache", statistics.median(cold),
                   min(cold), max(cold), len(cold), unit="s", target=MSK_TARGET_S,
                   note=f"whole process, {note}"),
            Figure("msk command, one recording, grid of another recording cached",
                   statistics.median(warm), min(warm), max(warm), len(warm), unit="s",
                   target=MSK_TARGET_S,
                   note=line["warm"].split("grid: ", 1)[-1].split(")")[0] + ")")]


def main(argv):
    from workshop_lib.osim import msk

    if not MODEL.is_file() or not RECORDING.is_file():
        print(f"benchmarks/msk.py: needs {MODEL} and {RECORDING}", file=sys.stderr)
        return 2
    recording = msk.read_recording(RECORDING)
    flexion, deviation = msk.wrist_angles(recording)
    seconds = flexion.shape[0] / msk.EMG_RATE_HZ
    figures = command_figures()

    last = {}

    def grid(workers):
        def run():
            last["geometry"] = msk.trajectory_geometry(msk.WristModel(MODEL), flexion,
                                                       deviation, workers=workers, cache=False)
        return run

    figures.append(figure("grid, one recording (fresh model, one process)", grid(1), runs=3,
                          warmup=0, unit="s"))
    figures.append(figure("grid, one recording (fresh model, a process per core)", grid(None),
                          runs=3, warmup=0, unit="s"))
    geometry = last["geometry"]
    figures[-1].note = (f"{geometry.workers} processes, {seconds:.2f} s of EMG, "
                        f"{geometry.poses} poses + "
                        f"{geometry.refined_values} refinement values + "
                        f"{geometry.direct_values} direct values, error estimate "
                        f"{geometry.error_estimate_m:.1e} m")

    figures.append(figure(
        "distinct angles, one recording",
        lambda: msk.trajectory_geometry(msk.WristModel(MODEL), flexion, deviation,
                                        method="distinct"), runs=1, warmup=0, unit="s"))
    figures[-1].note = f"{len(np.unique(flexion))} distinct angles of {flexion.shape[0]}"

    model = msk.WristModel(MODEL)
    subset = np.linspace(0, flexion.shape[0] - 1, PER_SAMPLE_SUBSET).astype(int)
    started = time.perf_counter()
    for i in subset:
        model.geometry(flexion[i], deviation[i], cache=False)
    per_pose = (time.perf_counter() - started) / len(subset)
    per_sample = per_pose * flexion.shape[0]
    figures.append(Figure("per-sample OpenSim, one recording (scaled)", per_sample, per_sample,
                          per_sample, 1, unit="s",
                          note=f"{per_pose * 1e3:.1f} ms per pose x {flexion.shape[0]} "
                               f"samples, from {len(subset)} poses (moment arms from the "
                               f"shared solve; computeMomentArm alone: 29 ms per pose)"))

    if "--all-teams" in argv:
        recordings = sorted(TEAMS.glob("*/*.mat"))
        with tempfile.TemporaryDirectory() as scratch:
            started = time.perf_counter()
            shared_model = msk.WristModel(MODEL)
            for path in recordings:
                msk.build_input_data(path, MODEL, Path(scratch) / path.parent.name / path.stem,
                                     model=shared_model)
            total = time.perf_counter() - started
        figures.append(Figure(f"msk for all {len(recordings)} team recordings", total, total,
                              total, 1, unit="s", note="one model, shared poses"))
    report(figures, argv)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
