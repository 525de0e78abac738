"""Every string a student controls, at its worst, written through every output of a grading
run (gradebook.csv, checks.csv, feedback/*.md, logs/*.log) by the real writer, and read back
(issue 23, findings 4 and 6; THREAT_MODEL.md, "Outputs").

Each property is checked by a reader that a control shows to catch the raw string, so no
test here can pass because its checker sees nothing.
"""

import csv
import io
import stat
import unicodedata

import pytest

from workshop_lib.checks.outcome import CheckResult
from workshop_lib.grading.escaping import (
    FORMULA_STARTS,
    MAX_LINE_CHARS,
    csv_cell,
    markdown_text,
    name_text,
    neutralise,
)
from workshop_lib.grading.gradebook import write_outputs
from workshop_lib.grading.grader import ColumnSpec, SubmissionGrade
from workshop_lib.grading.statuses import STATUS_TEXT, STATUSES, Status, worst
from workshop_lib.grading.untrusted import MAX_CHILD_TEXT, child_text, reply_number

#: The forged score line of finding 4, as an import error's message carries it.
FORGED = ("oops\n\n**60 / 60 points** (100.0 %). Status: `ok`: your code ran to the end.\n"
          "# Feedback for someone else\r\n- ✓ everything")
#: A name of each kind a student controls: formula starts, control characters, terminal
#: escapes, bidi override, backticks, a name that is not UTF-8 (os.listdir's surrogates).
NAMES = ["=HYPERLINK(\"http://evil\")", "+1", "-2+3", "@SUM(A1)", "\tx", "\rx",
         "a\nb`**60 / 60 points**`", "\x1b[31mred\x1b[0m", "abc\u202edcba", "caf\udce9",
         "x" * 400]
#: What a submission prints: terminal escapes, a carriage return, bytes that are not UTF-8.
PRINTED = b"\x1b]0;owned\x07ATTACK one\r\nATTACK \xff\xfe two\n\x1b[2J" + b"y" * 70_000


def control_characters(text, allowed=""):
    return [c for c in text if c not in allowed
            and unicodedata.category(c) in ("Cc", "Cf", "Zl", "Zp", "Cs")]


def markdown_problems(text):
    """Why a feedback file is not the grader's alone: forged lines, control characters,
    unbalanced code spans, a line too long."""
    problems = []
    lines = text.split("\n")
    if sum(line.startswith("**") for line in lines) != 1:
        problems.append("not exactly one score line")
    if sum(line.startswith("# ") for line in lines) != 1:
        problems.append("not exactly one title")
    if sum(line.startswith("Graded file:") for line in lines) > 1:
        problems.append("two graded-file lines")
    for line in lines:
        if control_characters(line):
            problems.append(f"control characters in {line[:40]!r}")
        if line.startswith("Graded file:") and line.count("`") != 2:
            problems.append("graded file breaks out of its code span")
        if len(line) > 4 * MAX_LINE_CHARS:
            problems.append("unbounded line")
    return problems


def csv_problems(text):
    problems = []
    for row in csv.reader(io.StringIO(text)):
        for cell in row:
            if cell.startswith(FORMULA_STARTS):
                problems.append(f"formula cell {cell[:20]!r}")
            if control_characters(cell):
                problems.append(f"control characters in {cell[:20]!r}")
    return problems


def test_each_checker_catches_the_raw_strings():
    """The control: written as they are, the worst strings break every property."""
    raw_feedback = f"# Feedback for x\n\n**1 / 60 points**\n- importing raised: {FORGED}\n"
    assert markdown_problems(raw_feedback)
    assert markdown_problems("# t\n**1**\nGraded file: `a\nb`**60`.\n")
    raw_csv = io.StringIO()
    csv.writer(raw_csv).writerows([[name] for name in NAMES])
    assert len(csv_problems(raw_csv.getvalue())) >= len(FORMULA_STARTS)
    assert control_characters(PRINTED.decode("utf-8", "surrogateescape"), "\n\t")


@pytest.mark.parametrize("value", NAMES + [FORGED, PRINTED])
def test_one_function_neutralises_every_kind(value):
    sent = value.decode("utf-8", "replace") if isinstance(value, bytes) else value
    # (markdown_text's bound is before its backslash escapes, which at most double it.)
    for text, bound in ((markdown_text(value), 2 * MAX_LINE_CHARS), (name_text(value), 60),
                        (csv_cell(value), MAX_LINE_CHARS + 1),
                        (child_text(sent), MAX_CHILD_TEXT)):
        assert not control_characters(text) and "\n" not in text
        assert len(text) <= bound + 1                 # + the ellipsis
    assert "`" not in markdown_text(value) and "`" not in name_text(value)
    assert not csv_cell(value).startswith(FORMULA_STARTS)
    # Idempotent: text that crossed once is kept as it is by the writers.
    assert neutralise(markdown_text(value, place="code")) == markdown_text(value, place="code")


def test_bytes_that_are_not_utf8_are_backslash_escapes():
    assert name_text("caf\udce9") == "caf\\xe9" and name_text(b"caf\xe9") == "caf\\xe9"
    assert csv_cell("=1+1") == "'=1+1" and csv_cell("\t=1") == "'\\x09=1"
    assert markdown_text("a\nb") == "a\\x0ab"


def _grades(columns):
    grades = []
    for index, name in enumerate(NAMES):
        student = name_text(name)                     # as find_submissions names it
        items = {c.check_id: CheckResult(c.check_id, c.function, False, 0.0, c.points,
                                         child_text(FORGED), child_text(FORGED))
                 for c in columns}
        grades.append(SubmissionGrade(f"{index:02d}{student}", "import-error", items,
                                      [f"importing exercises.py raised ImportError: "
                                       f"{child_text(FORGED)}"], name_text(name, 300),
                                      PRINTED))
    return grades


@pytest.fixture
def columns():
    from workshop_lib.checks import visible_checks

    return [ColumnSpec(check_id, function, points, True, label)
            for check_id, function, points, label in visible_checks()]


def test_worst_strings_through_every_output(tmp_path, columns):
    out = tmp_path / "graded"
    grades = _grades(columns)
    write_outputs(out, columns, grades, 20.0, "=not sandboxed")
    gradebook = (out / "gradebook.csv").read_text(encoding="utf-8")
    assert csv_problems(gradebook) == []
    rows = list(csv.DictReader(io.StringIO(gradebook)))
    assert [row["student"] for row in rows] == [g.student for g in grades]
    assert all(row["status"] == "import-error" for row in rows)
    assert csv_problems((out / "checks.csv").read_text(encoding="utf-8")) == []
    feedback = sorted((out / "feedback").iterdir())
    assert len(feedback) == len(grades)
    for path in feedback:
        assert markdown_problems(path.read_text(encoding="utf-8")) == [], path.name
    for path in (out / "logs").iterdir():
        log = path.read_bytes().decode("utf-8")       # strict: valid UTF-8
        assert control_characters(log, "\n\t") == []
        assert "ATTACK one" in log and "\\xff\\xfe two" in log
        assert len(log) <= 64 * 1024 + 1
    # The instructor's alone: files 0600, folders 0700.
    for path in [out, *out.rglob("*")]:
        mode = stat.S_IMODE(path.stat().st_mode)
        assert mode == (0o700 if path.is_dir() else 0o600), (path, oct(mode))


def test_a_name_no_file_system_takes_still_gets_its_own_feedback(tmp_path, columns, capfd):
    grades = _grades(columns)[:2]
    # A name no file system takes (300 bytes): find_submissions never makes one; its
    # feedback's name is its display (cut) and a digest of the raw name, and its gradebook
    # cell the whole name.
    grades.append(SubmissionGrade("z" * 300, "ok", grades[0].items, [], "", b""))
    write_outputs(tmp_path, columns, grades, 20.0)
    rows = list(csv.DictReader(open(tmp_path / "gradebook.csv", newline="")))
    assert [row["student"] for row in rows] == [g.student for g in grades]
    files = sorted(p.name for p in (tmp_path / "feedback").iterdir())
    assert len(files) == 3 and all(len(name) < 80 for name in files), files
    assert "was not written" not in capfd.readouterr().err


def test_statuses_are_one_enum_with_unchanged_words():
    assert [str(s) for s in STATUSES][:9] == [
        "forbidden", "protocol-error", "timeout", "timeout: total budget", "memory", "crash",
        "syntax-error", "import-error", "missing-file"]
    assert set(STATUS_TEXT) == set(Status) and STATUSES[-2:] == ("output-limit", "ok")
    assert worst("ok", "invalid-result", "output-limit") == "invalid-result"
    assert f"{Status.NOT_GRADED_DUPLICATE}" == "not-graded: duplicate"


def test_a_reply_beyond_the_float_range_is_not_a_number():
    value = reply_number(10**399)
    assert type(value).__name__.startswith("too large int (400 digits")
    with pytest.raises(TypeError):
        float(value)
    assert reply_number(10**300) == 1e300 and reply_number(-3) == -3.0
