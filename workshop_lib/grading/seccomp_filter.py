"""The system calls a sandbox may make: one allowlist, compiled once per grading run into the
seccomp-BPF program that bubblewrap loads (``--seccomp FD``) before it starts the runner.

Default deny. :data:`ALLOWED` names every call the sandboxed interpreter, numpy and the
runner's protocol need, each group with why; the list is measured (``python
benchmarks/sandbox_syscalls.py`` grades a class under ``strace -f`` and prints every call
made after the filter was loaded, and fails on one the list does not allow). A few allowed
calls are allowed only for some argument values (:data:`ARGUMENT_RULES`): the kernel reads
those arguments as 32-bit ``int`` or ``unsigned int``, so each is compared on its low 32
bits (a value with bit 32 set is the same value to the kernel, and gets the same verdict).
Every other call, and every refused value, fails with ``EPERM`` without running: the
student sees a Python ``PermissionError`` in their feedback, the grader a normal reply.
``clone3`` fails with ``ENOSYS`` (its flags sit in memory, where a filter cannot read them;
the C library then falls back to ``clone``, whose flags it can). System calls of another
architecture (i386, x32) kill the process (libseccomp's default for a foreign architecture).

Why an allowlist: what no namespace separates is kernel state reached through a shared inode
or a shared user (locks and leases, watches, page-cache residency, keyrings), and calls that
would let a submission leave its sandbox; a list of refused calls missed some, an allowlist
of what Python needs leaves out, by default, everything new. Page-cache timing needs no
special call at all, so the hidden inputs no longer rely on the filter: they are drawn for
each submission and run (THREAT_MODEL.md).

The filter is built with libseccomp (its official Python bindings, ``seccomp``, where they
are importable, else ``pyseccomp``, a ctypes binding of the same library with the same API).
Where neither loads, or the library cannot compile a rule, :func:`build_filter` raises
:class:`SeccompUnavailable` with one line, and grading refuses to start (``--no-sandbox``
aside). ``tests/test_seccomp_allowlist.py`` tries every x86_64 call outside the list, and
every refused argument value with and without bit 32, inside the real sandbox.
"""

from __future__ import annotations

import errno

#: Every call allowed with any arguments, by why it is needed. Measured on a graded class
#: (``benchmarks/sandbox_syscalls.py``: 40 calls; the runner's error paths and a student's
#: ordinary code add the time, thread and signal calls named here).
ALLOWED = {
    "starting: bubblewrap execs the interpreter after loading the filter (the sandbox holds "
    "no other program), then the C library's and the interpreter's own start":
        ("execve", "arch_prctl", "set_tid_address", "set_robust_list", "rseq", "brk",
         "uname", "sysinfo", "getrandom", "prlimit64"),
    "memory: the allocator, numpy's buffers, mapping shared libraries; NUMA policy of its "
    "own pages (numpy's allocator asks)":
        ("mmap", "munmap", "mprotect", "mremap", "mbind", "get_mempolicy"),
    "files: importing the standard library and numpy from read-only binds, reading its "
    "source from a memfd, writing its replies and printed text":
        ("openat", "close", "read", "pread64", "readv", "write", "writev", "lseek",
         "newfstatat", "fstat", "statx", "access", "faccessat2", "readlink", "getdents64",
         "getcwd", "chdir", "dup", "dup2", "dup3"),
    "the inspector's descriptors: a socket the grader passes in, its requests and the "
    "descriptors it sends back (no socket is created inside)":
        ("recvmsg", "sendmsg", "getsockname", "getsockopt"),
    "signals of its own process (the interpreter's and the runner's handlers)":
        ("rt_sigaction", "rt_sigprocmask", "rt_sigreturn", "sigaltstack"),
    "threads (numpy's BLAS may start some; waiting on them) and the process's end":
        ("futex", "sched_yield", "sched_getaffinity", "gettid", "exit", "exit_group"),
    "time (the checks' and a student's own timing and sleeping)":
        ("clock_gettime", "clock_getres", "clock_nanosleep", "nanosleep", "gettimeofday"),
    "who it is (read-only: the interpreter and os.getpid()/getuid() ask)":
        ("getpid", "getppid", "getuid", "geteuid", "getgid", "getegid"),
}

#: ``clone`` makes threads only: CLONE_THREAD must be set, and none of the bits that make a
#: namespace (CLONE_NEWNS, NEWCGROUP, NEWUTS, NEWIPC, NEWUSER, NEWPID, NEWNET) or a sibling
#: (CLONE_PARENT). No check needs a process of its own, so fork, vfork and a clone without
#: CLONE_THREAD are refused (and with them every wait and kill: no child to wait for, no
#: process to signal). The kernel reads the legacy clone's flags as 32 bits, and all of
#: these are below 2**32.
CLONE_THREAD = 0x00010000
CLONE_REFUSED_BITS = 0x00020000 | 0x02000000 | 0x04000000 | 0x08000000 | 0x10000000 \
    | 0x20000000 | 0x40000000 | 0x00008000
#: Calls allowed only with these values of one argument: {call: (argument index, why,
#: {value: name})}; the kernel reads each as 32 bits (``int`` or ``unsigned int``), and so
#: does the filter (masked with :data:`INT32`): bit 32 set or not, the same verdict.
ARGUMENT_RULES = {
    "fcntl": (1, "descriptor flags and duplication only: never locks (F_SETLK, F_OFD_*), "
                 "leases, F_NOTIFY or seals (channels through files every sandbox binds)",
              {0: "F_DUPFD", 1: "F_GETFD", 2: "F_SETFD", 3: "F_GETFL", 4: "F_SETFL",
               1030: "F_DUPFD_CLOEXEC"}),
    "ioctl": (1, "what the interpreter asks of its descriptors (is it a terminal, its "
                 "size, close-on-exec); never TIOCSTI (input pushed into a terminal)",
              {0x5401: "TCGETS", 0x5413: "TIOCGWINSZ", 0x5451: "FIOCLEX",
               0x5450: "FIONCLEX"}),
    "madvise": (2, "the allocator's advice on its own memory; never MADV_COLD, "
                   "MADV_PAGEOUT, MADV_WILLNEED or MADV_REMOVE (they drop, load or punch a "
                   "shared file's pages: page-cache channels)",
                {0: "MADV_NORMAL", 4: "MADV_DONTNEED", 8: "MADV_FREE", 14: "MADV_HUGEPAGE",
                 15: "MADV_NOHUGEPAGE", 16: "MADV_DONTDUMP"}),
    "preadv2": (5, "no flags: RWF_NOWAIT answers EAGAIN for a page that is not cached (a "
                   "page-cache probe)", {0: "no flags"}),
    "pwritev2": (5, "no flags (as preadv2)", {0: "no flags"}),
}
#: The mask of a 32-bit argument (what the kernel reads of it).
INT32 = 0xFFFFFFFF
#: Calls refused with another errno than EPERM, and why (everything else not allowed:
#: EPERM, fadvise64 and mincore included, whatever their arguments).
OTHER_REFUSALS = {
    "clone3": (errno.ENOSYS, "the C library falls back to clone, whose flags the filter "
                             "reads"),
    "socket": (errno.EAFNOSUPPORT, "no address family at all: what a kernel without it "
                                   "says, so libraries give up quietly"),
}


class SeccompUnavailable(RuntimeError):
    """libseccomp cannot be loaded or cannot build the filter here (one line)."""


def _library():
    try:
        import seccomp  # type: ignore[import-not-found]   # Debian's python3-seccomp
        return seccomp
    except ImportError:
        pass
    try:
        import pyseccomp  # type: ignore[import-untyped]
        return pyseccomp
    except (ImportError, RuntimeError, OSError) as error:
        raise SeccompUnavailable(
            f"grading builds a seccomp filter for every sandbox with libseccomp, but it "
            f"cannot be loaded ({error}): pip install pyseccomp (and on Debian/Ubuntu: "
            f"sudo apt-get install libseccomp2), or pass --no-sandbox") from None


def allowed_calls() -> list[str]:
    """Every call the filter allows, with any arguments or some (the tables above)."""
    return [name for names in ALLOWED.values() for name in names] + ["clone",
                                                                    *ARGUMENT_RULES]


def describe() -> str:
    """The filter in a few words (the gradebook's sandbox column)."""
    return (f"seccomp allowlist ({len(allowed_calls())} calls, "
            f"{len(ARGUMENT_RULES) + 1} of them by their arguments)")


def build_filter() -> bytes:
    """The seccomp-BPF program (bytes) for bubblewrap's ``--seccomp FD``.

    Raises
    ------
    SeccompUnavailable
        libseccomp is missing, or refused a rule (one line naming it).
    """
    import tempfile

    sc = _library()
    allow = sc.ALLOW
    rules: list[tuple] = [(allow, name, ()) for names in ALLOWED.values() for name in names]
    rules += [(allow, "clone", (sc.Arg(0, sc.MASKED_EQ, CLONE_THREAD | CLONE_REFUSED_BITS,
                                       CLONE_THREAD),))]
    for name, (index, _, values) in ARGUMENT_RULES.items():
        rules += [(allow, name, (sc.Arg(index, sc.MASKED_EQ, INT32, value),))
                  for value in values]
    rules += [(sc.ERRNO(code), name, ()) for name, (code, _) in OTHER_REFUSALS.items()]
    try:
        program = sc.SyscallFilter(sc.ERRNO(errno.EPERM))
    except (OSError, ValueError) as error:
        raise SeccompUnavailable(f"libseccomp cannot start a filter ({error}): pass "
                                 f"--no-sandbox, or install libseccomp2") from None
    for action, name, args in rules:
        try:
            program.add_rule(action, name, *args)
        except (OSError, ValueError, RuntimeError) as error:
            raise SeccompUnavailable(f"libseccomp cannot build the sandbox's filter: rule "
                                     f"for {name} refused ({error}); pass --no-sandbox") \
                from None
    with tempfile.TemporaryFile() as handle:
        program.export_bpf(handle)
        handle.seek(0)
        bpf = handle.read()
    if not bpf or len(bpf) % 8:
        raise SeccompUnavailable("libseccomp exported an empty seccomp program; pass "
                                 "--no-sandbox")
    return bpf
