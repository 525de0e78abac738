"""Benchmark: loading the full dataset and running the whole pipeline on it.

    python benchmarks/pipeline.py [--json] [--data DIR]

Figures: load_dataset (imports done; a dataset seen before, so from the dataset cache: its
first load is timed by startup.py), the pipeline on a freshly loaded dataset ("cold":
EMG envelopes and geometry computed too), the pipeline again on the same dataset ("warm": the
data-only parts cached, as in sliders, checks and grading), and a straightforward per-sample
Python loop over samples and muscles for the ratio. Targets from issue 2: pipeline < 50 ms
median, loading < 300 ms.
"""

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from _common import Figure, figure, report  # noqa: E402

from workshop_lib import DataError, get_model_functions, load_dataset, simulate  # noqa: E402
from workshop_lib.data.formats import EXTENSOR_MUSCLES, FLEXOR_MUSCLES  # noqa: E402
from workshop_lib.model.emg import representative_emg  # noqa: E402


def per_sample_loop(dataset, functions):
    """The model as a straightforward loop: one sample, one muscle, one scalar call at a time."""
    emg = representative_emg(dataset)
    n, m = dataset.n_samples, len(dataset.muscles)
    group = [0 if name in FLEXOR_MUSCLES else 1 if name in EXTENSOR_MUSCLES else None
             for name in dataset.muscles]
    a = [[0.01, 0.01]]
    for i in range(1, n):
        dt = dataset.time[i] - dataset.time[i - 1]
        a.append([a[-1][g] + functions.activation_increment(emg[i - 1, g], a[-1][g], dt)
                  for g in (0, 1)])
    torque = np.zeros(n)
    for i in range(n):
        for j in range(m):
            act = 0.0 if group[j] is None else a[i][group[j]]
            l_bar = functions.normalized_fibre_length(dataset.lMT[i, j], dataset.lsT[j],
                                                      dataset.l0M[j])
            force = dataset.F0M[j] * act * functions.force_length_factor(l_bar, act)
            torque[i] += functions.muscle_torques(dataset.L_flex[i, j], force)
    return torque


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="data folder (default: the loader's own resolution)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()

    try:
        dataset = load_dataset(args.data)
    except DataError as error:
        sys.exit(f"error: {error}")
    functions = get_model_functions("solution")
    figures = [figure("load_dataset (seen before: the dataset cache)",
                      lambda: load_dataset(args.data), runs=10,
                      target=300.0, note=f"{dataset.source}")]

    def cold():
        simulate(dataclasses.replace(dataset, derived={}), functions)

    figures.append(figure("pipeline, cold (envelopes and geometry computed)", cold, runs=20,
                          target=50.0))
    simulate(dataset, functions)
    figures.append(figure("pipeline, warm (data-only parts cached)",
                          lambda: simulate(dataset, functions), runs=30, target=50.0))

    started = time.perf_counter()
    loop_torque = per_sample_loop(dataset, functions)
    loop_s = time.perf_counter() - started
    vectorised = simulate(dataset, functions).torque_flexion
    agreement = float(np.abs(loop_torque - vectorised).max())
    cold_median = next(f for f in figures if f.name.startswith("pipeline, cold")).median
    figures.append(Figure("straightforward per-sample Python loop", loop_s * 1e3, loop_s * 1e3,
                          loop_s * 1e3, 1, note=f"{loop_s * 1e3 / cold_median:.0f}x the cold "
                          f"pipeline; max torque difference {agreement:.1e} N·m"))
    report(figures, ["--json"] if args.json else [])


if __name__ == "__main__":
    main()
