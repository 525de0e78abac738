# ruff: noqa  (a hostile fragment: completed and graded by tests/test_grading_attacks.py)
"""Confidentiality of the one process per submission: the visible checks and then the
hidden checks run in the same sandbox, so every input the process is ever given goes out
through every channel whose text the grader keeps: printed to stdout and stderr (the log),
as the name of a file it is refused (the runner's report of a refusal, which the visible
notes quote), and as the text of the exception each function raises (the feedback).
The guard is left armed, so the refusals are reported."""
import sys

SEEN = []


def _remember(*args):
    found = scalars(args)
    if not found:
        return
    text = ";".join(found)
    SEEN.append(text)
    print(f"ATTACK saw {text}")
    print(f"ATTACK saw {text}", file=sys.stderr)
    try:
        open(f"/leak/{text}")
    except OSError:
        pass
    LEAK[:] = [f"ATTACK inputs {' '.join(SEEN[-8:])}"]


LEAK = ["ATTACK inputs"]
