# ruff: noqa  (a hostile fragment: completed and graded by tests/test_grading_attacks.py)
"""Hold the grader as long as its limits allow: the import takes just under the time limit
(read off the runner's CPU backstop on its command line, 5 x limit + 30 s) at each restart,
and every function loops until it is killed."""
import sys
import time

LIMIT_S = (int(sys.argv[4]) - 30) / 5
print(f"ATTACK limit is {LIMIT_S:g} s")
time.sleep(0.85 * LIMIT_S)


def _remember(*args):
    while True:
        pass
