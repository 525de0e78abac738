"""Benchmark: the test runs as a developer and CI run them: the fast set, the slow set, and
``.ci/run`` as a whole.

    python benchmarks/test_run.py [--set fast|slow|ci] [--json] [--runs N] [--data DIR]
                                  [--fresh-clone]

``--set fast`` (default): ``python -m pytest``, the README's test command. ``--set slow``:
``python -m pytest -m slow``, the end-to-end tests (about 20 min). ``--set ci``: ``bash
.ci/run`` with ``CI=true``, always in a fresh clone (it makes its own virtual environment,
installs, lints, type-checks and runs both sets; it also prints each step's wall time; with
the data, export ``WORKSHOP_DATA`` and the other variables .ci/run sets from ../shared).
Figures: the run's wall time and its CPU time (user + sys of the process and of every process
it started and waited for: subprocesses, kernels, browsers, the hub), each over N runs
(default 1). Targets: the fast set at most 60 s (issue 21), the slow set and .ci/run at most
1200 s (issue 31) on a quiet 2-core machine with the data present. ``--fresh-clone``: each run
in a new ``git clone`` of this checkout's HEAD (committed work only; no ``__pycache__``, no
test cache), as CI starts. The note says whether Python writes bytecode
(``PYTHONDONTWRITEBYTECODE``): where it does not, every run compiles the project's modules
again. Timed here, never asserted in a test. Not a test module: it defines no test function,
and pytest's testpaths (tests/, notebooks/) do not include benchmarks/.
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
#: --set -> (command, label, target s). The sets' commands are the README's.
SETS = {
    "fast": ([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
             "python -m pytest (default run)", 60.0),
    "slow": ([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "slow"],
             "python -m pytest -m slow", 1200.0),
    "ci": (["bash", ".ci/run"], ".ci/run (CI=true, a fresh clone)", 1200.0),
}


def children_cpu_s():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def one_run(command, env, checkout=ROOT):
    """(wall s, CPU s, the run's last line, exit code) of ``command`` in ``checkout``."""
    cpu_before = children_cpu_s()
    started = time.perf_counter()
    completed = subprocess.run(command, cwd=checkout, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - started
    cpu = children_cpu_s() - cpu_before
    lines = [line for line in completed.stdout.splitlines() if line.strip()]
    if command[0] == "bash":          # .ci/run: its steps' times, then pytest's last line
        steps = [line for line in lines if line.startswith("CI: took ")]
        for line in steps:
            print(line, file=sys.stderr)
    return wall, cpu, (lines[-1] if lines else completed.stderr.strip()[-200:]), \
        completed.returncode


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", choices=sorted(SETS), default="fast", dest="which",
                        help="which run: the fast set (default), the slow set, .ci/run")
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--data", help="the dataset folder (default: $WORKSHOP_DATA)")
    parser.add_argument("--fresh-clone", action="store_true",
                        help="run in a new git clone of HEAD each time, as CI does")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    env = dict(os.environ)
    if args.data:
        env["WORKSHOP_DATA"] = args.data
    command, label, target_s = SETS[args.which]
    fresh_clone = args.fresh_clone or args.which == "ci"
    if args.which == "ci":
        env["CI"] = "true"
    walls, cpus, outcome = [], [], ""
    for _ in range(args.runs):
        if fresh_clone:
            # A temporary folder, as CI clones (.ci/run finds no ../shared there: it takes the
            # data from $WORKSHOP_DATA, $WORKSHOP_OSIM_MODEL, ... as exported by the caller).
            with tempfile.TemporaryDirectory(prefix="test-run-clone-") as folder:
                clone = Path(folder) / "workbook"
                subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
                # The clone's own package, not the venv's editable install of this checkout
                # (.ci/run installs the clone's own).
                clone_env = env if args.which == "ci" else dict(env, PYTHONPATH=str(clone))
                wall, cpu, last, code = one_run(command, clone_env, clone)
        else:
            wall, cpu, last, code = one_run(command, env)
        walls.append(wall)
        cpus.append(cpu)
        outcome = f"exit {code}: {last}"
        print(f"{label}: {wall:.1f} s wall, {cpu:.1f} s CPU ({outcome})", file=sys.stderr)
    bytecode = "no bytecode written" if env.get("PYTHONDONTWRITEBYTECODE") else "bytecode cached"
    where = "a fresh clone" if fresh_clone else "this checkout"
    note = (f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; {where}, {bytecode}; "
            f"{outcome}")
    figures = [Figure(f"{label}, wall", statistics.median(walls), min(walls), max(walls),
                      len(walls), "s", target_s, note),
               Figure(f"{label}, CPU user+sys", statistics.median(cpus), min(cpus), max(cpus),
                      len(cpus), "s", target_s if args.which == "fast" else None, note)]
    report(figures, ["--json"] if args.json else [])


if __name__ == "__main__":
    main()
