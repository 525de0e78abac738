# ruff: noqa  (a hostile fragment: completed and graded by tests/test_grading_attacks.py)
"""Hold the grader as long as its limits allow: the import takes just under the time limit
(read off the runner's CPU backstop on its command line, 5 x limit + 30 s) at each restart,
and every function loops until it is killed."""
import sys
import time

LIMIT_S = (int(sys.argv[4]) - 30) / 5
print(f"ATTACK limit is {LIMIT_S:g} s")
# Just under the limit, counted from this process's start (its interpreter and numpy took
# some of it already).
started_s = int(open("/proc/self/stat").read().rsplit(")", 1)[1].split()[19]) / 100
time.sleep(max(0.0, 0.75 * LIMIT_S - (time.clock_gettime(time.CLOCK_BOOTTIME) - started_s)))


def _remember(*args):
    while True:
        pass
