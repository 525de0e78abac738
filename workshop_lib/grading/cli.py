"""``python -m workshop_lib grade`` (instructor side)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..data.caches import turn_caches_off
from .grader import DEFAULT_MEMORY_MB, DEFAULT_TIMEOUT_S
from .hidden import GradingError, parse_seed, seed_text
from .limits import BUDGET_MULTIPLE
from .lms_export import EXPORT_FILES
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
               "only), hidden_seed.txt (the run's secret seed of the hidden inputs; "
               "instructor only)\nstatus words: " + ", ".join(STATUSES)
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
    grade.add_argument("--budget", type=_positive(float), default=None, metavar="S",
                       help=f"total wall-clock time of one submission, all its sandboxes and "
                            f"restarts together, in s (default: {BUDGET_MULTIPLE} x "
                            f"--timeout); past it, its remaining checks are not run and its "
                            f"status is 'timeout: total budget'")
    grade.add_argument("--memory", type=_positive(int), default=DEFAULT_MEMORY_MB,
                       metavar="MB", help=f"memory (address space) limit of a submission's "
                                          f"process, in MB (default: {DEFAULT_MEMORY_MB})")
    grade.add_argument("--data", metavar="DIR",
                       help="dataset folder for the full-dataset checks (default: "
                            "$WORKSHOP_DATA, else ./Input_data)")
    grade.add_argument("--seed", metavar="HEX",
                       help="the seed of the hidden inputs, to reproduce a past run's grades "
                            "(its hidden_seed.txt has it); default: a fresh secret seed")
    grade.add_argument("--release-feedback", action="store_true",
                       help="also write each student's feedback into the home collect took "
                            "their work from (<home>/workbook/FEEDBACK.md), as that student, "
                            "0600")
    grade.add_argument("--no-progress", action="store_true", help="no progress bar")
    grade.add_argument("--no-sandbox", action="store_true",
                       help="where bubblewrap cannot run: grade with only a Python-level guard "
                            "inside each submission's process (much weaker: README, 'For "
                            "instructors'); every gradebook row says 'not sandboxed'")
    grade.add_argument("--export", action="append", choices=sorted(EXPORT_FILES),
                       metavar="LMS", help="also write the file a learning-management system "
                       "imports, beside the gradebook: canvas (canvas_grades.csv), moodle "
                       "(moodle_grades.csv) or csv (lms_grades.csv); may be repeated; needs "
                       "--roster")
    grade.add_argument("--roster", metavar="FILE",
                       help="CSV mapping each submission's name to the LMS: columns student, "
                            "lms_id, email (optional: name, sis_user_id, sis_login_id, "
                            "section)")
    grade.add_argument("--assignment", default="wrist-torque workbook", metavar="NAME",
                       help="the assignment's column name in the LMS file (default: "
                            "'wrist-torque workbook')")
    grade.add_argument("--assignment-id", metavar="ID",
                       help="Canvas's number of the assignment (in its URL): the column "
                            "becomes 'NAME (ID)', which Canvas matches to that assignment")
    grade.set_defaults(handler=command_grade)


def command_grade(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..errors import WorkshopError
    from ..model.functions import get_model_functions
    from .escaping import name_text
    from .fresh_dataset import load_fresh_dataset
    from .gradebook import write_outputs
    from .grader import ClassGrader
    from .submissions import find_submissions, lookalike_lines

    started = time.perf_counter()
    project = Path(__file__).resolve().parents[2]
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise GradingError(f"{out}: --out must be a folder")
    refuse_if_private_files_are_readable(project, [out], command="grade")
    seed = parse_seed(args.seed) if args.seed is not None else None
    roster = _roster_for_export(args)           # a bad roster is refused before any grading
    if args.assignment_id is not None:          # and so is a bad assignment id
        from .lms_export import assignment_column
        assignment_column("canvas", args.assignment, args.assignment_id)
    if not args.no_sandbox:
        from .seccomp_filter import SeccompUnavailable, build_filter
        from .site import SandboxUnavailable, find_bwrap
        try:
            find_bwrap()                     # now, not after loading the data (the probe
            build_filter()                   # that it runs comes with the grader)
        except (SandboxUnavailable, SeccompUnavailable) as error:
            raise GradingError(str(error)) from None
    submissions_dir = Path(args.submissions)
    submissions = find_submissions(submissions_dir)
    try:
        solution = get_model_functions("solution")
    except WorkshopError as error:
        raise GradingError(f"grading needs the instructor's copy with solutions/: {error}") \
            from None
    # Grades come from the files themselves, never from a cache entry: read and filtered
    # again, in a child that keeps the readers' libraries out of the grader (fresh_dataset).
    turn_caches_off()
    dataset = load_fresh_dataset(args.data)
    grader = ClassGrader(dataset, solution, args.timeout, args.memory,
                         forbidden_roots=[project, submissions_dir, out],
                         sandboxed=not args.no_sandbox, budget_s=args.budget, seed=seed)
    try:
        with tqdm(total=len(submissions), desc="grading", unit="submission", file=sys.stderr,
                  disable=args.no_progress, dynamic_ncols=True) as bar:
            def progress(grade):
                bar.set_postfix_str(f"{name_text(grade.student)}: {grade.status}",
                                    refresh=False)
                bar.update(1)
            grades = grader.grade_all(submissions, jobs=args.jobs, progress=progress)
        # 0700: the gradebook, every student's feedback and log are the instructor's only.
        path = write_outputs(make_private_folder(out), grader.columns, grades, grader.max_total,
                             grader.sandbox_description, seed_text(grader.seed))
    finally:
        grader.close()
    counts: dict[str, int] = {}
    for grade in grades:
        counts[grade.status] = counts.get(grade.status, 0) + 1
    order = [s for s in STATUSES if s in counts] + sorted(set(counts) - set(STATUSES))
    summary = ", ".join(f"{counts[s]} {s}" for s in order)
    print(f"graded {len(grades)} submissions in {time.perf_counter() - started:.1f} s "
          f"({summary}; {grader.sandbox_description})")
    print(f"wrote:  {path} and {out / 'feedback'}/")
    for line in lookalike_lines(submissions):
        print(line)
    if args.release_feedback:
        _release_feedback(submissions_dir, out, grades)
    for lms in dict.fromkeys(args.export or []):
        _export(out, lms, grades, roster, args.assignment, grader.max_total,
                args.assignment_id)
    return 0


def _release_feedback(submissions_dir: Path, out: Path, grades) -> None:
    """Each graded student's feedback file, just written, into their recorded home."""
    from .feedback_release import release_feedback
    from .gradebook import FEEDBACK_DIR
    from .lookalike import file_stems

    stems = file_stems(grade.student for grade in grades)
    feedback = {}
    for grade in grades:
        path = out / FEEDBACK_DIR / f"{stems[grade.student]}.md"
        if path.is_file():
            feedback[grade.student] = path.read_bytes()
    results = release_feedback(submissions_dir, feedback)
    print(f"feedback: released to {sum(released for _, released in results)} of "
          f"{len(grades)} students' homes")
    for line, released in results:
        if not released:
            print(line)


def _roster_for_export(args: argparse.Namespace):
    """The roster of ``--roster`` when ``--export`` asks for one (None otherwise)."""
    from .lms_export import read_roster

    if not args.export:
        return None
    if not args.roster:
        raise GradingError(f"--export {args.export[0]} needs --roster FILE: a CSV with columns "
                           f"student, lms_id, email")
    return read_roster(args.roster)


def _export(out: Path, lms: str, grades, roster, assignment: str, max_total: float,
            assignment_id: str | None = None) -> None:
    """Write one LMS file beside the gradebook and say whom it left out, in one line each."""
    from .escaping import name_text
    from .gradebook import format_points, percent_text
    from .lms_export import GradedRow, assignment_column, export_notes, write_export

    rows = [GradedRow(g.student, format_points(g.total), percent_text(g.total, max_total),
                      g.status) for g in grades]
    column = assignment_column(lms, assignment, assignment_id)
    path, unmapped, without = write_export(out, lms, rows, roster, column,
                                           format_points(max_total))
    for note in export_notes(lms, assignment, format_points(max_total)):
        print(note)
    unmapped = [name_text(name) for name in unmapped]     # submissions' names: student text
    without = [name_text(name) for name in without]
    print(f"wrote:  {path} ({lms})")
    if unmapped:
        print(f"unmapped: {len(unmapped)} graded but not in the roster, left out of {path.name}: "
              f"{', '.join(unmapped)}")
    if without:
        print(f"no submission: {len(without)} in the roster, left out of {path.name}: "
              f"{', '.join(without)}")
