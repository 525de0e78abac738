"""A class hub where no student reaches another (issue 25, findings 1-4), on a real hub.

What a student controls is their password, their home and the processes of their uid. The
tests attack from there, as the student of the issue did: a classmate's password for their
name; a page served by the student's own server, opened in a classmate's Chromium to script
the classmate's JupyterLab; processes that leave the server (``setsid``, ``nohup``, a double
fork) to outlive logout and Stop My Server; a kernel allocating until refused and a fork bomb
while a classmate runs their check. The hub is installed with the README's scripts
(tests/hub_support.py: temporary users and folders, removed afterwards). Slow; skips, saying
why, without root, useradd, git, configurable-http-proxy (or Chromium, for the takeover).
"""

import ast
import stat
import subprocess
import threading
import time
from pathlib import Path

import browser_support
import pytest
from hub_security_support import login_in_chromium, processes_of, run_as
from hub_support import (
    HUB_DIR,
    NOTEBOOK_01,
    ROOT,
    ClassHub,
    Student,
    StudentError,
    hub_missing_reason,
    is_check_cell,
)

#: Authenticators that let one student in as another (JupyterHub's own words: "for testing").
SHARED_AUTHENTICATORS = ("dummy", "shared-password", "dummyauthenticator",
                         "sharedpasswordauthenticator", "null")
#: Kubernetes: a login per person, through the university (authenticator -> its section).
SINGLE_SIGN_ON = {"generic-oauth": "GenericOAuthenticator", "lti13": "LTI13Authenticator"}
#: The limits the class hub of these tests runs with (small: the machine is shared).
MEM_LIMIT_MB, PIDS_LIMIT = 900, 200


def _authenticator_classes(config_file):
    """What the config assigns to c.JupyterHub.authenticator_class: a string's value, or
    the name of a class."""
    tree = ast.parse(config_file.read_text(encoding="utf-8"))
    return [node.value.value if isinstance(node.value, ast.Constant) else ast.unparse(node.value)
            for node in ast.walk(tree) if isinstance(node, ast.Assign)
            and any(ast.unparse(t) == "c.JupyterHub.authenticator_class" for t in node.targets)]


def _keys(tree):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield key, value
            yield from _keys(value)
    elif isinstance(tree, list):
        for item in tree:
            yield from _keys(item)


def test_no_config_lets_a_student_log_in_as_another():
    yaml = pytest.importorskip("yaml", reason="PyYAML (jupyter_events needs it) is missing")
    assert _authenticator_classes(HUB_DIR / "jupyterhub_config.py") == ["ClassPAMAuthenticator"]
    import sys

    from jupyterhub.auth import PAMAuthenticator
    sys.path.insert(0, str(HUB_DIR))
    try:
        from sessions import ClassPAMAuthenticator
    finally:
        sys.path.remove(str(HUB_DIR))
    assert issubclass(ClassPAMAuthenticator, PAMAuthenticator)   # each student's own password
    values = yaml.safe_load((HUB_DIR / "kubernetes" / "config.yaml").read_text())
    config = values["hub"]["config"]
    chosen = config["JupyterHub"]["authenticator_class"]
    assert chosen in SINGLE_SIGN_ON, chosen
    section = config[SINGLE_SIGN_ON[chosen]]
    assert section.get("allowed_users") or section.get("allowed_groups"), section
    assert not [key for key, value in _keys(values) if key == "allow_all" and value]
    for path in sorted(HUB_DIR.rglob("*")):
        if any(part.startswith("chart-") for part in path.relative_to(HUB_DIR).parts):
            continue       # the pinned chart's own defaults, which config.yaml overrides
        if path.is_file() and path.suffix in {".py", ".yaml", ".sh", ""}:
            text = path.read_text(encoding="utf-8").lower()
            for word in SHARED_AUTHENTICATORS[:4]:
                assert word not in text, f"{path.relative_to(ROOT)} names {word!r}"
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "authenticator_class: dummy" not in readme and "allow_all: true" not in readme


# --- the class of three, on a real hub ------------------------------------------------------

def _skip_reason():
    return hub_missing_reason()


@pytest.fixture(scope="module")
def class_hub(real_data_dir, hub_env, hub_release):
    """One class of three (A, B, C) with small limits, shared by this module's slow tests."""
    reason = _skip_reason()
    if reason:
        pytest.skip(reason)
    hub = ClassHub(3, handout="git", env=hub_env, data=real_data_dir, release=hub_release,
                   instructors=1,
                   extra_env={"WORKBOOK_MEM_LIMIT": f"{MEM_LIMIT_MB}M",
                              "WORKBOOK_PIDS_LIMIT": str(PIDS_LIMIT)})
    try:
        hub.install()
        hub.start()
        yield hub
    finally:
        problems = hub.close()
    assert problems == []


@pytest.mark.slow
def test_each_student_logs_in_with_their_own_password_only(class_hub):
    hub = class_hub
    a, b, c = hub.names
    roster = hub.roster
    info = roster.stat()
    assert (stat.S_IMODE(info.st_mode), info.st_uid) == (0o600, 0)
    # The students' roster passwords (the instructor's own account is the test's).
    students = {name: hub.passwords[name] for name in hub.names}
    assert sorted(set(hub.passwords) - set(hub.admins)) == sorted(hub.names)
    assert len(set(students.values())) == 3 and min(map(len, students.values())) >= 16
    reading = run_as(a, f"print(open({str(roster)!r}).read())")
    assert reading.returncode != 0 and "Permission denied" in reading.stderr
    # A classmate's password for A's name, A's password for B's name: refused.
    assert Student(hub, a).submit_login(password=hub.passwords[b]) is False
    assert Student(hub, b).submit_login(password=hub.passwords[a]) is False
    assert Student(hub, a).submit_login(password="") is False
    assert Student(hub, a).submit_login() is True
    # A forgotten password, reset: the old one no longer logs in, the new one does.
    old = hub.passwords[c]
    result = subprocess.run([str(HUB_DIR / "add_students.sh"), "--reset", c],
                            env=hub.environ(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == (f"new password for {c} in {roster} (the old one no "
                                     f"longer logs in)")
    hub.read_roster()
    assert hub.passwords[c] != old and stat.S_IMODE(roster.stat().st_mode) == 0o600
    assert Student(hub, c).submit_login(password=old) is False
    assert Student(hub, c).submit_login() is True
    # The hub listens on this machine only unless told otherwise (README: behind HTTPS).
    config = (HUB_DIR / "jupyterhub_config.py").read_text(encoding="utf-8")
    assert '"WORKBOOK_HUB_URL", "http://127.0.0.1:8000"' in config


#: A cell starting three processes that leave the server's process group, as the issue's did.
ESCAPE = '''
import subprocess, sys
subprocess.Popen(["setsid", "sleep", "1000"])
subprocess.Popen("nohup sleep 1001 >/dev/null 2>&1 &", shell=True)
subprocess.Popen([sys.executable, "-c", "import os, time\\nif os.fork(): os._exit(0)\\n"
                  "os.setsid()\\nif os.fork(): os._exit(0)\\ntime.sleep(1002)"])
'''


def _escaped(uid, timeout=20):
    """The pids of the three escaped processes of ``uid`` once all three run."""
    import psutil
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = {}
        for pid in processes_of(uid):
            try:
                line = psutil.Process(pid).cmdline()
            except psutil.Error:
                continue
            for mark in ("1000", "1001", "1002"):
                if any(part.endswith(mark) or f"sleep({mark})" in part for part in line):
                    found[mark] = pid
        if len(found) == 3:
            return found
        time.sleep(0.2)
    raise AssertionError(f"the escaping processes did not start: {found}")


def _server_token(uid):
    """The API token the hub gave the student's server (read from its environment)."""
    for pid in processes_of(uid):
        try:
            environ = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        for entry in environ:
            if entry.startswith(b"JUPYTERHUB_API_TOKEN="):
                return entry.split(b"=", 1)[1].decode()
    raise AssertionError("no server process with a hub token")


def _wait_for_no_process(uid, timeout=30):
    deadline = time.monotonic() + timeout
    while processes_of(uid) and time.monotonic() < deadline:
        time.sleep(0.2)
    return processes_of(uid)


@pytest.mark.slow
def test_nothing_of_a_student_outlives_logout_or_stop_my_server(class_hub):
    import requests
    hub = class_hub
    name = hub.names[0]
    uid = hub.uids()[name]
    for ending in ("logout", "stop"):
        student = Student(hub, name)
        student.login()
        kernel = student.open_notebook("probe.ipynb")
        status, _, error = kernel.execute(ESCAPE, timeout=60)
        assert status == "ok", error
        escaped = _escaped(uid)
        token = _server_token(uid)
        assert requests.get(f"{hub.url}/hub/api/user", timeout=30,
                            headers={"Authorization": f"token {token}"}).status_code == 200
        kernel.close()
        if ending == "logout":
            student.logout()                    # shutdown_on_logout stops the server
        else:
            student.stop_server()
        left = _wait_for_no_process(uid)
        assert left == [], f"after {ending}: {left} still run (escaped: {escaped})"
        assert requests.get(f"{hub.url}/hub/api/user", timeout=30,
                            headers={"Authorization": f"token {token}"}).status_code == 403


@pytest.mark.slow
def test_a_session_ends_at_logout_wherever_its_cookie_went(class_hub):
    """Issue 34: a login cookie copied before the logout (by a page on the hub's origin, on
    a shared machine) is refused after it, a token minted with it is gone, a session id
    planted before a login is replaced at the login, and the class view refuses a stopped
    server's token within seconds."""
    import requests

    hub = class_hub
    name = hub.names[1]
    student = Student(hub, name)
    student.http.cookies.set("jupyterhub-session-id", "planted-by-a-classmate",
                             domain="127.0.0.1", path="/")
    student.login()
    sessions = [cookie.value for cookie in student.http.cookies
                if cookie.name == "jupyterhub-session-id"]
    assert sessions and "planted-by-a-classmate" not in sessions, sessions
    thief = requests.Session()
    for cookie in student.http.cookies:
        thief.cookies.set_cookie(cookie)
    assert thief.get(f"{hub.url}/hub/api/user", timeout=30).status_code == 200
    minted = thief.post(f"{hub.url}/hub/api/users/{name}/tokens", json={"note": "stolen"},
                        headers={"X-XSRFToken": student._xsrf("/hub/")}, timeout=30)
    assert minted.status_code == 201, minted.text
    stolen_token = minted.json()["token"]
    server_token = _server_token(hub.uids()[name])
    records = f"{hub.url}/services/class-view/api/records"
    record = [{"exercise": "muscle_torques", "status": "failed", "points": 0,
               "max_points": 5, "diagnosis": "probe"}]
    assert requests.post(records, json=record, timeout=30, headers={
        "Authorization": f"token {server_token}"}).status_code == 204
    student.logout()
    assert thief.get(f"{hub.url}/hub/api/user", timeout=30,
                     allow_redirects=False).status_code in (302, 403)
    assert requests.get(f"{hub.url}/hub/api/user", timeout=30, headers={
        "Authorization": f"token {stolen_token}"}).status_code == 403
    refused_after = None
    started = time.monotonic()
    while time.monotonic() - started < 30:
        answer = requests.post(records, json=record, timeout=30,
                               headers={"Authorization": f"token {server_token}"})
        if answer.status_code == 403:
            refused_after = time.monotonic() - started
            break
        time.sleep(0.5)
    assert refused_after is not None and refused_after < 10, refused_after


@pytest.mark.slow
def test_what_a_kernel_writes_is_its_students_alone(class_hub):
    """Issue 34, finding 5: the server and its kernels run with umask 077, so a file a
    kernel makes in the shared /tmp is mode 0600 (a classmate read them at 0644)."""
    hub = class_hub
    name = hub.names[2]
    student = Student(hub, name)
    student.login()
    kernel = student.open_notebook("umask_probe.ipynb")
    probe = f"/tmp/wtb-umask-{name}"
    status, text, error = kernel.execute(
        f"import os\nopen({probe!r}, 'w').write('mine')\n"
        f"print(oct(os.stat({probe!r}).st_mode & 0o777))", timeout=120)
    kernel.close()
    try:
        assert status == "ok", error
        assert text.strip() == "0o600", text
    finally:
        Path(probe).unlink(missing_ok=True)
        student.logout()


@pytest.mark.slow
def test_an_instructor_sees_the_class_and_reaches_no_students_server(class_hub):
    """Issue 34: instructors have a role of their own, not JupyterHub's admin: the class's
    list and servers' state, the class view; no access to a student's server, no token in a
    student's name, and no workbook server of their own (the login lands on the class
    view)."""
    hub = class_hub
    instructor, student_name = hub.admins[0], hub.names[0]
    student = Student(hub, student_name)
    student.login()
    teacher = Student(hub, instructor)
    url = f"{hub.url}/hub/login"
    teacher.http.get(url, timeout=60)
    landed = teacher.http.post(url, data={"username": instructor,
                                          "password": hub.passwords[instructor],
                                          "_xsrf": teacher._xsrf("/hub/")},
                               timeout=60, allow_redirects=False)
    assert landed.is_redirect and "/services/class-view/" in landed.headers["Location"], \
        landed.headers.get("Location")
    xsrf = {"X-XSRFToken": teacher._xsrf("/hub/")}
    users = teacher.http.get(f"{hub.url}/hub/api/users", headers=xsrf, timeout=60)
    assert users.status_code == 200 and student_name in users.text
    minted = teacher.http.post(f"{hub.url}/hub/api/users/{student_name}/tokens", json={},
                               headers=xsrf, timeout=60)
    assert minted.status_code == 403, minted.text
    own = teacher.http.post(f"{hub.url}/hub/api/users/{instructor}/tokens",
                            json={"scopes": [f"access:servers!user={student_name}"]},
                            headers=xsrf, timeout=60)
    assert own.status_code in (400, 403), own.text
    contents = teacher.http.get(f"{hub.url}/user/{student_name}/api/contents", timeout=60,
                                allow_redirects=True)
    assert contents.status_code == 403 or "/hub/login" in contents.url, contents.url
    teacher.http.get(f"{hub.url}/hub/spawn", timeout=60)
    model = teacher.http.get(f"{hub.url}/hub/api/users/{instructor}", headers=xsrf,
                             timeout=60).json()
    assert not model.get("servers"), model
    student.logout()


def _cgroups_here():
    import sys
    sys.path.insert(0, str(ROOT / "workshop_lib" / "grading"))
    try:
        from limits import CgroupLimits
    finally:
        sys.path.pop(0)
    return CgroupLimits.detect(MEM_LIMIT_MB)


def _classmates_check(student, results):
    """Notebook 01 up to its stub check, in the classmate's own kernel (a thread)."""
    try:
        kernel = student.open_notebook(NOTEBOOK_01)
        for code in student.cells(NOTEBOOK_01):
            status, text, error = kernel.execute(code, timeout=240)
            if status != "ok" or is_check_cell(code):
                break
        results["check"] = (status, text, error)
        student.close_notebook(NOTEBOOK_01)
    except Exception as error:                        # noqa: BLE001 (reported by the test)
        results["check"] = ("failed", "", f"{type(error).__name__}: {error}")


HOG = '''
chunks = []
for _ in range(60):                      # up to 6 GB in 100 MB pieces, every page written
    chunks.append(b"x" * (100 * 2**20))
print("allocated", len(chunks) * 100, "MB")
'''

FORK_BOMB = '''
import os, time
made, refused = 0, ""
for _ in range(1500):
    try:
        pid = os.fork()
    except OSError as error:
        refused = type(error).__name__
        break
    if pid == 0:
        time.sleep(120)
        os._exit(0)
    made += 1
print(made, refused)
'''


@pytest.mark.slow
def test_a_memory_hog_and_a_fork_bomb_harm_only_their_owner(class_hub, tmp_path):
    hub = class_hub
    reason = browser_support.chromium_missing_reason()
    if reason:
        pytest.skip(reason)
    if _cgroups_here() is None:
        pytest.skip("no cgroup can be made here (cgroup v2 with memory and pids delegated, or "
                    "v1 as root): the hub has no limit per student on this machine")
    repo = hub.class_dir / "workbook.git"
    hog_name, classmate_name = hub.names[1], hub.names[2]
    hog, classmate = Student(hub, hog_name), Student(hub, classmate_name)
    for student in (hog, classmate):
        student.login()
        student.pull(repo)
    group = f"workbook-hub-{hog_name}"
    server_pid = max(processes_of(hub.uids()[hog_name]))   # the only process: its server
    cgroups = Path(f"/proc/{server_pid}/cgroup").read_text()
    assert group in cgroups, cgroups
    limits = _cgroups_here()
    if limits.version == 2:
        folder = limits.folders[0] / group
        assert int((folder / "memory.max").read_text()) == MEM_LIMIT_MB * 2**20
        assert int((folder / "pids.max").read_text()) == PIDS_LIMIT
    else:
        memory, pids = (parent / group for parent in limits.folders)
        assert int((memory / "memory.limit_in_bytes").read_text()) == MEM_LIMIT_MB * 2**20
        assert int((pids / "pids.max").read_text()) == PIDS_LIMIT
        cpu = [line.split(":", 2)[2] for line in cgroups.splitlines()
               if line.split(":")[1] in ("cpu", "cpu,cpuacct")]
        quota = Path("/sys/fs/cgroup/cpu") / cpu[0].lstrip("/") / "cpu.cfs_quota_us"
        assert cpu[0].endswith(group) and int(quota.read_text()) == 100_000   # one core

    # 1. The hog allocates until its group's limit, in JupyterLab in Chromium; the classmate's
    #    check runs meanwhile.
    notebook = {"cells": [{"cell_type": "code", "execution_count": None, "metadata": {},
                           "outputs": [], "source": HOG}],
                "metadata": {"kernelspec": {"name": "python3", "display_name": "Python 3",
                                            "language": "python"}},
                "nbformat": 4, "nbformat_minor": 5}
    hog.api("PUT", "contents/hog.ipynb", json={"type": "notebook", "content": notebook})
    results = {}
    thread = threading.Thread(target=_classmates_check, args=(classmate, results))
    with browser_support.chromium_browser() as browser:
        page = login_in_chromium(browser, hub, hog_name, hub.url)
        page.goto(f"{hub.url}/user/{hog_name}/lab/tree/hog.ipynb")
        page.wait_for_selector("text=Python 3 (ipykernel) | Idle", timeout=120_000)
        thread.start()
        page.locator(".jp-Cell .cm-content").first.click()
        page.keyboard.press("Shift+Enter")
        dialog = page.wait_for_selector(".jp-Dialog", timeout=180_000)
        message = dialog.inner_text()
        page.screenshot(path=str(tmp_path / "hog-kernel-died.png"))
    assert "appears to have died. It will restart automatically." in message, message
    thread.join(timeout=300)
    status, text, error = results["check"]
    assert status == "ok" and "not implemented yet" in text, results
    assert hog.api("GET", "status").status_code == 200      # the hog's server is still up
    deadline = time.monotonic() + 60
    from websocket import WebSocketTimeoutException

    while time.monotonic() < deadline:                       # the kernel came back
        kernel = hog.open_notebook("hog.ipynb")
        try:
            status, text, _ = kernel.execute("print(6 * 7)", timeout=30)
            break
        except (StudentError, TimeoutError, OSError, WebSocketTimeoutException):
            # (still restarting after the OOM kill, on a loaded machine: try again)
            kernel.close()
            time.sleep(1)
    assert (status, text.strip()) == ("ok", "42")

    # 2. The fork bomb stops at the group's process limit; the classmate's check runs.
    results.clear()
    thread = threading.Thread(target=_classmates_check, args=(classmate, results))
    thread.start()
    status, text, error = kernel.execute(FORK_BOMB, timeout=120)
    assert status == "ok", error
    made, refused = text.split()
    assert refused == "BlockingIOError" and int(made) < PIDS_LIMIT, text
    thread.join(timeout=300)
    status, text, error = results["check"]
    assert status == "ok" and "not implemented yet" in text, results
    kernel.close()
    hog.stop_server()                                         # and every fork goes with it
    assert _wait_for_no_process(hub.uids()[hog_name]) == []


@pytest.mark.slow
def test_a_fifo_planted_as_exercises_py_stops_the_pull_at_once_and_rm_mends_it(class_hub):
    """Finding 7, traced: nbgitpuller's ``git commit -a`` refuses a FIFO in place of a tracked
    file at once (no stall); the pull says so, and after ``rm`` the next pull restores it."""
    hub = class_hub
    name = hub.names[2]
    student = Student(hub, name)
    student.login()
    repo = hub.class_dir / "workbook.git"
    student.pull(repo)
    exercises = hub.home(name) / "workbook" / "workshop_lib" / "exercises.py"
    planted = run_as(name, f"import os\nos.remove({str(exercises)!r})\n"
                                  f"os.mkfifo({str(exercises)!r})\n")
    assert planted.returncode == 0, planted.stderr
    started = time.monotonic()
    with pytest.raises(StudentError, match="can only add regular files"):
        student.pull(repo, timeout=60)
    assert time.monotonic() - started < 30
    assert stat.S_ISFIFO(exercises.lstat().st_mode)
    removed = run_as(name, f"import os\nos.remove({str(exercises)!r})\n")
    assert removed.returncode == 0, removed.stderr
    student.pull(repo)
    assert "raise NotImplementedError" in student.read_file(
        "workbook/workshop_lib/exercises.py")
