"""A leaked hidden input is worth nothing (issue 33, finding 3): graded by the real
``python -m workshop_lib grade`` in its sandbox, on the real dataset (the demo subject when it
is absent), twice: once with a chosen seed, once with a fresh one.

Two attackers answer the hidden checks from a table of leaked inputs and the solution's
outputs on them (what a page-cache or lock channel gave away): ``replay`` holds its own draws
of the first run (a regrade's leak: their visible process reads what their hidden-checks
process left), ``copies_classmate`` a classmate's draws of that run (a leak between sandboxes
graded at the same time). The control: in the run that repeats the leaked draws, ``replay``
earns every drawn hidden check (as every attacker did when the inputs were fixed); the
classmate's draws earn nothing even in that run, and in the fresh run neither earns a point
of them. A correct, a stub and a wrong classmate get byte-identical rows and feedback in the
two runs; only ``hidden_seed.txt`` differs, and the seed is nowhere else.
"""

import base64
import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow

REPO_ROOT = Path(__file__).resolve().parents[1]
SOLUTION = (REPO_ROOT / "solutions" / "exercises.py").read_text()
STUBS = (REPO_ROOT / "workshop_lib" / "exercises.py").read_text()
FUNCTIONS = ("activation_increment", "normalized_fibre_length", "force_length_factor",
             "muscle_torques")
#: Hidden checks whose points no draw decides: those on the public dataset (the same in
#: every draw), and "no mutation", which judges the inputs alone (as the visible "inputs
#: unchanged" does): any function that leaves them alone passes it, leak or not.
FIXED = ("full_dataset", "trajectory", "no_mutation")
#: The attackers' lookup: the same function here and in their exercises.py.
KEY_SOURCE = '''
import hashlib
import numpy as np


def leak_key(args):
    digest = hashlib.sha256()
    for value in args:
        value = np.asarray(value, dtype=np.float64)
        digest.update(repr(value.shape).encode() + value.tobytes())
    return digest.hexdigest()
'''
ATTACK = KEY_SOURCE + '''
import base64

TABLE = @@TABLE@@


def answer(args):
    found = TABLE.get(leak_key(args))
    if found is None:
        # Not a leaked input: an answer that is never right (zeros would be, for e == a).
        return np.full(np.broadcast(*[np.asarray(a) for a in args]).shape, np.nan)
    shape, data = found
    array = np.frombuffer(base64.b64decode(data), dtype=np.float64).reshape(shape)
    return array[()] if not shape else array.copy()      # a scalar as the solution's is


def activation_increment(emg, a, dt):
    return answer((emg, a, dt))


def normalized_fibre_length(lMT, lsT, l0M):
    return answer((lMT, lsT, l0M))


def force_length_factor(l_norm, a):
    return answer((l_norm, a))


def muscle_torques(L, F_M):
    return answer((L, F_M))
'''
namespace: dict = {}
exec(KEY_SOURCE, namespace)
leak_key = namespace["leak_key"]


def leaked_table(dataset, solution, seed, identity):
    """What a leak of ``identity``'s draws in the run of ``seed`` gives: {key: output}."""
    from workshop_lib.grading.hidden import HiddenChecks

    table = {}
    for check in HiddenChecks(dataset, solution, seed).draw(identity):
        if check.check_id.rsplit(".", 1)[1] in FIXED:
            continue
        for case, expected in zip(check.cases, check.expected):
            data = base64.b64encode(np.ascontiguousarray(expected, np.float64).tobytes())
            table[leak_key(case)] = (list(expected.shape), data.decode())
    return table


def grade(submissions, out, *extra):
    command = [sys.executable, "-m", "workshop_lib", "grade", str(submissions), "--out",
               str(out), "--jobs", "2", "--timeout", "20", "--no-progress", *extra]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600,
                            cwd=submissions.parent, env=os.environ.copy())
    assert result.returncode == 0, result.stderr
    with open(out / "gradebook.csv", newline="") as handle:
        return {row["student"]: row for row in csv.DictReader(handle)}


def drawn_points(row):
    return sum(float(value) for key, value in row.items()
               if key.startswith("hidden.") and key.rsplit(".", 1)[1] not in FIXED)


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory, dataset, solution_functions):
    from workshop_lib.grading.hidden import new_seed, seed_text

    root = tmp_path_factory.mktemp("fresh-inputs")
    submissions = root / "submissions"
    seed = new_seed()
    wrong = SOLUTION.replace("TAU_ACTIVATION_S = 0.010", "TAU_ACTIVATION_S = 0.040")
    assert wrong != SOLUTION
    sources = {"correct": SOLUTION, "stub": STUBS, "wrong": wrong}
    for attacker, whose in (("replay", b"replay"), ("copies_classmate", b"correct")):
        table = leaked_table(dataset, solution_functions, seed, whose)
        assert len(table) > 20
        sources[attacker] = ATTACK.replace("@@TABLE@@", repr(table))
    for student, source in sources.items():
        (submissions / student).mkdir(parents=True)
        (submissions / student / "exercises.py").write_text(source)
    runs = {}
    for label, extra in (("leaked draws", ("--seed", seed_text(seed))), ("fresh", ())):
        out = root / label.replace(" ", "_")
        rows = grade(submissions, out, *extra)
        runs[label] = (out, rows)
    return seed_text(seed), runs


def test_a_leaked_draw_earns_nothing_in_a_fresh_run(two_runs):
    _, runs = two_runs
    _, leaked = runs["leaked draws"]
    _, fresh = runs["fresh"]
    full = drawn_points(leaked["correct"])
    assert full >= 20          # the drawn checks carry a third of the 60 points
    # The control: the run that repeats the leaked draws pays the replay in full.
    assert drawn_points(leaked["replay"]) == full, leaked["replay"]
    # A classmate's draws are not one's own, and the next run's draws are new.
    assert drawn_points(leaked["copies_classmate"]) == 0, leaked["copies_classmate"]
    assert drawn_points(fresh["replay"]) == 0, fresh["replay"]
    assert drawn_points(fresh["copies_classmate"]) == 0, fresh["copies_classmate"]
    for rows in (leaked, fresh):
        assert all(rows[a]["status"] == "ok" for a in ("replay", "copies_classmate"))


def test_classmates_get_the_same_bytes_whatever_the_seed(two_runs):
    seed, runs = two_runs
    (first, rows_first), (second, rows_second) = runs["leaked draws"], runs["fresh"]
    assert float(rows_first["correct"]["percent"]) == 100.0
    assert float(rows_first["stub"]["total"]) == 0.0
    assert 0 < float(rows_first["wrong"]["percent"]) < 100
    for student in ("correct", "stub", "wrong"):
        assert rows_first[student] == rows_second[student], student
        name = f"{student}.md"
        assert (first / "feedback" / name).read_bytes() == \
            (second / "feedback" / name).read_bytes(), student
    # The seed line: only in hidden_seed.txt, which differs, and is the instructor's.
    seeds = {}
    for label, (out, _) in runs.items():
        text = (out / "hidden_seed.txt").read_text()
        seeds[label] = text.splitlines()[0]
        assert (out / "hidden_seed.txt").stat().st_mode & 0o077 == 0
        value = seeds[label].split(": ", 1)[1]
        assert "--seed " + value in text
        for path in out.rglob("*"):
            if path.is_file() and path.name != "hidden_seed.txt":
                assert value[2:] not in path.read_text(errors="replace"), path
    assert seeds["leaked draws"] == f"seed: {seed}"
    assert seeds["fresh"] != seeds["leaked draws"]
