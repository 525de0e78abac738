"""Shared helpers for the benchmark scripts.

Convention: every ``benchmarks/<name>.py`` measures with :func:`measure`, builds a list of
:class:`Figure`, and ends with ``report(figures)``: a human-readable table, or with
``--json`` on the command line, one JSON list on stdout (what benchmarks/report.py collects).
One that cannot run here exits with :data:`NOT_RUN_EXIT`, saying why on stderr.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from dataclasses import asdict, dataclass

from workshop_lib.model.memory import keep_freed_memory

# A benchmark is an entry point, like the command line and a notebook's setup(): it measures
# the workbook as those run it, with the allocator tuned (workshop_lib/model/memory.py).
keep_freed_memory()

#: Exit status of a benchmark that cannot run here (e.g. no browser): its last line on stderr
#: says why, and benchmarks/report.py lists it as "not run" rather than failed.
NOT_RUN_EXIT = 3


@dataclass
class Figure:
    """One measured figure: seconds (or another unit) over several runs, beside its target."""

    name: str
    median: float
    minimum: float
    maximum: float
    runs: int
    unit: str = "ms"
    target: float | None = None       # the figure must stay below this (same unit)
    note: str = ""

    @property
    def meets_target(self):
        return None if self.target is None else self.median < self.target


def measure(function, runs=20, warmup=1, unit="ms"):
    """Call ``function`` ``warmup`` + ``runs`` times; return (median, min, max) in ``unit``."""
    scale = {"ms": 1e3, "s": 1.0}[unit]
    for _ in range(warmup):
        function()
    samples = []
    for _ in range(runs):
        started = time.perf_counter()
        function()
        samples.append((time.perf_counter() - started) * scale)
    return statistics.median(samples), min(samples), max(samples)


def figure(name, function, runs=20, warmup=1, unit="ms", target=None, note=""):
    median, low, high = measure(function, runs, warmup, unit)
    return Figure(name, median, low, high, runs, unit, target, note)


def report(figures, argv=None):
    """Print the figures as a table, or as JSON with --json."""
    argv = sys.argv[1:] if argv is None else argv
    if "--json" in argv:
        print(json.dumps([asdict(f) | {"meets_target": f.meets_target} for f in figures]))
        return
    print(f"machine: {os.cpu_count()} cores")
    for f in figures:
        target = "" if f.target is None else (
            f"  target < {f.target:g} {f.unit}: {'met' if f.meets_target else 'MISSED'}")
        print(f"{f.name}: median {f.median:.2f} {f.unit} (min {f.minimum:.2f}, "
              f"max {f.maximum:.2f}, {f.runs} runs){target}"
              + (f"  [{f.note}]" if f.note else ""))


def dataset_from_argv(argv):
    """The dataset of ``--data DIR`` (default: the loader's own search), or exit with its
    one-line error."""
    from workshop_lib import DataError, load_dataset

    data = argv[argv.index("--data") + 1] if "--data" in argv else None
    try:
        return load_dataset(data)
    except DataError as error:
        sys.exit(f"error: {error}")
