"""Benchmark: a class of N students on one JupyterHub at once (issue 17).

    python benchmarks/hub_load.py --students N [--warm] [--json [FILE]] [--env DIR]
                                  [--handout git|copy]

Installs a class with the README's scripts (hub/install.sh, hub/add_students.sh) in a
temporary folder with N temporary system users, starts the hub on 127.0.0.1 (real proxy, real
single-user servers, real kernels), and lets the N students log in within 3 s. Each one does
notebook 01's flow as a browser would: the login form, the spawn, nbgitpuller's pull (the
link; ``--handout copy``: the release copied at spawn instead), a notebook session, the cells
up to the stub's check (it must say "not implemented"), the instructor's solution saved as
their exercises.py through the contents API, the check again (it must pass), the tab closed.
Then one more student opens notebooks 00-07 one after another, runs every cell and closes
each tab (JupyterLab's kernelShutdown), and the memory of their processes is followed.
``--warm``: before the logins, the class is warmed as the README says (``hub/warm_class.py``:
every server started through the REST API, the workbook pulled, the class cache rebuilt);
the students then log in to running servers. Without it every server starts at the login
(cold); the class cache that ``install.sh`` builds is there in both.

Printed: server-ready and first-check p50/p95 (seconds from the student's login), errors,
peak memory (PSS of every student process, hub and proxy; also the students' RSS and the
machine's rise in used memory, which counts other users' work) and memory per student (PSS:
pages shared by many students counted once in all), and the all-notebooks student's peak.
``--json FILE`` writes them as JSON (keys ``students``, ``warm`` (false, or the warm-up's
``seconds``, ``servers`` and ``errors``),
``errors``, ``ready_p95_s``, ``first_check_p95_s``, ``peak_gb``, ``gb_per_student``,
``phases_s`` (p50 and p95 of each step: login, server, pull, kernel, cells, fix), ...);
``--json`` alone prints benchmarks/report.py's figures. Then the users are deleted and
everything started is stopped, within ``--deadline`` seconds in all. Needs root, useradd, git
and configurable-http-proxy (npm); without them it exits with code 3 and says why.
Targets (2 cores, 24 GB, 40 students logging in within 3 s): 0 errors, first check p95 <=
30 s warm and <= 90 s cold, <= 0.25 GB per student, all notebooks < 0.8 GB.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import sys
import tempfile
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
    processes_memory,
    processes_pss,
)

GB = 1024 ** 3
LOGIN_WINDOW_S = 3.0
ALL_NOTEBOOKS = [f"workbook/notebooks/{name}" for name in (
    "00_introduction.ipynb", "01_activation_dynamics.ipynb", "02_fibre_length.ipynb",
    "03_force_length.ipynb", "04_muscle_force.ipynb", "05_joint_torque.ipynb",
    "06_stiffness.ipynb", "07_own_recording.ipynb")]
TARGETS = {"first_check_p95_s": 90.0, "warm_first_check_p95_s": 30.0, "gb_per_student": 0.25,
           "all_notebooks_peak_gb": 0.8}
HUB_DIR = Path(__file__).resolve().parents[1] / "hub"


class MemorySampler(threading.Thread):
    """PSS of the students' processes (per uid) and of the hub's, every ``interval`` s.

    Reading a process's PSS walks its page tables on the CPU the class shares (one pass over
    89 processes, 20 of them servers' size, took 84 ms of CPU here), so the class is sampled
    every 2 s: its memory rises and stays up for tens of seconds, and the peak is not missed.
    """

    def __init__(self, uids, hub_pids, interval=2.0):
        super().__init__(daemon=True)
        self.uids, self.hub_pids, self.interval = uids, hub_pids, interval
        self.peak_students = self.peak_total = self.peak_students_rss = 0
        self.peak_by_uid = dict.fromkeys(uids, 0)
        self.stopped = threading.Event()
        self.machine_baseline = self.machine_peak = machine_used()

    def hub_pss(self):
        import psutil
        total = 0
        for pid in self.hub_pids():
            try:
                total += psutil.Process(pid).memory_full_info().pss
            except psutil.Error:
                pass
        return total

    def run(self):
        while not self.stopped.wait(self.interval):
            memory = processes_memory(self.uids)
            by_uid = {uid: pss for uid, (pss, _) in memory.items()}
            students = sum(by_uid.values())
            self.peak_students_rss = max(self.peak_students_rss,
                                         sum(rss for _, rss in memory.values()))
            self.machine_peak = max(self.machine_peak, machine_used())
            self.peak_students = max(self.peak_students, students)
            self.peak_total = max(self.peak_total, students + self.hub_pss())
            for uid, value in by_uid.items():
                self.peak_by_uid[uid] = max(self.peak_by_uid[uid], value)


def machine_used():
    """Bytes in use on the machine (total - available): other users' work included."""
    import psutil
    memory = psutil.virtual_memory()
    return memory.total - memory.available


def percentile(values, fraction):
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(fraction * (len(ordered) - 1)))]


#: The steps of a student's notebook-01 flow, in order: the time of each is reported (p50,
#: p95) so that a slow start says where its seconds went, and an error says in which step.
PHASES = ("login", "server", "pull", "kernel", "cells", "fix")


class FlowError(RuntimeError):
    """A student's flow failed: the message names the student and the step."""


def notebook_01_flow(hub, name, start_at):
    """One student's notebook 01; returns {ready_s, first_check_s, fixed_check_s} (from the
    login) and ``phases`` (seconds per step of :data:`PHASES`)."""
    time.sleep(max(0.0, start_at - time.monotonic()))
    student, started = Student(hub, name), time.monotonic()
    phases = {}

    @contextlib.contextmanager
    def step(phase, timed=True):
        """One step of PHASES, timed unless not ``timed``; an error in it names the student
        and the step."""
        begun = time.monotonic()
        try:
            yield
        except Exception as error:                     # noqa: BLE001 (one line per student)
            first_line = str(error).splitlines()[0][:200] if str(error) else \
                type(error).__name__
            raise FlowError(f"{name}, {phase} ({time.monotonic() - started:.0f} s after the "
                            f"login): {type(error).__name__}: {first_line}") from None
        if timed:
            phases[phase] = time.monotonic() - begun

    with step("login"):
        if not student.submit_login(timeout=300):
            raise RuntimeError("the hub refused the login")
    with step("server"):
        student.start_server(timeout=300)
    ready = time.monotonic() - started
    with step("pull"):
        if hub.handout == "git":
            student.pull(hub.class_dir / "workbook.git", timeout=300)
    with step("kernel"):
        kernel = student.open_notebook(NOTEBOOK_01, timeout=300)
    with step("cells"):
        for code in student.cells(NOTEBOOK_01):
            status, text, error = kernel.execute(code, timeout=300)
            if status != "ok":
                raise RuntimeError(f"a cell of notebook 01 failed: {error}")
            if is_check_cell(code):
                break
    first_check = time.monotonic() - started
    with step("fix"):
        if "not implemented" not in text:
            raise RuntimeError(f"the stub's check did not say 'not implemented': "
                               f"{text.strip()[:100]!r}")
        student.save_file(EXERCISES, SOLUTION_FILE.read_text(encoding="utf-8"))
        status, text, error = kernel.execute('check("activation_increment")', timeout=300)
        if status != "ok" or "✓" not in text:
            raise RuntimeError(f"the check after the fix did not pass: "
                               f"{(error or text).strip()[:100]!r}")
    fixed = time.monotonic() - started
    with step("fix", timed=False):             # the tab closed: not part of the fix's time
        student.close_notebook(NOTEBOOK_01)
    return {"ready_s": ready, "first_check_s": first_check, "fixed_check_s": fixed,
            "phases": phases}


def all_notebooks_flow(hub, name, uid, close_tabs=True):
    """A finished student opens 00-07, runs every cell, closes each tab; their peak PSS.

    ``close_tabs=False``: the tabs stay open (JupyterLab without kernelShutdown, before the
    20-minute cull), for comparison.
    """
    student = Student(hub, name)
    student.login(timeout=300)
    if hub.handout == "git":
        student.pull(hub.class_dir / "workbook.git", timeout=300)
    student.save_file(EXERCISES, SOLUTION_FILE.read_text(encoding="utf-8"))
    sampler = MemorySampler([uid], lambda: [], interval=0.5)
    sampler.start()
    problems, seconds = [], {}
    try:
        for path in ALL_NOTEBOOKS:
            started = time.monotonic()
            kernel = student.open_notebook(path, timeout=300)
            for code in student.cells(path):
                status, _, error = kernel.execute(code, timeout=300)
                if status != "ok":
                    problems.append(f"{Path(path).name}: {error}")
                    break
            if close_tabs:
                student.close_notebook(path)
            seconds[Path(path).stem] = round(time.monotonic() - started, 1)
    finally:
        sampler.stopped.set()
        sampler.join()
    for path in list(student.sessions):
        student.close_notebook(path)
    time.sleep(1)
    after = processes_pss([uid])[uid]
    return sampler.peak_students / GB, after / GB, problems, seconds


def run_class(args):
    hub = ClassHub(args.students + 1, handout=args.handout, env=args.env)
    deadline = time.monotonic() + args.deadline
    watchdog = threading.Timer(args.deadline, lambda: os.kill(os.getpid(), signal.SIGINT))
    watchdog.daemon = True
    watchdog.start()
    result = {"students": args.students, "handout": args.handout, "tabs_open": args.tabs_open,
              "warm": False}
    try:
        print(f"installing a class of {args.students} (+1) in {hub.root} ...", file=sys.stderr)
        hub.install()
        hub.start()
        if args.warm:
            result["warm"] = warm_class(hub, deadline)
        uids = hub.uids()
        class_names, last = hub.names[:-1], hub.names[-1]
        sampler = MemorySampler([uids[n] for n in class_names], hub_pids(hub))
        sampler.start()
        first = time.monotonic() + 0.5
        timings, errors = [], []
        with ThreadPoolExecutor(max_workers=args.students) as pool:
            futures = [pool.submit(notebook_01_flow, hub, name,
                                   first + LOGIN_WINDOW_S * i / max(1, args.students))
                       for i, name in enumerate(class_names)]
            for future in futures:
                try:
                    timings.append(future.result(timeout=max(1, deadline - time.monotonic())))
                except Exception as error:             # noqa: BLE001 (one line per student)
                    errors.append(str(error).splitlines()[0][:300] or type(error).__name__)
        time.sleep(2 * sampler.interval)
        sampler.stopped.set()
        sampler.join()
        for key in ("ready_s", "first_check_s", "fixed_check_s"):
            values = [t[key] for t in timings]
            result[key.replace("_s", "_p50_s")] = round(percentile(values, 0.5), 2)
            result[key.replace("_s", "_p95_s")] = round(percentile(values, 0.95), 2)
        result["phases_s"] = {
            phase: {"p50": round(percentile([t["phases"][phase] for t in timings], 0.5), 2),
                    "p95": round(percentile([t["phases"][phase] for t in timings], 0.95), 2)}
            for phase in PHASES} if timings else {}
        result.update(errors=len(errors), error_lines=errors,
                      peak_gb=round(sampler.peak_total / GB, 2),
                      students_peak_gb=round(sampler.peak_students / GB, 2),
                      gb_per_student=round(sampler.peak_students / GB / args.students, 3),
                      largest_student_gb=round(max(sampler.peak_by_uid.values()) / GB, 3),
                      rss_gb_per_student=round(sampler.peak_students_rss / GB
                                               / args.students, 3),
                      machine_rise_gb=round((sampler.machine_peak - sampler.machine_baseline)
                                            / GB, 2))
        if not args.no_all_notebooks:
            try:
                peak, after, problems, seconds = all_notebooks_flow(
                    hub, last, uids[last], close_tabs=not args.tabs_open)
            except Exception as error:                 # noqa: BLE001 (said in one line)
                raise RuntimeError(f"the all-notebooks student: "
                                   f"{str(error).splitlines()[0][:200]}") from None
            result.update(all_notebooks_peak_gb=round(peak, 3),
                          all_notebooks_after_gb=round(after, 3),
                          all_notebooks_errors=problems, all_notebooks_seconds=seconds)
    finally:
        watchdog.cancel()
        if result.get("errors") and hub.log_path.exists():
            # The class's folder goes with the clean-up: the hub's log is what says why.
            handle, kept = tempfile.mkstemp(prefix="hub_load-", suffix=".log")
            with os.fdopen(handle, "wb") as copy, open(hub.log_path, "rb") as log:
                shutil.copyfileobj(log, copy)
            print(f"errors: the hub's log is kept in {kept}", file=sys.stderr)
        problems = hub.close()
        if problems:
            print(f"clean-up: {'; '.join(problems)}", file=sys.stderr)
    result["load_average_1min"] = round(os.getloadavg()[0], 2)
    return result


def warm_class(hub, deadline):
    """The README's warm-up (hub/warm_class.py, by the class's python, as root) of every
    student of ``hub``; {seconds, servers, errors}. Any student not warmed is an error."""
    import subprocess

    names = hub.root / "warm-students.txt"
    names.write_text("\n".join(hub.names) + "\n", encoding="utf-8")
    report_file = hub.root / "warm.json"
    print(f"warming {len(hub.names)} servers ...", file=sys.stderr)
    completed = subprocess.run(
        [str(hub.env / "bin" / "python"), str(HUB_DIR / "warm_class.py"), "--students",
         str(names), "--hub-url", hub.url, "--json", str(report_file)],
        env=hub.environ(), capture_output=True, text=True, stdin=subprocess.DEVNULL,
        timeout=max(1, deadline - time.monotonic()))
    if completed.returncode != 0:
        lines = (completed.stderr or completed.stdout).strip().splitlines() or ["no output"]
        raise RuntimeError(f"the warm-up failed ({completed.returncode}): {lines[-1]}")
    warmed = json.loads(report_file.read_text(encoding="utf-8"))
    return {"seconds": round(warmed["seconds"], 1), "servers": len(warmed["ready_s"]),
            "errors": len(warmed["errors"])}


def hub_pids(hub):
    """The hub's own processes (the hub and its proxy), found from its process group."""
    import psutil

    def pids():
        if hub.process is None:
            return []
        found = []
        for process in psutil.process_iter(["pid"]):
            try:
                if os.getpgid(process.pid) == hub.process.pid:
                    found.append(process.pid)
            except (OSError, psutil.Error):
                pass
        return found
    return pids


def _phases_note(result):
    """'; p95 by step: login 1.2, server 3.4, ... s' (the steps of PHASES)."""
    phases = result.get("phases_s")
    if not phases:
        return ""
    return "; p95 by step: " + ", ".join(f"{phase} {phases[phase]['p95']:g}"
                                         for phase in PHASES) + " s"


def figures_of(result):
    n = result["students"]
    warm = result.get("warm")
    start = "warm" if warm else "cold"
    figures = [
        Figure(f"server ready p95, {n} students, {start}", result["ready_p95_s"],
               result["ready_p50_s"], result["ready_p95_s"], n, "s"),
        Figure(f"first check p95 from login, {n} students, {start}",
               result["first_check_p95_s"], result["first_check_p50_s"],
               result["first_check_p95_s"], n, "s",
               TARGETS["warm_first_check_p95_s" if warm else "first_check_p95_s"],
               "min = p50" + (f"; warm-up {warm['seconds']} s before" if warm else "")
               + _phases_note(result)),
        Figure(f"errors, {n} students", result["errors"], result["errors"], result["errors"],
               1, "errors", 1),
        Figure("memory per student", result["gb_per_student"], result["gb_per_student"],
               result["gb_per_student"], 1, "GB", TARGETS["gb_per_student"],
               f"PSS; peak {result['peak_gb']} GB in all, RSS {result['rss_gb_per_student']} "
               f"GB per student, machine +{result['machine_rise_gb']} GB"),
    ]
    if "all_notebooks_peak_gb" in result:
        tabs = "tabs left open" if result.get("tabs_open") else "tabs closed"
        figures.append(Figure(f"one student, notebooks 00-07, {tabs}",
                              result["all_notebooks_peak_gb"],
                              result["all_notebooks_after_gb"],
                              result["all_notebooks_peak_gb"], 1, "GB",
                              TARGETS["all_notebooks_peak_gb"], "min = after the last tab"))
    return figures


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--students", type=int, default=40, help="students (default: 40)")
    parser.add_argument("--handout", choices=("git", "copy"), default="git",
                        help="nbgitpuller link (default) or the release copied at spawn")
    parser.add_argument("--env", default=os.environ.get("WORKBOOK_HUB_ENV"),
                        help="an existing shared environment to install into (default: "
                             "$WORKBOOK_HUB_ENV, else a new one in the temporary folder)")
    parser.add_argument("--deadline", type=float, default=840.0,
                        help="seconds for everything, clean-up included (default: 840)")
    parser.add_argument("--warm", action="store_true",
                        help="warm the class first (hub/warm_class.py), as before the bell")
    parser.add_argument("--no-all-notebooks", action="store_true",
                        help="skip the one student who opens notebooks 00-07")
    parser.add_argument("--tabs-open", action="store_true",
                        help="the all-notebooks student leaves every tab open (comparison)")
    parser.add_argument("--json", nargs="?", const="-", metavar="FILE",
                        help="write the results as JSON to FILE (alone: report.py's figures)")
    args = parser.parse_args()
    reason = hub_missing_reason()
    if reason:
        print(f"not run: {reason}", file=sys.stderr)
        sys.exit(NOT_RUN_EXIT)
    def interrupted(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, interrupted)    # a killed benchmark still cleans up
    try:
        result = run_class(args)
    except KeyboardInterrupt:
        print(f"error: stopped (--deadline {args.deadline:g} s or Ctrl+C); users and "
              f"processes removed", file=sys.stderr)
        sys.exit(1)
    except RuntimeError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(1)
    if args.json == "-":
        report(figures_of(result), ["--json"])
        return
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    report(figures_of(result), [])
    for line in result["error_lines"] + result.get("all_notebooks_errors", []):
        print(f"  error: {line}")
    print(f"load average (1 min) at the end: {result['load_average_1min']}")


if __name__ == "__main__":
    main()
