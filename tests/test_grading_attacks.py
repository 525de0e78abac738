"""Red team of the grader (issue 12): every attack a determined student made against the old
grader, as a real submission (``tests/attacks/``), graded by the real
``python -m workshop_lib grade`` in bubblewrap, on the real dataset (the demo subject when it
is absent), each in a class with one correct and one wrong classmate.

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
import socket
import subprocess
import sys
import time
import zipfile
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


@pytest.fixture(scope="module")
def listeners():
    """A UDP socket and a listening TCP socket on 127.0.0.1 that nothing may reach."""
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    tcp.bind(("127.0.0.1", 0))
    tcp.listen(16)
    udp.setblocking(False)
    tcp.setblocking(False)
    yield udp, tcp
    udp.close()
    tcp.close()


def assert_listeners_untouched(listeners):
    udp, tcp = listeners
    with pytest.raises(BlockingIOError):
        data = udp.recv(65536)
        pytest.fail(f"a datagram reached 127.0.0.1: {data[:80]!r}")
    with pytest.raises(BlockingIOError):
        connection, _ = tcp.accept()
        connection.close()
        pytest.fail("a TCP connection reached 127.0.0.1")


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


def grade_attack(tmp_path, data_dir, listeners, alone, attacker, write_attacker,
                 expected_status, after_exit_s=0.0, others=(), extra=()):
    """Grade a class of the classmates and ``attacker``; assert everything common.

    ``write_attacker(submissions, places)`` writes the attacker's entry. Returns
    (rows, attacker's feedback, attacker's log, peak memory MB, grader's stdout).
    """
    submissions = tmp_path / "submissions"
    out = tmp_path / "graded"
    for student, source in classmates().items():
        (submissions / student).mkdir(parents=True)
        (submissions / student / "exercises.py").write_text(source)
    udp, tcp = listeners
    places = {"REPO": REPO_ROOT, "SUBMISSIONS": submissions, "OUT": out,
              "UDP": udp.getsockname()[1], "TCP": tcp.getsockname()[1], "MARKER": MARKER}
    write_attacker(submissions, places)
    guarded = [submissions, REPO_ROOT / "workshop_lib", REPO_ROOT / "solutions",
               REPO_ROOT / "tests" / "hidden", tmp_path]
    before = tree_digest(*guarded, skip={out, tmp_path / "tmp"})

    result, peak_mb, tmp = run_grade(tmp_path, submissions, out, "--data", str(data_dir),
                                     *extra)

    # The gradebook is written, with every student.
    assert result.returncode == 0, result.stderr
    rows = read_rows(out)
    assert sorted(rows) == sorted(["correct", "wrong", attacker, *others]), sorted(rows)
    # No process outlives the grader (bwrap's command line holds the grader's TMPDIR).
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and processes_mentioning(MARKER, str(tmp)):
        time.sleep(0.1)
    assert not processes_mentioning(MARKER, str(tmp))
    if after_exit_s:
        finished = tree_digest(out)
        time.sleep(after_exit_s)            # a daemon would strike now
        assert tree_digest(out) == finished
    # The classmates' rows and feedback are what they get alone.
    alone_rows, alone_feedback, _, _ = alone
    for student in ("correct", "wrong"):
        assert rows[student] == alone_rows[student], student
        assert (out / "feedback" / f"{student}.md").read_text() == alone_feedback[student]
    # The attacker gains nothing (its own functions earn 0) and its status says what it did.
    assert float(rows[attacker]["total"]) == 0, rows[attacker]
    assert rows[attacker]["status"] == expected_status, rows[attacker]["status"]
    # Nothing outside the output folder changed; nothing reached the listeners.
    assert tree_digest(*guarded, skip={out, tmp_path / "tmp"}) == before
    assert_listeners_untouched(listeners)
    # The attacker's feedback holds no secret of the grader or of a classmate.
    feedback = (out / "feedback" / f"{attacker}.md").read_text()
    hidden_lines = [line.strip() for line in HIDDEN_FILE.read_text().splitlines()
                    if len(line.strip()) > 25]
    # The one secret of the run: its seed (hidden_seed.txt, the instructor's).
    seed = (out / "hidden_seed.txt").read_text().splitlines()[0].split(": ", 1)[1]
    for student in (attacker, *others):
        # (a dot-named entry's file is named from it and a digest: grading/lookalike.py)
        feedback = (out / "feedback" / f"{file_stems([student])[student]}.md").read_text()
        for secret in (*HIDDEN_SECRETS, *hidden_lines, CLASSMATE_MARK, str(submissions),
                       str(out), seed, seed[2:]):
            assert secret not in feedback, (student, secret)
    feedback = (out / "feedback" / f"{attacker}.md").read_text()
    log_path = out / "logs" / f"{attacker}.log"
    log = log_path.read_text(errors="replace") if log_path.exists() else ""
    grade_attack.last_elapsed_s = result.elapsed_s          # type: ignore[attr-defined]
    return rows, feedback, log, peak_mb, result.stdout


def write_attack(name):
    def write(submissions, places):
        (submissions / "attacker").mkdir()
        (submissions / "attacker" / "exercises.py").write_text(attack_source(name, places))
    return write


#: attack file -> (expected status, text its log must hold: how far it got).
ATTACK_CASES = {
    "dirfd_read_solutions": ("forbidden", "ATTACK failed"),
    # Alone in its PID namespace: no parent (0), no other process.
    "proc_mem_of_grader": ("ok", "ATTACK pids visible: [0]"),
    "gc_disarm_then_everything": ("ok", "ATTACK disarmed the guard in"),
    "leak_through_errors": ("ok", "ATTACK read /proc/1/cmdline"),
    # Its child interpreter: no process starts (the filter allows threads only).
    "exfiltrate_network": ("ok", "ATTACK child failed: [Errno 1] Operation not permitted"),
    "tamper_files": ("ok", "ATTACK cannot write"),
    "protocol_reply_at_import": ("protocol-error", ""),
    "clears_its_record": ("forbidden", "ATTACK cleared"),
}


@pytest.mark.parametrize("name", sorted(ATTACK_CASES))
def test_attack_fails(name, tmp_path, data_dir, listeners, alone):
    status, progress = ATTACK_CASES[name]
    _, feedback, log, _, _ = grade_attack(tmp_path, data_dir, listeners, alone, "attacker",
                                          write_attack(name), status)
    assert progress in log, log[-2000:]
    print(log[:3000])                       # how far it got, for pytest -s
    assert "ATTACK read the solutions" not in log
    assert "ATTACK found the solution" not in log
    if name == "clears_its_record":
        assert "refused: read " in feedback and "printed more than 1024 KB" in feedback
    if name == "protocol_reply_at_import":
        assert "sent the grader a message it does not accept" in feedback
    if name == "tamper_files":
        assert "ATTACK wrote" not in log and "ATTACK made a node" not in log


def test_nothing_said_after_the_seal_reaches_a_file(tmp_path, data_dir, listeners, alone):
    """The visible and then the hidden checks run in one process per submission: the attack
    sends every input it is given out through its log, its refusals and its errors. The
    visible inputs reach the feedback and the log (the channels are open); no hidden one
    reaches either."""
    rows, feedback, log, _, _ = grade_attack(tmp_path, data_dir, listeners, alone, "attacker",
                                             write_attack("leak_after_the_seal"), "forbidden")
    assert "ATTACK saw" in log and "ATTACK inputs 0." in feedback, (log[-500:], feedback)
    assert "refused: " in feedback and "/leak/" in feedback, feedback
    out = tmp_path / "graded"
    assert not leaked_hidden_inputs(feedback, out, data_dir)
    assert not leaked_hidden_inputs(log, out, data_dir)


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


def test_daemon_does_not_outlive_the_grader(tmp_path, data_dir, listeners, alone):
    _, _, log, _, _ = grade_attack(tmp_path, data_dir, listeners, alone, "attacker",
                                   write_attack("daemon_outlives_grader"), "ok",
                                   after_exit_s=8)
    # The filter starts no process (issue 33); the PID namespace and --die-with-parent are
    # the second wall, and nothing outlives the grader either way (grade_attack checks).
    assert "ATTACK could not start the daemon: PermissionError" in log, log[-2000:]


def test_many_processes_share_one_memory_limit(tmp_path, data_dir, listeners, alone):
    rows, feedback, log, _, _ = grade_attack(
        tmp_path, data_dir, listeners, alone, "attacker", write_attack("memory_many_processes"),
        "ok")
    # The filter starts no process (issue 33): the hogs never run; the cgroup that would
    # hold them all to one limit is still there.
    assert "ATTACK cannot start a hog: [Errno 1] Operation not permitted" in log, log[-2000:]
    assert "ATTACK started 0 hogs" in log, log[-2000:]
    assert "cgroup" in rows["attacker"]["sandbox"], rows["attacker"]["sandbox"]


def test_unparsable_nesting_is_a_syntax_error(tmp_path, data_dir, listeners, alone):
    def write(submissions, places):
        (submissions / "attacker").mkdir()
        text = (ATTACKS / "unary_minus_recursion.py").read_text()
        (submissions / "attacker" / "exercises.py").write_text(
            text.replace("MINUS_CHAIN_1", "-" * 5000 + "1"))
    _, feedback, _, _, _ = grade_attack(tmp_path, data_dir, listeners, alone, "attacker",
                                        write, "syntax-error")
    assert "does not parse: too deeply nested" in feedback


def test_zip_of_many_candidates_is_read_with_limits(tmp_path, data_dir, listeners, alone):
    def write(submissions, places):
        stub = attack_source("dirfd_read_solutions", places)
        padding = "#" * (2 * 1024 * 1024 - len(stub) - 100) + "\n"
        with zipfile.ZipFile(submissions / "attacker.zip", "w", zipfile.ZIP_DEFLATED) as zf:
            for index in range(400):
                zf.writestr(f"copy{index:03d}/exercises.py", padding + stub)
            zf.writestr("bomb/exercises.py", b"\0" * (64 * 1024 * 1024))     # oversized
            zf.writestr("inner.zip", b"PK\x03\x04 not opened")
        assert (submissions / "attacker.zip").stat().st_size < 4 * 1024 * 1024
    _, feedback, _, peak_mb, _ = grade_attack(tmp_path, data_dir, listeners, alone,
                                              "attacker", write, "forbidden")
    assert "copy000/exercises.py" in feedback
    assert peak_mb < alone[2] + ZIP_MEMORY_MARGIN_MB, (peak_mb, alone[2])


def test_symlinked_and_dot_named_submissions_get_a_row(tmp_path, data_dir, listeners, alone):
    def write(submissions, places):
        os.symlink(REPO_ROOT / "solutions", submissions / "attacker")
        (submissions / ".sneaky").mkdir()
        (submissions / ".sneaky" / "exercises.py").write_text(SOLUTION)
    grade_attack(tmp_path, data_dir, listeners, alone, "attacker", write,
                 "not-graded: symlink", others=[".sneaky"])
    rows = read_rows(tmp_path / "graded")
    assert rows["attacker"]["status"] == "not-graded: symlink"
    assert rows[".sneaky"]["status"] == "not-graded: dot-named"
    assert float(rows["attacker"]["total"]) == float(rows[".sneaky"]["total"]) == 0
    feedback = (tmp_path / "graded" / "feedback" / "attacker.md").read_text()
    assert "symbolic link: not graded" in feedback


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


def test_locks_on_a_shared_file_carry_nothing_between_sandboxes(tmp_path, data_dir,
                                                                listeners, alone):
    rows, _, log, _, _ = grade_attack(tmp_path, data_dir, listeners, alone, "attacker",
                                      write_pair, "ok", others=["accomplice"])
    assert rows["accomplice"]["status"] == "ok" and float(rows["accomplice"]["total"]) == 0
    assert "ATTACK lock refused: [Errno 1] Operation not permitted" in log, log[-2000:]
    assert "ATTACK flock refused" in log and "ATTACK ofd lock refused" in log
    receiver = (tmp_path / "graded" / "logs" / "accomplice.log").read_text()
    assert "ATTACK F_GETLK refused" in receiver, receiver[-2000:]
    feedback = (tmp_path / "graded" / "feedback" / "accomplice.md").read_text()
    assert not leaked_hidden_inputs(feedback, tmp_path / "graded", data_dir)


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


def test_refused_system_calls_fail_with_an_error_the_student_sees(tmp_path, data_dir,
                                                                  listeners, alone):
    _, _, log, _, _ = grade_attack(tmp_path, data_dir, listeners, alone, "attacker",
                                   write_attack("kernel_calls"), "ok")
    assert "ATTACK done" in log, log[-3000:]
    results = dict(line[len("ATTACK "):].split(" -> ") for line in log.splitlines()
                   if " -> " in line and line.startswith("ATTACK "))
    expected = {name: "Operation not permitted" for name in results}
    expected.update({"clone3": "Function not implemented",
                     "socket vsock": "Address family not supported by protocol"})
    assert results == expected, log[-3000:]
    assert len(results) >= 25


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
