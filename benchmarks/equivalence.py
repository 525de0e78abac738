"""Snapshot every output a refactoring must keep, and compare two snapshots (issue 21).

    python benchmarks/equivalence.py snapshot DIR     # with the tree to test on PYTHONPATH
    python benchmarks/equivalence.py compare BEFORE AFTER

Against main, from this tree:

    git archive main | tar -x -C /tmp/main
    EQUIVALENCE_ROOT=/tmp/main PYTHONPATH=/tmp/main python benchmarks/equivalence.py \
        snapshot /tmp/eq/before
    PYTHONPATH=. python benchmarks/equivalence.py snapshot /tmp/eq/after
    python benchmarks/equivalence.py compare /tmp/eq/before /tmp/eq/after

A snapshot holds the run's arrays (``run --model solution``, cache off), every visible check
result (the solution, the stubs, every planted mistake of ``tests/mistakes/``, the optional
exercise's mistakes) with its message, hint, score, points and status, the printed reports
(of the solution, the stubs, every planted mistake and the optional exercise),
the gradebook's columns, the hidden checks' ids, points, kinds and the bytes of their
inputs and expected outputs, and ``describe_exception``'s message and hint for one planted
function of each kind of exception it names. ``compare`` says which entries differ (arrays bit
for bit, results field by field) and exits 1 when one does. Not a benchmark: report.py skips
it.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

#: The tree whose workbook is snapshotted: this one, or $EQUIVALENCE_ROOT (e.g. an export of
#: main: ``git archive main | tar -x -C /tmp/main``, then run this file with it set).
ROOT = Path(os.environ.get("EQUIVALENCE_ROOT") or Path(__file__).resolve().parents[1])


def _result(result):
    return {"check_id": result.check_id, "function": result.function,
            "passed": bool(result.passed), "score": result.score, "points": result.points,
            "points_earned": round(result.score * result.points, 2),
            "message": result.message, "hint": result.hint, "status": str(result.status),
            "details": {key: str(value) for key, value in result.details.items()},
            "visible": result.visible}


def _digest(values):
    hasher = hashlib.sha256()
    for value in values:
        array = np.ascontiguousarray(np.asarray(value, dtype=np.float64))
        hasher.update(repr(array.shape).encode())
        hasher.update(array.tobytes())
    return hasher.hexdigest()


# One planted function per kind of exception ``describe_exception`` names (issue 21: its
# split must not change one message); each takes muscle_torques' (L, F_M).
def _if_on_array(L, F_M):
    if L > 0:
        return L * F_M
    return -L * F_M


def _broadcast(L, F_M):
    return L * np.ones(2) * F_M


def _matmul(L, F_M):
    return L @ F_M[:2]


def _caret(L, F_M):
    return L ^ 2


def _math_exp(L, F_M):
    import math
    return math.exp(L) * F_M


def _ellipsis(L, F_M):
    return L * ...


def _typo(L, F_M):
    return L * F_m  # noqa: F821


def _unknown_name(L, F_M):
    return L * force  # noqa: F821


def _attribute_typo(L, F_M):
    return np.multipy(L, F_M)


def _attribute(L, F_M):
    return L.no_such_thing


def _divides(L, F_M):
    return 1.0 / 0.0


def _recurses(L, F_M):
    return _recurses(L, F_M)


def _times_out(L, F_M):
    from workshop_lib.model.student_code import CallTimeout
    raise CallTimeout(0.5)


def _exits(L, F_M):
    raise SystemExit(3)


def _type_error(L, F_M):
    return float(L[0]) + "text"


def _ufunc_type_error(L, F_M):
    return np.add(L, np.array(["text"]))


def _silent(L, F_M):
    raise RuntimeError()


PLANTED_EXCEPTIONS = (_if_on_array, _broadcast, _matmul, _caret, _math_exp, _ellipsis, _typo,
                      _unknown_name, _attribute_typo, _attribute, _divides, _recurses,
                      _times_out, _exits, _type_error, _ufunc_type_error, _silent)


def _exception_messages() -> dict:
    """Each planted function's (exception type, message, hint) from describe_exception."""
    from workshop_lib.model.student_code import describe_exception

    L, F_M = np.array([0.01, -0.02, 0.03]), np.array([10.0, 20.0, 30.0])
    messages = {}
    for function in PLANTED_EXCEPTIONS:
        try:
            function(L, F_M)
        except BaseException as error:  # noqa: BLE001  (every kind is what is planted)
            messages[function.__name__] = [type(error).__name__,
                                           *describe_exception(function, error)]
            messages[f"{function.__name__}/unknown function"] = list(
                describe_exception(None, error))
    return messages


def snapshot(folder: Path) -> None:
    sys.path[:0] = [str(ROOT), str(ROOT / "tests")]
    from mistakes import MISTAKES
    from mistakes.optional import OPTIONAL_MISTAKES

    from workshop_lib.checks import check, check_all, run_checks, visible_checks
    from workshop_lib.data.reading import load_dataset
    from workshop_lib.grading.hidden import HiddenChecks
    from workshop_lib.model.functions import functions_from_file, solution_functions

    folder.mkdir(parents=True, exist_ok=True)
    subprocess.run([sys.executable, "-m", "workshop_lib", "run", "--model", "solution",
                    "--no-cache", "--out", str(folder / "run.npz")], check=True,
                   env=os.environ | {"PYTHONPATH": str(ROOT)})
    solution = solution_functions()
    stubs = functions_from_file(ROOT / "workshop_lib" / "exercises.py", "_equivalence_stubs")
    dataset = load_dataset()
    out = {"visible_checks": [list(row) for row in visible_checks()], "results": {},
           "reports": {}}
    out["reports"]["solution"] = str(check_all(solution))
    out["reports"]["stubs"] = str(check_all(stubs))
    for label, functions in (("solution", solution), ("stubs", stubs)):
        for name in [row[1] for row in visible_checks()][::3]:
            out["results"][f"{label}/{name}"] = [
                _result(r) for r in run_checks(name, functions.get(name), dataset)]
    for name, mistake, function, _ in MISTAKES:
        results = run_checks(name, function, dataset)
        out["results"][f"mistake/{name}/{mistake}"] = [_result(r) for r in results]
        out["reports"][f"mistake/{name}/{mistake}"] = str(check(name, {name: function},
                                                                dataset))
    for mistake, function, _ in OPTIONAL_MISTAKES:
        report = check("excitation_from_emg", {"excitation_from_emg": function})
        out["results"][f"optional/{mistake}"] = [_result(r) for r in report.results]
        out["reports"][f"optional/{mistake}"] = str(report)
    optional = check("excitation_from_emg", solution)
    out["results"]["optional/solution"] = [_result(r) for r in optional.results]
    out["hidden"] = [{"check_id": c.check_id, "function": c.function, "points": c.points,
                      "kind": c.kind, "cases": _digest(v for case in c.cases for v in case),
                      "expected": _digest(c.expected)}
                     # A fixed seed and entry name: the same draws in both snapshots.
                     for c in HiddenChecks(dataset, solution, 0).draw(b"equivalence")]
    out["exceptions"] = _exception_messages()
    (folder / "checks.json").write_text(json.dumps(out, indent=1, ensure_ascii=False),
                                        encoding="utf-8")
    print(f"snapshot in {folder}: {len(out['results'])} result lists, "
          f"{len(out['hidden'])} hidden checks")


def compare(before: Path, after: Path) -> int:
    differences = []
    old, new = np.load(before / "run.npz"), np.load(after / "run.npz")
    if sorted(old.files) != sorted(new.files):
        differences.append(f"run.npz arrays: {sorted(old.files)} vs {sorted(new.files)}")
    for key in sorted(set(old.files) & set(new.files)):
        a, b = old[key], new[key]
        if a.dtype != b.dtype or a.shape != b.shape or a.tobytes() != b.tobytes():
            differences.append(f"run.npz[{key}] differs")
    old_checks = json.loads((before / "checks.json").read_text(encoding="utf-8"))
    new_checks = json.loads((after / "checks.json").read_text(encoding="utf-8"))
    for section in sorted(set(old_checks) | set(new_checks)):
        a, b = old_checks.get(section), new_checks.get(section)
        if isinstance(a, dict) and isinstance(b, dict):
            for key in sorted(set(a) | set(b)):
                if a.get(key) != b.get(key):
                    differences.append(f"{section}[{key}]:\n  before {a.get(key)}\n"
                                       f"  after  {b.get(key)}")
        elif a != b:
            differences.append(f"{section} differs")
    for line in differences:
        print(line)
    print(f"{len(differences)} differences" if differences else "identical")
    return 1 if differences else 0


if __name__ == "__main__":
    command, *folders = sys.argv[1:]
    if command == "snapshot":
        snapshot(Path(folders[0]))
    else:
        sys.exit(compare(Path(folders[0]), Path(folders[1])))
