"""Every benchmark's figures in one report: median and spread beside the target.

    python benchmarks/report.py [--data DIR] [--timeout S] [--only NAME ...] [--json] [--hub]

Runs each ``benchmarks/*.py`` (except ``_common.py`` and this file) one after another, as a
subprocess with ``--json`` (the convention of ``benchmarks/_common.py``), and prints each of its
figures: the median, the spread (minimum to maximum) over its runs, the target and whether the
median meets it, together with the machine's core count and load. A script that cannot run
here (a missing package such as opensim, or a benchmark that exits with status 3 saying
why, such as the browser's without chromium), fails, times out or prints no figures gets one line
saying so; the others are still reported. Exit status: 0 when every script either reported or
lacked an optional dependency, 1 otherwise. Missed targets are shown, not turned into a failure.
A slow benchmark (hub_load.py, a class on a JupyterHub) runs only with its flag (--hub) or
when --only names it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

BENCHMARKS_DIR = Path(__file__).resolve().parent
NOT_BENCHMARKS = {"_common.py", "equivalence.py", Path(__file__).name}
#: The benchmarks the issues ask for (loading and pipeline, slider callback, slider latency in
#: the browser, grading per submission, msk per recording, the shipped wrist geometry against
#: OpenSim): a full report says so when one of
#: them is absent.
EXPECTED_BENCHMARKS = ("pipeline.py", "sliders.py", "slider_latency.py", "grading.py", "msk.py",
                       "startup.py", "test_run.py", "wrist_geometry.py")
#: Exit status of a benchmark that cannot run here and says why on stderr (no browser, no
#: Pyodide folder): reported as not run, like a missing package. The same number as
#: benchmarks/_common.py's NOT_RUN_EXIT (imported there by the scripts, not here: report.py
#: must run without the workbook importable).
NOT_RUN_EXIT = 3
DEFAULT_TIMEOUT_S = 900.0
#: Benchmarks left out unless their flag is given (or they are named in --only): a class on a
#: hub (40 students logging in, 30 in the live view) takes minutes and root (system users).
OPTIONAL_BENCHMARKS = {"hub_load.py": "--hub", "instructor_view.py": "--hub"}
FIGURE_FIELDS = ("name", "median", "minimum", "maximum", "runs", "unit")
MISSING_MODULE = re.compile(r"No module named '([\w.]+)'")

# Script outcomes.
REPORTED, MISSING_DEPENDENCY, FAILED = "reported", "missing dependency", "failed"


@dataclass
class ScriptResult:
    """What one benchmark script gave: its figures, or why it gave none."""

    script: str
    status: str
    seconds: float
    figures: list = field(default_factory=list)
    message: str = ""


def benchmark_scripts(directory, only=()):
    """The benchmark scripts in ``directory``, by name; ``only`` keeps those named (with or
    without ``.py``)."""
    wanted = {name if name.endswith(".py") else f"{name}.py" for name in only}
    scripts = sorted(path for path in Path(directory).glob("*.py")
                     if path.name not in NOT_BENCHMARKS)
    if wanted:
        unknown = wanted - {path.name for path in scripts}
        if unknown:
            raise SystemExit(f"error: no benchmark named {', '.join(sorted(unknown))} in "
                             f"{directory} (have: {', '.join(p.name for p in scripts)})")
        scripts = [path for path in scripts if path.name in wanted]
    return scripts


def run_script(path, timeout_s, env):
    """Run one benchmark with ``--json`` in its own process group; classify the outcome."""
    started = time.perf_counter()
    process = subprocess.Popen([sys.executable, str(path), "--json"], cwd=BENCHMARKS_DIR.parent,
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               stdin=subprocess.DEVNULL, text=True, start_new_session=True)
    try:
        stdout, stderr = process.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        # The whole group: a benchmark may have started kernels or worker processes.
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        return ScriptResult(path.name, FAILED, time.perf_counter() - started,
                            message=f"timed out after {timeout_s:g} s")
    seconds = time.perf_counter() - started
    if process.returncode == NOT_RUN_EXIT:
        return ScriptResult(path.name, MISSING_DEPENDENCY, seconds,
                            message=last_line(stderr).removeprefix("not run: "))
    if process.returncode != 0:
        missing = MISSING_MODULE.search(stderr)
        if missing:
            return ScriptResult(path.name, MISSING_DEPENDENCY, seconds,
                                message=f"needs the {missing.group(1).split('.')[0]} package, "
                                        "which is not installed here")
        return ScriptResult(path.name, FAILED, seconds,
                            message=f"exit code {process.returncode}: {last_line(stderr)}")
    try:
        figures = parse_figures(stdout)
    except ValueError as error:
        return ScriptResult(path.name, FAILED, seconds, message=str(error))
    if not figures:
        return ScriptResult(path.name, FAILED, seconds,
                            message="printed no figures" + (f": {last_line(stderr)}"
                                                            if stderr.strip() else ""))
    return ScriptResult(path.name, REPORTED, seconds, figures)


def last_line(text):
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else "(no message)"


def parse_figures(stdout):
    """The JSON list of figures a benchmark printed last on stdout, checked field by field."""
    candidates = [line for line in stdout.splitlines() if line.lstrip().startswith("[")]
    if not candidates:
        raise ValueError("did not print a JSON list of figures (the --json convention of "
                         "benchmarks/_common.py)")
    try:
        figures = json.loads(candidates[-1])
    except json.JSONDecodeError as error:
        raise ValueError(f"printed invalid JSON ({error})") from None
    if not isinstance(figures, list):
        raise ValueError("printed JSON that is not a list of figures")
    for item in figures:
        missing = [key for key in FIGURE_FIELDS if not isinstance(item, dict) or key not in item]
        if missing:
            raise ValueError(f"printed a figure without {', '.join(missing)}: {item!r}")
        if item.get("target") is not None and item.get("meets_target") is None:
            item["meets_target"] = item["median"] < item["target"]
    return figures


def format_figure(figure):
    """One line: name, median, spread, runs, target and verdict."""
    unit = figure["unit"]
    line = (f"  {figure['name']}: median {figure['median']:.3g} {unit}, spread "
            f"{figure['minimum']:.3g} to {figure['maximum']:.3g} {unit} "
            f"({figure['runs']} run{'s' if figure['runs'] != 1 else ''})")
    if figure.get("target") is None:
        line += ", no target"
    else:
        verdict = "met" if figure["meets_target"] else "MISSED"
        line += f", target < {figure['target']:g} {unit}: {verdict}"
    if figure.get("note"):
        line += f"  [{figure['note']}]"
    return line


def format_result(result):
    if result.status == REPORTED:
        return "\n".join([f"{result.script} ({result.seconds:.1f} s)"]
                         + [format_figure(f) for f in result.figures])
    label = "not run" if result.status == MISSING_DEPENDENCY else "FAILED"
    took = f" ({result.seconds:.1f} s)" if result.seconds else ""
    return f"{result.script}: {label}: {result.message}{took}"


def load_average():
    """The 1-minute load average, or None where the system does not tell."""
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else None


def machine_description():
    text = (f"machine: {os.cpu_count()} cores, {platform.machine()}, Python "
            f"{platform.python_version()}")
    if load_average() is not None:
        text += f", load average {load_average():.2f} (1 min)"
    return text


def busy_warning(loads):
    """A warning when other work competed for the cores during the run, else ''."""
    peak = max((load for load in loads if load is not None), default=None)
    if peak is None or peak <= os.cpu_count():
        return ""
    return (f"warning: the load average reached {peak:.1f} on {os.cpu_count()} cores: other "
            "work competed with the benchmarks; rerun on an idle machine for final figures")


def summary(results):
    figures = [f for r in results for f in r.figures]
    with_target = [f for f in figures if f.get("target") is not None]
    missed = sum(1 for f in with_target if not f["meets_target"])
    counts = {status: sum(r.status == status for r in results)
              for status in (MISSING_DEPENDENCY, FAILED)}
    return (f"{len(figures)} figures from {len(results) - sum(counts.values())} scripts; "
            f"{len(with_target) - missed} of {len(with_target)} targets met"
            + (f", {missed} MISSED" if missed else "")
            + f"; {counts[MISSING_DEPENDENCY]} not run (missing dependency), "
            f"{counts[FAILED]} failed")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="the workshop's Input_data folder, passed to every "
                                       "benchmark as WORKSHOP_DATA (default: the loader's own)")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S,
                        help=f"seconds each script may take (default {DEFAULT_TIMEOUT_S:g})")
    parser.add_argument("--only", nargs="+", default=(), metavar="NAME",
                        help="run only these benchmarks (e.g. pipeline grading)")
    parser.add_argument("--hub", action="store_true",
                        help="also run hub_load.py (40 students) and instructor_view.py (30) "
                             "on a JupyterHub (minutes; root: it creates temporary users)")
    parser.add_argument("--benchmarks-dir", type=Path, default=BENCHMARKS_DIR,
                        help=argparse.SUPPRESS)
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object (machine and every script's outcome)")
    args = parser.parse_args(argv)

    env = dict(os.environ)
    env.setdefault("MPLBACKEND", "Agg")
    if args.data:
        if not Path(args.data).is_dir():
            raise SystemExit(f"error: --data {args.data}: no such folder")
        env["WORKSHOP_DATA"] = str(Path(args.data).resolve())

    scripts = benchmark_scripts(args.benchmarks_dir, args.only)
    left_out = [path for path in scripts if path.name in OPTIONAL_BENCHMARKS and not args.only
                and not getattr(args, OPTIONAL_BENCHMARKS[path.name][2:])]
    scripts = [path for path in scripts if path not in left_out]
    # Only a full report of the project's own folder owes every figure the issues ask for.
    full_report = args.benchmarks_dir == BENCHMARKS_DIR and not args.only
    results = [ScriptResult(name, FAILED, 0.0, message=f"benchmarks/{name} does not exist")
               for name in (EXPECTED_BENCHMARKS if full_report else ())
               if name not in {path.name for path in scripts}]
    if not args.json:
        print(machine_description())
        print("each figure: median and spread (minimum to maximum) over its runs\n", flush=True)
        for result in results:
            print(format_result(result), flush=True)
        for path in left_out:
            print(f"{path.name}: left out (slow): {OPTIONAL_BENCHMARKS[path.name]} runs it",
                  flush=True)
    loads = [load_average()]
    for path in scripts:
        results.append(run_script(path, args.timeout, env))
        loads.append(load_average())
        if not args.json:
            print(format_result(results[-1]), flush=True)
    if args.json:
        print(json.dumps({"cores": os.cpu_count(), "machine": machine_description(),
                          "busy_warning": busy_warning(loads),
                          "scripts": [vars(r) for r in results]}))
    else:
        print(f"\n{summary(results)}")
        if busy_warning(loads):
            print(busy_warning(loads))
    return 1 if any(r.status == FAILED for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
