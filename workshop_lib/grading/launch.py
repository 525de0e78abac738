"""The launcher of one sandbox: run by the grader's base interpreter (``python -I -S -B``),
outside the sandbox, as the grader, on no byte of the submission; then it becomes bubblewrap.

argv: ``launch.py SPEC_JSON BWRAP ARG...``; SPEC is ``{"procs": [cgroup.procs files],
"binds": [[host folder, mount point], ...], "uid": N or null}``. In this order:

1. join the submission's cgroup(s), so that every process of the sandbox is in them from
   its first instruction;
2. (root, ``uid`` set) in a mount namespace of its own, bind each folder the submission's
   uid cannot reach (under a mode-700 /root, say) onto a mount point it can, so bubblewrap,
   which opens its sources as that uid, finds them (the namespace and its mounts go away with
   the sandbox; the host's mounts are not touched); then drop every group and become ``uid``;
3. join a new, empty session keyring (KEYCTL_JOIN_SESSION_KEYRING with no name), so that no
   key of the grader's session is reachable and nothing a run leaves there reaches the next
   (the seccomp filter then refuses every keyring call inside);
4. ``execv`` bubblewrap, which keeps this process (``--die-with-parent`` watches the grader).

Any failure exits with status 125 and one line on stderr: the grader reports it.
"""

import json
import os
import sys

CLONE_NEWNS = 0x00020000
MS_BIND, MS_REC, MS_PRIVATE = 0x1000, 0x4000, 0x40000
KEYCTL_JOIN_SESSION_KEYRING = 1
#: keyctl's system call number (glibc has no wrapper; libkeyutils is not needed).
SYS_KEYCTL = {"x86_64": 250, "aarch64": 219}


def _fail(what, error):
    sys.stderr.write(f"grader launcher: {what}: {error}\n")
    sys.exit(125)


def main():
    import ctypes

    spec = json.loads(sys.argv[1])
    command = sys.argv[2:]
    libc = ctypes.CDLL(None, use_errno=True)
    for procs in spec.get("procs", []):
        try:
            with open(procs, "w") as handle:
                handle.write("0")
        except OSError as error:
            _fail(f"joining the cgroup {procs}", error)
    uid = spec.get("uid")
    if uid is not None:
        if spec.get("binds"):
            if libc.unshare(CLONE_NEWNS) != 0:
                _fail("unshare(CLONE_NEWNS)", os.strerror(ctypes.get_errno()))
            if libc.mount(b"none", b"/", None, MS_REC | MS_PRIVATE, None) != 0:
                _fail("making / private", os.strerror(ctypes.get_errno()))
            for source, target in spec["binds"]:
                if libc.mount(os.fsencode(source), os.fsencode(target), None,
                              MS_BIND | MS_REC, None) != 0:
                    _fail(f"binding {source}", os.strerror(ctypes.get_errno()))
        os.setgroups([])
        os.setresgid(uid, uid, uid)
        os.setresuid(uid, uid, uid)
        if os.getuid() != uid or os.geteuid() != uid or os.getgroups():
            _fail("switching user", f"still uid {os.getuid()}")
    number = SYS_KEYCTL.get(os.uname().machine)
    if number is None:
        _fail("joining a new session keyring", f"unknown machine {os.uname().machine}")
    if libc.syscall(number, KEYCTL_JOIN_SESSION_KEYRING, None) < 0:
        _fail("joining a new session keyring", os.strerror(ctypes.get_errno()))
    try:
        os.execv(command[0], command)
    except OSError as error:
        _fail(f"starting {command[0]}", error)


if __name__ == "__main__":
    main()
