"""Benchmark of issue 14: compare-opensim and the sensitivity explorer.

Figures (the workshop's recording, solution model):
- one comparison at every 40th sample (206 poses x 43 Millard muscles, equilibrated for the
  compliant and for the rigid-tendon model, plus the workbook's own run), target < 60 s;
- the delay / shape-factor explorer's slider callback (compute + redraw + PNG), headless,
  target < 150 ms like the other explorers;
- the whole one-at-a-time sensitivity study (11-12 runs of the chain).

Usage: python benchmarks/opensim_comparison.py [--json] [--data DIR]
Needs opensim (requirements-msk.txt) and ../shared/MSK_modelling/Wrist_Model.osim for the
first figure; without them only the explorer and the study are timed.
"""

import importlib.util
import itertools
import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import dataset_from_argv, figure, report  # noqa: E402

from workshop_lib import get_model_functions  # noqa: E402

MODEL = Path(__file__).resolve().parents[2] / "shared" / "MSK_modelling" / "Wrist_Model.osim"
COMPARISON_TARGET_S = 60.0
SLIDER_TARGET_MS = 150.0
#: (delay ms, A) positions the slider benchmark cycles through (A needs the optional
#: exercise: the solution model has it).
POSITIONS = [(20.0, -1.0), (50.0, -2.0), (100.0, -3.0), (10.0, -0.5), (0.0, -1.5)]


def main(argv):
    from workshop_lib.teaching.sensitivity import DelayShapeExplorer, sensitivity_study

    dataset = dataset_from_argv(argv)
    model = get_model_functions("solution")
    note = f"{dataset.n_samples} samples, solution model, {os.cpu_count()} cores"
    figures = []
    if importlib.util.find_spec("opensim") is not None and MODEL.is_file():
        from workshop_lib.teaching.opensim_comparison import compare_opensim

        last = {}

        def compare():
            last["comparison"] = compare_opensim(dataset, model, MODEL, every=40)

        figures.append(figure("compare-opensim, every 40th sample", compare, runs=3,
                              warmup=0, unit="s", target=COMPARISON_TARGET_S))
        comparison = last["comparison"]
        figures[-1].note = (f"{len(comparison.samples)} poses x {len(dataset.muscles)} "
                            f"muscles, {comparison.poses} equilibria; {note}")
    else:
        print(f"benchmarks/opensim_comparison.py: no opensim or no {MODEL}: the comparison "
              f"is not timed", file=sys.stderr)
    explorer = DelayShapeExplorer(dataset, model)
    positions = itertools.cycle(POSITIONS)
    figures.append(figure("slider callback: delay / shape-factor explorer (compute + redraw)",
                          lambda: explorer.update(*next(positions)), runs=20, warmup=2,
                          target=SLIDER_TARGET_MS, note=note))
    figures.append(figure("sensitivity study, one at a time (both ends of 6 ranges)",
                          lambda: sensitivity_study(dataset, model), runs=3, warmup=0,
                          unit="s", note=note))
    report(figures, ["--json"] if "--json" in argv else [])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
