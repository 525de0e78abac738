"""Benchmark: what a person waits for before the model runs (issue 16).

    python benchmarks/startup.py [--json] [--data DIR] [--runs N]

Figures, each over ``--runs`` runs (median, spread):
- the machine's floor: a bare ``python -c "import numpy"``, as a whole process;
- ``import workshop_lib`` and ``from workshop_lib import load_dataset, get_model_functions,
  simulate`` (the README's example), each timed inside a fresh process (target 0.15 s);
- ``python -m workshop_lib run --matlab-compatible --out x.npz`` as a whole process, with the
  caches warm (target 0.5 s) and with ``--no-cache`` (the first run of a dataset);
- ``load_dataset`` of a dataset seen before (the cache, target 20 ms) and the first time (no
  entry yet: parsed, then kept; target 60 ms), imports done, each in a fresh cache folder;
- the first code cell of notebook 01 (imports, load, setup) in a fresh kernel through nbclient,
  kernel start not included (target 0.6 s).

Every process gets its own cache folder (``XDG_CACHE_HOME`` under a temporary folder), so the
user's cache is not used and "warm" means warmed here.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import Figure, report  # noqa: E402

PROJECT = Path(__file__).resolve().parents[1]


def _spread(name, samples, unit, target=None, note=""):
    return Figure(name, statistics.median(samples), min(samples), max(samples), len(samples),
                  unit, target, note)


def _process_seconds(command, environment, runs):
    """Wall time of a whole process (s), ``runs`` times after one warm-up."""
    samples = []
    for index in range(runs + 1):
        started = time.perf_counter()
        completed = subprocess.run(command, cwd=PROJECT, env=environment, capture_output=True,
                                   text=True, timeout=300)
        elapsed = time.perf_counter() - started
        if completed.returncode != 0:
            raise SystemExit(f"error: {' '.join(command)} failed: "
                             f"{completed.stderr.strip().splitlines()[-1:]}")
        if index:
            samples.append(elapsed)
    return samples


def _timed_in_process(statement, environment, runs):
    """Seconds a statement takes inside a fresh interpreter, ``runs`` fresh interpreters."""
    script = ("import time\nstarted = time.perf_counter()\n" + statement +
              "\nprint(time.perf_counter() - started)\n")
    samples = []
    for _ in range(runs):
        completed = subprocess.run([sys.executable, "-c", script], cwd=PROJECT,
                                   env=environment, capture_output=True, text=True, timeout=300)
        if completed.returncode != 0:
            raise SystemExit(f"error: {statement!r} failed: {completed.stderr.strip()[-300:]}")
        samples.append(float(completed.stdout.strip().splitlines()[-1]))
    return samples


def _loading_ms(data, environment, runs):
    """(first time, seen before) load_dataset in ms, imports done, fresh cache folders."""
    script = (
        "import os, sys, tempfile, time\n"
        "os.environ['XDG_CACHE_HOME'] = tempfile.mkdtemp()\n"
        "from workshop_lib.data.reading import load_dataset\n"
        "from workshop_lib.data import dataset_cache\n"
        "load_dataset(sys.argv[1], cache=False)       # imports and page cache warm\n"
        "started = time.perf_counter(); load_dataset(sys.argv[1])\n"
        "first = time.perf_counter() - started\n"
        "started = time.perf_counter(); load_dataset(sys.argv[1])\n"
        "print(first * 1e3, (time.perf_counter() - started) * 1e3)\n")
    first, cached = [], []
    for _ in range(runs):
        completed = subprocess.run([sys.executable, "-c", script, data], cwd=PROJECT,
                                   env=environment, capture_output=True, text=True, timeout=300)
        if completed.returncode != 0:
            raise SystemExit(f"error: loading {data} failed: {completed.stderr.strip()[-300:]}")
        a, b = completed.stdout.split()
        first.append(float(a))
        cached.append(float(b))
    return first, cached


def _first_cell_seconds(environment, runs):
    """The first code cell of notebook 01 in a fresh kernel (s), kernel start excluded."""
    import nbformat
    from nbclient import NotebookClient

    notebook = nbformat.read(PROJECT / "notebooks" / "01_activation_dynamics.ipynb", 4)
    first = next(cell for cell in notebook.cells if cell.cell_type == "code")
    samples = []
    saved = dict(os.environ)
    os.environ.update(environment)          # the kernel inherits this process's environment
    try:
        for _ in range(runs + 1):
            probe = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(first.source)])
            client = NotebookClient(probe, kernel_name="python3", timeout=120,
                                    resources={"metadata": {"path": str(PROJECT / "notebooks")}})
            with client.setup_kernel():
                started = time.perf_counter()
                client.execute_cell(probe.cells[0], 0)
                samples.append(time.perf_counter() - started)
    finally:
        os.environ.clear()
        os.environ.update(saved)
    return samples[1:]                      # the first kernel also warms the disk cache


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="data folder (default: $WORKSHOP_DATA, else the "
                                       "loader's own resolution)")
    parser.add_argument("--runs", type=int, default=10, help="runs per figure (default 10)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()

    from workshop_lib.data.demo import demo_data_dir
    from workshop_lib.data.formats import REQUIRED_FILES
    from workshop_lib.data.reading import resolve_data_dir

    folder = resolve_data_dir(args.data)
    # The loader's own fallback: without the nine files, the demo subject's folder.
    data = str(folder if all((folder / name).is_file() for name in REQUIRED_FILES)
               else demo_data_dir())
    cache_home = tempfile.mkdtemp(prefix="startup-benchmark-")
    environment = {**os.environ, "XDG_CACHE_HOME": cache_home, "PYTHONWARNINGS": "ignore"}
    environment.pop("WORKSHOP_CACHE", None)
    environment["WORKSHOP_DATA"] = data
    out = Path(cache_home) / "run.npz"
    runs = args.runs

    floor = _process_seconds([sys.executable, "-c", "import numpy"], environment, runs)
    run_command = [sys.executable, "-m", "workshop_lib", "run", "--matlab-compatible", "--out",
                   str(out)]
    warm = _process_seconds(run_command, environment, runs)
    cold = _process_seconds(run_command + ["--no-cache"], environment, max(3, runs // 3))
    figures = [
        _spread("whole process: python -c 'import numpy' (the machine's floor)", floor, "s"),
        _spread("whole process: run --matlab-compatible --out x.npz (caches warm)", warm, "s",
                target=0.5, note=f"beside a bare python -c 'import numpy': "
                f"{statistics.median(floor):.2f} s, so {statistics.median(warm):.2f} s is "
                f"{statistics.median(warm) / statistics.median(floor):.1f}x the machine's "
                f"floor"),
        _spread("whole process: run ... --no-cache (a dataset's first run)", cold, "s"),
        _spread("import workshop_lib (in a fresh process)",
                _timed_in_process("import workshop_lib", environment, runs), "s", target=0.15),
        _spread("from workshop_lib import load_dataset, get_model_functions, simulate",
                _timed_in_process("from workshop_lib import load_dataset, "
                                  "get_model_functions, simulate", environment, runs), "s",
                target=0.15),
    ]
    first, cached = _loading_ms(data, environment, runs)
    figures += [_spread("load_dataset, seen before (the cache)", cached, "ms", target=20.0,
                        note=data),
                _spread("load_dataset, the first time (parsed, then kept)", first, "ms",
                        target=60.0)]
    try:
        figures.append(_spread("notebook 01, first code cell (imports, load, setup), fresh "
                               "kernel", _first_cell_seconds(environment, max(3, runs // 2)),
                               "s", target=0.6))
    except ImportError as error:
        print(f"note: no notebook figure ({error})", file=sys.stderr)
    report(figures, ["--json"] if args.json else [])


if __name__ == "__main__":
    main()
