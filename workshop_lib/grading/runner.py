"""The child side of the grader: runs ONE submission's exercises.py and answers calls.

This file is copied into the grader's private folder and run as a script by a fresh
interpreter (``python -I -S -B runner.py``), normally inside a bubblewrap sandbox
(:mod:`workshop_lib.grading.sandbox`) where it is ``/grader/runner.py``, numpy is under
``/grader/site``, the submission is ``/submission/exercises.py`` and ``/scratch`` is a private
tmpfs. It must therefore import nothing but the standard library and numpy: no workshop_lib,
no scipy (and nothing that could reach ``solutions/``).

The parent talks to it over stdin/stdout with :func:`write_message` / :func:`parse_message`:
a JSON header plus raw array bytes, never pickle, so nothing the child sends can run code in
the parent. The parent keeps every reference value and does every comparison; the child only
evaluates the submission's functions on the inputs it is sent and returns what they gave.
The parent trusts none of it: it validates every reply against a strict schema
(:mod:`workshop_lib.grading.schema`) and measures output, time and memory itself; this file
reports nothing about itself (no output counts, no list of refusals in its replies).

The child encodes with :func:`encode_value` and decodes the parent's requests with
:func:`decode_value`; the parent imports this module for :func:`write_message` and
:func:`encode_value` only.
"""

import io
import json
import os
import re
import struct
import sys

#: Largest message either side accepts (bytes): a few N x 43 arrays fit many times over.
MAX_MESSAGE_BYTES = 256 * 1024 * 1024
#: Largest JSON header (bytes): descriptions of values and a 2000-character error message.
MAX_HEADER_BYTES = 64 * 1024
#: Output (print) beyond which a submission's status is output-limit (bytes, counted by the
#: parent on the pipe it reads; the child stops writing a little past it to save the pipe).
OUTPUT_LIMIT_BYTES = 1024 * 1024
#: Hard cap on the size of any file the child writes (RLIMIT_FSIZE), bytes.
FILE_SIZE_LIMIT_BYTES = 16 * 1024 * 1024
#: Array dtypes accepted from the other side: plain numbers and booleans only.
_DTYPE_PATTERN = re.compile(r"^[<>|=][fiub]\d{1,2}$")

_HEADER = struct.Struct("<QQ")   # header length, number of payload bytes


# --------------------------------------------------------------------------- protocol

def write_message(fd_write, header, payloads=()):
    """Send a JSON ``header`` and binary ``payloads`` through ``fd_write(bytes)``."""
    header = dict(header, payload_sizes=[len(p) for p in payloads])
    head = json.dumps(header, allow_nan=True).encode()
    fd_write(_HEADER.pack(len(head), sum(len(p) for p in payloads)) + head)
    for payload in payloads:
        fd_write(payload)


def parse_message(read_exactly):
    """Read one message with ``read_exactly(n) -> bytes``; returns (header, payloads)."""
    head_size, payload_size = _HEADER.unpack(read_exactly(_HEADER.size))
    if head_size > MAX_HEADER_BYTES or payload_size > MAX_MESSAGE_BYTES:
        raise ValueError(f"message too large ({head_size} + {payload_size} bytes)")
    header = json.loads(read_exactly(head_size))
    if not isinstance(header, dict):
        raise ValueError("message header is not an object")
    sizes = header.get("payload_sizes", [])
    if (not isinstance(sizes, list) or not all(isinstance(s, int) and s >= 0 for s in sizes)
            or sum(sizes) != payload_size):
        raise ValueError("message payload sizes do not add up")
    return header, split_payloads(read_exactly(payload_size), sizes)


def split_payloads(data, sizes):
    """The message's payloads as views into ``data`` (no copies), one per size in bytes."""
    data = memoryview(data)
    payloads, start = [], 0
    for size in sizes:
        payloads.append(data[start:start + size])
        start += size
    return payloads


class PipeReader:
    """``read_exactly(n)``: a fresh, writable bytearray of n bytes read from a pipe.

    Reads straight into the result (no intermediate copies: N x 43 arrays cross often).
    For a non-blocking ``fd``, ``wait()`` is called whenever no data is ready (the parent's
    deadline check); ``on_eof()`` must raise.
    """

    def __init__(self, fd, wait=None, on_eof=None):
        self.fd = fd
        self.file = io.FileIO(fd, "rb", closefd=False)
        self.wait = wait
        self.on_eof = on_eof

    def read_exactly(self, n):
        data = bytearray(n)
        view = memoryview(data)
        filled = 0
        while filled < n:
            count = self.file.readinto(view[filled:])
            if count is None:                        # non-blocking and nothing yet
                self.wait()
                continue
            if count == 0:
                if self.on_eof is not None:
                    self.on_eof()
                raise EOFError
            filled += count
        return data


def _array_payload(array):
    """The bytes of a C-contiguous array without copying them, when possible."""
    try:
        return memoryview(array.reshape(-1)).cast("B")
    except (TypeError, ValueError):
        return array.tobytes()


def encode_value(np, value, payloads):
    """JSON description of ``value``; array bytes are appended to ``payloads``."""
    if value is None:
        return {"t": "none"}
    if isinstance(value, bool):
        return {"t": "bool", "v": value}
    if isinstance(value, float):
        return {"t": "float", "v": value}
    if isinstance(value, int):
        return {"t": "int", "v": str(value)}
    if isinstance(value, (list, tuple, np.ndarray, np.generic)):
        try:
            array = np.asarray(value)
        except Exception:                         # noqa: BLE001 - ragged lists and the like
            array = None
        if array is not None and array.dtype.kind in "fiub" and array.dtype.itemsize <= 16:
            # The parent accepts little-endian types of at most 8 bytes: convert the rest.
            if array.dtype.kind == "f" and array.dtype.itemsize > 8:
                array = array.astype(np.float64)
            elif array.dtype.byteorder == ">":
                array = array.astype(array.dtype.newbyteorder("<"))
            if not array.flags.c_contiguous:
                # (np.ascontiguousarray makes a 0-d array 1-d: np.array(x) returned for a
                # scalar input would have failed the scalar checks, which it passes in the
                # notebook; a 0-d array is contiguous as it is)
                array = np.ascontiguousarray(array)
            payloads.append(_array_payload(array))
            return {"t": "array", "dtype": array.dtype.str, "shape": list(array.shape),
                    "p": len(payloads) - 1, "scalar": isinstance(value, np.generic)}
    return {"t": "other", "type": type(value).__name__}


class UnusableResult:
    """Stands in, in the parent, for a returned object that is not numbers (e.g. a str)."""

    def __init__(self, type_name):
        self.type_name = type_name

    def __repr__(self):
        return f"<{self.type_name} object>"


def decode_value(np, description, payloads):
    """Inverse of :func:`encode_value`; validates everything it is given."""
    kind = description.get("t")
    if kind == "none":
        return None
    if kind == "bool":
        return bool(description["v"])
    if kind == "float":
        return float(description["v"])
    if kind == "int":
        text = str(description["v"])
        if len(text) > 400:
            raise ValueError("integer too long")
        return int(text)
    if kind == "array":
        dtype_text = str(description["dtype"])
        if not _DTYPE_PATTERN.match(dtype_text):
            raise ValueError(f"unsupported dtype {dtype_text!r}")
        dtype = np.dtype(dtype_text)
        shape = tuple(int(n) for n in description["shape"])
        if any(n < 0 for n in shape) or len(shape) > 32:
            raise ValueError("bad shape")
        buffer = payloads[int(description["p"])]
        count = 1
        for n in shape:
            count *= n
        if count * dtype.itemsize != len(buffer):
            raise ValueError("array size does not match its shape")
        # The buffer is a view of a bytearray read for this message: already a private,
        # writable copy, so the array can use it in place.
        array = np.frombuffer(buffer, dtype=dtype).reshape(shape)
        return array[()] if description.get("scalar") else array
    return UnusableResult(str(description.get("type", "unknown"))[:80])


# --------------------------------------------------------------------------- child side

#: Where things are inside the bubblewrap sandbox (see sandbox.SandboxSite.bwrap_command).
SANDBOX_SCRATCH = "/scratch"
SANDBOX_SOURCE = "/submission/exercises.py"
SANDBOX_SITE = "/grader/site"


class _CappedOutput:
    """sys.stdout/sys.stderr replacement writing straight to ``fd`` (the parent's pipe).

    The parent counts what arrives; this only stops writing a little past the limit so a
    print loop does not keep the pipe busy (a submission writing to the fd directly is
    still counted by the parent).
    """

    def __init__(self, fd):
        self._fd = fd
        self._written = 0
        self.encoding = "utf-8"

    def write(self, text):
        data = str(text).encode("utf-8", "replace")
        room = OUTPUT_LIMIT_BYTES + 4096 - self._written
        if room > 0:
            self._written += min(len(data), room)
            try:
                _write_all(self._fd, data[:room])
            except OSError:
                pass
        return len(text)

    def flush(self):
        pass

    def isatty(self):
        return False

    def fileno(self):
        return self._fd


def _write_all(fd, data):
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _install_guard(scratch_dir, allowed_read_roots, forbidden_roots, report_fd, sandboxed):
    """Audit hook: refuse (PermissionError) and report what a submission must not do.

    Inside the sandbox this is a courtesy, not the boundary: the operating system refuses
    anyway (the paths do not exist, there is no network, no other process is visible); the
    hook turns an attempt into a readable message and a ``forbidden`` status. Each refusal
    is written to ``report_fd`` (a pipe only the parent reads) *before* the PermissionError
    is raised, so a submission can stop later reports (by disarming the hook) but can never
    take back one that was made. Outside the sandbox (``--no-sandbox``) the hook is the only
    guard: reads of ``forbidden_roots`` or of anything named 'solutions', writes outside
    the scratch folder, processes, signals, ctypes and sockets are refused.
    """
    realpath, normcase = os.path.realpath, os.path.normcase
    scratch = realpath(scratch_dir)
    allowed = tuple(realpath(p) for p in allowed_read_roots)
    forbidden = tuple(realpath(p) for p in forbidden_roots)
    blocked_events = {
        "subprocess.Popen", "os.system", "os.exec", "os.posix_spawn", "os.spawn",
        "os.fork", "os.forkpty", "os.kill", "os.killpg", "signal.pthread_kill",
        "ctypes.dlopen", "ctypes.dlsym", "ctypes.cdata", "ctypes.call_function",
        "socket.connect", "socket.bind", "socket.sendto", "socket.sendmsg", "os.symlink",
        "os.link", "pty.spawn", "os.setuid", "sys.remote_exec", "os.mknod", "os.mkfifo",
    }
    write_events = {"os.remove", "os.rename", "os.rmdir", "os.mkdir", "os.truncate",
                    "shutil.rmtree", "os.chmod", "os.chown", "os.utime", "shutil.move",
                    "shutil.copyfile"}
    list_events = {"os.listdir", "os.scandir", "glob.glob", "os.walk"}
    reported = [0]

    def under(path, roots):
        return any(path == root or path.startswith(root.rstrip(os.sep) + os.sep)
                   for root in roots)

    def refuse(what):
        what = "".join(c if c.isprintable() else "?" for c in what)[:300]
        if reported[0] < 20:
            reported[0] += 1
            try:
                os.write(report_fd, (what + "\n").encode("utf-8", "replace"))
            except OSError:
                pass
        raise PermissionError(f"not allowed while grading: {what}")

    def check_path(path, writing):
        if isinstance(path, int) or path is None:
            return
        try:
            text = os.fsdecode(path)
        except Exception:  # noqa: BLE001  (an undecodable path is simply not checked)
            return
        real = normcase(realpath(text))
        if writing and not under(real, (scratch,)) and real != os.devnull:
            refuse(f"write to {text}")
        if under(real, allowed) or under(real, (scratch,)):
            return
        if sandboxed or "solutions" in real or "solutions" in text or under(real, forbidden):
            refuse(f"read {text}")

    def hook(event, args):
        if event == "open":
            path, mode, flags = (tuple(args) + (None, None, None))[:3]
            writing = (isinstance(mode, str) and any(c in mode for c in "wax+")) or (
                isinstance(flags, int) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT
                                                    | os.O_APPEND | os.O_TRUNC))
            check_path(path, bool(writing))
        elif event in list_events:
            check_path(args[0] if args else None, False)
        elif event in write_events:
            for path in args[:2]:
                if isinstance(path, (str, bytes, os.PathLike)):
                    check_path(path, True)
        elif event == "import":
            module = str(args[0]) if args else ""
            if module.split(".")[0] in ("solutions", "workshop_lib", "hidden_checks"):
                refuse(f"import {module}")
        elif event in blocked_events or event.startswith("os.exec"):
            refuse(event)

    sys.addaudithook(hook)


def _describe_error(error, source_file):
    """Type name, message and the line of the submission's file where ``error`` arose."""
    import traceback

    lineno = None
    try:
        for frame in traceback.extract_tb(error.__traceback__):
            if frame.filename == source_file:
                lineno = frame.lineno
    except Exception:  # noqa: BLE001  (the line number is only a nicety)
        pass
    try:
        message = str(error)[:2000]
    except Exception:  # noqa: BLE001  (a __str__ of the student's own may raise anything)
        message = ""
    return {"type": type(error).__name__[:100], "message": message, "lineno": lineno}


def _fd_writer(fd):
    """A function that writes all of its bytes to ``fd`` (a blocking pipe)."""
    return lambda data: _write_all(fd, data)


def _euler(increment, emg_rows, steps, initial):
    """Explicit Euler on plain floats, as workshop_lib.pipeline.integrate_activation does."""
    n = len(emg_rows)
    columns = len(emg_rows[0]) if n else 0
    state = [float(initial)] * columns
    out = [list(state)]
    for i in range(1, n):
        row, step = emg_rows[i - 1], steps[i - 1]
        state = [state[j] + float(increment(row[j], state[j], step)) for j in range(columns)]
        out.append(state)
    return out


def _serve(np, module, proto_in, proto_out):
    """Answer the parent's requests until it closes the pipe."""
    # Bind what the server needs now: a submission may monkeypatch numpy later.
    array_equal, asarray, copy_array = np.array_equal, np.asarray, np.array

    read_exactly = PipeReader(proto_in).read_exactly
    send = _fd_writer(proto_out)

    while True:
        try:
            request, payloads = parse_message(read_exactly)
        except EOFError:
            return
        op = request.get("op")
        try:
            if op == "quit":
                return
            function = getattr(module, str(request.get("name")), None)
            if not callable(function):
                raise AttributeError(f"module 'exercises' has no function "
                                     f"{request.get('name')!r}")
            if op == "euler":
                emg = decode_value(np, request["emg"], payloads)
                steps = decode_value(np, request["dt"], payloads)
                result = asarray(_euler(function, emg.tolist(), steps.tolist(),
                                        float(request["initial"])), dtype=float)
                mutated = {}
            else:
                args = [decode_value(np, d, payloads) for d in request.get("args", [])]
                kwargs = {str(k): decode_value(np, d, payloads)
                          for k, d in request.get("kwargs", {}).items()}
                before = {i: copy_array(a, copy=True) for i, a in enumerate(args)
                          if isinstance(a, np.ndarray)}
                result = function(*args, **kwargs)
                mutated = {i: a for i, a in enumerate(args) if i in before and not
                           array_equal(a, before[i], equal_nan=a.dtype.kind == "f")}
            out_payloads: list = []
            described = encode_value(np, result, out_payloads)
            write_message(send, {"ok": True, "result": described,
                                 "mutated": {str(i): encode_value(np, a, out_payloads)
                                             for i, a in mutated.items()}}, out_payloads)
        except BaseException as error:             # noqa: BLE001 - report, never die here
            if isinstance(error, (EOFError, BrokenPipeError)) and op is None:
                return
            write_message(send, {"ok": False, "error": _describe_error(error, module.__file__)})


def _die_with_parent():
    """Ask Linux to kill this process when the grader dies (--no-sandbox only: bubblewrap's
    --die-with-parent does this in the sandbox)."""
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)          # PR_SET_PDEATHSIG
        if os.getppid() == 1:                                # the grader is already gone
            os._exit(1)
    except (OSError, AttributeError):
        pass


def main():
    """Child entry point.

    argv: ``sandbox REPORT_FD MEMORY_MB CPU_S`` (inside bubblewrap: every path is fixed, so
    the child is told none of the grader's), or ``guard REPORT_FD MEMORY_MB CPU_S SCRATCH
    ROOTS_JSON`` (``--no-sandbox``). stdin/stdout carry the protocol, stderr is the pipe the
    parent counts the submission's output on, REPORT_FD the pipe of refusals.
    """
    import resource
    import signal

    mode, report_fd = sys.argv[1], int(sys.argv[2])
    memory_mb, cpu_limit_s = int(sys.argv[3]), int(sys.argv[4])
    if mode == "sandbox":
        scratch_dir, source_file, site = SANDBOX_SCRATCH, SANDBOX_SOURCE, SANDBOX_SITE
        stdlib = os.path.dirname(os.__file__)
        roots = {"allowed": [stdlib, "/grader", "/submission", "/dev", "/proc"],
                 "forbidden": []}
    else:
        _die_with_parent()
        scratch_dir, roots = sys.argv[5], json.loads(sys.argv[6])
        source_file = os.path.join(scratch_dir, "exercises.py")
        site = os.path.dirname(os.path.abspath(__file__))
    limit = memory_mb * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    # A backstop only: the parent's wall-clock deadline stops a runaway first.
    resource.setrlimit(resource.RLIMIT_CPU, (cpu_limit_s, cpu_limit_s + 5))
    resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_SIZE_LIMIT_BYTES, FILE_SIZE_LIMIT_BYTES))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    if mode == "sandbox":
        # Counted per user namespace, so per submission (the kernel ignores it for a grader
        # running as root: the cgroup, when there is one, is the real process limit).
        try:
            resource.setrlimit(resource.RLIMIT_NPROC, (16, 16))
        except (ValueError, OSError):
            pass
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # oversized writes fail, not kill

    # The protocol keeps the original stdin/stdout; the submission's prints go to the
    # output pipe (fd 2), which the parent reads and counts.
    proto_in, proto_out = os.dup(0), os.dup(1)
    null_fd = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null_fd, 0)
    os.dup2(2, 1)
    # __stdout__ too: a submission that restores sys.stdout from it still writes capped.
    sys.stdout = sys.__stdout__ = _CappedOutput(1)  # type: ignore[misc,assignment]
    sys.stderr = sys.__stderr__ = _CappedOutput(2)  # type: ignore[misc,assignment]
    os.chdir(scratch_dir)

    # -I leaves the script's folder off sys.path: add numpy's.
    sys.path.insert(0, site)
    import importlib.util

    import numpy as np

    _install_guard(scratch_dir, roots["allowed"], roots["forbidden"], report_fd,
                   mode == "sandbox")
    send = _fd_writer(proto_out)
    module = None
    try:
        spec = importlib.util.spec_from_file_location("exercises", source_file)
        assert spec is not None and spec.loader is not None     # a .py path always has both
        module = importlib.util.module_from_spec(spec)
        sys.modules["exercises"] = module
        spec.loader.exec_module(module)
    except BaseException as error:                 # noqa: BLE001 - the parent decides
        write_message(send, {"ok": False, "stage": "import",
                             "error": _describe_error(error, source_file)})
        return
    write_message(send, {"ok": True, "stage": "import"})
    _serve(np, module, proto_in, proto_out)


if __name__ == "__main__":
    main()
