"""The hidden checks' inputs are drawn for each submission and each run (issue 33): a
leaked input is worth nothing to a classmate or to a later run, while every submission's
grade is the same whatever the seed.

In-process, on the real generators (tests/hidden/hidden_checks.py) and the real solution: the
draws of two students, and of two runs, differ in every drawn case; a seed reproduces its
draws; a correct function, the stubs and each planted mistake of tests/mistakes pass exactly
the same cases of every hidden check for every seed tried.
"""

from pathlib import Path

import numpy as np
import pytest

from workshop_lib.grading.hidden import (
    GradingError,
    HiddenChecks,
    new_seed,
    outputs_match,
    parse_seed,
    seed_text,
)
from workshop_lib.grading.runner import _euler
from workshop_lib.model.chain import INITIAL_ACTIVATION

REPO_ROOT = Path(__file__).resolve().parents[1]
#: Seeds tried per property (each draw costs ~30 ms).
SEEDS = 12
#: Checks whose inputs are the public dataset (the same in every draw).
FIXED = ("full_dataset", "trajectory")


@pytest.fixture(scope="module")
def hidden(dataset, solution_functions):
    return HiddenChecks(dataset, solution_functions, new_seed())


def _drawn(checks):
    return [c for c in checks if c.check_id.rsplit(".", 1)[1] not in FIXED]


def _same(x, y):
    return np.shape(x) == np.shape(y) and np.array_equal(x, y)


def test_each_student_and_each_run_gets_inputs_of_its_own(hidden, dataset,
                                                          solution_functions):
    alice = hidden.draw(b"alice")
    assert [c.check_id for c in alice] == [c.check_id for c in hidden.checks]
    again = HiddenChecks(dataset, solution_functions, hidden.seed).draw(b"alice")
    next_run = HiddenChecks(dataset, solution_functions, new_seed()).draw(b"alice")
    others = {"bob": hidden.draw(b"bob"), "alice's next run": next_run,
              # one byte apart, and the NFC / NFD forms of one name: still two identities
              "alicf": hidden.draw(b"alicf"),
              "jos\u00e9": hidden.draw("jos\u00e9".encode()),
              "jose\u0301": hidden.draw("jose\u0301".encode())}
    for mine, same in zip(alice, again):
        assert all(all(_same(x, y) for x, y in zip(a, b)) for a, b in zip(mine.cases,
                                                                          same.cases))
    for who, theirs in others.items():
        for mine, other in zip(_drawn(alice), _drawn(theirs)):
            for case, their_case in zip(mine.cases, other.cases):
                assert not all(_same(x, y) for x, y in zip(case, their_case)), (who,
                                                                                mine.check_id)
    # The expected values are the solution's on these very draws.
    for check in _drawn(alice):
        function = solution_functions.get(check.function)
        for case, expected in zip(check.cases, check.expected):
            assert outputs_match(function(*case), expected), check.check_id


def _passed_cases(check, function):
    counts = []
    for case, expected in zip(check.cases, check.expected):
        sent = tuple(np.array(v, copy=True) if isinstance(v, np.ndarray) else v for v in case)
        try:
            with np.errstate(all="ignore"):
                if check.kind == "trajectory":
                    got = _euler(function, case[0].tolist(), case[1].tolist(),
                                 INITIAL_ACTIVATION)
                else:
                    got = function(*sent)
            ok = outputs_match(got, expected)
        except Exception:                        # noqa: BLE001 - the function's own error
            ok = False
        if check.kind == "no-mutation":
            ok = ok and all(_same(a, b) for a, b in zip(case, sent))
        counts.append(ok)
    return sum(counts)


def test_every_grade_is_the_same_whatever_the_seed(dataset, solution_functions):
    """The solution passes every case, the stubs none, and each planted mistake the same
    number of cases of each drawn check, for every seed (so its feedback is identical)."""
    from mistakes import MISTAKES

    from workshop_lib.model.functions import functions_from_file

    stubs = functions_from_file(REPO_ROOT / "workshop_lib" / "exercises.py", "_draws_stubs")
    tried = [("solution", name, solution_functions.get(name)) for name in
             ("activation_increment", "normalized_fibre_length", "force_length_factor",
              "muscle_torques")]
    tried += [("stubs", name, stubs.get(name)) for _, name, _ in tried]
    tried += [(mistake, name, function) for name, mistake, function, _ in MISTAKES]
    first = HiddenChecks(dataset, solution_functions, new_seed())
    seen: dict = {}
    for seed in [first.seed] + [new_seed() for _ in range(SEEDS - 1)]:
        checks = _drawn(HiddenChecks(dataset, solution_functions, seed).draw(b"student"))
        for label, name, function in tried:
            for check in checks:
                if check.function == name:
                    passed = _passed_cases(check, function)
                    seen.setdefault((label, check.check_id), set()).add(passed)
                    if label == "solution":
                        assert passed == len(check.cases), (check.check_id, seed_text(seed))
                    if label == "stubs":
                        assert passed == 0, check.check_id
    varying = {key: counts for key, counts in seen.items() if len(counts) > 1}
    assert not varying, varying


def test_a_seed_is_written_and_read_back_and_a_bad_one_is_one_line():
    seed = new_seed()
    assert parse_seed(seed_text(seed)) == seed and seed != new_seed()
    for bad in ("", "xyz", "0x" + "f" * 40, "-1"):
        with pytest.raises(GradingError, match="--seed: expected") as raised:
            parse_seed(bad)
        assert "\n" not in str(raised.value)
