"""Benchmark: the default test run, ``python -m pytest`` (the fast set), as a developer runs it.

    python benchmarks/test_run.py [--json] [--runs N] [--data DIR]

Figures: the run's wall time and its CPU time (user + sys of the pytest process and of every
process it started and waited for: subprocesses, kernels), each over N runs (default 1: one
run is about a minute). Target from issue 21: both at most 60 s on a quiet 2-core machine with
the data present. Timed here, never asserted in a test. Not a test module: it defines no
test function, and pytest's testpaths (tests/, notebooks/) do not include benchmarks/.
"""

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import Figure, report  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 60.0


def children_cpu_s():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def one_run(env):
    """(wall s, CPU s, pytest's last line, exit code) of one `python -m pytest`."""
    cpu_before = children_cpu_s()
    started = time.perf_counter()
    completed = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
                               cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - started
    cpu = children_cpu_s() - cpu_before
    lines = [line for line in completed.stdout.splitlines() if line.strip()]
    return wall, cpu, (lines[-1] if lines else completed.stderr.strip()[-200:]), \
        completed.returncode


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--data", help="the dataset folder (default: $WORKSHOP_DATA)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    env = dict(os.environ)
    if args.data:
        env["WORKSHOP_DATA"] = args.data
    walls, cpus, outcome = [], [], ""
    for _ in range(args.runs):
        wall, cpu, last, code = one_run(env)
        walls.append(wall)
        cpus.append(cpu)
        outcome = f"exit {code}: {last}"
        print(f"python -m pytest: {wall:.1f} s wall, {cpu:.1f} s CPU ({outcome})",
              file=sys.stderr)
    note = f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; {outcome}"
    figures = [Figure("python -m pytest (default run), wall", statistics.median(walls),
                      min(walls), max(walls), len(walls), "s", TARGET_S, note),
               Figure("python -m pytest (default run), CPU user+sys", statistics.median(cpus),
                      min(cpus), max(cpus), len(cpus), "s", TARGET_S, note)]
    report(figures, ["--json"] if args.json else [])


if __name__ == "__main__":
    main()
