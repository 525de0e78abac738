"""What every sandboxed child of one grading run needs, prepared once: a private folder with
the child runner, the inspector (:mod:`.inspector`, which reads a submission's bytes in the
same confinement) and their launcher, the bubblewrap command line (see
:mod:`workshop_lib.grading.sandbox` for what the sandbox shows and hides), the seccomp
filter (:mod:`.seccomp_filter`, compiled once, handed to each child as a fresh memfd), the
block of uids its submissions run as when the grader is root (:mod:`.identity`), and the
resource limits (:mod:`.limits`)."""

from __future__ import annotations

import fcntl
import glob
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import launch, runner
from .identity import IdentityUnavailable, reserve_block, unreachable_roots
from .limits import CgroupLimits
from .seccomp_filter import SeccompUnavailable, build_filter, describe
from .untrusted import INSPECTOR

#: uid and gid of the submission inside the sandbox ("nobody").
SANDBOX_UID = 65534
#: Size of the sandbox's private /scratch (bytes).
SCRATCH_BYTES = 64 * 1024 * 1024
#: How to install bubblewrap, for the one-line error.
INSTALL_HINT = ("install bubblewrap (Debian/Ubuntu: sudo apt-get install bubblewrap; Fedora: "
                "sudo dnf install bubblewrap) on a Linux kernel with user namespaces, or pass "
                "--no-sandbox to grade with the weaker Python-level guard")


class SandboxUnavailable(RuntimeError):
    """bubblewrap is missing or cannot start a sandbox here (one line, with the remedy)."""



def _shared_libraries(files, skip_roots):
    """{path in the sandbox: host file} of the shared libraries ``files`` load (via ldd).

    Libraries under ``skip_roots`` (already bound with their folder) are left out. Returns
    None when ldd is missing or fails, so the caller can bind the system folders instead.
    """
    ldd = shutil.which("ldd")
    if ldd is None or not files:
        return None
    try:
        result = subprocess.run([ldd, *files], capture_output=True, text=True, timeout=60,
                                env={"PATH": "/usr/bin:/bin", "LC_ALL": "C"}, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    found = {}
    for line in result.stdout.splitlines():
        line = line.strip()
        if line.endswith(":") or "=>" not in line and not line.startswith("/"):
            continue
        path = line.split("=>", 1)[-1].strip().split(" (", 1)[0].strip()
        if not path.startswith("/") or not os.path.exists(path):
            continue
        real = os.path.realpath(path)
        if any(real.startswith(root + os.sep) or path.startswith(root + os.sep)
               for root in skip_roots):
            continue
        found[path] = real
    return found or None


def find_bwrap():
    """The bwrap executable, or raise SandboxUnavailable saying how to install it.

    ``$WORKSHOP_BWRAP`` names another one (e.g. a bwrap built from source).
    """
    path = os.environ.get("WORKSHOP_BWRAP") or shutil.which("bwrap") or (
        "/usr/bin/bwrap" if os.access("/usr/bin/bwrap", os.X_OK) else None)
    if path is not None and not os.access(path, os.X_OK):
        path = None
    if path is None:
        raise SandboxUnavailable(f"grading runs every submission in a bubblewrap sandbox, "
                                 f"but bwrap is not installed: {INSTALL_HINT}")
    return path


@dataclass
class ChildLaunch:
    """One runner's start: its command, folder and environment, the descriptors it inherits,
    those the parent closes once it has started, and its scratch folder (no sandbox only)."""

    command: list
    cwd: Any
    env: dict
    pass_fds: tuple
    close_fds: tuple
    scratch: Path | None = None


class SandboxSite:
    """What every child of one grading run shares; ``close()`` removes it.

    Parameters
    ----------
    forbidden_roots : iterable of path
        Only for ``sandboxed=False``: folders the Python-level guard refuses to read (the
        sandbox needs no list: it shows nothing that is not needed).
    sandboxed : bool
        Run children under bubblewrap (raises SandboxUnavailable where it cannot run).
    memory_mb : int
        The memory limit of one submission (MB): per process (RLIMIT_AS) and, with a cgroup,
        for all its processes together.
    """

    def __init__(self, forbidden_roots=(), sandboxed=True, memory_mb=2048):
        self.sandboxed = bool(sandboxed)
        self.memory_mb = int(memory_mb)
        self.root = Path(tempfile.mkdtemp(prefix="workshop-grader-"))
        self.startup_s = None
        self.uids = None                # a UidBlock when the grader is root
        self.binds = []                 # [host folder, mount point] for the launcher
        self._reach = None              # the folder of those mount points
        try:
            self._prepare(forbidden_roots)
        except BaseException:
            self.close()
            raise

    def _prepare(self, forbidden_roots):
        self.site = self.root / "site"
        self.site.mkdir()
        shutil.copyfile(runner.__file__, self.site / "runner.py")
        numpy_dir = Path(np.__file__).resolve().parent
        libs = numpy_dir.parent / "numpy.libs"
        self.scratch_parent = self.root / "scratch"
        self.scratch_parent.mkdir()
        if not self.sandboxed:
            os.symlink(numpy_dir, self.site / "numpy")
            if libs.is_dir():
                os.symlink(libs, self.site / "numpy.libs")
            paths = sysconfig.get_paths()
            self.allowed_read_roots = sorted({str(numpy_dir), str(libs), str(self.site),
                                              paths["stdlib"], paths["platstdlib"]})
            self.forbidden_roots = sorted({str(Path(p).resolve()) for p in forbidden_roots})
            self.limits = None
            self.description = "not sandboxed"
            return
        self.bwrap = find_bwrap()
        self.python = os.path.realpath(sys.executable)   # the base interpreter, not the venv
        try:
            self.seccomp_bpf = build_filter()
            if os.geteuid() == 0:
                self.uids = reserve_block()
        except (SeccompUnavailable, IdentityUnavailable) as error:
            raise SandboxUnavailable(str(error)) from None
        shutil.copyfile(launch.__file__, self.site / "launch.py")
        shutil.copyfile(INSPECTOR, self.site / "inspector.py")
        if self.uids is not None:
            # bubblewrap opens what it binds as the submission's uid: the runner and the
            # inspector must be readable by it (the folder holds nothing else it could use).
            for path, mode in ((self.root, 0o711), (self.site, 0o755),
                               (self.site / "runner.py", 0o644),
                               (self.site / "inspector.py", 0o644)):
                os.chmod(path, mode)
        self._base = self._reachable(self._bwrap_base(numpy_dir, libs))
        self.limits = CgroupLimits.detect(self.memory_mb)
        if self.limits is not None:
            self.limits.remove_stale()
            limits = self.limits.describe()
        elif os.geteuid() == 0:
            limits = (f"per-process limits only ({self.memory_mb} MB each; the kernel does "
                      f"not apply RLIMIT_NPROC to root, and no cgroup could be created)")
        else:
            limits = f"per-process limits only ({self.memory_mb} MB each, 16 processes)"
        who = ("its own uid per submission (a reserved range)" if self.uids is not None
               else "the grader's uid")
        self.description = f"bubblewrap sandbox, {describe()}, {who}; {limits}"
        self._probe()

    def _reachable(self, args):
        """``args`` with every bind source the submissions' uids cannot reach moved to a
        mount point they can (bound there by the launcher, in a mount namespace of its own)."""
        if self.uids is None:
            return args
        sources = [args[i + 1] for i, arg in enumerate(args) if arg == "--ro-bind"]
        hidden = unreachable_roots(sources, self.uids.first)
        if not hidden:
            return args
        # The mount points must be reachable themselves: not under the grader's TMPDIR,
        # which may be private (pytest's is), but in /tmp (world-searchable everywhere).
        for stale in glob.glob("/tmp/workshop-grader-reach-*-*"):       # killed graders'
            pid = stale.rsplit("/", 1)[1].split("-")[3]
            if pid.isdigit() and not os.path.exists(f"/proc/{pid}"):
                shutil.rmtree(stale, ignore_errors=True)
        reach = Path(tempfile.mkdtemp(prefix=f"workshop-grader-reach-{os.getpid()}-",
                                      dir="/tmp"))  # noqa: S108
        os.chmod(reach, 0o711)
        self._reach = reach
        if unreachable_roots([str(reach / "x")], self.uids.first):
            raise SandboxUnavailable(f"{reach}: not reachable by the submissions' uids")
        moved = []
        for index, folder in enumerate(hidden):
            # The mount point ends with the folder's own path, so a process's command line
            # still says where its files come from (tests find a run's processes by it).
            point = reach / str(index)
            for part in ("", *Path(folder).parts[1:]):
                point = point / part if part else point
                point.mkdir(exist_ok=True)
                os.chmod(point, 0o755)
            self.binds.append([folder, str(point)])
            moved.append((folder, str(point)))
        out = list(args)
        for i, arg in enumerate(args):
            if arg != "--ro-bind":
                continue
            for folder, mount_point in moved:
                if args[i + 1] == folder or args[i + 1].startswith(folder + os.sep):
                    out[i + 1] = mount_point + args[i + 1][len(folder):]
                    break
        return out

    def next_uid(self):
        """The uid of the next submission (None: the grader's own, as a normal user)."""
        return self.uids.next_uid() if self.uids is not None else None

    def seccomp_fd(self):
        """A fresh memfd holding the filter (bubblewrap reads it to its end: one per child)."""
        fd = os.memfd_create("seccomp.bpf")
        os.write(fd, self.seccomp_bpf)
        os.lseek(fd, 0, os.SEEK_SET)
        return fd

    def launch_command(self, bwrap_command, procs=(), uid=None):
        """The launcher (launch.py: cgroup, uid, session keyring) in front of bubblewrap."""
        spec = {"procs": list(procs), "binds": self.binds if uid is not None else [],
                "uid": uid}
        return [self.python, "-I", "-S", "-B", str(self.site / "launch.py"), json.dumps(spec),
                *bwrap_command]

    def _bwrap_base(self, numpy_dir, libs):
        """The bwrap options every child shares (see the module docstring)."""
        stdlib = os.path.dirname(os.path.realpath(os.__file__))
        args = [self.bwrap, "--unshare-all", "--unshare-user", "--die-with-parent",
                "--new-session", "--as-pid-1", "--cap-drop", "ALL", "--uid", str(SANDBOX_UID),
                "--gid", str(SANDBOX_UID), "--hostname", "grading", "--clearenv"]
        if "--disable-userns" in _bwrap_help(self.bwrap):
            args.append("--disable-userns")       # no nested user namespace, no new caps
        for key, value in sandbox_environment().items():
            args += ["--setenv", key, value]
        args += ["--ro-bind", self.python, self.python, "--ro-bind", stdlib, stdlib]
        if os.path.isdir(os.path.join(stdlib, "site-packages")):
            # The base interpreter's own packages are not needed (-S): hide them.
            args += ["--tmpfs", os.path.join(stdlib, "site-packages")]
        elf = [self.python] + [
            path for path in glob.glob(os.path.join(stdlib, "lib-dynload", "*.so"))
            if "_tkinter" not in path]                   # X11 and Tk: nothing a check needs
        elf += glob.glob(str(numpy_dir / "**" / "*.so"), recursive=True)
        if libs.is_dir():
            elf += [str(p) for p in libs.iterdir()]
        shared = _shared_libraries(elf, [stdlib, str(numpy_dir), str(libs)])
        if shared is None:
            # Without ldd: the system's library folders (no instructor file lives there).
            for folder in ("/lib", "/lib64", "/usr/lib", "/usr/lib64"):
                if os.path.isdir(folder):
                    args += ["--ro-bind", folder, folder]
        else:
            for dest, source in sorted(shared.items()):
                args += ["--ro-bind", source, dest]
        args += ["--ro-bind", str(numpy_dir), f"{runner.SANDBOX_SITE}/numpy"]
        if libs.is_dir():
            args += ["--ro-bind", str(libs), f"{runner.SANDBOX_SITE}/numpy.libs"]
        # /proc/keys and /proc/key-users list the keys (and key counts) of every uid the
        # sandbox can view: as a normal user, the grader's own. An empty file hides them.
        (self.site / "empty").touch()
        os.chmod(self.site / "empty", 0o644)
        args += ["--ro-bind", str(self.site / "runner.py"), "/grader/runner.py",
                 "--ro-bind", str(self.site / "inspector.py"), "/grader/inspector.py",
                 "--proc", "/proc", "--ro-bind", str(self.site / "empty"), "/proc/keys",
                 "--ro-bind", str(self.site / "empty"), "/proc/key-users", "--dev", "/dev",
                 "--size", str(SCRATCH_BYTES), "--tmpfs", runner.SANDBOX_SCRATCH,
                 "--chdir", runner.SANDBOX_SCRATCH]
        return args

    def bwrap_command(self, source_fd, seccomp_fd, program):
        """The full bwrap command of one child: the shared options, the submission (none
        when ``source_fd`` is None), the filter, then the base interpreter running
        ``program`` (e.g. ``["/grader/runner.py", ...]`` or ``["-c", code]``)."""
        source = [] if source_fd is None else [
            "--ro-bind-data", str(source_fd), runner.SANDBOX_SOURCE]
        return self._base + source + [
            "--seccomp", str(seccomp_fd), "--remount-ro", "/", "--remount-ro", "/dev",
            self.python, "-I", "-S", "-B", *program]

    def inspector_command(self, seccomp_fd, args, uid=None, program=None):
        """The inspection child (:mod:`.inspector`) in a submission's confinement: the
        launcher (``uid``, a fresh session keyring; no cgroup: it limits itself), then the
        same bubblewrap options, with no submission file: it reads the submission through
        the descriptors it is given (``args``), which bubblewrap passes on.
        ``program`` replaces ``/grader/inspector.py`` (a test's probe)."""
        return self.launch_command(self.bwrap_command(
            None, seccomp_fd, [*(program or ["/grader/inspector.py"]), *args]), uid=uid)

    def runner_command(self, source_fd, seccomp_fd, child_args):
        return self.bwrap_command(source_fd, seccomp_fd, ["/grader/runner.py", *child_args])

    def runner_launch(self, source, report_fd, memory_mb, cpu_s, group=None, uid=None):
        """How to start the runner of one submission's ``source`` (bytes): sandboxed, through
        the launcher (``group``'s cgroup, ``uid``) and bubblewrap, the source from memory;
        otherwise the runner's guard alone, the source in a scratch folder of its own.
        ``report_fd`` is the refusal pipe's write end, passed to the child."""
        if self.sandboxed:
            source_fd = os.memfd_create("exercises.py")
            filter_fd = self.seccomp_fd()
            os.write(source_fd, source)
            os.lseek(source_fd, 0, os.SEEK_SET)
            command = self.runner_command(
                source_fd, filter_fd, ["sandbox", str(report_fd), str(memory_mb), cpu_s])
            # The launcher joins the cgroup (before bwrap starts, so every process of the
            # sandbox is in it from its first instruction), becomes the submission's uid and
            # a fresh session keyring, then execs bwrap.
            command = self.launch_command(
                command, group.procs_files if group is not None else (), uid)
            return ChildLaunch(command, self.root, {"PATH": "/usr/bin:/bin", "LANG": "C.UTF-8"},
                               (report_fd, source_fd, filter_fd), (source_fd, filter_fd))
        scratch = Path(tempfile.mkdtemp(dir=self.scratch_parent))
        (scratch / "exercises.py").write_bytes(source)
        roots = json.dumps({"allowed": self.allowed_read_roots,
                            "forbidden": self.forbidden_roots})
        command = [sys.executable, "-I", "-S", "-B", str(self.site / "runner.py"), "guard",
                   str(report_fd), str(memory_mb), cpu_s, str(scratch), roots]
        return ChildLaunch(command, scratch, child_environment(scratch), (report_fd,), (),
                           scratch)

    def _probe(self):
        """Start one empty sandbox (numpy imported) through the launcher: it must work, the
        filter must hold (flock refused), and it is timed."""
        fd = os.memfd_create("exercises.py")
        filter_fd = self.seccomp_fd()
        code = (f"import sys, fcntl\nsys.path.insert(0, {runner.SANDBOX_SITE!r})\nimport numpy\n"
                f"try:\n    fcntl.flock(0, fcntl.LOCK_SH)\nexcept PermissionError:\n"
                f"    sys.exit(0)\nsys.exit(42)\n")
        try:
            command = self.launch_command(self.bwrap_command(fd, filter_fd, ["-c", code]),
                                          uid=self.uids.first if self.uids else None)
            started = time.perf_counter()
            result = subprocess.run(command, capture_output=True, text=True, timeout=120,
                                    pass_fds=(fd, filter_fd), stdin=subprocess.DEVNULL,
                                    check=False)
            self.startup_s = time.perf_counter() - started
        except (OSError, subprocess.TimeoutExpired) as error:
            raise SandboxUnavailable(f"bubblewrap could not start a sandbox ({error}): "
                                     f"{INSTALL_HINT}") from None
        finally:
            os.close(fd)
            os.close(filter_fd)
        if result.returncode == 42:
            raise SandboxUnavailable("the sandbox's seccomp filter did not take effect (flock "
                                     "was not refused): update bubblewrap, or pass "
                                     "--no-sandbox")
        if result.returncode != 0:
            lines = [line for line in result.stderr.splitlines() if line.strip()]
            why = lines[-1].strip()[:200] if lines else f"exit code {result.returncode}"
            raise SandboxUnavailable(f"bubblewrap cannot start a sandbox here ({why}): "
                                     f"{INSTALL_HINT}")

    def close(self):
        if self.uids is not None:
            self.uids.close()
        if self._reach is not None:
            shutil.rmtree(self._reach, ignore_errors=True)
        shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


_HELP: dict[str, str] = {}


def _bwrap_help(bwrap):
    if bwrap not in _HELP:
        try:
            _HELP[bwrap] = subprocess.run([bwrap, "--help"], capture_output=True, text=True,
                                          timeout=10, check=False).stdout
        except (OSError, subprocess.TimeoutExpired):
            _HELP[bwrap] = ""
    return _HELP[bwrap]


def enlarge_pipe(fd, size=1024 * 1024):
    """Grow a pipe's buffer (Linux F_SETPIPE_SZ): N x 43 arrays cross in few wake-ups."""
    try:
        fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), size)
    except OSError:
        pass


def sandbox_environment():
    """A minimal environment: no PYTHONPATH, no WORKSHOP_* variables, one BLAS thread."""
    return {
        "PATH": "/usr/bin:/bin", "HOME": runner.SANDBOX_SCRATCH, "LANG": "C.UTF-8",
        "TMPDIR": runner.SANDBOX_SCRATCH,
        "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
        "PYTHONHASHSEED": "0", "PYTHONDONTWRITEBYTECODE": "1",
    }


def child_environment(scratch):
    environment = sandbox_environment()
    environment["HOME"] = environment["TMPDIR"] = str(scratch)
    return environment
