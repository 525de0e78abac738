"""Benchmark: the default test run, ``python -m pytest`` (the fast set), as a developer runs it.

    python benchmarks/test_run.py [--json] [--runs N] [--data DIR] [--fresh-clone]

Figures: the run's wall time and its CPU time (user + sys of the pytest process and of every
process it started and waited for: subprocesses, kernels), each over N runs (default 1: one
run is about a minute). Target from issue 21: both at most 60 s on a quiet 2-core machine with
the data present. ``--fresh-clone``: each run in a new ``git clone`` of this checkout's
HEAD (committed work only; no ``__pycache__``, no test cache), as CI starts. The note says
whether Python writes bytecode (``PYTHONDONTWRITEBYTECODE``): where it does not, every
run compiles the project's modules again. Timed here, never asserted in a test. Not a test
module: it defines no test function, and pytest's testpaths (tests/, notebooks/) do not
include benchmarks/.
"""

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import Figure, report  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 60.0


def children_cpu_s():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def one_run(env, checkout=ROOT):
    """(wall s, CPU s, pytest's last line, exit code) of one `python -m pytest` in
    ``checkout``."""
    cpu_before = children_cpu_s()
    started = time.perf_counter()
    completed = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
                               cwd=checkout, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - started
    cpu = children_cpu_s() - cpu_before
    lines = [line for line in completed.stdout.splitlines() if line.strip()]
    return wall, cpu, (lines[-1] if lines else completed.stderr.strip()[-200:]), \
        completed.returncode


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--data", help="the dataset folder (default: $WORKSHOP_DATA)")
    parser.add_argument("--fresh-clone", action="store_true",
                        help="run in a new git clone of HEAD each time, as CI does")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    env = dict(os.environ)
    if args.data:
        env["WORKSHOP_DATA"] = args.data
    walls, cpus, outcome = [], [], ""
    for _ in range(args.runs):
        if args.fresh_clone:
            with tempfile.TemporaryDirectory(prefix="test-run-clone-") as folder:
                clone = Path(folder) / "workbook"
                subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
                # The clone's own package, not the venv's editable install of this checkout.
                clone_env = dict(env, PYTHONPATH=str(clone))
                wall, cpu, last, code = one_run(clone_env, clone)
        else:
            wall, cpu, last, code = one_run(env)
        walls.append(wall)
        cpus.append(cpu)
        outcome = f"exit {code}: {last}"
        print(f"python -m pytest: {wall:.1f} s wall, {cpu:.1f} s CPU ({outcome})",
              file=sys.stderr)
    bytecode = "no bytecode written" if env.get("PYTHONDONTWRITEBYTECODE") else "bytecode cached"
    where = "a fresh clone" if args.fresh_clone else "this checkout"
    note = (f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; {where}, {bytecode}; "
            f"{outcome}")
    figures = [Figure("python -m pytest (default run), wall", statistics.median(walls),
                      min(walls), max(walls), len(walls), "s", TARGET_S, note),
               Figure("python -m pytest (default run), CPU user+sys", statistics.median(cpus),
                      min(cpus), max(cpus), len(cpus), "s", TARGET_S, note)]
    report(figures, ["--json"] if args.json else [])


if __name__ == "__main__":
    main()
