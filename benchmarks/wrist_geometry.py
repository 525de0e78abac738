"""Benchmark of issue 32: the wrist model's geometry shipped with the workbook, against
OpenSim itself.

Figures:
- the largest error of lMT and of the moment arms at 1000 random poses per path (flexion at
  deviation 0, deviation at flexion 0, over the model's whole range) that the fit never saw,
  targets 20 µm (lMT) and 50 µm (moment arms);
- the workshop subject posed by the recording's convention with it against the same subject
  posed by msk with OpenSim: the largest difference of the torques and of the default
  stiffness estimates, in parts per million of the OpenSim-posed one's largest magnitude,
  target 5000 ppm (0.5 %);
- what setup()'s posing costs (the cue's angle and the table's interpolation).

Usage: python benchmarks/wrist_geometry.py [--json] [--data DIR]
Needs opensim (requirements-msk.txt) and the model ($WORKSHOP_OSIM_MODEL or
MSK_modelling/Wrist_Model.osim) for the accuracy figures; without them only the cost is timed.
"""

import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import Figure, dataset_from_argv, figure, report  # noqa: E402

from workshop_lib.data.places import opensim_model_file  # noqa: E402
from workshop_lib.data.posing import pose_by_recording  # noqa: E402
from workshop_lib.data.wrist_geometry import PATHS, wrist_geometry  # noqa: E402

POSES = 1000
SEED = 32
TARGETS_UM = {"lMT": 20.0, "moment arms": 50.0}
#: 0.5 % of the largest magnitude, in parts per million (the figures are far smaller).
RESULT_TARGET_PPM = 5000.0
POSING_TARGET_MS = 200.0


def accuracy_figures(data):
    import numpy as np

    from workshop_lib.osim.geometry import WristModel
    from workshop_lib.osim.surrogate_fit import largest_errors, subject_differences

    path, reason = opensim_model_file()
    if path is None:
        print(f"accuracy not measured: {reason}", file=sys.stderr)
        return []
    model, geometry = WristModel(path), wrist_geometry()
    rng = np.random.default_rng(SEED)
    figures = []
    for name in PATHS:
        errors = largest_errors(model, geometry, name,
                                rng.uniform(*geometry.ranges[name], POSES))
        for quantity, value in (("lMT", errors["lMT"]),
                                ("moment arms", max(errors["L_flex"], errors["L_dev"]))):
            um = value * 1e6
            figures.append(Figure(f"{quantity} along {name}, largest error at {POSES} unseen "
                                  f"poses", um, um, um, 1, "µm", TARGETS_UM[quantity]))
    with tempfile.TemporaryDirectory() as out:
        differences = subject_differences(model, Path(data.source), Path(out) / "posed")
    for name, value in differences.items():
        ppm = value * 1e6
        figures.append(Figure(f"{name}: shipped vs OpenSim-posed, of max |OpenSim|", ppm,
                              ppm, ppm, 1, "ppm", RESULT_TARGET_PPM))
    return figures


def main(argv):
    dataset = dataset_from_argv(argv)
    figures = [figure("setup()'s posing by the recording's convention (shipped geometry)",
                      lambda: pose_by_recording(dataset), runs=20, target=POSING_TARGET_MS,
                      note=f"{dataset.n_samples} samples, {os.cpu_count()} cores")]
    from importlib.util import find_spec

    if find_spec("opensim") is not None:
        figures += accuracy_figures(dataset)
    else:
        print("accuracy not measured: opensim is not installed", file=sys.stderr)
    report(figures, argv)


if __name__ == "__main__":
    main(sys.argv[1:])
