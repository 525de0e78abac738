"""Fit the wrist model's geometry once with OpenSim, for the workbook to pose without it
(:mod:`workshop_lib.data.wrist_geometry`: the file it reads and the notice it ships).

Run from the project's folder, with ``requirements-msk.txt`` installed::

    python -m workshop_lib.osim.surrogate_fit --model ../shared/MSK_modelling/Wrist_Model.osim

Along each path a recording poses (flexion over the model's range at deviation 0, deviation
over its range at flexion 0) it poses the model (:class:`.geometry.WristModel`: the very
values ``msk`` writes, lMT with ``getLength`` and the moment arms with OpenSim's own solve) at
nodes :data:`START_STEP_RAD` apart, then checks every interval at :data:`CHECKS_PER_INTERVAL`
points inside it: where linear interpolation misses OpenSim at one by more than
:data:`TOLERANCE_M` (a tenth of what the workbook promises), the worst of them becomes a node
and both sides are checked in turn, down to :data:`SMALLEST_STEP_RAD` (where a wrapping
surface makes a moment arm jump, the nodes close in on the jump). The values are stored as
float32 (their rounding, under 3e-8 m, is far below the tolerance). The stored file is then
checked against OpenSim at :data:`CHECK_POSES` random poses per path that the fit never saw,
and the largest errors go into the file; the test of the shipped file
(tests/test_wrist_geometry.py) and ``benchmarks/wrist_geometry.py`` draw poses of their own.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import sys
from pathlib import Path

import numpy as np

from ..data.wrist_geometry import GEOMETRY_FILE, LICENSE_FILE, PATHS, QUANTITIES, WristGeometry
from .geometry import WristModel

#: Largest interpolation error accepted at an interval's midpoint (m): lMT, L_flex, L_dev.
TOLERANCE_M = np.array([2e-6, 5e-6, 5e-6])
#: The first nodes' spacing (rad) on each path, the points checked inside every interval
#: (evenly spaced: a glitch of a wrapping surface narrower than their spacing, 2.5e-4 rad in
#: flexion and 1.25e-4 rad in deviation at the start, can slip through) and the narrowest
#: interval that is still split (rad).
START_STEP_RAD = {"flexion": 0.002, "deviation": 0.001}
CHECKS_PER_INTERVAL = 7
SMALLEST_STEP_RAD = 1e-7
#: Random unseen poses per path of the fit's own check.
CHECK_POSES = 2000
CHECK_SEED = 20260101


def pose(model: WristModel, path: str, angle: float) -> np.ndarray:
    """OpenSim's lMT, L_flex, L_dev of the 43 muscles at one angle of a path, (3, 43)."""
    flexion, deviation = (angle, 0.0) if path == "flexion" else (0.0, angle)
    return model.geometry(flexion, deviation, cache=False)


def refined_path(model: WristModel, path: str, low: float, high: float):
    """The nodes (rad) and OpenSim's values there, (n,) and (n, 3, 43), of one path."""
    start = np.linspace(low, high, int(np.ceil((high - low) / START_STEP_RAD[path])) + 1)
    values = {float(x): pose(model, path, x) for x in start}
    pending = list(zip(start[:-1], start[1:]))
    fractions = np.arange(1, CHECKS_PER_INTERVAL + 1) / (CHECKS_PER_INTERVAL + 1)
    while pending:
        a, b = pending.pop()
        if b - a <= SMALLEST_STEP_RAD:
            continue
        inside = a + fractions * (b - a)
        at_inside = np.array([pose(model, path, x) for x in inside])
        linear = values[a] + fractions[:, None, None] * (values[b] - values[a])
        error = (np.abs(at_inside - linear) / TOLERANCE_M[:, None]).max(axis=(1, 2))
        if error.max() > 1.0:
            worst = int(error.argmax())
            values[float(inside[worst])] = at_inside[worst]
            pending += [(a, float(inside[worst])), (float(inside[worst]), b)]
    nodes = np.array(sorted(values))
    return nodes, np.array([values[x] for x in nodes])


def model_notice(model_path: Path) -> str:
    """The model file's own copyright and licence notice (its ``<publications>``)."""
    found = re.search(r"<publications>(.*?)</publications>", model_path.read_text(errors="replace"),
                      re.S)
    if found is None:
        raise SystemExit(f"{model_path}: no <publications> element, expected the ARMS model's "
                         f"copyright notice there")
    return " ".join(found.group(1).split())


def largest_errors(model: WristModel, surrogate: WristGeometry, path: str, angles) -> dict:
    """Largest |surrogate - OpenSim| (m) of each quantity at ``angles`` of one path."""
    truth = np.array([pose(model, path, x) for x in angles])
    error = np.abs(surrogate.along(path, angles)[:, :, surrogate.columns(model.muscles)]
                   - truth)
    return {name: float(error[:, k].max()) for k, name in enumerate(QUANTITIES)}


#: The workshop subject's results compared with the OpenSim-posed ones
#: (:func:`subject_differences`): torques about both axes, the two default stiffness estimates.
COMPARED_RESULTS = ("torque_flexion", "torque_deviation", "stiffness_flexion_analytic",
                    "stiffness_deviation_analytic", "stiffness_flexion_short_range",
                    "stiffness_deviation_short_range")


def subject_differences(model: WristModel, folder: Path, out: Path) -> dict:
    """The subject of ``folder`` posed by the recording's convention twice, by ``msk`` with
    OpenSim (into ``out``) and by ``setup()``'s shipped geometry, both run with the solution's
    functions: for each of :data:`COMPARED_RESULTS`, the largest difference as a fraction of
    the OpenSim-posed result's largest magnitude."""
    from ..data.posing import pose_by_recording
    from ..data.reading import load_dataset
    from ..model import simulate
    from ..model.functions import solution_functions
    from .msk import build_input_data

    build_input_data(folder / "Raw_EMG.mat", model.path, out, mvc_dir=folder, model=model,
                     cache=False)
    by_opensim = simulate(load_dataset(out, cache=False), solution_functions())
    by_shipped = simulate(pose_by_recording(load_dataset(folder, cache=False))[0],
                          solution_functions())
    differences = {}
    for name in COMPARED_RESULTS:
        expected, got = getattr(by_opensim, name), getattr(by_shipped, name)
        differences[name] = float(np.nanmax(np.abs(got - expected))
                                  / np.nanmax(np.abs(expected)))
    return differences


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True, type=Path, help="Wrist_Model.osim")
    parser.add_argument("--out", type=Path, default=GEOMETRY_FILE)
    args = parser.parse_args(argv)
    model = WristModel(args.model)
    model.prepare()
    coordinates = {"flexion": model._flexion, "deviation": model._deviation}
    notice = model_notice(args.model)
    arrays: dict = dict(muscles=np.array(model.muscles), notice=np.array(notice),
                        model_file=np.array(args.model.name),
                        model_sha256=np.array(hashlib.sha256(args.model.read_bytes())
                                              .hexdigest()),
                        opensim_version=np.array(model._osim.GetVersion()))
    arrays.update(zip(("F0M", "l0M", "lsT"), model.properties))
    for path in PATHS:
        coordinate = coordinates[path]
        nodes, values = refined_path(model, path, coordinate.getRangeMin(),
                                     coordinate.getRangeMax())
        arrays[f"{path}_nodes"], arrays[f"{path}_values"] = nodes, values.astype(np.float32)
        print(f"{path}: {nodes.size} nodes", file=sys.stderr)
    np.savez_compressed(args.out, **arrays)
    surrogate, rng = WristGeometry(args.out), np.random.default_rng(CHECK_SEED)
    for path in PATHS:
        low, high = surrogate.ranges[path]
        for name, value in largest_errors(model, surrogate, path,
                                          rng.uniform(low, high, CHECK_POSES)).items():
            arrays[f"check_{path}_{name}_max_error_m"] = np.array(value)
            print(f"{path} {name}: largest error at {CHECK_POSES} unseen poses {value:.1e} m")
    np.savez_compressed(args.out, **arrays)
    args.out.with_name(LICENSE_FILE.name).write_text(
        f"{args.out.name} is derived from the OpenSim model {args.model.name}, the ARMS hand\n"
        f"and wrist model, whose copyright and licence notice (from the model file) follows.\n"
        f"Cite: McFarland DC, Binder-Markey BI, Nichols JA, Wohlman SJ, de Bruin M, Murray WM.\n"
        f"A Musculoskeletal Model of the Hand and Wrist Capable of Simulating Functional\n"
        f"Tasks. bioRxiv 2021, doi:10.1101/2021.12.28.474357\n\n{notice}\n")
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
