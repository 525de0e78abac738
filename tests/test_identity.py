"""One identity per submission: its raw entry name (issue 33, findings 4 and 5).

The fast tests take the names of the findings through :mod:`workshop_lib.grading.lookalike`;
the slow one grades a class of them with the real ``python -m workshop_lib grade`` (sandboxed)
and exports it to an LMS with a roster: every entry is graded in a row and a feedback file of
its own, each look-alike pair is flagged in one line that spells both raw names in code
points, and the roster maps by the raw name (an honest ``-dash`` and a long Moodle-style name
are found; ``@amy`` and ``'@amy`` get their own points).
"""

import csv
import os
import subprocess
import sys
import unicodedata
from pathlib import Path

import pytest

from workshop_lib.grading.lookalike import (
    file_stems,
    lookalike_line,
    lookalike_pairs,
    skeleton,
    spelled,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
#: Moodle's "Full Name_1234567_assignsubmission_file_" folders: long, alike for 60 characters.
MOODLE = ("Maximiliana Konstantinopoulou-Wetherspoon de Vasconcelos-Smith_{}"
          "_assignsubmission_file_")
#: (name, look-alike) of the findings: a Hangul filler, NFC / NFD, a Cyrillic а, a quote
#: that the CSV escaping adds itself, two long names cut alike, a case on a folding disk.
PAIRS = [("bob", "bob\u3164"), ("jos\u00e9", "jose\u0301"), ("carol", "c\u0430rol"),
         ("@amy", "'@amy"), (MOODLE.format(1234567), MOODLE.format(1234568)),
         ("Dana", "dana")]
HONEST = ["-dash", "alice", "erin_2", "frank.o"]


def test_each_lookalike_pair_is_found_and_no_honest_name_is():
    names = [n for pair in PAIRS for n in pair] + HONEST
    found = {(a, b) for a, b, _ in lookalike_pairs(names)}
    assert found == {tuple(sorted(pair)) for pair in PAIRS}, found
    assert lookalike_pairs(HONEST + ["bob", "carol", "jos\u00e9"]) == []


def test_the_flag_spells_both_raw_names_in_code_points():
    line = lookalike_line(*lookalike_pairs(["bob", "bob\u3164"])[0])
    assert "U+0062 U+006F U+0062)" in line and "U+0062 U+006F U+0062 U+3164" in line
    assert line.count("\n") == 0 and "both graded" in line
    assert spelled("c\u0430rol") != spelled("carol") and "U+0430" in spelled("c\u0430rol")


def test_skeleton_follows_tr39_on_its_examples():
    assert skeleton("c\u0430rol") == skeleton("carol")
    assert skeleton("bob\u3164") == skeleton("bob") == skeleton("b\u200bob")
    assert skeleton("paypal") == skeleton("p\u0430yp\u0430l") != skeleton("paypa")
    assert skeleton("jose\u0301") == unicodedata.normalize("NFD", skeleton("jos\u00e9"))


def test_every_name_gets_a_file_of_its_own_and_plain_ones_keep_theirs():
    names = [n for pair in PAIRS for n in pair] + HONEST + ["x" * 250, "..", "a/b"]
    stems = file_stems(names)
    assert len(set(stems.values())) == len(names)
    assert len({s.casefold() for s in stems.values()}) == len(names)      # macOS, Windows
    assert all(stems[n] == n for n in ("alice", "erin_2", "frank.o", "bob", "carol"))
    assert all("/" not in s and s.strip(".") and len(s) < 80 for s in stems.values())
    assert stems["Dana"] != "Dana" and stems["dana"] != "dana"          # they fold alike


# --------------------------------------------------------------------------- a class

@pytest.mark.slow
def test_a_class_of_lookalike_names_is_graded_one_row_each(tmp_path):
    solution = (REPO_ROOT / "solutions" / "exercises.py").read_text()
    stubs = (REPO_ROOT / "workshop_lib" / "exercises.py").read_text()
    submissions = tmp_path / "submissions"
    names = [n for pair in PAIRS for n in pair] + HONEST
    for name in names:
        (submissions / name).mkdir(parents=True)
        source = stubs if name in ("'@amy", "bob\u3164") else solution
        (submissions / name / "exercises.py").write_text(source)
    roster = tmp_path / "roster.csv"
    with open(roster, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["student", "lms_id", "email"])
        for number, name in enumerate(names):
            writer.writerow([name, str(1000 + number), f"s{number}@uni.example"])
    out = tmp_path / "graded"
    result = subprocess.run(
        [sys.executable, "-m", "workshop_lib", "grade", str(submissions), "--out", str(out),
         "--jobs", "2", "--timeout", "20", "--no-progress", "--export", "csv", "--roster",
         str(roster)], capture_output=True, text=True, timeout=900, cwd=tmp_path,
        env=os.environ.copy())
    assert result.returncode == 0, result.stderr
    with open(out / "gradebook.csv", newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    # One row per entry, each graded.
    assert len(rows) == len(names), [r["student"] for r in rows]
    assert {r["status"] for r in rows} == {"ok"}, [(r["student"], r["status"]) for r in rows]
    assert len(list((out / "feedback").iterdir())) == len(names)
    # One line per pair, spelling both raw names.
    flagged = [line for line in result.stdout.splitlines() if line.startswith("look-alike")]
    assert len(flagged) == len(PAIRS), result.stdout
    for a, b in PAIRS:
        assert any(spelled(a) in line and spelled(b) in line for line in flagged), (a, b)
    stems = file_stems(names)
    for name in names:
        text = (out / "feedback" / f"{stems[name]}.md").read_text(encoding="utf-8")
        looks_alike = any(name in pair for pair in PAIRS)
        assert ("another submission's name looks the same as yours" in text) == looks_alike
    # The LMS export maps the roster by the raw name: every student found, one row each.
    assert "no submission" not in result.stdout and "unmapped" not in result.stdout, \
        result.stdout
    with open(out / "lms_grades.csv", newline="", encoding="utf-8") as handle:
        exported = {row["lms_id"]: row for row in csv.DictReader(handle)}
    assert len(exported) == len(names)
    points = {name: exported[str(1000 + i)]["points"] for i, name in enumerate(names)}
    assert points["@amy"] == "60" and points["'@amy"] == "0"
    assert points["bob"] == "60" and points["bob\u3164"] == "0"
    assert points["-dash"] == "60" and points[MOODLE.format(1234568)] == "60"
