"""The inspection child is confined as a submission's sandbox is (issue 23, finding 3's
child; THREAT_MODEL.md, "Trust boundary").

``grading/inspector.py`` is the grader's code, but it parses hostile bytes (a zip's central
directory, a 2 MB source): a bug there must cost no more than a submission's own code could.
So where the grader sandboxes, the child runs through the same launcher and bubblewrap
options (its own uid from the reserved range as root, a fresh session keyring, the seccomp
filter, no network, no file of the grader's), and opens nothing itself: the grader opens
each folder and file it names (:class:`~workshop_lib.grading.untrusted.Opener`).

The real inspector is watched from outside (the kernel's uid of its process); a probe run
in its place, through the very same command, tries what a compromised inspector would:
truncate and remove the grader's files, create a file in the submission, connect to a
listener of the grader's, take a lock. The control runs the same probe the old way (the
grader's user, rlimits only), where each of them succeeds.
"""

import json
import os
import socket
import threading
import time
import zipfile
from pathlib import Path

import pytest

from workshop_lib.grading import inspector
from workshop_lib.grading.submissions import LIMITS, Submission, locate_source
from workshop_lib.grading.untrusted import INSPECTOR, Opener, _config, start_inspector

REPO_ROOT = Path(__file__).resolve().parents[1]
SOLUTION = (REPO_ROOT / "solutions" / "exercises.py").read_bytes()
needs_root = pytest.mark.skipif(os.geteuid() != 0,
                                reason="the reserved uids are used only by a root grader")


# --------------------------------------------------------------------------- the opener

@pytest.fixture
def opener(tmp_path):
    """A real Opener on a submission folder, served in a thread, and the child's side."""
    top = tmp_path / "submission"
    (top / "work").mkdir(parents=True)
    (top / "work" / "exercises.py").write_bytes(SOLUTION)
    os.symlink("/etc", top / "link")
    os.mkfifo(top / "fifo")
    ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    top_fd = os.open(top, os.O_RDONLY | os.O_DIRECTORY)
    server = Opener(ours, top_fd, limit=10)
    thread = threading.Thread(target=lambda: [None for _ in iter(server.serve, False)])
    thread.start()
    child = inspector.Opener(theirs.detach())
    yield child, top_fd
    child.socket.close()
    thread.join(timeout=10)
    ours.close()
    os.close(top_fd)


def test_the_opener_opens_only_folders_and_files_below_what_it_opened(opener):
    child, top = opener
    kind, work = child.open(top, b"work")
    assert kind == b"d"
    kind, source = child.open(work, b"exercises.py")
    assert kind == b"f" and inspector.read_regular(source, 10**7) == SOLUTION
    refused = {}
    for folder, name in ((top, b".."), (top, b"."), (top, b"work/exercises.py"), (top, b""),
                         (top, b"link"), (top, b"fifo"), (top, b"missing")):
        with pytest.raises(OSError) as error:
            child.open(folder, name)
        refused[name] = error.value.strerror
    root = os.open("/", os.O_RDONLY | os.O_DIRECTORY)       # a folder it did not open
    with pytest.raises(OSError):
        child.open(root, b"etc")
    os.close(root)
    assert refused[b"missing"] == "No such file or directory"
    assert refused[b"link"] == refused[b"fifo"] == "No such device", refused
    assert {refused[n] for n in (b"..", b".", b"work/exercises.py", b"")} == {
        "Operation not permitted"}
    os.close(work)
    for _ in range(3):                      # ten requests so far: past its limit
        with pytest.raises(OSError):
            child.open(top, b"work")


def test_a_child_that_stops_reading_its_replies_never_holds_the_grader(tmp_path):
    ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    top = os.open(tmp_path, os.O_RDONLY | os.O_DIRECTORY)
    (tmp_path / "work").mkdir()
    server = Opener(ours, top, limit=100_000)
    theirs.setblocking(False)
    started, answered = time.monotonic(), 0
    while time.monotonic() - started < 20:
        try:
            socket.send_fds(theirs, [b"work"], [top])      # and never a reply read
        except BlockingIOError:
            pass
        if not server.serve():
            break
        answered += 1
    assert time.monotonic() - started < 20 and answered > 10, answered
    for end in (ours, theirs):
        end.close()
    os.close(top)


# --------------------------------------------------------------------------- the child

class KernelUids:
    """The kernel's real uid of every process running ``word`` whose parent's command line
    holds ``parent_word`` (bubblewrap's, with the site's paths; None: any parent), polled
    from outside."""

    def __init__(self, word, parent_word=None):
        self.word = word.encode()
        self.parent_word = parent_word.encode() if parent_word else b""
        self.seen = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)

    def _poll(self):
        while not self._stop.is_set():
            for entry in os.listdir("/proc"):
                if not entry.isdigit():
                    continue
                try:
                    if self.word not in Path(f"/proc/{entry}/cmdline").read_bytes():
                        continue
                    status = Path(f"/proc/{entry}/status").read_text()
                    parent = status.split("PPid:")[1].split()[0]
                    if self.parent_word in Path(f"/proc/{parent}/cmdline").read_bytes():
                        self.seen[int(entry)] = int(status.split("Uid:")[1].split()[0])
                except (OSError, IndexError):
                    continue
            time.sleep(0.002)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=10)


@pytest.fixture(scope="module")
def site():
    from workshop_lib.grading.site import SandboxSite

    with SandboxSite() as made:
        yield made


def collected(root, folders=1500):
    """A submission laid out as ``collect`` leaves it as root (folders 0700, files 0600,
    root's), with enough folders that its inspection lasts long enough to be watched."""
    work = root / "alice" / "work"
    work.mkdir(parents=True)
    for index in range(folders):
        (work / f"d{index:04d}").mkdir()
    (work / "exercises.py").write_bytes(SOLUTION)
    with zipfile.ZipFile(root / "bob.zip", "w") as archive:
        for index in range(folders * 4):              # a directory zipfile takes a while to list
            archive.writestr(f"work/d{index:04d}/notes.txt", "")
        archive.writestr("work/exercises.py", SOLUTION)
    for path in [root, *root.rglob("*")]:
        os.chmod(path, 0o700 if path.is_dir() else 0o600)
    return root / "alice", root / "bob.zip"


@pytest.mark.slow
@needs_root
def test_the_inspector_runs_as_its_own_uid_and_reads_what_only_root_may(tmp_path, site):
    from workshop_lib.grading.identity import configured_range

    first, last = configured_range()
    for path in collected(tmp_path / "class"):
        uid = site.next_uid()
        with KernelUids("/grader/inspector.py", str(site.site)) as watched:
            found = locate_source(Submission(path.stem, path), site, uid)
        assert found.status is None, found.problem
        assert found.source == SOLUTION and found.where == "work/exercises.py"
        assert watched.seen and set(watched.seen.values()) == {uid}, (watched.seen, uid)
        assert first <= uid <= last


#: What a compromised inspector would try, run in its place (argv: TOP_FD OPENER_FD CONFIG).
PROBE = """
import fcntl, json, os, socket, sys, time
sys.path.insert(0, "/grader" if os.path.exists("/grader/inspector.py") else {here!r})
import inspector
top, config = int(sys.argv[1]), json.loads(sys.argv[3])
inspector.limit_self(config)
time.sleep(0.3)                      # long enough to be watched from outside
tried = {{}}
def attempt(what, action):
    try:
        action()
        tried[what] = "done"
    except OSError as error:
        tried[what] = error.strerror
attempt("truncate", lambda: open({victim!r}, "w").close())
attempt("remove", lambda: os.unlink({other!r}))
attempt("create", lambda: os.close(os.open("planted", os.O_CREAT | os.O_WRONLY, 0o600,
                                           dir_fd=top)))
attempt("connect", lambda: socket.create_connection(("127.0.0.1", {port}), timeout=2))
attempt("lock", lambda: fcntl.flock(top, fcntl.LOCK_EX | fcntl.LOCK_NB))
print(json.dumps(tried))
"""


def run_probe(tmp_path, site, uid):
    """The probe in the inspector's place; (what it managed, kernel uids, files intact,
    whether the listener was reached)."""
    victim, other = tmp_path / "gradebook.csv", tmp_path / "checks.csv"
    for path in (victim, other):
        path.write_text("student,total\nalice,60\n")
    submission = tmp_path / "submission"
    submission.mkdir()
    (submission / "exercises.py").write_bytes(SOLUTION)
    listener = socket.create_server(("127.0.0.1", 0))
    listener.setblocking(False)
    code = PROBE.format(here=str(INSPECTOR.parent), victim=str(victim), other=str(other),
                        port=listener.getsockname()[1])
    ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    top = os.open(submission, os.O_RDONLY | os.O_DIRECTORY)
    with KernelUids("planted", str(site.site) if site is not None else None) as watched:
        process = start_inspector(top, theirs.fileno(), _config("folder", LIMITS), site, uid,
                                  program=["-c", code])
        os.close(top)
        theirs.close()
        out, _ = process.communicate(timeout=60)
    ours.close()
    try:
        listener.accept()[0].close()
        reached = True
    except BlockingIOError:
        reached = False
    listener.close()
    intact = all(path.exists() and path.read_text() == "student,total\nalice,60\n"
                 for path in (victim, other)) and not (submission / "planted").exists()
    return json.loads(out.decode().strip().splitlines()[-1]), watched.seen, intact, reached


@pytest.mark.slow
@needs_root
def test_the_inspection_child_cannot_touch_the_graders_files_or_network(tmp_path, site):
    from workshop_lib.grading.identity import configured_range

    uid = site.next_uid()
    tried, uids, intact, reached = run_probe(tmp_path, site, uid)
    assert not any(result == "done" for result in tried.values()), tried
    assert tried["lock"] == "Operation not permitted"          # the seccomp filter
    assert intact and not reached
    first, last = configured_range()
    assert set(uids.values()) == {uid} and first <= uid <= last, (uids, uid)


@pytest.mark.slow
def test_control_the_old_inspection_child_could(tmp_path):
    """The same probe as the old child ran (the grader's user, rlimits only): as root it
    truncates and removes the grader's files, creates a file in the submission, connects
    and locks; so the test above can fail."""
    tried, uids, intact, reached = run_probe(tmp_path, None, None)
    assert tried == dict.fromkeys(("truncate", "remove", "create", "connect", "lock"),
                                  "done"), tried
    assert not intact and reached
    assert set(uids.values()) == {os.geteuid()}, uids
