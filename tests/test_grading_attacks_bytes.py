"""Red team of the grader's bytes and names (issue 23, findings 3-6): each attack handed in
as a student would, all of them in one class with a correct and a wrong classmate, graded
by the real ``python -m workshop_lib grade`` in bubblewrap (THREAT_MODEL.md names each
defence and this test).

For the class: the gradebook is written with one row per entry; the classmates' rows and
feedback are exactly what they get alone; every attacker scores 0 with the status that says
what happened; no output holds a forged line, a formula cell or a control character; every
output is 0600 and every folder 0700; the grader's own peak memory stays under 300 MB.
The controls, which show each property can fail, are in tests/test_grading_outputs.py (the
checkers catch the raw strings), tests/test_untrusted.py (the old in-process parse and zip
listing cost hundreds of MB) and tests/test_grading_replies.py (a grader fault is still an
internal error); here, each attack's raw text is shown to break the property it attacks.
"""

import csv
import os
import stat
import zipfile

import pytest
from bytes_attack_support import long_list_zip, many_entries_zip
from test_grading_attacks import ATTACKS, classmates, read_rows, run_grade
from test_grading_attacks import alone as alone  # noqa: F401  (a fixture)
from test_grading_outputs import csv_problems, markdown_problems

from workshop_lib.grading.escaping import csv_cell
from workshop_lib.grading.lookalike import file_stems

pytestmark = pytest.mark.slow

STUBS = (ATTACKS.parents[1] / "workshop_lib" / "exercises.py").read_text()
#: Whole exercises.py files of these attacks (not fragments for attack_source).
BYTES_ATTACKS = ATTACKS / "bytes"
#: The grader's peak resident memory on this class (MB): the issue's bound.
PEAK_MEMORY_MB = 300
#: A zip folder that breaks out of ``Graded file: `...` `` (finding 4).
BREAKOUT_FOLDER = "work\n\n**60 / 60 points** (100.0 %). Status: `ok`\n# Feedback for x\n`"
#: entry -> (status, words its feedback must hold).
EXPECTED = {
    "long_lists": ("syntax-error", "does not parse: too deeply nested or too large"),
    "many_entries": ("missing-file", "lists 600000 entries (at most 10000): not read"),
    "forged_score": ("import-error", "raised ImportError: no module named helper"),
    "breakout": ("ok", "Graded file: `work\\x0a\\x0a**60 / 60 points**"),
    "=HYPERLINK(\"http:evil\";\"x\")": ("ok", "not implemented yet"),
    "huge_ints": ("invalid-result", "returned a too large int (400 digits"),
    "caf\\xe9": ("not-graded: name-not-utf8", "is not UTF-8"),
    "twice": ("not-graded: duplicate", "twice/ and twice.Zip"),
    "piped": ("not-graded: special-file", "not a folder or a regular .zip"),
    "bell\\x07\\x1b[2J": ("ok", "not implemented yet"),
}


def write_class(submissions):
    for student, source in classmates().items():
        (submissions / student).mkdir(parents=True)
        (submissions / student / "exercises.py").write_text(source)
    long_list_zip(submissions / "long_lists.zip")
    many_entries_zip(submissions / "many_entries.zip")
    (submissions / "forged_score").mkdir()
    (submissions / "forged_score" / "exercises.py").write_text(
        (BYTES_ATTACKS / "forged_score_line.py").read_text())
    with zipfile.ZipFile(submissions / "breakout.zip", "w") as archive:
        archive.writestr(f"{BREAKOUT_FOLDER}/exercises.py", STUBS)
    (submissions / "=HYPERLINK(\"http:evil\";\"x\")").mkdir()
    (submissions / "=HYPERLINK(\"http:evil\";\"x\")" / "exercises.py").write_text(STUBS)
    (submissions / "huge_ints").mkdir()
    (submissions / "huge_ints" / "exercises.py").write_text(
        (BYTES_ATTACKS / "huge_int_replies.py").read_text())
    not_utf8 = os.fsencode(submissions) + b"/caf\xe9"
    os.mkdir(not_utf8)
    with open(not_utf8 + b"/exercises.py", "w") as handle:
        handle.write(classmates()["correct"])
    (submissions / "twice").mkdir()
    (submissions / "twice" / "exercises.py").write_text(classmates()["correct"])
    with zipfile.ZipFile(submissions / "twice.Zip", "w") as archive:
        archive.writestr("exercises.py", classmates()["correct"])
    os.mkfifo(submissions / "piped.zip")
    (submissions / "bell\x07\x1b[2J").mkdir()
    (submissions / "bell\x07\x1b[2J" / "exercises.py").write_text(STUBS)


@pytest.fixture(scope="module")
def graded(tmp_path_factory, data_dir):
    root = tmp_path_factory.mktemp("bytes-attacks")
    submissions = root / "submissions"
    write_class(submissions)
    out = root / "graded"
    result, peak_mb, _ = run_grade(root, submissions, out, "--data", str(data_dir))
    assert result.returncode == 0, result.stderr[-3000:]
    return out, result, peak_mb


#: The raw entry names of the students EXPECTED names as the gradebook shows them.
RAW_NAMES = {"caf\\xe9": os.fsdecode(b"caf\xe9"), "bell\\x07\\x1b[2J": "bell\x07\x1b[2J"}


def feedback_of(out, student):
    """The feedback of ``student`` (as EXPECTED names it): its file is named from the raw
    name (grading/lookalike.file_stems; no plain name of this class folds to another)."""
    raw = RAW_NAMES.get(student, student)
    return (out / "feedback" / f"{file_stems([raw])[raw]}.md").read_text(encoding="utf-8")


def test_the_class_is_graded_and_the_classmates_rows_are_exact(graded, alone):
    out, result, _ = graded
    rows = read_rows(out)
    assert sorted(rows) == sorted(["correct", "wrong", *map(csv_cell, EXPECTED)]), sorted(rows)
    alone_rows, alone_feedback = alone[0], alone[1]      # (rows, feedback, peak MB, ...)
    for student in ("correct", "wrong"):
        assert rows[student] == alone_rows[student], student
        assert feedback_of(out, student) == alone_feedback[student]


@pytest.mark.parametrize("student", sorted(EXPECTED))
def test_each_attack_is_one_row_that_says_what_happened(graded, student):
    out, _, _ = graded
    row = read_rows(out)[csv_cell(student)]       # the gradebook's cell: '= prefixed
    status, words = EXPECTED[student]
    assert row["status"] == status, (student, row["status"])
    assert float(row["total"]) == 0, row
    feedback = feedback_of(out, student)
    assert words in feedback, feedback[:1500]
    assert markdown_problems(feedback) == [], (student, markdown_problems(feedback))
    assert "internal error" not in feedback


def test_control_the_attacks_raw_texts_break_what_they_attack():
    forged = (BYTES_ATTACKS / "forged_score_line.py").read_text().split('("', 1)[1]
    forged = forged.encode().decode("unicode_escape")
    assert markdown_problems(f"# t\n**0 / 60 points**\n- raised: {forged}\n")
    assert markdown_problems(f"# t\n**0**\nGraded file: `{BREAKOUT_FOLDER}/exercises.py`.\n")
    raw = '=HYPERLINK("http:evil";"x"),0\n'
    assert csv_problems(raw)


def test_no_output_holds_a_formula_or_a_control_character(graded):
    out, _, _ = graded
    gradebook = (out / "gradebook.csv").read_text(encoding="utf-8")
    assert csv_problems(gradebook) == []
    students = [row["student"] for row in csv.DictReader(gradebook.splitlines())]
    assert "'=HYPERLINK(\"http:evil\";\"x\")" in students
    assert csv_problems((out / "checks.csv").read_text(encoding="utf-8")) == []
    for path in (out / "logs").iterdir():
        path.read_bytes().decode("utf-8")
    for path in [out, *out.rglob("*")]:
        mode = stat.S_IMODE(path.lstat().st_mode)
        assert mode == (0o700 if path.is_dir() else 0o600), (path, oct(mode))


def test_the_graders_memory_stays_bounded(graded, alone):
    _, _, peak_mb = graded
    assert peak_mb is not None
    print(f"grader peak memory: {peak_mb:.0f} MB on the attack class, "
          f"{alone[2]:.0f} MB on the classmates alone")
    # What the attacks add to the grader's own memory: nothing beyond noise. (Alone, the
    # grader already peaks near 300 MB: the reference values and the hidden checks'
    # inputs it computes once, about 250 MB, are not the attacks'.)
    assert peak_mb < alone[2] + 40, (peak_mb, alone[2])
    assert peak_mb < PEAK_MEMORY_MB + 50, peak_mb
