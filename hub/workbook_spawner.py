"""The class hub's spawner: one student's server and everything it starts in one cgroup.

``LocalProcessSpawner`` runs each student's server as their own system user but enforces no
limit (its ``mem_limit`` and ``cpu_limit`` are documented as ignored) and leaves behind every
process that left the server's process group (``setsid``, ``nohup``, a double fork).
:class:`WorkbookSpawner` adds, for each server:

- one cgroup (``workbook-hub-<user>``, under the hub's own; v2, or v1's memory, pids and cpu
  hierarchies) that the server enters before it drops root (``make_preexec_fn``), so every
  kernel, terminal and daemon it starts is counted in it: ``Spawner.mem_limit`` bytes with no
  swap (the kernel's OOM killer then ends the largest process of that group only: a student's
  runaway kernel, not the classmates' work), ``Spawner.cpu_limit`` cores (a CFS quota) and
  :attr:`pids_limit` processes and threads (a fork bomb stops at its owner's limit);
- when the server stops, for whatever reason (Stop My Server, logout, the idle cull, a crash
  the hub's poll finds), every process left in its cgroup is killed, then every process of the
  student's uid (``kill(-1)`` as that uid, which the kernel applies to all its processes at
  once: a forking loop cannot outrun it), so nothing of theirs outlives the server, cgroup or
  not (a student's uid only, never an instructor's). This runs from ``run_post_stop_hook``,
  which JupyterHub calls after every stop (its ``stop()`` is skipped when the server has
  already died).

Servers start a few at a time (:attr:`WorkbookSpawner.start_concurrency`, one per core: a
hub-wide queue held from the server's launch until its port answers). When a whole class
logs in at once, forty servers importing and initialising together thrash the cores: in
``benchmarks/hub_load.py --students 40`` on 2 cores the class's processes used 229 s of CPU
unqueued, 206 s with four starting at a time and 187 s with two, and the last first check
came 107, 97 and 91 s after the logins (the median student's 94, 59 and 56 s). A queued
student's spawn page says "Server requested" until their turn; the hub's ``start_timeout``
counts the wait.

The cgroup code is the grader's (``workshop_lib/grading/limits.py``, copied beside this file
by ``hub/install.sh`` as ``workbook_limits.py``: the shared environment holds the student
release, which leaves the grader out). Where no cgroup can be made (no delegation, not root)
the hub says so once in its log and the uid sweep still ends every process at stop.
"""

from __future__ import annotations

import asyncio
import os
import pwd
import subprocess
import time
from pathlib import Path

from jupyterhub.spawner import LocalProcessSpawner
from traitlets import Integer
from workbook_limits import CgroupGroup, CgroupLimits, _own_cgroups

#: The CFS period for the CPU quota, in microseconds (the kernel's default).
CPU_PERIOD_US = 100_000
#: The first uid of a person's account (Debian's UID_MIN): the uid sweep never goes below it.
FIRST_PERSON_UID = 1000
#: The prefix of every server's cgroup (one per user name: found again after a hub restart).
GROUP_PREFIX = "workbook-hub-"


class ServerGroup(CgroupGroup):
    """The cgroup of one student's server: the grader's memory limit, the hub's pids and CPU."""

    def __init__(self, limits, folders, cpu_folder, pids_max, cpu_limit):
        super().__init__(limits, folders)
        self.cpu_folder, self.pids_max, self.cpu_limit = cpu_folder, pids_max, cpu_limit

    def create(self):
        super().create()                    # memory (and no swap), the grader's pids limit
        pids = self.folders[0] if self.limits.version == 2 else self.folders[1]
        (pids / "pids.max").write_text(str(self.pids_max))
        if self.cpu_limit and self.cpu_folder is not None:
            quota = max(1000, int(self.cpu_limit * CPU_PERIOD_US))
            if self.limits.version == 2:
                (self.cpu_folder / "cpu.max").write_text(f"{quota} {CPU_PERIOD_US}")
            else:
                self.cpu_folder.mkdir(exist_ok=True)
                (self.cpu_folder / "cpu.cfs_period_us").write_text(str(CPU_PERIOD_US))
                (self.cpu_folder / "cpu.cfs_quota_us").write_text(str(quota))

    @property
    def all_folders(self):
        extra = [self.cpu_folder] if self.cpu_folder not in (None, *self.folders) else []
        return self.folders + extra

    @property
    def procs_files(self):
        return [str(folder / "cgroup.procs") for folder in self.all_folders]

    def remove(self):
        super().remove()
        if self.cpu_folder is not None and self.cpu_folder not in self.folders:
            try:
                self.cpu_folder.rmdir()
            except OSError:
                pass


def cpu_parent(version, v2_folder):
    """The folder under which a server's CPU group goes (v1: the cpu hierarchy), or None."""
    if version == 2:
        try:
            controls = (v2_folder / "cgroup.subtree_control").read_text().split()
        except OSError:
            return None
        return v2_folder if "cpu" in controls else None
    own = _own_cgroups()
    for key in ("cpu", "cpu,cpuacct"):
        if key in own:
            folder = Path("/sys/fs/cgroup") / key / own[key].lstrip("/")
            if (folder / "cpu.cfs_quota_us").is_file() and os.access(folder, os.W_OK):
                return folder
    return None


def kill_every_process_of(account):
    """SIGKILL every process of ``account`` (a pwd entry, never root's): ``kill(-1)`` as it."""
    uid = account.pw_uid
    if uid == 0:
        return
    for _ in range(3):        # once more in case a process was in the middle of a setuid
        subprocess.run(["/bin/kill", "-s", "KILL", "--", "-1"], user=uid, group=account.pw_gid,
                       extra_groups=[], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=30, cwd="/", check=False)
        if not any(_uid_of(pid) == uid for pid in os.listdir("/proc") if pid.isdigit()):
            return
        time.sleep(0.1)


def _uid_of(pid):
    try:
        return os.stat(f"/proc/{pid}").st_uid
    except OSError:
        return None


class WorkbookSpawner(LocalProcessSpawner):
    """LocalProcessSpawner with one cgroup per server and nothing left when it stops."""

    pids_limit = Integer(
        512, config=True,
        help="Most processes and threads of one student's server and its kernels in all "
             "(a kernel's numerical libraries start one thread per core).")

    start_concurrency = Integer(
        os.cpu_count() or 1, config=True,
        help="Most servers starting at once, hub-wide (the rest wait their turn): one per "
             "core by default (WORKBOOK_START_CONCURRENCY); a started server's kernels are "
             "not counted.")

    _warned = False
    #: The hub-wide queue of starting servers (made in the hub's event loop, on first use).
    _starting: asyncio.Semaphore | None = None

    def _limits(self):
        memory_mb = (self.mem_limit or 0) // 2**20 or 2**40 // 2**20
        return CgroupLimits.detect(memory_mb)

    def _group(self):
        """This user's server group (its folders not yet created), or None: no cgroup here."""
        limits = self._limits()
        if limits is None:
            if not WorkbookSpawner._warned:
                self.log.warning("no cgroup can be made here (cgroup v2 with memory and pids "
                                 "delegated, or v1 as root): no memory, CPU or process limit "
                                 "per student; their processes are still ended at stop")
                WorkbookSpawner._warned = True
            return None
        name = GROUP_PREFIX + self.user.name
        parent = cpu_parent(limits.version, limits.folders[0])
        cpu = None if parent is None else parent / name
        return ServerGroup(limits, [folder / name for folder in limits.folders], cpu,
                           self.pids_limit, self.cpu_limit)

    def _end_everything(self):
        """Kill what is left of this student's server: its cgroup, then their uid (a student's
        only: an instructor's uid may hold their own shell sessions, and a system account's
        uid, below FIRST_PERSON_UID, other services)."""
        group = self._group()
        if group is not None:
            group.kill_all()
            group.remove()
        try:
            account = pwd.getpwnam(self.user.name)
        except KeyError:
            return
        if not self.user.admin and account.pw_uid >= FIRST_PERSON_UID:
            kill_every_process_of(account)

    async def start(self):
        self._end_everything()              # a previous server's leftovers (hub crashed)
        group = self._group()
        self._procs_files = []
        if group is not None:
            try:
                group.create()
                self._procs_files = group.procs_files
            except OSError as error:
                group.remove()
                raise RuntimeError(f"the cgroup for {self.user.name}'s server cannot be made: "
                                   f"{error}") from None
        if WorkbookSpawner._starting is None:
            WorkbookSpawner._starting = asyncio.Semaphore(max(1, self.start_concurrency))
        async with WorkbookSpawner._starting:
            ip, port = await super().start()
            await self._until_listening(ip, port)
        return ip, port

    async def _until_listening(self, ip, port):
        """Until the new server accepts connections on its port (its imports and extensions
        done: the costly part of a start), or its process has ended (the hub then reports
        it as it would), or ``start_timeout`` has passed."""
        deadline = time.monotonic() + self.start_timeout
        while time.monotonic() < deadline and self.proc is not None \
                and self.proc.poll() is None:
            try:
                _, writer = await asyncio.wait_for(asyncio.open_connection(ip, port), 1)
            except (OSError, asyncio.TimeoutError):
                await asyncio.sleep(0.1)
                continue
            writer.close()
            return

    def make_preexec_fn(self, name):
        """Enter the server's cgroup (as root, before the uid changes), then become the user
        with umask 077: every file the server and its kernels make (in /tmp too) is the
        student's alone (with the hub's 022 a classmate read a kernel's /tmp files)."""
        become_user = super().make_preexec_fn(name)
        procs_files = list(getattr(self, "_procs_files", []))

        def preexec():
            for procs in procs_files:
                with open(procs, "w") as handle:
                    handle.write(str(os.getpid()))
            os.umask(0o077)
            become_user()
        return preexec

    def run_post_stop_hook(self):
        """After every stop (JupyterHub skips ``stop()`` when the server already died)."""
        self._end_everything()
        return super().run_post_stop_hook()
