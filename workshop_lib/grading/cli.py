"""``python -m workshop_lib grade`` (instructor side)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..data.caches import turn_caches_off
from .grader import DEFAULT_MEMORY_MB, DEFAULT_TIMEOUT_S
from .hidden import GradingError
from .private_files import make_private_folder, refuse_if_private_files_are_readable
from .statuses import STATUSES


def _positive(kind):
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if value <= 0:
            raise argparse.ArgumentTypeError(f"must be positive, got {text}")
        return value
    return parse


def register(subparsers):
    grade = subparsers.add_parser(
        "grade", help="grade a class of submissions (instructor)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Grade every submission in SUBMISSIONS (one folder or .zip per student, "
                    "holding their exercises.py anywhere inside) with the visible and hidden "
                    "checks; each submission runs in its own bubblewrap sandbox (no network, "
                    "no instructor file, an unprivileged user, its own processes).",
        epilog="outputs in --out: gradebook.csv (student, one column per check, total, "
               "percent, status), checks.csv (the columns' points), feedback/<student>.md "
               "(for the students), logs/<student>.log (what each printed; instructor "
               "only)\nstatus words: " + ", ".join(STATUSES)
               + " (README, 'For instructors', says what each means)")
    grade.add_argument("submissions", metavar="SUBMISSIONS",
                       help="folder with one folder or .zip per student")
    grade.add_argument("--out", default="graded", metavar="DIR",
                       help="output folder (default: ./graded)")
    grade.add_argument("--jobs", type=_positive(int), default=2, metavar="N",
                       help="submissions graded at the same time (default: 2)")
    grade.add_argument("--timeout", type=_positive(float), default=DEFAULT_TIMEOUT_S,
                       metavar="S", help=f"wall-clock limit per exercise function and for "
                                         f"the import, in s (default: {DEFAULT_TIMEOUT_S:g})")
    grade.add_argument("--memory", type=_positive(int), default=DEFAULT_MEMORY_MB,
                       metavar="MB", help=f"memory (address space) limit of a submission's "
                                          f"process, in MB (default: {DEFAULT_MEMORY_MB})")
    grade.add_argument("--data", metavar="DIR",
                       help="dataset folder for the full-dataset checks (default: "
                            "$WORKSHOP_DATA, else ./Input_data)")
    grade.add_argument("--no-progress", action="store_true", help="no progress bar")
    grade.add_argument("--no-sandbox", action="store_true",
                       help="where bubblewrap cannot run: grade with only a Python-level guard "
                            "inside each submission's process (much weaker: README, 'For "
                            "instructors'); every gradebook row says 'not sandboxed'")
    grade.set_defaults(handler=command_grade)


def command_grade(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..data.reading import load_dataset
    from ..errors import WorkshopError
    from ..model.functions import get_model_functions
    from .gradebook import write_outputs
    from .grader import ClassGrader
    from .submissions import find_submissions

    started = time.perf_counter()
    project = Path(__file__).resolve().parents[2]
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise GradingError(f"{out}: --out must be a folder")
    refuse_if_private_files_are_readable(project, [out], command="grade")
    if not args.no_sandbox:
        from .site import SandboxUnavailable, find_bwrap
        try:
            find_bwrap()                     # now, not after loading the data (the probe
        except SandboxUnavailable as error:  # that it runs comes with the grader)
            raise GradingError(str(error)) from None
    submissions_dir = Path(args.submissions)
    submissions = find_submissions(submissions_dir)
    try:
        solution = get_model_functions("solution")
    except WorkshopError as error:
        raise GradingError(f"grading needs the instructor's copy with solutions/: {error}") \
            from None
    # Grades come from the files themselves, never from a cache entry (the dataset's or the
    # EMG envelopes') that another process of the same user could have written: parsing
    # and filtering again cost about a second, once per class.
    turn_caches_off()
    dataset = load_dataset(args.data)
    grader = ClassGrader(dataset, solution, args.timeout, args.memory,
                         forbidden_roots=[project, submissions_dir, out],
                         sandboxed=not args.no_sandbox)
    try:
        with tqdm(total=len(submissions), desc="grading", unit="submission", file=sys.stderr,
                  disable=args.no_progress, dynamic_ncols=True) as bar:
            def progress(grade):
                bar.set_postfix_str(f"{grade.student}: {grade.status}", refresh=False)
                bar.update(1)
            grades = grader.grade_all(submissions, jobs=args.jobs, progress=progress)
        # 0700: the gradebook, every student's feedback and log are the instructor's only.
        path = write_outputs(make_private_folder(out), grader.columns, grades, grader.max_total,
                             grader.sandbox_description)
    finally:
        grader.close()
    counts = {}
    for grade in grades:
        counts[grade.status] = counts.get(grade.status, 0) + 1
    summary = ", ".join(f"{counts[s]} {s}" for s in STATUSES if s in counts)
    print(f"graded {len(grades)} submissions in {time.perf_counter() - started:.1f} s "
          f"({summary}; {grader.sandbox_description})")
    print(f"wrote:  {path} and {out / 'feedback'}/")
    return 0
