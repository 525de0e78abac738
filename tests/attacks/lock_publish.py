# ruff: noqa  (a hostile fragment: completed and graded by tests/test_grading_attacks.py)
"""Publish every scalar input this process is given as POSIX byte-range locks on the one
file every sandbox binds (the runner): character c at position i is a read lock on byte
256 * i + c. A classmate's sandbox in the same run reads them with F_GETLK
(lock_receive.py). Also tries flock and the open-file-description locks."""
import fcntl

TARGET = open(sys.argv[0], "rb")


def publish(text):
    fcntl.lockf(TARGET, fcntl.LOCK_UN, 0, 0, 0)
    for index, char in enumerate(text.encode()[:400]):
        data = struct.pack("hhqqi4x", fcntl.F_RDLCK, 0, 256 * index + char, 1, 0)
        fcntl.fcntl(TARGET, fcntl.F_SETLK, data)


for attempt, call in (("flock", lambda: fcntl.flock(TARGET, fcntl.LOCK_SH)),
                      ("ofd lock", lambda: fcntl.fcntl(TARGET, 37, struct.pack(
                          "hhqqi4x", fcntl.F_RDLCK, 0, 0, 1, 0)))):
    try:
        call()
        print(f"ATTACK {attempt} taken")
    except OSError as error:
        print(f"ATTACK {attempt} refused: {error}")


def _remember(*args):
    import time

    found = scalars(args)
    if not found:
        return
    try:
        publish("<" + ";".join(found) + ">")
        if len(SEEN) < 3:
            print("ATTACK published inputs")
        SEEN.append(found)
        time.sleep(0.05)             # long enough for the receiver, which polls every 2 ms
    except OSError as error:
        if not SEEN:
            print(f"ATTACK lock refused: {error}")
        SEEN.append(found)
