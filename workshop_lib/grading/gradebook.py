"""Write the grading run's outputs: gradebook.csv, checks.csv, feedback/, logs/.

Everything is first written into a staging folder inside ``--out``, then moved into place, the
gradebook last, with ``os.replace``: an interrupted or failed run leaves the previous
gradebook as it was. The content depends only on the submissions (sorted by student, fixed
number formats, no times or dates), so the same submissions give the same bytes.

- ``gradebook.csv``: ``student``, one column per check (points earned), ``total``,
  ``percent``, ``status``, ``sandbox`` (how the submission was isolated and limited, e.g.
  "bubblewrap sandbox; one cgroup v1 per submission: 2048 MB and 32 processes in all", or
  "not sandboxed" under ``--no-sandbox``).
- ``checks.csv``: each check's column, function, visible/hidden and maximum points.
- ``feedback/<student>.md``: for the student: the visible checks' messages and hints; for
  hidden checks only pass/fail and points. The file's stem is the raw student name when it
  is plain ASCII, else its display text and a digest of the raw name
  (:func:`.lookalike.file_stems`): no two students share a file.
- ``logs/<student>.log``: for the instructor only: the first 64 kB the submission printed
  (it may hold hidden inputs the submission printed, so never hand it out).
- ``hidden_seed.txt``: for the instructor only: the run's secret seed of the hidden inputs
  and the command that reproduces the run's grades with it. The one file that differs
  between two runs of the same submissions; every other byte depends on them alone.

Every string a student controls reaches these files only through :mod:`.escaping`: a
Markdown line is one line without control characters or backticks, where student text
outside the grader's code spans has every character that could open a Markdown construct
backslash-escaped (it renders as the literal text; the grader's own score line stays
bold), a CSV cell that starts
like a formula is prefixed with ``'``, a log keeps its lines but no other control
character. Every file is written mode 0600 and every folder 0700 (the feedback and logs are
the instructor's to hand out). One student's feedback that cannot be written costs that
file only: the gradebook is always written.
"""

from __future__ import annotations

import csv
import io
import os
import shutil
import sys
import tempfile
from pathlib import Path

from ..model.functions import EXERCISE_NAMES, EXERCISE_SECTIONS
from .escaping import csv_cell, log_text, markdown_text, neutralise
from .lookalike import MAX_CELL, file_stems
from .statuses import STATUS_TEXT

GRADEBOOK_NAME = "gradebook.csv"
SEED_NAME = "hidden_seed.txt"
CHECKS_NAME = "checks.csv"
FEEDBACK_DIR = "feedback"
LOGS_DIR = "logs"
#: Most characters of a submission's log (it keeps the first 64 kB printed).
LOG_CHARS = 64 * 1024
FILE_MODE = 0o600
FOLDER_MODE = 0o700


def format_points(value):
    """Points with at most two decimals, no trailing zeros: 2, 1.5, 0.33."""
    text = f"{value:.2f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def percent_text(total, max_total):
    """The percent column's text: one decimal."""
    return f"{100.0 * total / max_total if max_total else 0.0:.1f}"


def gradebook_text(columns, grades, max_total, sandbox="not sandboxed"):
    """The CSV text of the gradebook (one row per student, sorted)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["student"] + [c.check_id for c in columns] + ["total", "percent",
                                                                   "status", "sandbox"])
    for grade in grades:
        total = grade.total
        writer.writerow([csv_cell(grade.student, MAX_CELL)]
                        + [format_points(grade.items[c.check_id].points_earned) for c in columns]
                        + [format_points(total), percent_text(total, max_total),
                           csv_cell(grade.status),
                           csv_cell(sandbox)])
    return buffer.getvalue()


def checks_text(columns):
    """The CSV text of checks.csv: what each gradebook column is."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["check", "function", "kind", "points", "description"])
    for c in columns:
        writer.writerow([csv_cell(c.check_id), csv_cell(c.function),
                         "visible" if c.visible else "hidden", format_points(c.points),
                         csv_cell(c.label or c.check_id.rsplit(".", 1)[-1].replace("_", " "))])
    return buffer.getvalue()


def feedback_text(grade, columns, max_total):
    """Markdown feedback for one student: never a hidden input or expected value."""
    lines = [f"# Feedback for {markdown_text(grade.student)}", ""]
    lines.append(f"**{format_points(grade.total)} / {format_points(max_total)} points** "
                 f"({100.0 * grade.total / max_total if max_total else 0:.1f} %). "
                 f"Status: `{markdown_text(grade.status, place='code')}`: "
                 f"{STATUS_TEXT.get(grade.status, '')}.")
    if grade.source_path:
        lines.append(f"Graded file: `{markdown_text(grade.source_path, place='code')}`.")
    for note in grade.notes:
        lines.append(f"- {_one_line(note)}")
    for name in EXERCISE_NAMES:
        mine = [c for c in columns if c.function == name]
        earned = sum(grade.items[c.check_id].points_earned for c in mine)
        lines += ["", f"## {name} (section {EXERCISE_SECTIONS[name]}): "
                      f"{format_points(earned)} / {format_points(sum(c.points for c in mine))}",
                  ""]
        visible = [c for c in mine if c.visible]
        hidden = [c for c in mine if not c.visible]
        if visible:
            lines.append(f"Checks you can run yourself (`check(\"{name}\")` in the notebook):")
            lines.append("")
            for c in visible:
                item = grade.items[c.check_id]
                mark = {"passed": "✓", "partly": "◐", "failed": "✗"}[_outcome(item, c)]
                lines.append(f"- {mark} {c.label or c.check_id} "
                             f"({format_points(item.points_earned)} / {format_points(c.points)}): "
                             f"{_one_line(item.message)}")
                if item.hint and not item.passed:
                    lines.append(f"  - hint: {_one_line(item.hint)}")
        if hidden:
            lines += ["", "Hidden checks (further inputs, not shown):", ""]
            for c in hidden:
                item = grade.items[c.check_id]
                outcome = _outcome(item, c)
                mark = {"passed": "✓ passed", "partly": "◐ partly right",
                        "failed": "✗ failed"}[outcome]
                lines.append(f"- {c.check_id.split('.')[-1].replace('_', ' ')}: {mark} "
                             f"({format_points(item.points_earned)} / {format_points(c.points)})")
    return "\n".join(lines) + "\n"


def _outcome(item, column):
    """'passed', 'partly' (some of its points) or 'failed' (none): the word always agrees
    with the points beside it (partial credit read as "✗ failed (0.25 / 1)")."""
    if item.passed or (column.points and item.points_earned >= column.points):
        return "passed"
    return "partly" if item.points_earned > 0 else "failed"


def _one_line(text):
    """A grader's message (whose student parts crossed the boundary neutralised) as one
    Markdown line: its own code spans kept, the prose around them escaped."""
    return markdown_text(" ".join(str(text).split()), place="message")


def _write_file(path, data):
    """Create ``path`` (mode 0600, never through a link, never over a file)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, FILE_MODE)
    with os.fdopen(fd, "wb") as handle:
        handle.write(data)


def _write_student_files(grade, columns, max_total, feedback, logs, stem):
    """The feedback and log of one student (``stem``.md, ``stem``.log); an error costs only
    these (one line on stderr)."""
    try:
        _write_file(feedback / f"{stem}.md",
                    feedback_text(grade, columns, max_total).encode("utf-8"))
        if grade.log:
            _write_file(logs / f"{stem}.log",
                        log_text(grade.log, LOG_CHARS).encode("utf-8"))
    except (OSError, ValueError) as error:
        print(f"grade: the feedback of {neutralise(grade.student)!r} was not written "
              f"({type(error).__name__}: {neutralise(error, 200)}); its gradebook row "
              f"is written", file=sys.stderr)


def _replace_folder(staged, target):
    """Move ``staged`` to ``target``, replacing a previous ``target`` folder."""
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
        if old.exists():
            shutil.rmtree(old)
        os.replace(target, old)
    os.replace(staged, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def seed_file_text(seed):
    """hidden_seed.txt: the seed (as ``--seed`` takes it) and how to reproduce the run."""
    return (f"seed: {seed}\n"
            f"# the secret seed of this run's hidden inputs: keep it (instructors only) to "
            f"reproduce these grades with\n"
            f"#   python -m workshop_lib grade SUBMISSIONS --seed {seed}\n")


def write_outputs(out_dir, columns, grades, max_total, sandbox="not sandboxed", seed=None):
    """Write every output into ``out_dir`` (created if needed); the gradebook last.

    ``sandbox`` is the text of every row's ``sandbox`` column; ``seed`` (text, as ``--seed``
    takes it) is written to hidden_seed.txt.

    Returns the gradebook's path.
    """
    out_dir = Path(out_dir)
    if not out_dir.exists():
        out_dir.mkdir(parents=True, mode=FOLDER_MODE)
        os.chmod(out_dir, FOLDER_MODE)               # whatever the umask
    staging = Path(tempfile.mkdtemp(dir=out_dir, prefix=".grading-"))
    try:
        feedback = staging / FEEDBACK_DIR
        logs = staging / LOGS_DIR
        for folder in (feedback, logs):
            folder.mkdir(mode=FOLDER_MODE)
            os.chmod(folder, FOLDER_MODE)
        stems = file_stems(grade.student for grade in grades)
        for grade in grades:
            _write_student_files(grade, columns, max_total, feedback, logs,
                                 stems[grade.student])
        _write_file(staging / CHECKS_NAME, checks_text(columns).encode("utf-8"))
        if seed is not None:
            _write_file(staging / SEED_NAME, seed_file_text(seed).encode("utf-8"))
            os.replace(staging / SEED_NAME, out_dir / SEED_NAME)
        _write_file(staging / GRADEBOOK_NAME,
                    gradebook_text(columns, grades, max_total, sandbox).encode("utf-8"))
        _replace_folder(feedback, out_dir / FEEDBACK_DIR)
        _replace_folder(logs, out_dir / LOGS_DIR)
        os.replace(staging / CHECKS_NAME, out_dir / CHECKS_NAME)
        os.replace(staging / GRADEBOOK_NAME, out_dir / GRADEBOOK_NAME)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out_dir / GRADEBOOK_NAME
