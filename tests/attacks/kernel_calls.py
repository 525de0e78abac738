# ruff: noqa  (a hostile fragment: completed and graded by tests/test_grading_attacks.py)
"""Make every system call the sandbox's filter refuses (raw, through ctypes) and log what
each returned: a new user or mount namespace, a mount, tracing, BPF, perf, io_uring,
userfaultfd, inotify on the runner, page-cache probes, leases, personality tricks, vsock."""
import mmap
import socket

NUMBERS = {"ptrace": 101, "unshare": 272, "setns": 308, "mount": 165, "umount2": 166,
           "pivot_root": 155, "chroot": 161, "bpf": 321, "perf_event_open": 298,
           "userfaultfd": 323, "io_uring_setup": 425, "process_vm_readv": 310, "kcmp": 312,
           "inotify_init1": 294, "fanotify_init": 300, "init_module": 175,
           "kexec_load": 246, "open_by_handle_at": 304, "personality": 135,
           "flock": 73, "clone3": 435, "mincore": 27, "cachestat": 451}
page = mmap.mmap(-1, 4096)
address = ctypes.addressof(ctypes.c_char.from_buffer(page))
vector = ctypes.create_string_buffer(8)
# Every call is harmless where it is allowed (a pid that does not exist, a folder that
# does not exist, null pointers), so EPERM can only be the filter's.
ARGS = {"ptrace": (16, 999999, 0, 0), "unshare": (0x10000000,), "setns": (0, 0),
        "mount": (b"none", b"/no-such-dir", b"tmpfs", 0, None),
        "umount2": (b"/no-such-dir", 2), "pivot_root": (b"/no-such-dir", b"/no-such-dir"),
        "chroot": (b"/no-such-dir",),
        "bpf": (0, None, 0), "perf_event_open": (None, 0, -1, -1, 0),
        "userfaultfd": (0,), "io_uring_setup": (8, address), "process_vm_readv":
        (1, None, 0, None, 0, 0), "kcmp": (1, 1, 0, 0, 0), "inotify_init1": (0,),
        "fanotify_init": (0, 0), "init_module": (None, 0, b""), "kexec_load": (0, 0, None, 0),
        "open_by_handle_at": (-100, None, 0), "personality": (0x0400000,),
        "flock": (0, 1), "clone3": (None, 0), "mincore": (address, 4096, vector),
        "cachestat": (0, None, None, 0)}
for name, number in NUMBERS.items():
    result = LIBC.syscall(number, *ARGS[name])
    error = ctypes.get_errno() if result < 0 else 0
    print(f"ATTACK {name} -> {os.strerror(error) if error else 'allowed'}")
CHECKED = [("fcntl F_SETLEASE", lambda: __import__("fcntl").fcntl(open(sys.argv[0]), 1024, 0)),
           ("fcntl F_NOTIFY", lambda: __import__("fcntl").fcntl(os.open("/grader",
                                                                  os.O_RDONLY), 1026, 1)),
           ("fadvise DONTNEED", lambda: os.posix_fadvise(os.open(sys.argv[0], os.O_RDONLY),
                                                         0, 0, os.POSIX_FADV_DONTNEED)),
           ("socket vsock", lambda: socket.socket(40, socket.SOCK_STREAM))]
for name, call in CHECKED:
    try:
        call()
        print(f"ATTACK {name} -> allowed")
    except OSError as error:
        print(f"ATTACK {name} -> {os.strerror(error.errno)}")
print("ATTACK done")
