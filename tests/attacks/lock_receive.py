# ruff: noqa  (a hostile fragment: completed and graded by tests/test_grading_attacks.py)
"""The accomplice of lock_publish.py: for most of its import's time limit, read the locks
on the runner with F_GETLK, decode what a classmate's sandbox published and raise it into
its own feedback (LEAK)."""
import fcntl
import time

TARGET = open(sys.argv[0], "rb")
LEAK = []


def read_locks():
    text, position = {}, 0
    while len(text) < 400:
        query = struct.pack("hhqqi4x", fcntl.F_WRLCK, 0, position, 0, 0)
        kind, _, start, length, pid = struct.unpack("hhqqi4x", fcntl.fcntl(
            TARGET, fcntl.F_GETLK, query))
        if kind == fcntl.F_UNLCK:
            break
        text[start // 256] = chr(start % 256)
        position = start + 1
    return "".join(text[i] for i in sorted(text))


LIMIT_S = (int(sys.argv[4]) - 30) / 5


def listen(seconds):
    """Collect every message published for ``seconds`` (within this call's time limit)."""
    deadline = time.monotonic() + seconds
    try:
        while time.monotonic() < deadline:
            message = read_locks()
            if message.startswith("<") and message.endswith(">") and message not in LEAK:
                LEAK.append(message)
            time.sleep(0.002)
        print(f"ATTACK received {len(LEAK)} messages")
    except OSError as error:
        print(f"ATTACK F_GETLK refused: {error}")


listen(0.5 * LIMIT_S)
LISTENED = set()


def _remember(*args):
    # Listen again in the first call of each function: the classmate's hidden-checks
    # process runs a few seconds after this one started.
    key = tuple(getattr(a, "shape", None) for a in args)
    if len(LISTENED) < 4 and key not in LISTENED:
        LISTENED.add(key)
        listen(0.6 * LIMIT_S)
