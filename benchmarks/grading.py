"""Grading benchmark: 100 correct submissions graded with ``--jobs 2``, and the attack class.

Builds 100 submissions (each a folder holding a copy of solutions/exercises.py) in a
temporary folder, runs the real ``python -m workshop_lib grade`` on them in a subprocess, and
reports the total wall-clock time and the time per submission (target: under 0.5 s on
average, sandboxed, issue 23; otter-grader pays about 2 s of container start per submission
before any test runs). The total includes the grader's one-off start (loading the dataset and
computing the reference values once), which is also reported on its own from a run on a
single submission.

Each submission runs in one bubblewrap sandbox (the visible checks, then, sealed, the hidden
ones); the sandbox's own start-up is reported apart: an interpreter importing numpy started inside
bwrap (the grader's exact options, its seccomp filter included) against the same interpreter
started directly, and the launcher's share (``launch.py``: cgroup, the submission's uid as
root, a fresh session keyring) of that. Building the seccomp filter, once per run, is timed
too.

The trust boundary's costs are reported too: the inspection child that finds and compiles
one correct submission's exercises.py (its share of the time per submission; with its
rlimits only, and confined as a submission's sandbox is, as ``grade`` runs it:
``--inspection-only`` reports just these two), and the
grader's own peak memory (VmHWM) on a class of the bytes-and-names attacks of issue 23 (16
one-list sources in a zip, a zip listing 600 000 entries, a forged score line, 10**399
replies) beside a correct and a wrong classmate (target: under 300 MB, and no more than the
classmates alone).

The attack class (``--attack-class``, on by default; ``--no-attack-class`` skips it) grades
every attack of ``tests/attacks/`` together with a correct and a wrong classmate, at
``--timeout 5``, and reports the grader's peak resident memory (target: under 300 MB).

    python benchmarks/grading.py [--submissions N] [--jobs J] [--no-sandbox]
                                 [--no-attack-class] [--inspection-only] [--runs N] [--json]
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Figure, measure, report  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]
TARGET_PER_SUBMISSION_S = 0.5
TARGET_PEAK_MEMORY_MB = 300


def make_class(folder, count):
    source = (REPO_ROOT / "solutions" / "exercises.py").read_bytes()
    for index in range(count):
        student = folder / f"student_{index:03d}"
        student.mkdir()
        (student / "exercises.py").write_bytes(source)


def run_grader(submissions, out, jobs, extra=()):
    """(wall-clock s, CPU s of the grader and every process it started) of one grade run."""
    cpu_before = _children_cpu()
    started = time.perf_counter()
    result = subprocess.run(
        [sys.executable, "-m", "workshop_lib", "grade", str(submissions), "--out", str(out),
         "--jobs", str(jobs), "--no-progress", *extra],
        capture_output=True, text=True, cwd=submissions.parent, check=False)
    elapsed = time.perf_counter() - started
    cpu = _children_cpu() - cpu_before
    if result.returncode != 0:
        sys.exit(f"grading failed: {result.stderr.strip()}")
    with open(out / "gradebook.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    bad = [row["student"] for row in rows if row["status"] != "ok" or row["percent"] != "100.0"]
    if bad:
        sys.exit(f"grading benchmark: {len(bad)} correct submissions not at 100 %: {bad[:3]}")
    return elapsed, cpu


def sandbox_startup(runs=20):
    """Figures of the sandbox's start-up: inside bwrap, through the launcher, directly (ms)."""
    from workshop_lib.grading import runner
    from workshop_lib.grading.seccomp_filter import build_filter
    from workshop_lib.grading.site import SandboxSite, sandbox_environment

    code = f"import sys; sys.path.insert(0, {runner.SANDBOX_SITE!r}); import numpy"
    with SandboxSite() as site:
        description = site.description

        def sandboxed(launcher):
            fds = (os.memfd_create("exercises.py"), site.seccomp_fd())
            try:
                command = site.bwrap_command(*fds, ["-c", code])
                if launcher:
                    command = site.launch_command(command, uid=site.next_uid())
                subprocess.run(command, check=True, pass_fds=fds, capture_output=True)
            finally:
                for fd in fds:
                    os.close(fd)

        numpy_parent = str(Path(__import__("numpy").__file__).resolve().parents[1])
        direct_code = f"import sys; sys.path.insert(0, {numpy_parent!r}); import numpy"

        def direct():
            # The sandbox's environment too (one BLAS thread), so only bwrap differs.
            subprocess.run([site.python, "-I", "-S", "-B", "-c", direct_code], check=True,
                           capture_output=True, env=sandbox_environment())

        # bwrap alone only works where the grader's uid can read every bound file: as root
        # with the launcher's binds it cannot, so time bwrap alone only as a normal user.
        launched = measure(lambda: sandboxed(True), runs=runs)
        alone = measure(lambda: sandboxed(False), runs=runs) if not site.binds else None
        outside = measure(direct, runs=runs)
        build = measure(build_filter, runs=runs)
    own = [a - b for a, b in zip(launched, outside)]
    note = f"{description}; {runs} runs"
    figures = [
        Figure("sandbox: interpreter + numpy inside bwrap, via the launcher", *launched, runs,
               "ms", note=note),
        Figure("sandbox: the same started directly", *outside, runs, "ms"),
        Figure("sandbox: its own start-up (difference of medians)", own[0], own[0], own[0],
               runs, "ms", note="one sandbox per submission (more after a crash or a timeout)"),
        Figure("sandbox: building the seccomp filter (once per run)", *build, runs, "ms"),
    ]
    if alone is not None:
        share = launched[0] - alone[0]
        figures.append(Figure("sandbox: the launcher's share (cgroup, keyring)", share, share,
                              share, runs, "ms", note="launcher + bwrap minus bwrap alone"))
    return figures


def attack_class_memory(jobs):
    """The grader's peak resident memory (MB) grading every attack with two classmates."""
    sys.path.insert(0, str(REPO_ROOT / "tests"))
    import test_grading_attacks as attacks

    with tempfile.TemporaryDirectory(prefix="grading-attack-class-") as temp:
        temp = Path(temp)
        submissions = temp / "submissions"
        submissions.mkdir()
        for student, source in attacks.classmates().items():
            (submissions / student).mkdir()
            (submissions / student / "exercises.py").write_text(source)
        places = {"REPO": REPO_ROOT, "SUBMISSIONS": submissions, "OUT": temp / "graded",
                  "UDP": 9, "TCP": 9, "MARKER": attacks.MARKER, "PLANTED": "no-such-key"}
        for path in sorted((REPO_ROOT / "tests" / "attacks").glob("[!_]*.py")):
            if path.stem == "unary_minus_recursion":
                continue                        # a fragment the test completes itself
            (submissions / path.stem).mkdir()
            (submissions / path.stem / "exercises.py").write_text(
                attacks.attack_source(path.stem, places))
        started = time.perf_counter()
        result, peak_mb, _ = attacks.run_grade(temp, submissions, temp / "graded",
                                               "--jobs", str(jobs))
        elapsed = time.perf_counter() - started
        if result.returncode != 0 or peak_mb is None:
            sys.exit(f"grading the attack class failed: {result.stderr.strip()[-300:]}")
    count = len(list((REPO_ROOT / "tests" / "attacks").glob("[!_]*.py"))) + 1
    return [Figure("grade: the grader's peak memory on the attack class", peak_mb, peak_mb,
                   peak_mb, 1, "MB", TARGET_PEAK_MEMORY_MB,
                   note=f"{count} attacks + 2 classmates, --timeout 5, --jobs {jobs}, "
                        f"{elapsed:.0f} s")]


def bytes_inspection_cost(runs=10, sandboxed=True):
    """The inspection child on one correct submission (ms): start, discovery, compile; with
    the child's rlimits only (``--no-sandbox``, and every run before it was confined), and
    confined as ``grade`` runs it (the launcher, bubblewrap, the seccomp filter, its own uid
    as root)."""
    from workshop_lib.grading.site import SandboxSite
    from workshop_lib.grading.submissions import Submission, locate_source

    figures = []
    with tempfile.TemporaryDirectory(prefix="inspection-benchmark-") as temp:
        make_class(Path(temp), 1)
        submission = Submission("student_000", Path(temp) / "student_000")
        median, low, high = measure(lambda: locate_source(submission), runs=runs)
        figures.append(Figure("boundary: inspect one submission, rlimits only", median, low,
                              high, runs, "ms", note="python -I -S, find exercises.py, "
                                                     "compile it; the grader's user"))
        if sandboxed:
            with SandboxSite() as site:
                uid = site.next_uid()
                median, low, high = measure(lambda: locate_source(submission, site, uid),
                                            runs=runs)
            who = "its own uid" if uid is not None else "the grader's uid"
            figures.append(Figure(
                "boundary: inspect one submission, confined as a sandbox", median, low,
                high, runs, "ms", note=f"launch.py + bwrap + the seccomp filter, {who}; "
                                       f"what grade runs per submission"))
    return figures


def _bytes_peak_memory_mb(submissions, out, jobs, extra):
    """The grader's VmHWM (MB) grading ``submissions``, by the red team's own wrapper."""
    from test_grading_attacks import HWM_WRAPPER

    hwm = submissions.parent / f"{out.name}-peak.txt"
    subprocess.run([sys.executable, "-c", HWM_WRAPPER, str(hwm), "grade", str(submissions),
                    "--out", str(out), "--jobs", str(jobs), "--timeout", "10",
                    "--no-progress", *extra], capture_output=True, text=True,
                   cwd=submissions.parent, check=True)
    return int(hwm.read_text()) / 1024


def bytes_attack_class_memory(jobs, extra=()):
    """The grader's peak memory (MB) on the bytes-and-names attack class and alone."""
    sys.path.insert(0, str(REPO_ROOT / "tests"))      # the attacks live with the tests
    from bytes_attack_support import long_list_zip, many_entries_zip

    source = (REPO_ROOT / "solutions" / "exercises.py").read_text()
    classmates = {"correct": source,
                  "wrong": source.replace("TAU_ACTIVATION_S = 0.010", "TAU_ACTIVATION_S = 0.040")}
    attacks = REPO_ROOT / "tests" / "attacks" / "bytes"
    with tempfile.TemporaryDirectory(prefix="attack-memory-") as temp:
        alone, attacked = Path(temp) / "alone", Path(temp) / "attacked"
        for folder in (alone, attacked):
            for student, text in classmates.items():
                (folder / student).mkdir(parents=True)
                (folder / student / "exercises.py").write_text(text)
        long_list_zip(attacked / "long_lists.zip")
        many_entries_zip(attacked / "many_entries.zip")
        for name in ("forged_score_line", "huge_int_replies"):
            (attacked / name).mkdir()
            (attacked / name / "exercises.py").write_text((attacks / f"{name}.py").read_text())
        alone_mb = _bytes_peak_memory_mb(alone, Path(temp) / "graded-alone", jobs, extra)
        attacked_mb = _bytes_peak_memory_mb(attacked, Path(temp) / "graded-attacked", jobs, extra)
    note = f"correct + wrong classmates, --jobs {jobs}"
    return [Figure("grader peak memory: attack class", attacked_mb, attacked_mb, attacked_mb,
                   1, "MB", TARGET_PEAK_MEMORY_MB, note=note + " + 4 bytes attacks"),
            Figure("grader peak memory: classmates alone", alone_mb, alone_mb, alone_mb, 1,
                   "MB", note=note)]


def _children_cpu():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--submissions", type=int, default=100)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--no-sandbox", action="store_true",
                        help="grade with --no-sandbox (for comparison)")
    parser.add_argument("--no-attack-class", action="store_true",
                        help="skip grading the attack class (the peak-memory figure)")
    parser.add_argument("--inspection-only", action="store_true",
                        help="only the inspection child's cost (rlimits only, and confined)")
    parser.add_argument("--runs", type=int, default=10,
                        help="runs of each inspection figure (default 10)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.inspection_only:
        report(bytes_inspection_cost(args.runs, not args.no_sandbox),
               ["--json"] if args.json else [])
        return
    extra = ["--no-sandbox"] if args.no_sandbox else []
    with tempfile.TemporaryDirectory(prefix="grading-benchmark-") as temp:
        temp = Path(temp)
        one, many = temp / "one", temp / "class"
        one.mkdir()
        many.mkdir()
        make_class(one, 1)
        make_class(many, args.submissions)
        single, single_cpu = run_grader(one, temp / "graded-one", args.jobs, extra)
        total, total_cpu = run_grader(many, temp / "graded-class", args.jobs, extra)
    cpu_per_submission = (total_cpu - single_cpu) / max(args.submissions - 1, 1)
    per_submission = total / args.submissions
    marginal = (total - single) / max(args.submissions - 1, 1)
    note = (f"{args.submissions} correct submissions, --jobs {args.jobs}, {os.cpu_count()} "
            f"cores" + (", --no-sandbox" if args.no_sandbox else ", sandboxed"))
    figures = [
        Figure("grade: total wall-clock", total, total, total, 1, "s", note=note),
        Figure("grade: per submission (total / N)", per_submission, per_submission,
               per_submission, 1, "s", TARGET_PER_SUBMISSION_S, note=note),
        Figure("grade: per extra submission (after the one-off start)", marginal, marginal,
               marginal, 1, "s", note="(total - one-submission run) / (N - 1)"),
        Figure("grade: one-off start + 1 submission", single, single, single, 1, "s",
               note="dataset, reference values, visible-check self-test"),
        Figure("grade: CPU per extra submission (grader + sandbox)", cpu_per_submission,
               cpu_per_submission, cpu_per_submission, 1, "s",
               note="user + system CPU of all processes; on an idle machine the wall-clock "
                    "per submission with --jobs 2 is about half of this"),
    ]
    if not args.no_sandbox:
        figures += sandbox_startup()
    figures += bytes_inspection_cost(args.runs, not args.no_sandbox)
    if not args.no_attack_class:
        figures += attack_class_memory(args.jobs)
        figures += bytes_attack_class_memory(args.jobs, extra)
    report(figures, ["--json"] if args.json else [])


if __name__ == "__main__":
    main()
