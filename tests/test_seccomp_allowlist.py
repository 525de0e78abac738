"""The sandbox's seccomp filter is an allowlist (issue 33): inside the real sandbox (the
grader's launcher, bubblewrap options and filter, the submission's uid as root), one process
makes every x86_64 system call outside the list, and every listed call with each argument
value the filter refuses (with and without bit 32 set: the kernel reads those arguments as
32 bits), and each is refused; an allowed value with bit 32 set is allowed, as the kernel
runs it. The control runs the same probe in the same sandbox under a filter that allows
everything: there the kernel runs most of the calls (the probe's harmless arguments give
EFAULT, EBADF, EINVAL...), and the attacks of findings 1 and 2 (a lock command or
MADV_PAGEOUT with bit 32 set, preadv2 with RWF_NOWAIT) are not refused, so the probe tells the
filter's refusals apart.
"""

import errno
import json
import os
import subprocess

import pytest

from workshop_lib.grading import seccomp_filter
from workshop_lib.grading.seccomp_filter import (
    ARGUMENT_RULES,
    CLONE_REFUSED_BITS,
    CLONE_THREAD,
    INT32,
    OTHER_REFUSALS,
    allowed_calls,
)

pytestmark = pytest.mark.skipif(os.uname().machine != "x86_64",
                                reason="the system-call numbers swept are x86_64's")

#: Numbers swept: every x86_64 call (about 460 today) and the empty numbers up to 1024.
SWEEP_END = 1024
BIT32 = 1 << 32
#: x86_64 numbers of the calls whose arguments the probe sets.
NR = {"fcntl": 72, "ioctl": 16, "madvise": 28, "preadv2": 327, "pwritev2": 328, "clone": 56}
#: Calls the control (no filter) skips: pause() would wait for ever, and vfork's child would
#: run the probe on its parent's stack.
CONTROL_SKIPS = {34, 58}
#: uretprobe (335) and uprobe (336): newer kernels pass them through every seccomp filter on
#: purpose (they act only from a probe's trampoline: elsewhere 335 kills the caller with
#: SIGILL and 336 answers EPROTO, as on this machine, with the grader's filter and without
#: alike); this libseccomp names neither, so the sweep leaves them out where it names none.
BEFORE_SECCOMP = {335, 336}

PROBE = r"""
import ctypes, json, mmap, os, sys
libc = ctypes.CDLL(None, use_errno=True)
libc.syscall.restype = ctypes.c_long
libc.syscall.argtypes = [ctypes.c_long] * 7
page = mmap.mmap(-1, 4096)
address = ctypes.addressof(ctypes.c_char.from_buffer(page))
fd = os.open("/grader/runner.py", os.O_RDONLY)
buffer = ctypes.create_string_buffer(16)
iovec = (ctypes.c_uint64 * 2)(ctypes.addressof(buffer), 16)
places = {"PAGE": address, "FD": fd, "IOV": ctypes.addressof(iovec)}
me = os.getpid()
out = []
for label, number, args in json.loads(sys.stdin.read()):
    values = [places.get(a, a) if isinstance(a, str) else a for a in args]
    values = [v - (1 << 64) if v >= 1 << 63 else v for v in values]
    values += [0] * (6 - len(values))
    ctypes.set_errno(0)
    result = libc.syscall(number, *values)
    if os.getpid() != me:
        os._exit(0)                     # a fork or clone that was let through: its child
    out.append([label, ctypes.get_errno() if result < 0 else 0])
import threading, time
threading.Thread(target=time.sleep, args=(0.01,)).start()    # threads and sleeping work
out.append(["thread", 0])
print(json.dumps(out))
"""


def number_of(name):
    """The call's x86_64 number, as libseccomp knows it (negative: unknown)."""
    import pyseccomp  # type: ignore[import-untyped]

    return pyseccomp.resolve_syscall(pyseccomp.Arch.NATIVE, name)


def _named(number):
    import pyseccomp

    try:
        pyseccomp.resolve_syscall(pyseccomp.Arch.NATIVE, number)
    except ValueError:
        return False
    return True


def plan(skip=()):
    """[label, number, args] of every probe, and {label: expected errno or "runs"}."""
    allowed = {number_of(name) for name in allowed_calls()}
    other = {number_of(name): code for name, (code, _) in OTHER_REFUSALS.items()}
    probes, expected = [], {}

    def add(label, number, args, outcome):
        probes.append([label, number, args])
        expected[label] = outcome

    unassigned = {n for n in BEFORE_SECCOMP if not _named(n)}
    for number in range(SWEEP_END):
        if number not in allowed and number not in skip and number not in unassigned:
            add(f"nr {number}", number, [INT32 * (BIT32 + 1)] * 6,
                other.get(number, errno.EPERM))
    for name, (index, _, values) in ARGUMENT_RULES.items():
        width = {"fcntl": 1100, "ioctl": 0x5500, "madvise": 120}.get(name, 128)
        start = 0x5400 if name == "ioctl" else 0
        tried = set(range(start, width)) | {INT32, 0x7FFFFFFF}
        for value in sorted(tried):
            for high in (0, BIT32):
                args = {"fcntl": ["FD", 0, 0], "ioctl": ["FD", 0, 0],
                        "madvise": ["PAGE", 4096, 0],
                        "preadv2": ["FD", "IOV", 1, 0, 0, 0],
                        "pwritev2": [INT32, "IOV", 1, 0, 0, 0]}[name]
                args[index] = value | high
                verdict = "runs" if value in values else errno.EPERM
                add(f"{name} {value | high:#x}", NR[name], args, verdict)
    # A process (SIGCHLD alone: fork), and a thread with a namespace bit or CLONE_PARENT.
    flags = [0] + [1 << bit for bit in range(32) if CLONE_REFUSED_BITS >> bit & 1]
    for flag in flags:
        for high in (0, BIT32):
            thread = CLONE_THREAD | 0x900 if flag else 0       # + CLONE_VM | CLONE_SIGHAND
            add(f"clone {flag | thread | high:#x}", NR["clone"],
                [flag | thread | 17 | high, 0], errno.EPERM)
    expected["thread"] = 0
    return probes, expected


def run_probe(site, bpf, probes):
    """The probe inside ``site``'s sandbox, under the seccomp program ``bpf``."""
    source_fd = os.memfd_create("exercises.py")
    filter_fd = os.memfd_create("seccomp.bpf")
    os.write(filter_fd, bpf)
    os.lseek(filter_fd, 0, os.SEEK_SET)
    try:
        command = site.launch_command(
            site.bwrap_command(source_fd, filter_fd, ["-c", PROBE]),
            uid=site.next_uid())
        result = subprocess.run(command, capture_output=True, text=True, timeout=120,
                                pass_fds=(source_fd, filter_fd), input=json.dumps(probes),
                                check=False)
    finally:
        os.close(source_fd)
        os.close(filter_fd)
    assert result.returncode == 0, result.stderr[-2000:]
    return dict(json.loads(result.stdout.splitlines()[-1]))


@pytest.fixture(scope="module")
def site():
    from workshop_lib.grading.site import SandboxSite, SandboxUnavailable

    try:
        with SandboxSite() as made:
            yield made
    except SandboxUnavailable as error:
        pytest.skip(f"no sandbox here: {error}")


def test_every_call_outside_the_list_and_every_refused_value_is_refused(site):
    probes, expected = plan()
    got = run_probe(site, site.seccomp_bpf, probes)
    wrong = {label: (expected[label], got[label]) for label in expected
             if (got[label] in (errno.EPERM, errno.ENOSYS, errno.EAFNOSUPPORT)
                 if expected[label] == "runs" else got[label] != expected[label])}
    assert not wrong, dict(list(wrong.items())[:40])
    assert sum(1 for v in expected.values() if v != "runs") > 2000


def test_control_without_the_filter_the_probe_sees_the_kernel_run_them(site):
    import tempfile

    import pyseccomp

    program = pyseccomp.SyscallFilter(pyseccomp.ALLOW)
    with tempfile.TemporaryFile() as handle:
        program.export_bpf(handle)
        handle.seek(0)
        allow_all = handle.read()
    probes, expected = plan(skip=CONTROL_SKIPS)
    # Not the clones: a thread on the probe's own stack would crash it.
    got = run_probe(site, allow_all, [p for p in probes if not p[0].startswith("clone")])
    swept = [label for label in expected if label.startswith("nr ")]
    refused = [label for label in swept if got[label] == errno.EPERM]
    # The kernel itself refuses a few with EPERM (capabilities the sandbox lacks).
    assert len(refused) < 0.1 * len(swept), refused
    # Findings 1 and 2: what the old filter let through runs without a filter.
    for label in ("fcntl 0x100000006", "fcntl 0x100000402", "madvise 0x100000015",
                  "preadv2 0x8", "preadv2 0x100000008"):
        assert got[label] != errno.EPERM, label


def test_the_tables_say_why_and_name_calls_libseccomp_knows():
    for why, names in seccomp_filter.ALLOWED.items():
        assert len(why) > 30 and names, why
    for name in allowed_calls() + list(OTHER_REFUSALS):
        assert number_of(name) >= 0, name
    assert len(allowed_calls()) == len(set(allowed_calls()))
    for name in ("flock", "fadvise64", "mincore", "keyctl", "ptrace", "io_uring_setup",
                 "unshare", "mount", "bpf", "kill", "inotify_init1", "cachestat"):
        assert name not in allowed_calls(), name
