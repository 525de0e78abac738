"""The parent side of the grader's sandbox: one child process per submission, trusting none.

:class:`SandboxSite` prepares, once per grading run, what every child needs and nothing else:
a private folder holding a copy of the child runner (:mod:`workshop_lib.grading.runner`), the
bubblewrap command line, and the resource limits. :class:`SubmissionProcess` starts one
child for one submission:

- **sandboxed** (the default): ``bwrap`` with new user, PID, IPC, UTS, cgroup and network
  namespaces (no network at all), ``--die-with-parent``, ``--new-session``, every capability
  dropped, uid/gid 65534 inside (outside: a uid of its own, grader as root, :mod:`.identity`),
  a seccomp filter (:mod:`.seccomp_filter`), a fresh session keyring (``launch.py``), no
  further user namespaces, and a read-only view of only
  the base interpreter, its standard library, the shared libraries they and numpy load
  (found with ``ldd`` once per run), numpy's installed files, ``/grader/runner.py`` and this
  one submission's ``exercises.py`` (copied in from memory, at ``/submission``); a private
  64 MB tmpfs ``/scratch`` as scratch (also HOME, TMPDIR and the working folder; not
  ``/tmp``, so that no host path the submission names can look like its own); a fresh
  ``/proc`` of its own PID namespace; a minimal ``/dev``; the rest of ``/`` read-only and
  empty. No instructor file is reachable by any path.
  The whole submission (every process it starts) shares one cgroup with a memory and a
  process limit where the machine lets the grader create one (cgroup v2 with the memory and
  pids controllers delegated, or cgroup v1 memory and pids hierarchies, as root); otherwise
  each process gets RLIMIT_AS and RLIMIT_NPROC, and :attr:`SandboxSite.description` says so.
- **not sandboxed** (``--no-sandbox``): ``python -I -S -B runner.py`` in a scratch folder with
  the runner's Python audit hook as the only guard; every row says "not sandboxed".

Either way the parent trusts nothing the child sends: replies are validated by
:mod:`.schema` (anything else: status ``protocol-error``); the submission's output is the
child's stderr pipe, counted here; refusals arrive on a separate pipe, written by the runner
before it refuses; time is the parent's deadline; memory is the cgroup's count of OOM kills,
or a MemoryError (which only costs the submission its own call).

:meth:`SubmissionProcess.function` gives a stand-in callable that sends its arguments to the
child and returns the child's result as plain data, so the checks run in the grader with the
grader's numpy, against reference values the child never sees. A confidential process
(made with ``confidential=True``, or sealed with :meth:`SubmissionProcess.seal` once the
visible checks are done, before it is sent a hidden input) passes on no text from the child
at all: its errors carry no message, its notes are the grader's own words, and nothing it
prints reaches the log.
"""

from __future__ import annotations

import io
import linecache
import os
import select
import shutil
import signal
import subprocess
import time
from typing import Any

import numpy as np

from . import runner
from .proxy import SubmittedFunction, plain_argument, student_exception
from .schema import (
    ProtocolError,
    parse_refusals,
    read_reply,
    validate_call_reply,
    validate_import_reply,
)
from .site import enlarge_pipe
from .statuses import PROCESS_STATUSES
from .untrusted import source_lines

#: What the instructor's log keeps of a submission's output (bytes).
LOG_BYTES = 64 * 1024
#: Most refusals recorded per process, and bytes read from the report pipe.
MAX_REFUSALS = 20
MAX_REPORT_BYTES = 64 * 1024
class SubmissionStopped(RuntimeError):
    """The submission's process is gone (timeout, crash, memory): the call has no result."""


# --------------------------------------------------------------------------- one child

class SubmissionProcess:
    """One running child for one submission's source code.

    Parameters
    ----------
    site : SandboxSite
    source : bytes
        The submission's exercises.py (given to the child from memory; the original is
        never touched).
    memory_mb : int
        Memory limit (MB): per process, and for the whole submission with a cgroup.
    confidential : bool
        From the start, no text from the child reaches a note, an error or the log (see
        :meth:`seal`, which makes a running process so).
    uid : int, optional
        The kernel uid of the submission (grader as root: one of its reserved range).
    budget : TimeBudget, optional
        The submission's total time, shared by all its processes and restarts.
    """

    def __init__(self, site, source, memory_mb, confidential=False, uid=None, budget=None):
        self.site = site
        self.uid = uid
        self.budget = budget
        self.source = source
        self.memory_mb = memory_mb
        self.confidential = confidential
        self.events = []            # statuses other than ok seen so far
        self.notes = []             # one-line explanations, for the feedback
        self.forbidden = []         # refusals the runner's guard reported
        self.output_bytes = 0       # counted here, on the pipe
        self.log = b""
        self.process: Any = None      # subprocess.Popen once started
        self.deadline: Any = None     # time.monotonic() seconds
        self.timeout_s: Any = None
        self._by_budget = False
        self._fds: dict = {}
        self._report = b""
        self._report_bytes = 0
        self._group: Any = None
        self._scratch: Any = None
        self._source_label: Any = None

    # ----------------------------------------------------------------- lifecycle

    def start(self, timeout_s):
        """Start the child and import the submission. Returns None or the import error.

        The import error is an (exception type name, message) pair; a child that dies,
        breaks the protocol or overruns ``timeout_s`` while importing raises
        SubmissionStopped.
        """
        self.close()
        self.set_budget(timeout_s)
        request_r, request_w = os.pipe()
        reply_r, reply_w = os.pipe()
        output_r, output_w = os.pipe()
        report_r, report_w = os.pipe()
        for fd in (request_w, reply_w):
            enlarge_pipe(fd)
        cpu_s = str(int(5 * timeout_s + 30))
        if self.site.sandboxed and self.site.limits:
            self._group = self.site.limits.new_group()
        launch = self.site.runner_launch(self.source, report_w, self.memory_mb, cpu_s,
                                         self._group, self.uid)
        self._scratch = launch.scratch
        child_ends = [request_r, reply_w, output_w, report_w, *launch.close_fds]
        try:
            self.process = subprocess.Popen(
                launch.command, stdin=request_r, stdout=reply_w, stderr=output_w,
                pass_fds=launch.pass_fds, cwd=launch.cwd, env=launch.env,
                start_new_session=True, close_fds=True)
        finally:
            for fd in child_ends:
                os.close(fd)
        self._fds = {"request": request_w, "reply": reply_r, "output": output_r,
                     "report": report_r}
        for fd in self._fds.values():
            os.set_blocking(fd, False)
        self._reply_file = io.FileIO(reply_r, "rb", closefd=False)
        doing = "importing the module" + (" (hidden checks)" if self.confidential else "")
        try:
            header, _ = self._receive(doing)
            error = validate_import_reply(header)
        except ProtocolError as problem:
            self._protocol_error(doing, problem)
        if error is None:
            return None
        type_name, message, _ = error
        self._classify_error(type_name)
        if self.confidential:
            return type_name, ""
        return type_name, message

    def seal(self):
        """Make the process confidential from here on, before it is sent a hidden input.

        What the child has written so far is read first (its output into the log, its
        refusals into the notes): all of it was written before the child held a hidden
        input, and any byte that could depend on one is written after, so it is read after
        the seal and reaches nothing but the counts. A restart after this is sealed too.
        """
        ready = [fd for key in ("output", "report") if (fd := self._fds.get(key)) is not None]
        try:
            self._drain(ready)
        except ProtocolError as problem:
            self._kill()
            self._note_protocol_error("finishing the visible checks", problem)
        self.confidential = True

    def set_budget(self, timeout_s):
        """Start a new wall-clock budget of ``timeout_s`` seconds for the calls that follow,
        cut short by the submission's total budget (:class:`~.limits.TimeBudget`)."""
        self.timeout_s = timeout_s
        self.deadline = time.monotonic() + timeout_s
        self._by_budget = self.budget is not None and self.budget.deadline < self.deadline
        if self._by_budget:
            self.deadline = self.budget.deadline

    @property
    def alive(self):
        return self.process is not None and self.process.poll() is None

    def close(self):
        """Stop the child (its whole sandbox), read what is left of its pipes, clean up."""
        if self.process is not None:
            request = self._fds.pop("request", None)
            if request is not None:
                os.close(request)               # EOF: a well-behaved runner exits now
            if self.process.poll() is None:
                try:
                    self.process.wait(timeout=0.5)
                except subprocess.TimeoutExpired:
                    pass
            self._kill()
            self._drain_after_exit()
            self.process = None
        for fd in self._fds.values():
            os.close(fd)
        self._fds = {}
        if self._group is not None:
            self._check_oom()
            self._group.kill_all()
            self._group.remove()
            self._group = None
        if self._scratch is not None:
            shutil.rmtree(self._scratch, ignore_errors=True)
            self._scratch = None

    def _kill(self):
        try:
            os.killpg(self.process.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        if self._group is not None:
            self._group.kill_all()
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass

    def _drain_after_exit(self):
        """Read the output and report pipes to their end (bounded: 1 s)."""
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline and ("output" in self._fds or "report" in self._fds):
            fds = [self._fds[k] for k in ("output", "report") if k in self._fds]
            ready, _, _ = select.select(fds, [], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                break
            try:
                self._drain(ready)
            except ProtocolError as problem:
                self._note_protocol_error("stopping", problem)

    # ----------------------------------------------------------------- calls

    def function(self, name):
        """A callable standing in for the submission's function ``name`` (see SubmittedFunction)."""
        return SubmittedFunction(self, name)

    def call(self, name, args, kwargs=None):
        """Call the child's ``name(*args, **kwargs)``; return its result, or raise its error.

        Arrays the function modified in place are modified in the caller's arrays too, so a
        check that looks for input mutation sees it.
        """
        payloads: list = []
        args = list(args)
        request = {"op": "call", "name": name,
                   "args": [runner.encode_value(np, plain_argument(a), payloads) for a in args],
                   "kwargs": {k: runner.encode_value(np, plain_argument(v), payloads)
                              for k, v in (kwargs or {}).items()}}
        result, mutated = self._exchange(request, payloads, f"running {name}", len(args))
        for index, changed in mutated.items():
            target = args[index]
            if isinstance(target, np.ndarray) and changed.shape == target.shape:
                try:
                    np.copyto(target, changed, casting="unsafe")
                except (ValueError, TypeError):
                    pass
        return result

    def euler(self, name, emg, dt, initial):
        """The activation trajectory (N x groups) integrated in the child with ``name``."""
        payloads: list = []
        request = {"op": "euler", "name": name,
                   "emg": runner.encode_value(np, np.asarray(emg, float), payloads),
                   "dt": runner.encode_value(np, np.asarray(dt, float), payloads),
                   "initial": float(initial)}
        result, _ = self._exchange(request, payloads, f"integrating {name}", 0)
        return result

    def _exchange(self, request, payloads, doing, arg_count):
        if self.confidential:
            doing = f"{doing} (hidden checks)"
        if not self.alive:
            raise SubmissionStopped(f"the submission's process is not running "
                                    f"({self._last_event() or 'stopped'})")
        try:
            runner.write_message(self._writer(doing), request, payloads)
            header, reply_payloads = self._receive(doing)
            kind, value = validate_call_reply(header, reply_payloads, arg_count)
        except ProtocolError as problem:
            self._protocol_error(doing, problem)
        if kind == "ok":
            return value
        type_name, message, lineno = value
        self._classify_error(type_name)
        if self.confidential:
            raise student_exception(type_name, "")
        self._raise_at_line(student_exception(type_name, message), lineno)

    @property
    def source_label(self):
        """The file name the submission's frames carry in the grader (see _raise_at_line)."""
        if self._source_label is None:
            self._source_label = f"<submission {id(self):x}>/exercises.py"
            lines = source_lines(self.source)
            linecache.cache[self._source_label] = (len(self.source), None, lines,
                                                   self._source_label)
        return self._source_label

    def _raise_at_line(self, error, lineno):
        """Raise ``error`` from a frame at line ``lineno`` of the submission's source.

        The checks name the line of the student's code where an error arose by looking for
        frames of the function's file in the traceback; this gives them one, so a sandboxed
        submission's feedback reads like the notebook's.
        """
        if not isinstance(lineno, int) or lineno < 1 or lineno > 100_000:
            raise error
        code = compile("\n" * (lineno - 1) + "raise error", self.source_label, "exec")
        exec(code, {"error": error})

    def _classify_error(self, type_name):
        # A child can only hurt itself by claiming these: the call it answers scores 0.
        if type_name == "MemoryError":
            self._event("memory", f"ran out of memory (limit {self.memory_mb} MB)")
        elif type_name in ("SystemExit", "KeyboardInterrupt"):
            self._event("crash", f"tried to stop the process ({type_name})")

    def _event(self, status, note):
        if note not in self.notes:
            self.notes.append(note)
        self.events.append(status)

    def _last_event(self):
        return self.notes[-1] if self.notes else ""

    def _remaining(self, doing):
        remaining = self.deadline - time.monotonic()
        if remaining <= 0:
            self._kill()
            if self._by_budget:
                self.budget.spent = True
                self._event("timeout", f"stopped while {doing}: {self.budget.describe()}")
                raise SubmissionStopped(self.budget.describe())
            self._event("timeout", f"stopped after {self.timeout_s:g} s while {doing}")
            raise SubmissionStopped(f"time limit of {self.timeout_s:g} s exceeded")
        return remaining

    def _check_oom(self):
        if self._group is not None and self._group.oom_kills() > 0:
            self._event("memory", f"ran out of memory (the submission's processes together "
                                  f"passed {self.memory_mb} MB and were stopped)")

    def _died(self, doing):
        code = self.process.poll()
        if code is None:
            self._kill()
            code = self.process.poll()
        self._check_oom()
        if code is not None and code < 0:
            how = f"killed by signal {_signal_name(-code) or -code}"
        elif (self.site.sandboxed and code is not None and code > 128
              and _signal_name(code - 128)):
            # bwrap reports a child killed by signal N as exit code 128 + N.
            how = f"killed by signal {_signal_name(code - 128)}"
        else:
            how = f"exited with code {code}"
        if self.confidential:
            # An exit code or a signal number is a byte the submission chooses: from the
            # process that holds the hidden inputs, only the fact that it stopped.
            self._event("crash", f"the process stopped while {doing}")
            raise SubmissionStopped("the submission's process stopped")
        self._event("crash", f"the process {how} while {doing}")
        raise SubmissionStopped(f"the submission's process {how}")

    def _protocol_error(self, doing, problem):
        self._kill()
        self._note_protocol_error(doing, problem)
        raise SubmissionStopped("the submission's process broke the grading protocol") \
            from None

    def _note_protocol_error(self, doing, problem):
        detail = "" if self.confidential else f" ({problem})"
        self._event("protocol-error", f"sent the grader a message it does not accept while "
                                      f"{doing}{detail}; the process was stopped")

    # ----------------------------------------------------------------- pipes

    def _wait(self, doing, read_fd=None, write_fd=None):
        """Until ``read_fd`` is readable or ``write_fd`` writable, within the deadline.

        Meanwhile the output and report pipes are read, so a child blocked on printing
        never blocks the grader.
        """
        while True:
            remaining = self._remaining(doing)
            reads = [fd for fd in (read_fd, self._fds.get("output"), self._fds.get("report"))
                     if fd is not None]
            ready, writable, _ = select.select(reads, [write_fd] if write_fd is not None
                                               else [], [], remaining)
            side = [fd for fd in ready if fd != read_fd]
            if side:
                self._drain(side)
            if (read_fd is not None and read_fd in ready) or writable:
                return

    def _drain(self, fds):
        """Read what is ready on the output and report pipes (counted and capped here)."""
        for key in ("output", "report"):
            fd = self._fds.get(key)
            if fd is None or fd not in fds:
                continue
            while True:
                try:
                    chunk = os.read(fd, 65536)
                except BlockingIOError:
                    break
                if not chunk:
                    os.close(self._fds.pop(key))
                    break
                if key == "output":
                    self._count_output(chunk)
                else:
                    self._take_report(chunk)

    def _count_output(self, chunk):
        self.output_bytes += len(chunk)
        if len(self.log) < LOG_BYTES and not self.confidential:
            self.log += chunk[:LOG_BYTES - len(self.log)]
        if self.output_bytes > runner.OUTPUT_LIMIT_BYTES and "output-limit" not in self.events:
            self._event("output-limit", f"printed more than "
                        f"{runner.OUTPUT_LIMIT_BYTES // 1024} KB (the rest was dropped)")

    def _take_report(self, chunk):
        self._report_bytes += len(chunk)
        if self._report_bytes > MAX_REPORT_BYTES:
            raise ProtocolError("the refusal report is larger than the guard ever writes")
        self._report += chunk
        complete, _, self._report = self._report.rpartition(b"\n")
        if not complete:
            return
        for attempt in parse_refusals(complete + b"\n"):
            if len(self.forbidden) >= MAX_REFUSALS:
                break
            self.forbidden.append(attempt)
            if self.confidential:
                self._event("forbidden", "refused: something not allowed while grading, in "
                                         "the hidden checks' process")
            else:
                self._event("forbidden", f"refused: {attempt}")

    def _writer(self, doing):
        fd = self._fds["request"]

        def write(data):
            # Write straight away (the pipe usually has room); wait, with the deadline,
            # only when it is full, so a child that stops reading cannot block the grader.
            view = memoryview(data)
            while view:
                try:
                    view = view[os.write(fd, view):]
                except BlockingIOError:
                    self._wait(doing, write_fd=fd)
                except (BrokenPipeError, OSError):
                    self._died(doing)
        return write

    def _read_exactly(self, n, doing):
        data = bytearray(n)
        view = memoryview(data)
        filled = 0
        while filled < n:
            count = self._reply_file.readinto(view[filled:])
            if count is None:                        # nothing yet
                self._wait(doing, read_fd=self._fds["reply"])
                continue
            if count == 0:
                self._died(doing)
            filled += count
        return data

    def _receive(self, doing):
        return read_reply(lambda n: self._read_exactly(n, doing))

    # ----------------------------------------------------------------- summary

    @property
    def status(self):
        """The worst status seen (see statuses.PROCESS_STATUSES)."""
        for status in PROCESS_STATUSES:
            if status in self.events:
                return status
        return "ok"


def _signal_name(number):
    """'SIGKILL' for 9; None for a number that is no signal."""
    try:
        return signal.Signals(number).name
    except ValueError:
        return None
