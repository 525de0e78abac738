"""The system calls no sandbox may make: one table, compiled once per grading run into the
seccomp-BPF program that bubblewrap loads (``--seccomp FD``) before it starts the runner.

A sandbox is separated from its classmates by namespaces (mounts, PIDs, IPC, network, UTS,
cgroup); what no namespace separates is *kernel state reached through a shared inode or a
shared user*: POSIX and BSD locks and leases on a file every sandbox binds (the runner, the
interpreter, numpy), inotify/fanotify/dnotify watches on those files, their page-cache
residency, and the kernel's keyrings. :data:`REFUSED` names every call that reaches one of
these, or that would let a submission leave its sandbox (new namespaces, mounts, tracing,
BPF, io_uring, loading kernel code). Each refused call fails with ``EPERM`` (``ENOSYS`` for
``clone3``, whose flags a filter cannot read, so that the C library falls back to ``clone``,
whose flags it can), never kills the process: the student sees a Python ``PermissionError``
in their feedback, the grader a normal reply. System calls of another architecture (i386,
x32) kill the process (libseccomp's default for a foreign architecture).

The filter is built with libseccomp (its official Python bindings, ``seccomp``, where they
are importable, else ``pyseccomp``, a ctypes binding of the same library with the same API).
Where neither loads, or the library cannot compile a rule, :func:`build_filter` raises
:class:`SeccompUnavailable` with one line, and grading refuses to start (``--no-sandbox``
aside). ``tests/test_grading_attacks.py`` runs a submission that makes every refused call.
"""

from __future__ import annotations

import errno

#: Why each group of calls is refused (the threat model, THREAT_MODEL.md, names them).
REFUSED = {
    "kernel keyrings (shared with the grader and every process of the same uid)":
        ("add_key", "keyctl", "request_key"),
    "locks on files every sandbox binds (a channel between sandboxes)":
        ("flock",),
    "watching files every sandbox binds, or their page cache (channels between sandboxes)":
        ("inotify_init", "inotify_init1", "inotify_add_watch", "fanotify_init",
         "fanotify_mark", "mincore", "cachestat"),
    "tracing and reading other processes":
        ("ptrace", "process_vm_readv", "process_vm_writev", "process_madvise", "kcmp",
         "pidfd_getfd", "perf_event_open", "bpf", "userfaultfd", "lookup_dcookie",
         "name_to_handle_at", "open_by_handle_at"),
    "new namespaces, mounts and roots":
        ("unshare", "setns", "mount", "umount2", "pivot_root", "chroot", "mount_setattr",
         "move_mount", "open_tree", "fsopen", "fsconfig", "fsmount", "fspick"),
    "io_uring (bypasses this filter for the calls it runs)":
        ("io_uring_setup", "io_uring_enter", "io_uring_register"),
    "the kernel itself: modules, kexec, clock, swap, accounting, quotas, reboot":
        ("init_module", "finit_module", "delete_module", "kexec_load", "kexec_file_load",
         "reboot", "swapon", "swapoff", "acct", "quotactl", "quotactl_fd", "syslog",
         "settimeofday", "clock_settime", "clock_adjtime", "adjtimex", "sethostname",
         "setdomainname", "iopl", "ioperm", "vhangup", "uselib", "nfsservctl"),
}
#: fcntl commands refused (F_GETLK, F_SETLK, F_SETLKW, F_OFD_GETLK, F_OFD_SETLK,
#: F_OFD_SETLKW: byte-range locks; F_SETLEASE, F_GETLEASE: leases; F_NOTIFY: dnotify).
FCNTL_REFUSED = (5, 6, 7, 36, 37, 38, 1024, 1025, 1026)
#: clone flags that make a namespace: a clone with any of them is refused.
CLONE_NAMESPACE_FLAGS = (0x00020000, 0x02000000, 0x04000000, 0x08000000, 0x10000000,
                         0x20000000, 0x40000000)
#: posix_fadvise(POSIX_FADV_DONTNEED) drops a shared file's page cache (a channel);
#: madvise MADV_COLD / MADV_PAGEOUT (20, 21) do the same through a mapping.
FADVISE_REFUSED = (4,)
MADVISE_REFUSED = (20, 21)
#: personality() may only set the default (0): no READ_IMPLIES_EXEC, ADDR_NO_RANDOMIZE
#: or other tricks (libseccomp cannot allow 0xffffffff, the query, beside 0 in one rule;
#: nothing the runner or numpy runs asks).
#: ioctls that push input into a terminal or drive the console (TIOCSTI, TIOCLINUX).
IOCTL_REFUSED = (0x5412, 0x541C)
#: Socket families allowed (AF_UNIX, AF_INET, AF_INET6, AF_NETLINK: all inside the sandbox's
#: empty network namespace); every other family (vsock reaches the host, AF_ALG the kernel's
#: crypto, ...) is refused.
SOCKET_FAMILIES = (1, 2, 10, 16)
MAX_SOCKET_FAMILY = 64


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


def refused_calls():
    """Every system call name refused outright (the table above, flattened)."""
    return [name for names in REFUSED.values() for name in names]


def build_filter():
    """The seccomp-BPF program (bytes) for bubblewrap's ``--seccomp FD``.

    Raises
    ------
    SeccompUnavailable
        libseccomp is missing, or refused a rule (one line naming it).
    """
    import tempfile

    sc = _library()
    perm = sc.ERRNO(errno.EPERM)
    rules: list[tuple] = [(perm, name, ()) for name in refused_calls()]
    rules += [(perm, "fcntl", (sc.Arg(1, sc.EQ, cmd),)) for cmd in FCNTL_REFUSED]
    rules += [(perm, "clone", (sc.Arg(0, sc.MASKED_EQ, flag, flag),))
              for flag in CLONE_NAMESPACE_FLAGS]
    rules += [(sc.ERRNO(errno.ENOSYS), "clone3", ())]
    rules += [(perm, "fadvise64", (sc.Arg(3, sc.EQ, advice),)) for advice in FADVISE_REFUSED]
    rules += [(perm, "madvise", (sc.Arg(2, sc.EQ, advice),)) for advice in MADVISE_REFUSED]
    rules += [(perm, "ioctl", (sc.Arg(1, sc.MASKED_EQ, 0xFFFFFFFF, request),))
              for request in IOCTL_REFUSED]
    rules += [(perm, "personality", (sc.Arg(0, sc.GT, 0),))]
    rules += [(sc.ERRNO(errno.EAFNOSUPPORT), "socket", (sc.Arg(0, sc.EQ, family),))
              for family in range(MAX_SOCKET_FAMILY) if family not in SOCKET_FAMILIES]
    rules += [(sc.ERRNO(errno.EAFNOSUPPORT), "socket",
               (sc.Arg(0, sc.GE, MAX_SOCKET_FAMILY),))]
    try:
        program = sc.SyscallFilter(sc.ALLOW)
    except (OSError, ValueError) as error:
        raise SeccompUnavailable(f"libseccomp cannot start a filter ({error}): pass "
                                 f"--no-sandbox, or install libseccomp2") from None
    for action, name, args in rules:
        try:
            program.add_rule(action, name, *args)
        except (OSError, ValueError, RuntimeError) as error:
            # A call this kernel's libseccomp does not know (an older library): skip only
            # calls that are newer than it; every other failure is fatal.
            if name in ("cachestat", "quotactl_fd", "mount_setattr", "process_madvise",
                        "pidfd_getfd", "fsopen", "fsconfig", "fsmount", "fspick",
                        "move_mount", "open_tree"):
                continue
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
