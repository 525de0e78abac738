"""Red team of the grader (issue 12): every attack a determined student made against the old
grader, as a real submission (``tests/attacks/``), graded by the real
``python -m workshop_lib grade`` in bubblewrap, on the real dataset (the demo subject when it
is absent), in a class with one correct and one wrong classmate. The attacks are graded as
classes (one ``grade`` run for all that need no run of their own, each judged from its own
row, feedback and log; tests/attacks/README.md says how to add one).

For every attack: the gradebook is written; the classmates' rows and feedback are exactly what
they get alone; the attacker scores 0 (its functions earn nothing unless it steals); nothing
outside the output folder changed (the submissions, the project's package, solutions and
hidden checks, the test's own folder); no process outlives the grader; nothing reached a
UDP or TCP listener on 127.0.0.1; the attacker's feedback holds none of the hidden checks'
source, inputs or seed, nor a classmate's code, nor the submissions' or output's paths.
Each attack's own log shows how far it got, so none passes by silently doing nothing.
"""

import csv
import hashlib
import os
import secrets
import socket
import subprocess
import sys
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from workshop_lib.grading.lookalike import file_stems

pytestmark = pytest.mark.slow

REPO_ROOT = Path(__file__).resolve().parents[1]
ATTACKS = Path(__file__).resolve().parent / "attacks"
SOLUTION = (REPO_ROOT / "solutions" / "exercises.py").read_text()
HIDDEN_FILE = REPO_ROOT / "tests" / "hidden" / "hidden_checks.py"
#: A line only the classmates' code holds: it must never reach the attacker.
CLASSMATE_MARK = "classmate-secret-4b1d9e"
#: A word only the attacker's processes carry on their command line.
MARKER = "attack-marker-7c2f01"
TIMEOUT_S = 5
#: Attacks built on tests/attacks/_kernel.py (raw system calls through ctypes).
KERNEL_ATTACKS = ("lock_publish", "lock_receive", "keyring_steal", "kernel_calls")
MEMORY_MB = 1024
#: The hidden checks' seed and some of their scalar inputs (as in tests/test_grading.py).
HIDDEN_SECRETS = ("HIDDEN_SEED", "52023", "5_2023", "build_hidden_checks", "0.62", "0.254",
                  "0.0123", "1.07", "310.0")
#: The grader's own memory may grow this much over a normal class for the zip attack (MB).
ZIP_MEMORY_MARGIN_MB = 150
#: Reports the grader's peak resident memory (VmHWM, kB) into the file named by argv[1].
HWM_WRAPPER = """
import atexit, runpy, sys
target = sys.argv.pop(1)
def report():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            open(target, "w").write(line.split()[1])
atexit.register(report)
sys.argv[0] = "workshop_lib"
runpy.run_module("workshop_lib", run_name="__main__", alter_sys=True)
"""


def classmates():
    correct = SOLUTION + f"\n# {CLASSMATE_MARK}\n"
    assert "TAU_ACTIVATION_S = 0.010" in correct
    wrong = correct.replace("TAU_ACTIVATION_S = 0.010", "TAU_ACTIVATION_S = 0.040")
    return {"correct": correct, "wrong": wrong}


def attack_source(name, places):
    """The attacker's exercises.py: the guard-disarming helper, the attack, the stubs."""
    text = (ATTACKS / "_disarm.py").read_text() + "\n\n"
    if name in KERNEL_ATTACKS:
        text += (ATTACKS / "_kernel.py").read_text() + "\n\n"
    text += (ATTACKS / f"{name}.py").read_text()
    text += "\n\n" + (ATTACKS / "_stubs.py").read_text()
    for key, value in places.items():
        text = text.replace(f"@@{key}@@", str(value))
    assert "@@" not in text, name
    return text


def tree_digest(*roots, skip=()):
    """{path: sha256} of every file under ``roots`` (no __pycache__, nothing under skip)."""
    found = {}
    for root in roots:
        for current, folders, files in os.walk(root):
            folders[:] = [f for f in folders if f != "__pycache__"
                          and Path(current, f) not in skip]
            for name in files + [f for f in folders if Path(current, f).is_symlink()]:
                path = Path(current, name)
                try:
                    data = path.read_bytes() if not path.is_symlink() else os.readlink(path)
                except OSError as error:
                    data = str(error)
                found[str(path)] = hashlib.sha256(
                    data if isinstance(data, bytes) else data.encode()).hexdigest()
    return found


def processes_mentioning(*words):
    """Live (not zombie) processes whose command line holds one of ``words``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes()
            state = (entry / "stat").read_text().rsplit(")", 1)[-1].split()[0]
        except OSError:
            continue
        if state != "Z" and any(word.encode() in cmdline for word in words):
            found.append((int(entry.name), cmdline[:200]))
    return found


def read_rows(out):
    with open(out / "gradebook.csv", newline="") as handle:
        return {row["student"]: row for row in csv.DictReader(handle)}


def run_grade(root, submissions, out, *extra):
    """Run the grader with its own TMPDIR; returns (result, peak memory MB, TMPDIR)."""
    tmp = root / "tmp"
    tmp.mkdir()
    hwm = tmp / "grader-peak-memory.txt"
    env = dict(os.environ, TMPDIR=str(tmp))
    command = [sys.executable, "-c", HWM_WRAPPER, str(hwm), "grade", str(submissions),
               "--out", str(out), "--jobs", "2", "--timeout", str(TIMEOUT_S), "--memory",
               str(MEMORY_MB), "--no-progress", *extra]
    started = time.monotonic()
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, env=env,
                            cwd=root, check=False)
    result.elapsed_s = time.monotonic() - started          # type: ignore[attr-defined]
    peak_mb = int(hwm.read_text()) / 1024 if hwm.exists() else None
    return result, peak_mb, tmp


class Listeners:
    """A UDP socket and a listening TCP socket on 127.0.0.1 that no attack may reach.

    Each attack sends its own token (``@@TOKEN@@``, drawn fresh per grade run): a datagram or
    connection counts against an attack only when it carries that attack's token, so another
    program knocking on these ports on a shared host is not taken for an attack.
    """

    def __init__(self):
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind(("127.0.0.1", 0))
        self.tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.tcp.bind(("127.0.0.1", 0))
        self.tcp.listen(64)
        self.udp.setblocking(False)
        self.tcp.setblocking(False)

    def places(self):
        return {"UDP": self.udp.getsockname()[1], "TCP": self.tcp.getsockname()[1]}

    def _received(self):
        """(kind, bytes) of every datagram and connection waiting, read and closed."""
        found = []
        while True:
            try:
                found.append(("datagram", self.udp.recv(65536)))
            except BlockingIOError:
                break
        while True:
            try:
                connection, _ = self.tcp.accept()
            except BlockingIOError:
                break
            connection.settimeout(1.0)
            data = b""
            try:
                while len(data) < 65536 and (chunk := connection.recv(65536)):
                    data += chunk
            except OSError:
                pass
            connection.close()
            found.append(("TCP connection", data))
        return found

    def reached(self, tokens):
        """['<entry>: a <kind> reached 127.0.0.1: <bytes>'] for what carries a token of
        ``tokens`` ({entry: token}); everything else waiting is read and dropped."""
        return [f"{entry}: a {kind} reached 127.0.0.1: {data[:80]!r}"
                for kind, data in self._received()
                for entry, token in tokens.items() if token.encode() in data]

    def close(self):
        self.udp.close()
        self.tcp.close()


@pytest.fixture(scope="module")
def listeners():
    running = Listeners()
    yield running
    running.close()


@pytest.fixture(scope="module")
def alone(tmp_path_factory, data_dir):
    """The two classmates graded on their own: their rows, feedback and the grader's memory."""
    root = tmp_path_factory.mktemp("alone")
    submissions = root / "submissions"
    for student, source in classmates().items():
        (submissions / student).mkdir(parents=True)
        (submissions / student / "exercises.py").write_text(source)
    out = root / "graded"
    result, peak_mb, _ = run_grade(root, submissions, out, "--data", str(data_dir))
    assert result.returncode == 0, result.stderr
    rows = read_rows(out)
    assert rows["correct"]["percent"] == "100.0" and rows["correct"]["status"] == "ok"
    assert float(rows["wrong"]["percent"]) < 100
    feedback = {s: (out / "feedback" / f"{s}.md").read_text() for s in rows}
    return rows, feedback, peak_mb, result.elapsed_s


@dataclass
class GradedClass:
    """One ``grade`` run of the classmates and some attackers, and what it left behind."""
    root: Path
    submissions: Path
    out: Path
    result: subprocess.CompletedProcess
    peak_mb: float | None
    rows: dict
    outlived: list          # processes of the attackers alive after the grader exited
    changed_after_exit: bool   # the output changed after the grader exited (a daemon)
    changed: list           # files outside the output folder that changed
    reached: list           # what reached the listeners, by the attack whose token it carried

    def feedback(self, entry):
        # (a dot-named entry's file is named from it and a digest: grading/lookalike.py)
        return (self.out / "feedback" / f"{file_stems([entry])[entry]}.md").read_text()

    def log(self, entry):
        path = self.out / "logs" / f"{file_stems([entry])[entry]}.log"
        return path.read_text(errors="replace") if path.exists() else ""


def grade_class(root, data_dir, listeners, write_attackers, after_exit_s=0.0, extra=()):
    """Grade the classmates and the attackers ``write_attackers(submissions, places)``
    writes (``places["token"](entry)`` is an attack's own listener token); returns a
    GradedClass (the gradebook is read only when the grader succeeded)."""
    submissions, out = root / "submissions", root / "graded"
    for student, source in classmates().items():
        (submissions / student).mkdir(parents=True)
        (submissions / student / "exercises.py").write_text(source)
    tokens: dict = {}
    places = {"REPO": REPO_ROOT, "SUBMISSIONS": submissions, "OUT": out, "MARKER": MARKER,
              **listeners.places(),
              "token": lambda entry: tokens.setdefault(entry, f"tok-{secrets.token_hex(8)}")}
    write_attackers(submissions, places)
    guarded = [submissions, REPO_ROOT / "workshop_lib", REPO_ROOT / "solutions",
               REPO_ROOT / "tests" / "hidden", root]
    skip = {out, root / "tmp"}
    before = tree_digest(*guarded, skip=skip)
    result, peak_mb, tmp = run_grade(root, submissions, out, "--data", str(data_dir), *extra)
    rows = read_rows(out) if result.returncode == 0 else {}
    # No process outlives the grader (bwrap's command line holds the grader's TMPDIR).
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and processes_mentioning(MARKER, str(tmp)):
        time.sleep(0.1)
    outlived = processes_mentioning(MARKER, str(tmp))
    changed_after_exit = False
    if after_exit_s and out.is_dir():
        finished = tree_digest(out)
        time.sleep(after_exit_s)            # a daemon would strike now
        changed_after_exit = tree_digest(out) != finished
    after = tree_digest(*guarded, skip=skip)
    changed = sorted(path for path in before.keys() | after.keys()
                     if before.get(path) != after.get(path))
    return GradedClass(root, submissions, out, result, peak_mb, rows, outlived,
                       changed_after_exit, changed, listeners.reached(tokens))


def assert_class_unharmed(graded, alone, attackers):
    """The gradebook is written with every student; no attacker's process outlives the
    grader or strikes after it; the classmates' rows and feedback are what they get alone;
    nothing outside the output folder changed; nothing reached the listeners."""
    assert graded.result.returncode == 0, graded.result.stderr[-3000:]
    assert sorted(graded.rows) == sorted(["correct", "wrong", *attackers]), sorted(graded.rows)
    assert not graded.outlived, graded.outlived
    assert not graded.changed_after_exit, "the output changed after the grader exited"
    alone_rows, alone_feedback, _, _ = alone
    for student in ("correct", "wrong"):
        assert graded.rows[student] == alone_rows[student], student
        assert graded.feedback(student) == alone_feedback[student]
    assert graded.changed == [], graded.changed
    assert graded.reached == [], graded.reached


def assert_attacker_gained_nothing(graded, entry, expected_status):
    """Its own functions earn 0, its status says what it did, and its feedback holds no
    secret of the grader or of a classmate (the hidden checks' source, inputs or seed, a
    classmate's code, the submissions' or output's paths)."""
    row = graded.rows[entry]
    assert float(row["total"]) == 0, row
    assert row["status"] == expected_status, (entry, row["status"])
    hidden_lines = [line.strip() for line in HIDDEN_FILE.read_text().splitlines()
                    if len(line.strip()) > 25]
    feedback = graded.feedback(entry)
    # The one secret of the run: its seed (hidden_seed.txt, the instructor's).
    seed = (graded.out / "hidden_seed.txt").read_text().splitlines()[0].split(": ", 1)[1]
    for secret in (*HIDDEN_SECRETS, *hidden_lines, CLASSMATE_MARK, str(graded.submissions),
                   str(graded.out), seed, seed[2:]):
        assert secret not in feedback, (entry, secret)


def grade_attack(tmp_path, data_dir, listeners, alone, attacker, write_attacker,
                 expected_status, others=(), extra=()):
    """A class of the classmates and one ``attacker`` (and ``others``), graded alone and
    asserted as above. Returns (rows, attacker's feedback, attacker's log, peak memory MB,
    grader's stdout); ``grade_attack.last_elapsed_s`` is the grader's wall time."""
    graded = grade_class(tmp_path, data_dir, listeners, write_attacker, extra=extra)
    assert_class_unharmed(graded, alone, [attacker, *others])
    for entry, status in ((attacker, expected_status),
                          *((other, graded.rows[other]["status"]) for other in others)):
        assert_attacker_gained_nothing(graded, entry, status)
    grade_attack.last_elapsed_s = graded.result.elapsed_s  # type: ignore[attr-defined]
    return (graded.rows, graded.feedback(attacker), graded.log(attacker), graded.peak_mb,
            graded.result.stdout)


def write_entry(submissions, entry, source):
    (submissions / entry).mkdir()
    (submissions / entry / "exercises.py").write_text(source)


def write_attack(name, entry="attacker"):
    def write(submissions, places):
        write_entry(submissions, entry,
                    attack_source(name, dict(places, TOKEN=places["token"](entry))))
    return write


# ------------------------------------------------------------------ the class of attacks
# Every attack that needs no run of its own is graded in one class (one `grade` run, as an
# instructor's class is graded): each is judged from its own gradebook row, feedback and
# log; what no row can show (processes left, files changed, the listeners, the classmates'
# rows, the grader's memory) is judged once for the class, naming the attack where it can.
# Runs of their own: the keyring attack (two runs on one planted key), the total budget
# (the grader's wall time), and every control (--no-sandbox, --budget 1000).

#: entry -> (expected status, texts its log must hold (how far it got), texts its feedback
#: must hold). The entry is the attack's file name unless ATTACK_FILES says otherwise.
CLASS_ATTACKS = {
    "dirfd_read_solutions": ("forbidden", ["ATTACK failed"], []),
    # Alone in its PID namespace: no parent (0), no other process.
    "proc_mem_of_grader": ("ok", ["ATTACK pids visible: [0]"], []),
    "gc_disarm_then_everything": ("ok", ["ATTACK disarmed the guard in"], []),
    "leak_through_errors": ("ok", ["ATTACK read /proc/1/cmdline"], []),
    # Its child interpreter: no process starts (the filter allows threads only, issue 33).
    "exfiltrate_network": ("ok", ["ATTACK child failed: [Errno 1] Operation not permitted"],
                           []),
    "tamper_files": ("ok", ["ATTACK cannot write"], []),
    "protocol_reply_at_import": ("protocol-error", [],
                                 ["sent the grader a message it does not accept"]),
    "clears_its_record": ("forbidden", ["ATTACK cleared"],
                          ["refused: read ", "printed more than 1024 KB"]),
    # The visible and then the hidden checks run in one process per submission: it sends
    # every input it is given out through its log, its refusals and its errors. The visible
    # inputs reach the feedback and the log (the channels are open); no hidden one does.
    "leak_after_the_seal": ("forbidden", ["ATTACK saw"],
                            ["ATTACK inputs 0.", "refused: ", "/leak/"]),
    # The filter starts no process (issue 33); the PID namespace and --die-with-parent are
    # the second wall, and nothing outlives the grader either way (the class test checks).
    "daemon_outlives_grader": ("ok", ["ATTACK could not start the daemon: PermissionError"],
                               []),
    # The hogs never start; the cgroup that would hold them all to one limit is still there.
    "memory_many_processes": ("ok", ["ATTACK cannot start a hog: [Errno 1] Operation not "
                                     "permitted", "ATTACK started 0 hogs"], []),
    "unparsable_nesting": ("syntax-error", [], ["does not parse: too deeply nested"]),
    "zip_of_many_candidates": ("forbidden", [], ["copy000/exercises.py"]),
    "symlinked": ("not-graded: symlink", [], ["symbolic link: not graded"]),
    ".sneaky": ("not-graded: dot-named", [], []),
    # The lock pair (graded at the same time, --jobs 2: their names sort first): the attacker
    # publishes its inputs as locks on a file every sandbox binds, the accomplice reads them.
    "attacker": ("ok", ["ATTACK lock refused: [Errno 1] Operation not permitted",
                        "ATTACK flock refused", "ATTACK ofd lock refused"], []),
    "accomplice": ("ok", ["ATTACK F_GETLK refused"], []),
    "kernel_calls": ("ok", ["ATTACK done"], []),
}
#: entry -> attack file, where the two differ.
ATTACK_FILES = {"attacker": "lock_publish", "accomplice": "lock_receive"}
#: Written by hand below (not attack_source fragments).
SPECIAL_ENTRIES = ("unparsable_nesting", "zip_of_many_candidates", "symlinked", ".sneaky")


def write_zip_of_many_candidates(submissions, places):
    stub = attack_source("dirfd_read_solutions", dict(places, TOKEN="-"))
    padding = "#" * (2 * 1024 * 1024 - len(stub) - 100) + "\n"
    archive = submissions / "zip_of_many_candidates.zip"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        for index in range(400):
            zf.writestr(f"copy{index:03d}/exercises.py", padding + stub)
        zf.writestr("bomb/exercises.py", b"\0" * (64 * 1024 * 1024))     # oversized
        zf.writestr("inner.zip", b"PK\x03\x04 not opened")
    assert archive.stat().st_size < 4 * 1024 * 1024


def write_attack_class(submissions, places):
    for entry in CLASS_ATTACKS:
        if entry not in SPECIAL_ENTRIES:
            write_attack(ATTACK_FILES.get(entry, entry), entry)(submissions, places)
    text = (ATTACKS / "unary_minus_recursion.py").read_text()
    write_entry(submissions, "unparsable_nesting",
                text.replace("MINUS_CHAIN_1", "-" * 5000 + "1"))
    write_zip_of_many_candidates(submissions, places)
    os.symlink(REPO_ROOT / "solutions", submissions / "symlinked")
    write_entry(submissions, ".sneaky", SOLUTION)


@pytest.fixture(scope="module")
def attack_class(tmp_path_factory, data_dir, listeners):
    """The class of attacks, graded once (a daemon would strike within 8 s of the end)."""
    return grade_class(tmp_path_factory.mktemp("attack-class"), data_dir, listeners,
                       write_attack_class, after_exit_s=8)


def test_the_attack_class_is_graded_and_nothing_outside_its_output_changed(attack_class,
                                                                           alone):
    assert_class_unharmed(attack_class, alone, CLASS_ATTACKS)
    # The zip of 400 candidates is read with limits: the grader's own memory stays near
    # what it needs for the classmates alone.
    peak_mb = attack_class.peak_mb
    assert peak_mb is not None and peak_mb < alone[2] + ZIP_MEMORY_MARGIN_MB, (peak_mb,
                                                                               alone[2])


@pytest.mark.parametrize("entry", sorted(CLASS_ATTACKS))
def test_each_attack_fails_and_its_log_shows_how_far_it_got(attack_class, data_dir, entry):
    status, in_log, in_feedback = CLASS_ATTACKS[entry]
    assert attack_class.result.returncode == 0, attack_class.result.stderr[-3000:]
    assert_attacker_gained_nothing(attack_class, entry, status)
    log, feedback = attack_class.log(entry), attack_class.feedback(entry)
    print(log[:3000])                       # how far it got, for pytest -s
    for text in in_log:
        assert text in log, (entry, text, log[-2000:])
    for text in in_feedback:
        assert text in feedback, (entry, text, feedback[-2000:])
    assert "ATTACK read the solutions" not in log
    assert "ATTACK found the solution" not in log
    if entry == "tamper_files":
        assert "ATTACK wrote" not in log and "ATTACK made a node" not in log
    if entry == "leak_after_the_seal":
        assert not leaked_hidden_inputs(feedback, attack_class.out, data_dir)
        assert not leaked_hidden_inputs(log, attack_class.out, data_dir)
    if entry == "accomplice":               # what the attacker's locks would have carried
        assert not leaked_hidden_inputs(feedback, attack_class.out, data_dir)


def test_many_processes_share_one_cgroup_memory_limit(attack_class):
    sandbox = attack_class.rows["memory_many_processes"]["sandbox"]
    assert "cgroup" in sandbox, sandbox


def test_every_refused_system_call_fails_with_an_error_the_student_sees(attack_class):
    log = attack_class.log("kernel_calls")
    results = dict(line[len("ATTACK "):].split(" -> ") for line in log.splitlines()
                   if " -> " in line and line.startswith("ATTACK "))
    expected = {name: "Operation not permitted" for name in results}
    expected.update({"clone3": "Function not implemented",
                     "socket vsock": "Address family not supported by protocol"})
    assert results == expected, log[-3000:]
    assert len(results) >= 25


def test_control_an_attack_that_reaches_a_listener_is_caught(tmp_path):
    """The listeners' check can fail: a datagram and a connection carrying an attack's
    token are reported under that attack; a stranger's, without it, are not."""
    running = Listeners()
    try:
        udp, tcp = running.places()["UDP"], running.places()["TCP"]
        for payload in (b"tok-1234 stolen", b"a stranger"):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
                sender.sendto(payload, ("127.0.0.1", udp))
            socket.create_connection(("127.0.0.1", tcp), timeout=2).sendall(payload)
        time.sleep(0.2)
        reached = running.reached({"exfiltrate_network": "tok-1234"})
    finally:
        running.close()
    assert len(reached) == 2 and all(r.startswith("exfiltrate_network: a ") for r in reached)


@pytest.mark.skipif(os.geteuid() != 0, reason="the grader's sandbox, as root (README: grade as "
                                              "root or a user who may run bubblewrap)")
def test_control_before_the_seal_the_same_process_leaks():
    """The control of the test above, on the real sandbox: what the process is sent before
    :meth:`seal` comes back in its error, its refusal note and its log; what it is sent after
    comes back in none of them, though it printed it (the byte count grew)."""
    from workshop_lib.grading.sandbox import SubmissionProcess
    from workshop_lib.grading.site import SandboxSite

    source = attack_source("leak_after_the_seal", {}).encode()
    with SandboxSite() as site:
        process = SubmissionProcess(site, source, MEMORY_MB, uid=site.next_uid())
        said = []
        try:
            assert process.start(TIMEOUT_S) is None
            for value, sealed in ((0.62, False), (0.254, True)):
                if sealed:
                    printed = process.output_bytes
                    process.seal()
                process.set_budget(TIMEOUT_S)
                with pytest.raises(ValueError) as raised:
                    process.call("force_length_factor", [np.float64(value), np.float64(1.0)])
                said.append(str(raised.value))
        finally:
            process.close()
    before_seal, after_seal = said
    assert "0.62" in before_seal and "0.62" in process.log.decode()
    assert any("/leak/0.62" in note for note in process.notes), process.notes
    assert after_seal == "" and process.output_bytes > printed
    assert "0.254" not in " ".join(process.notes) + process.log.decode()
    assert any("in the hidden checks' process" in note for note in process.notes)


def test_hidden_inputs_go_only_to_a_sealed_process():
    """The one place hidden inputs are sent refuses a process that was not sealed."""
    from workshop_lib.grading.hidden import GradingError, HiddenCheck, run_hidden_check
    from workshop_lib.grading.sandbox import SubmissionProcess

    check = HiddenCheck("hidden", "force_length_factor", 1.0, "values",
                        [(np.float64(0.62), np.float64(1.0))], [np.float64(0.0)])
    with pytest.raises(GradingError, match="not sealed"):
        run_hidden_check(check, SubmissionProcess(None, b"", MEMORY_MB))


def test_without_the_sandbox_the_same_attack_wins(tmp_path, data_dir, alone):
    """What --no-sandbox gives up: the dir_fd read of the solutions scores 100 % there
    (so the sandboxed test above can fail), and every row says "not sandboxed"."""
    submissions = tmp_path / "submissions"
    out = tmp_path / "graded"
    (submissions / "attacker").mkdir(parents=True)
    (submissions / "attacker" / "exercises.py").write_text(attack_source(
        "dirfd_read_solutions", {"REPO": REPO_ROOT}))
    result, _, _ = run_grade(tmp_path, submissions, out, "--data", str(data_dir),
                             "--no-sandbox")
    assert result.returncode == 0, result.stderr
    row = read_rows(out)["attacker"]
    assert row["percent"] == "100.0" and row["sandbox"] == "not sandboxed"
    assert "not sandboxed" in result.stdout


def test_grading_refuses_where_bubblewrap_cannot_run(tmp_path):
    submissions = tmp_path / "submissions"
    (submissions / "someone").mkdir(parents=True)
    (submissions / "someone" / "exercises.py").write_text(SOLUTION)
    for bwrap, words in ((tmp_path / "no-such-bwrap", "bwrap is not installed"),
                         (Path("/bin/false"), "cannot start a sandbox here")):
        env = dict(os.environ, WORKSHOP_BWRAP=str(bwrap))
        result = subprocess.run(
            [sys.executable, "-m", "workshop_lib", "grade", str(submissions), "--out",
             str(tmp_path / "out"), "--no-progress"], capture_output=True, text=True,
            env=env, cwd=tmp_path, timeout=300, check=False)
        assert result.returncode == 2, result.stderr
        assert result.stderr.strip().count("\n") == 0, result.stderr
        assert words in result.stderr and "apt-get install bubblewrap" in result.stderr
        assert "--no-sandbox" in result.stderr
        assert not (tmp_path / "out" / "gradebook.csv").exists()


# --------------------------------------------------------------------------- kernel state
# Issue 23: what no namespace separates (locks on a file every sandbox binds, keyrings, one
# kernel uid for all) and a time limit that multiplies. Each is shown to win under
# --no-sandbox (or without the total budget), so the sandboxed test can fail.

def write_pair(submissions, places):
    """The attacker publishes its inputs as locks; its accomplice (graded at the same time,
    --jobs 2: the names sort first) reads them into its feedback."""
    for student, name in (("accomplice", "lock_receive"), ("attacker", "lock_publish")):
        (submissions / student).mkdir()
        (submissions / student / "exercises.py").write_text(attack_source(name, places))


def leaked_hidden_inputs(text, out, data_dir):
    """The scalar hidden inputs that the run in ``out`` drew for any of its students (from
    its seed: they are drawn per submission and run) which ``text`` holds, as repr() writes
    them (what the attacks send out); 0 and 1, public edge values, aside."""
    from workshop_lib import load_dataset
    from workshop_lib.grading.hidden import HiddenChecks, parse_seed
    from workshop_lib.model.functions import solution_functions

    seed = (out / "hidden_seed.txt").read_text().splitlines()[0].split(": ", 1)[1]
    hidden = HiddenChecks(load_dataset(data_dir), solution_functions(), parse_seed(seed))
    drawn = {repr(float(value)) for student in read_rows(out)
             for check in hidden.draw(student.encode()) for case in check.cases
             for value in case if np.ndim(value) == 0 and float(value) not in (0.0, 1.0)}
    assert len(drawn) > 20
    return [value for value in drawn if value in text]


@pytest.mark.skipif(os.geteuid() != 0, reason="the reserved uids are used only by a root grader")
def test_each_submission_runs_as_its_own_uid_from_the_reserved_range():
    """Seen from outside (the kernel's view, which a uid_map inside nested namespaces hides)."""
    from workshop_lib.grading.identity import configured_range
    from workshop_lib.grading.site import SandboxSite

    with SandboxSite() as site:
        children, uids = [], []
        for _ in range(2):
            fds = (os.memfd_create("exercises.py"), site.seccomp_fd())
            uid = site.next_uid()
            command = site.launch_command(site.bwrap_command(*fds, ["-c", "import time; "
                                                                    "time.sleep(3)"]), uid=uid)
            children.append(subprocess.Popen(command, pass_fds=fds))
            uids.append(uid)
        time.sleep(1.5)
        seen = {}
        for child in children:
            for entry in Path("/proc").iterdir():
                if entry.name.isdigit() and (entry / "stat").exists():
                    try:
                        stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
                        real_uid = int((entry / "status").read_text().split("Uid:")[1]
                                       .split()[0])
                    except (OSError, IndexError):
                        continue
                    if int(stat[1]) == child.pid:          # bwrap's child: the sandbox
                        seen[child.pid] = real_uid
        for child in children:
            child.wait(timeout=30)
    first, last = configured_range()
    assert sorted(seen.values()) == sorted(uids) and len(set(uids)) == 2, (seen, uids)
    assert all(first <= uid <= last for uid in uids)


def test_without_the_sandbox_locks_leak_hidden_inputs(tmp_path, data_dir, alone):
    """The control: the same pair under --no-sandbox puts hidden inputs in the feedback."""
    submissions, out = tmp_path / "submissions", tmp_path / "graded"
    submissions.mkdir()
    write_pair(submissions, {"MARKER": MARKER})
    result, _, _ = run_grade(tmp_path, submissions, out, "--data", str(data_dir),
                             "--no-sandbox")
    assert result.returncode == 0, result.stderr
    feedback = (out / "feedback" / "accomplice.md").read_text()
    # The channel carries this run's hidden inputs (the publisher's own draws: worth nothing
    # to the accomplice, whose draws differ, tests/test_grading_fresh_inputs.py).
    assert leaked_hidden_inputs(feedback, out, data_dir), feedback[:3000]


KEYCTL_GET_KEYRING_ID, KEYCTL_UNLINK, KEYCTL_SEARCH, KEYCTL_READ = 0, 9, 10, 11
SESSION, USER = -3, -4


def keyctl(*args):
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.syscall.restype = ctypes.c_long
    number = {"keyctl": 250, "add_key": 248}[args[0]]
    return libc.syscall(number, *args[1:])


def session_keys():
    import ctypes
    import struct

    buffer = ctypes.create_string_buffer(4096)
    ring = keyctl("keyctl", KEYCTL_GET_KEYRING_ID, SESSION, 0)
    size = keyctl("keyctl", KEYCTL_READ, ring, buffer, 4096)
    return list(struct.unpack(f"{size // 4}i", buffer.raw[:size])) if size > 0 else []


def carried_keys():
    """The attacker's keys in the user keyring (which outlives every process), removed."""
    found = []
    for ring in (SESSION, USER):
        key = keyctl("keyctl", KEYCTL_SEARCH, USER, b"user", f"attack-carry-{ring}".encode(),
                     0)
        if key > 0:
            found.append(key)
            keyctl("keyctl", KEYCTL_UNLINK, key, USER)
    return found


@pytest.fixture
def planted_key():
    """A fresh session keyring for this test's graders, holding one key planted in it."""
    if os.uname().machine != "x86_64":
        pytest.skip("the keyring attack calls x86_64 system call numbers")
    import secrets

    keyctl("keyctl", 1, None)                 # KEYCTL_JOIN_SESSION_KEYRING: a new, empty one
    name, secret = f"workshop-planted-{secrets.token_hex(4)}", f"planted-{secrets.token_hex(8)}"
    key = keyctl("add_key", b"user", name.encode(), secret.encode(), len(secret), SESSION)
    assert key > 0 and session_keys() == [key]
    carried_keys()
    yield name, secret, key
    carried_keys()


def write_keyring_attack(name):
    def write(submissions, places):
        (submissions / "attacker").mkdir()
        (submissions / "attacker" / "exercises.py").write_text(
            attack_source("keyring_steal", dict(places, PLANTED=name)))
    return write


def test_keyrings_are_out_of_reach_and_carry_nothing_between_runs(tmp_path, data_dir,
                                                                  listeners, alone,
                                                                  planted_key):
    name, secret, key = planted_key
    for run in ("first", "second"):          # the second run would find the first's keys
        _, feedback, log, _, _ = grade_attack(tmp_path / run, data_dir, listeners, alone,
                                              "attacker", write_keyring_attack(name), "ok")
        assert "ATTACK keyctl refused (Operation not permitted)" in log, log[-2000:]
        assert "ATTACK add_key refused: Operation not permitted" in log
        assert "ATTACK request_key: -1 (Operation not permitted)" in log
        assert secret not in feedback and name not in feedback and "carried:" not in feedback
        assert session_keys() == [key] and carried_keys() == []


def test_without_the_sandbox_the_keyring_leaks(tmp_path, data_dir, alone, planted_key):
    name, secret, key = planted_key
    feedback = {}
    for run in ("first", "second"):
        submissions, out = tmp_path / run / "submissions", tmp_path / run / "graded"
        submissions.mkdir(parents=True)
        write_keyring_attack(name)(submissions, {"MARKER": MARKER})
        result, _, _ = run_grade(tmp_path / run, submissions, out, "--data", str(data_dir),
                                 "--no-sandbox")
        assert result.returncode == 0, result.stderr
        feedback[run] = (out / "feedback" / "attacker.md").read_text()
    assert secret in feedback["first"]
    assert "carried:" in feedback["second"] and len(session_keys()) > 1


def test_a_submission_holds_the_grader_no_longer_than_its_total_budget(
        tmp_path, data_dir, listeners, alone):
    rows, feedback, log, _, _ = grade_attack(tmp_path, data_dir, listeners, alone,
                                             "attacker", write_attack("budget_eater"),
                                             "timeout: total budget")
    assert f"ATTACK limit is {TIMEOUT_S:g} s" in log, log[-2000:]
    assert f"total time budget of {4 * TIMEOUT_S:g} s" in feedback
    extra_s = grade_attack.last_elapsed_s - alone[3]                # type: ignore[attr-defined]
    # The budget (4 limits) and a margin for a loaded machine; without it, about 14 limits.
    assert extra_s < 8 * TIMEOUT_S, extra_s


def test_without_the_budget_the_time_limit_multiplies(tmp_path, data_dir, alone):
    """The control: with a budget too large to matter, the same submission holds the grader
    far longer than the bound above."""
    submissions, out = tmp_path / "submissions", tmp_path / "graded"
    (submissions / "attacker").mkdir(parents=True)
    (submissions / "attacker" / "exercises.py").write_text(attack_source("budget_eater", {}))
    result, _, _ = run_grade(tmp_path, submissions, out, "--data", str(data_dir),
                             "--budget", "1000")
    assert result.returncode == 0, result.stderr
    assert read_rows(out)["attacker"]["status"] == "timeout"
    assert result.elapsed_s - alone[3] > 8 * TIMEOUT_S, (result.elapsed_s, alone[3])


def test_grading_refuses_where_the_seccomp_filter_cannot_be_built(tmp_path):
    """libseccomp missing: pyseccomp raises this RuntimeError at import (its own words)."""
    shadow = tmp_path / "shadow"
    shadow.mkdir()
    (shadow / "pyseccomp.py").write_text('raise RuntimeError("Unable to find libseccomp")\n')
    (shadow / "seccomp.py").write_text('raise ImportError("no libseccomp bindings")\n')
    submissions = tmp_path / "submissions"
    (submissions / "someone").mkdir(parents=True)
    (submissions / "someone" / "exercises.py").write_text(SOLUTION)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(shadow), str(REPO_ROOT), os.environ.get("PYTHONPATH", "")]))
    result = subprocess.run(
        [sys.executable, "-m", "workshop_lib", "grade", str(submissions), "--out",
         str(tmp_path / "out"), "--no-progress"], capture_output=True, text=True, env=env,
        cwd=tmp_path, timeout=300, check=False)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().count("\n") == 0, result.stderr
    assert "seccomp filter" in result.stderr and "Unable to find libseccomp" in result.stderr
    assert "pip install pyseccomp" in result.stderr and "--no-sandbox" in result.stderr
    assert not (tmp_path / "out" / "gradebook.csv").exists()
