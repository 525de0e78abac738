"""Limits on a whole submission (every process it starts): its total time
(:class:`TimeBudget`), and one cgroup with a memory and a process limit, where the machine
lets the grader create one (cgroup v2 with the memory and pids controllers delegated, or
cgroup v1 memory and pids hierarchies, as root)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

#: Most processes (and threads) of one submission in all, where a cgroup enforces it.
MAX_TASKS = 32
#: The default total budget of a submission, in multiples of the per-function --timeout: a
#: normal submission needs well under one (under a second for its import and every call);
#: one function that loops costs two (it loops in the visible and again in the hidden
#: checks), so a student with one such bug keeps the points of the rest whatever the
#: machine's load, and the rows of a rerun stay byte-identical.
BUDGET_MULTIPLE = 4


class TimeBudget:
    """The wall-clock time of one submission: its sandbox, every import, call and restart.

    The per-call limit (``--timeout``) bounds one function; without this, a submission whose
    every function runs until killed and whose import takes just under the limit at each
    restart costs about 16 limits (the visible and the hidden checks, four functions each,
    an import and a call each). Once :attr:`deadline` passes, nothing of the submission
    starts again.
    """

    def __init__(self, total_s):
        self.total_s = float(total_s)
        self.deadline = time.monotonic() + self.total_s
        self.spent = False              # set when a process was stopped for it

    def remaining(self):
        return self.deadline - time.monotonic()

    def describe(self):
        return (f"the submission's total time budget of {self.total_s:g} s (all its "
                f"processes and restarts together) was used up")


def _own_cgroups():
    """{controller or '' (v2): path} of this process, from /proc/self/cgroup."""
    found = {}
    try:
        with open("/proc/self/cgroup") as handle:
            for line in handle:
                parts = line.rstrip("\n").split(":", 2)
                if len(parts) == 3:
                    for controller in parts[1].split(",") if parts[1] else [""]:
                        found[controller] = parts[2]
    except OSError:
        pass
    return found


class CgroupLimits:
    """One cgroup per submission under the grader's own: memory and process count in all.

    ``folders`` are the parent folders (one for cgroup v2, memory and pids for v1), each
    writable by the grader. :meth:`detect` returns None where no such folder exists.
    """

    def __init__(self, version, folders, memory_mb):
        self.version = version
        self.folders = folders
        self.memory_bytes = int(memory_mb) * 1024 * 1024
        self._count = 0

    @classmethod
    def detect(cls, memory_mb):
        own = _own_cgroups()
        base = Path("/sys/fs/cgroup")
        v2 = base / own.get("", "/").lstrip("/")
        try:
            controls = (v2 / "cgroup.subtree_control").read_text().split()
            if {"memory", "pids"} <= set(controls) and os.access(v2, os.W_OK):
                return cls(2, [v2], memory_mb)
        except OSError:
            pass
        if "memory" in own and "pids" in own:
            memory = base / "memory" / own["memory"].lstrip("/")
            pids = base / "pids" / own["pids"].lstrip("/")
            if all((f / "cgroup.procs").is_file() and os.access(f, os.W_OK)
                   for f in (memory, pids)):
                return cls(1, [memory, pids], memory_mb)
        return None

    def remove_stale(self):
        """Remove the empty groups of graders that were killed (SIGKILL leaves them)."""
        for folder in self.folders:
            for group in folder.glob("workshop-grader-*-*"):
                pid = group.name.split("-")[2]
                if pid.isdigit() and not Path(f"/proc/{pid}").exists():
                    try:
                        group.rmdir()               # fails, harmlessly, unless empty
                    except OSError:
                        pass

    def describe(self):
        return (f"one cgroup v{self.version} per submission: "
                f"{self.memory_bytes // 2**20} MB and {MAX_TASKS} processes in all")

    def new_group(self):
        """A fresh group (its folders created and limited), or None if that failed."""
        self._count += 1
        name = f"workshop-grader-{os.getpid()}-{self._count}"
        group = CgroupGroup(self, [folder / name for folder in self.folders])
        try:
            group.create()
        except OSError:
            group.remove()
            return None
        return group


class CgroupGroup:
    """The cgroup of one submission's sandbox."""

    def __init__(self, limits, folders):
        self.limits = limits
        self.folders = folders

    def create(self):
        for folder in self.folders:
            folder.mkdir()
        if self.limits.version == 2:
            folder = self.folders[0]
            (folder / "memory.max").write_text(str(self.limits.memory_bytes))
            if (folder / "memory.swap.max").exists():
                (folder / "memory.swap.max").write_text("0")
            (folder / "pids.max").write_text(str(MAX_TASKS))
        else:
            memory, pids = self.folders
            (memory / "memory.limit_in_bytes").write_text(str(self.limits.memory_bytes))
            if (memory / "memory.memsw.limit_in_bytes").exists():
                try:
                    (memory / "memory.memsw.limit_in_bytes").write_text(
                        str(self.limits.memory_bytes))
                except OSError:          # swap accounting off: memory alone is the limit
                    pass
            (pids / "pids.max").write_text(str(MAX_TASKS))

    @property
    def procs_files(self):
        return [str(folder / "cgroup.procs") for folder in self.folders]

    def oom_kills(self):
        """How many processes the kernel killed for passing the group's memory limit."""
        name = "memory.events" if self.limits.version == 2 else "memory.oom_control"
        try:
            for line in (self.folders[0] / name).read_text().splitlines():
                key, _, value = line.partition(" ")
                if key == "oom_kill":
                    return int(value)
        except (OSError, ValueError):
            pass
        return 0

    def pids(self):
        found: set[int] = set()
        for folder in self.folders:
            try:
                found.update(int(p) for p in (folder / "cgroup.procs").read_text().split())
            except (OSError, ValueError):
                pass
        return found

    def kill_all(self):
        """SIGKILL every process still in the group (a daemon that left the PID tree)."""
        for pid in self.pids():
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass

    def remove(self):
        deadline = time.monotonic() + 5
        for folder in self.folders:
            while folder.exists():
                try:
                    folder.rmdir()
                except OSError:
                    if time.monotonic() > deadline:
                        break
                    self.kill_all()
                    time.sleep(0.01)
