"""Grading benchmark: 100 correct submissions graded with ``--jobs 2``.

Builds 100 submissions (each a folder holding a copy of solutions/exercises.py) in a
temporary folder, runs the real ``python -m workshop_lib grade`` on them in a subprocess, and
reports the total wall-clock time and the time per submission (target: under 1 s on average;
otter-grader pays about 2 s of container start per submission before any test runs). The
total includes the grader's one-off start (loading the dataset and computing the reference
values once), which is also reported on its own from a run on a single submission.

    python benchmarks/grading.py [--submissions N] [--jobs J] [--json]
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
from _common import Figure, report  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]
TARGET_PER_SUBMISSION_S = 1.0


def make_class(folder, count):
    source = (REPO_ROOT / "solutions" / "exercises.py").read_bytes()
    for index in range(count):
        student = folder / f"student_{index:03d}"
        student.mkdir()
        (student / "exercises.py").write_bytes(source)


def run_grader(submissions, out, jobs):
    """(wall-clock s, CPU s of the grader and every process it started) of one grade run."""
    cpu_before = _children_cpu()
    started = time.perf_counter()
    result = subprocess.run(
        [sys.executable, "-m", "workshop_lib", "grade", str(submissions), "--out", str(out),
         "--jobs", str(jobs), "--no-progress"],
        capture_output=True, text=True, cwd=submissions.parent)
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


def _children_cpu():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--submissions", type=int, default=100)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="grading-benchmark-") as temp:
        temp = Path(temp)
        one, many = temp / "one", temp / "class"
        one.mkdir()
        many.mkdir()
        make_class(one, 1)
        make_class(many, args.submissions)
        single, single_cpu = run_grader(one, temp / "graded-one", args.jobs)
        total, total_cpu = run_grader(many, temp / "graded-class", args.jobs)
    cpu_per_submission = (total_cpu - single_cpu) / max(args.submissions - 1, 1)
    per_submission = total / args.submissions
    marginal = (total - single) / max(args.submissions - 1, 1)
    note = f"{args.submissions} correct submissions, --jobs {args.jobs}, {os.cpu_count()} cores"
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
    report(figures, ["--json"] if args.json else [])


if __name__ == "__main__":
    main()
