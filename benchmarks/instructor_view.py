"""Benchmark: the instructor's live view with a class checking at once (issue 26).

    python benchmarks/instructor_view.py --students N [--checks K] [--json [FILE]] [--env DIR]

Installs a class with the README's scripts in a temporary folder (N temporary system users),
starts the hub on 127.0.0.1 with its class-view service, logs every student in, pulls the
workbook and opens notebook 01's kernel with its setup cells run. Then:

- ``check_overhead_ms_median``: in one student's kernel, the median time of
  ``check("activation_increment")`` with reporting on minus the median with it off
  (``WORKSHOP_CLASS_VIEW_URL`` unset), alternated (a difference of two medians: noisy on a
  busy machine), and ``report_call_ms_median``, the time of the one call the check makes
  (building the records and starting the thread that sends them), median of 50;
- all N students run K checks each at the same moment; an instructor's session polls
  ``api/summary`` as the page does (every 0.25 s here, to time it finely), and
  ``page_update_p95_s`` is the 95th percentile, over the checks, of the time from a check's
  end to the first summary that counts it; ``records_lost`` is the number of checks the
  summary never counted (after 30 s).

``--json FILE`` writes ``students``, ``records_lost``, ``page_update_p95_s``,
``check_overhead_ms_median`` (and the rest); ``--json`` alone prints benchmarks/report.py's
figures. Targets: check overhead <= 10 ms median; page update p95 <= 3 s with 30-60
students; 0 records lost. Needs root, useradd, git and configurable-http-proxy; without them
it exits with code 3 and says why.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from _common import NOT_RUN_EXIT, Figure, report  # noqa: E402
from hub_support import (  # noqa: E402
    EXERCISES,
    NOTEBOOK_01,
    SOLUTION_FILE,
    ClassHub,
    Student,
    hub_missing_reason,
    is_check_cell,
)

TARGETS = {"check_overhead_ms_median": 10.0, "page_update_p95_s": 3.0}
#: The kernel's own timing of one check, printed as a number of ms.
TIMED_CHECK = """
import os, time
from workshop_lib.checks.report import check
_url = os.environ.get("WORKSHOP_CLASS_VIEW_URL")
def _timed(on):
    if on:
        os.environ["WORKSHOP_CLASS_VIEW_URL"] = _url
    else:
        os.environ.pop("WORKSHOP_CLASS_VIEW_URL", None)
    started = time.perf_counter()
    check("activation_increment")
    return (time.perf_counter() - started) * 1e3
_on, _off = [], []
for _ in range({runs}):
    _off.append(_timed(False)); _on.append(_timed(True))
os.environ["WORKSHOP_CLASS_VIEW_URL"] = _url
from workshop_lib.checks.class_record import report_checks
_results = check("activation_increment").results
_direct = []
for _ in range(50):
    started = time.perf_counter()
    report_checks(_results)
    _direct.append((time.perf_counter() - started) * 1e3)
print(sorted(_on)[len(_on) // 2] - sorted(_off)[len(_off) // 2], sorted(_direct)[25])
"""


def prepare(hub, name):
    """A student logged in, the workbook pulled, notebook 01's setup run, the solution saved."""
    student = Student(hub, name)
    student.login(timeout=300)
    student.pull(hub.class_dir / "workbook.git", timeout=300)
    kernel = student.open_notebook(NOTEBOOK_01, timeout=300)
    for code in student.cells(NOTEBOOK_01):
        if is_check_cell(code):
            break
        status, _, error = kernel.execute(code, timeout=300)
        if status != "ok":
            raise RuntimeError(f"{name}: a setup cell of notebook 01 failed: {error}")
    student.save_file(EXERCISES, SOLUTION_FILE.read_text(encoding="utf-8"))
    return student, kernel


class SummaryPoller(threading.Thread):
    """The instructor's page: the summary's record count, with the time it was first seen."""

    def __init__(self, hub, interval=0.25):
        super().__init__(daemon=True)
        import requests
        self.http = requests.Session()
        self.url = f"{hub.url}/services/class-view/api/summary"
        login = f"{hub.url}/hub/login"
        self.http.get(login, timeout=60)
        xsrf = next((c.value for c in self.http.cookies if c.name == "_xsrf"), "")
        instructor = hub.admins[0]
        self.http.post(login, data={"username": instructor,
                                    "password": hub.passwords[instructor], "_xsrf": xsrf},
                       timeout=60, allow_redirects=False)
        self.interval = interval
        self.seen = []                 # (monotonic time, record count)
        self.stopped = threading.Event()

    def count(self):
        response = self.http.get(self.url, timeout=30)
        response.raise_for_status()
        return response.json()["records"]

    def run(self):
        while not self.stopped.wait(self.interval):
            try:
                self.seen.append((time.monotonic(), self.count()))
            except Exception:  # noqa: BLE001 - a missed poll is a later first sight
                continue

    def first_time_at_least(self, count):
        return next((at for at, seen in self.seen if seen >= count), None)


def run(students, checks, overhead_runs, env=None):
    hub = ClassHub(students, handout="git", env=env, instructors=1)
    try:
        hub.install()
        hub.start(timeout=300)
        with ThreadPoolExecutor(max_workers=min(students, 16)) as pool:
            ready = list(pool.map(lambda name: prepare(hub, name), hub.names))
        poller = SummaryPoller(hub)
        _, kernel = ready[0]
        status, text, error = kernel.execute(TIMED_CHECK.format(runs=overhead_runs), 600)
        if status != "ok":
            raise RuntimeError(f"the timed check failed: {error}")
        overhead_ms, direct_ms = map(float, text.strip().splitlines()[-1].split())
        poller.start()
        # Every student's K checks at the same moment; the end time of each check.
        ends = []
        lock = threading.Lock()

        def checking(pair):
            _, kernel = pair
            for _ in range(checks):
                status, _, error = kernel.execute('check("activation_increment")', 300)
                with lock:
                    ends.append(time.monotonic())
                if status != "ok":
                    raise RuntimeError(error)

        time.sleep(3)                 # the timed checks' own reports arrive first
        start_count = poller.count()
        with ThreadPoolExecutor(max_workers=students) as pool:
            list(pool.map(checking, ready))
        expected = start_count + len(ends)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (not poller.seen or poller.seen[-1][1]
                                               < expected):
            time.sleep(0.25)
        poller.stopped.set()
        final = poller.count()
        ends.sort()
        delays = []
        for index, end in enumerate(ends, start=1):
            seen = poller.first_time_at_least(start_count + index)
            if seen is not None:
                delays.append(max(0.0, seen - end))
        delays.sort()
        p95 = delays[min(len(delays) - 1, round(0.95 * (len(delays) - 1)))] if delays \
            else float("nan")
        return {"students": students, "checks_per_student": checks,
                "records_sent": len(ends),
                "records_lost": max(0, expected - final),
                "page_update_p95_s": p95,
                "page_update_median_s": statistics.median(delays) if delays else float("nan"),
                "check_overhead_ms_median": overhead_ms,
                "report_call_ms_median": direct_ms,
                "overhead_runs": overhead_runs}
    finally:
        problems = hub.close()
        if problems:
            print(f"warning: clean-up: {problems}", file=sys.stderr)


def figures_of(result):
    return [
        Figure("live view: check overhead with reporting on (median)",
               result["check_overhead_ms_median"], result["check_overhead_ms_median"],
               result["check_overhead_ms_median"], result["overhead_runs"], "ms",
               TARGETS["check_overhead_ms_median"]),
        Figure("live view: the report's own call in check() (median of 50)",
               result["report_call_ms_median"], result["report_call_ms_median"],
               result["report_call_ms_median"], 50, "ms", TARGETS["check_overhead_ms_median"]),
        Figure(f"live view: page update p95, {result['students']} students checking at once",
               result["page_update_p95_s"], result["page_update_p95_s"],
               result["page_update_p95_s"], result["students"] * result["checks_per_student"],
               "s", TARGETS["page_update_p95_s"],
               note=f"median {result['page_update_median_s']:.2f} s, "
                    f"{result['records_lost']} records lost"),
    ]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--students", type=int, default=30)
    parser.add_argument("--checks", type=int, default=3, help="checks per student at once")
    parser.add_argument("--overhead-runs", type=int, default=15)
    parser.add_argument("--json", nargs="?", const="-", metavar="FILE")
    parser.add_argument("--env", metavar="DIR", help="an existing shared environment to reuse "
                                                    "(else one is built, about a minute)")
    args = parser.parse_args(argv)
    reason = hub_missing_reason()
    if reason:
        print(f"not run: {reason}", file=sys.stderr)
        return NOT_RUN_EXIT
    result = run(args.students, args.checks, args.overhead_runs, args.env)
    if args.json == "-":
        report(figures_of(result), ["--json"])
        return 0
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    report(figures_of(result), [])
    print(f"records lost: {result['records_lost']} of {result['records_sent']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
