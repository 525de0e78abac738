"""Warm before the bell, on a real JupyterHub (issue 25, finding 6; README, "Warm before the
bell" and "The class cache").

A class of two installed with the README's scripts (tests/hub_support.py): ``install.sh``
builds the class cache, root's and read-only; ``hub/warm.sh`` starts both servers through the
hub's REST API and pulls their workbook; a student who then logs in lands on the running
server (the same process), their kernel runs notebook 01's check without importing
scipy.signal or scipy.io and keeps nothing of the dataset in their home, and it cannot write
the class cache nor read the warm-up's token. The servers run with the arguments of
``hub/hub_settings.py``, the one source Kubernetes shares. A student the hub does not know
is one line and exit status 1. Skips, saying why, without root, useradd, git or
configurable-http-proxy.
"""

from __future__ import annotations

import importlib
import importlib.util
import pwd
import subprocess
import sys
import time

import pytest
from hub_support import NOTEBOOK_01, ROOT, ClassHub, Student, hub_missing_reason, is_check_cell

pytestmark = pytest.mark.slow

_spec = importlib.util.spec_from_file_location("hub_settings", ROOT / "hub" / "hub_settings.py")
hub_settings = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hub_settings)
sys.path.insert(0, str(ROOT / "hub"))
import warm_class  # noqa: E402 (hub/, beside hub_settings)

#: Run first in the student's warm kernel: the warm-up's imports are there, its names are
#: not, and this is the kernel's first counted execution (as in a kernel nobody used).
PRELOADED = f"""
import sys
print("PRELOADED:" + str(all(m in sys.modules for m in {warm_class.PRELOAD_MODULES!r})))
print("NAMES:" + str([n for n in ("plots", "check", "workshop_lib") if n in globals()]))
print("COUNT:" + str(get_ipython().execution_count))
"""

#: Run in the student's kernel after the check: what it imported, what its cache holds, and
#: whether it could write the class cache.
PROBE = """
import sys, pathlib, os
print("IMPORTED:" + ",".join(m for m in ("scipy.io", "scipy.signal", "h5py", "matio")
                             if m in sys.modules))
home_cache = pathlib.Path.home() / ".cache" / "wrist-torque-workbook"
print(f"HOME-ENTRIES:{len(list(home_cache.rglob('*.npy')))}")
shared = pathlib.Path(os.environ["WORKSHOP_DATA"]) / "class-cache"
outcomes = []
for attempt in (lambda: open(next(shared.glob("datasets/*.npy")), "ab"),
                lambda: (shared / "signals" / "planted.npy").write_bytes(b"x"),
                lambda: (shared.parent / "class-cache.new").mkdir()):
    try:
        attempt()
        outcomes.append("wrote")
    except PermissionError:
        outcomes.append("refused")
print("WRITES:" + ",".join(outcomes))
"""


def server_processes(uids):
    """The single-user servers (psutil processes, ``info["cmdline"]`` read) of ``uids``."""
    import psutil
    for process in psutil.process_iter(["uids", "cmdline"]):
        cmdline = process.info["cmdline"] or []
        if (process.info["uids"] and process.info["uids"].real in uids
                and any(part.endswith("jupyterhub-singleuser") for part in cmdline)):
            yield process


def server_process(uid):
    """(pid, command line) of the student's single-user server."""
    for process in server_processes({uid}):
        return process.pid, process.info["cmdline"]
    return None, []


def warm(hub, *args):
    return subprocess.run([str(ROOT / "hub" / "warm.sh"), *args], env=hub.environ(),
                          capture_output=True, text=True, timeout=600,
                          stdin=subprocess.DEVNULL)


def test_a_warmed_class_logs_in_to_running_servers(real_data_dir, tmp_path, hub_env,
                                                   hub_release):
    reason = hub_missing_reason()
    if reason:
        pytest.skip(reason)
    hub = ClassHub(2, handout="git", env=hub_env, data=real_data_dir, release=hub_release)
    try:
        hub.install()
        cache = hub.class_dir / "data" / "class-cache"
        entries = sorted(cache.rglob("*.npy"))
        # The raw files' dataset and the subject posed as recorded (what setup() loads), and
        # their signals (the EMG's: one entry when both have the same).
        kinds = [path.parent.name for path in entries]
        assert kinds.count("datasets") == 2 and 1 <= kinds.count("signals") <= 2, kinds
        for path in [cache, *cache.iterdir(), *entries]:
            status = path.stat()
            assert status.st_uid == 0, path
            assert oct(status.st_mode & 0o777) == ("0o755" if path.is_dir() else "0o444"), path
        # What only slowed every server's start is not in the class's environment (each
        # package of hub/requirements-hub-remove.txt, as its metadata names it).
        removed = [line.strip() for line in (ROOT / "hub" / "requirements-hub-remove.txt")
                   .read_text(encoding="utf-8").splitlines()
                   if line.strip() and not line.startswith("#")]
        probe = subprocess.run([str(hub.env / "bin" / "python"), "-c",
                                "import importlib.metadata as m, sys\n"
                                "for name in sys.argv[1:]:\n"
                                "    try: print(m.distribution(name).name)\n"
                                "    except m.PackageNotFoundError: pass", *removed],
                               capture_output=True, text=True, timeout=60)
        assert removed and probe.returncode == 0 and probe.stdout.strip() == "", \
            probe.stdout + probe.stderr
        hub.start()
        token = hub.class_dir / "state" / hub_settings.WARM_TOKEN_NAME
        assert oct(token.stat().st_mode & 0o777) == "0o600" and token.stat().st_uid == 0

        names = tmp_path / "students.txt"
        names.write_text("\n".join(hub.names) + "\n", encoding="utf-8")
        started = time.monotonic()
        completed = warm(hub, "--students", str(names), "--hub-url", hub.url)
        assert completed.returncode == 0, completed.stderr
        assert "warm: 2 of 2 students ready in" in completed.stdout, completed.stdout
        assert "workbook pulled" in completed.stdout
        warmed_in = time.monotonic() - started

        uids = hub.uids()
        pids = {}
        for name in hub.names:
            pid, cmdline = server_process(uids[name])
            assert pid, f"{name}: no server running after the warm-up"
            # The one source's arguments, on the real server's command line.
            assert set(hub_settings.ONE_MACHINE_ARGS) <= set(cmdline), cmdline
            pids[name] = pid
            copy = hub.home(name) / "workbook"
            assert (copy / "workshop_lib" / "exercises.py").is_file()
            assert copy.stat().st_uid == uids[name]

        student = Student(hub, hub.names[0])
        login_started = time.monotonic()
        student.login(timeout=120)
        login_s = time.monotonic() - login_started
        assert server_process(uids[student.name])[0] == pids[student.name]   # not respawned
        # The warm-up started notebook 01's kernel; the notebook's tab joins it.
        (warm_session,) = student.api("GET", "sessions").json()
        assert warm_session["path"] == NOTEBOOK_01
        kernel = student.open_notebook(NOTEBOOK_01, timeout=180)
        assert student.sessions[NOTEBOOK_01][0] == warm_session["id"]
        # Its modules are imported, and nothing else of the warm-up shows: no name in the
        # student's namespace, no execution counted.
        status, text, error = kernel.execute(PRELOADED, timeout=60)
        assert status == "ok", error
        # COUNT: what the first cell of a fresh kernel prints (ipykernel's shell has already
        # counted the running cell: its reply says 1, the shell's counter reads 2).
        assert text.split() == ["PRELOADED:True", "NAMES:[]", "COUNT:2"], text
        text = ""
        for code in student.cells(NOTEBOOK_01):
            status, text, error = kernel.execute(code, timeout=180)
            assert status == "ok", error
            if is_check_cell(code):
                break
        assert "not implemented" in text, text[-300:]
        status, text, error = kernel.execute(PROBE, timeout=60)
        assert status == "ok", error
        lines = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
        assert lines["IMPORTED"] == "", lines
        assert lines["HOME-ENTRIES"] == "0", lines
        assert lines["WRITES"] == "refused,refused,refused", lines
        # The student cannot read the warm-up's token either.
        account = pwd.getpwnam(student.name)
        peek = subprocess.run(["/usr/bin/cat", str(token)], user=account.pw_uid,
                              group=account.pw_gid, extra_groups=[], capture_output=True,
                              text=True, timeout=30, cwd="/")
        assert peek.returncode != 0 and peek.stdout == ""
        student.close_notebook(NOTEBOOK_01)

        # A name the hub does not know: one line, exit status 1, the others still warmed.
        names.write_text(f"{hub.names[1]}\nnobody{hub.tag}\n", encoding="utf-8")
        completed = warm(hub, "--students", str(names), "--hub-url", hub.url,
                         "--no-class-cache")
        assert completed.returncode == 1
        errors = completed.stderr.strip().splitlines()
        assert errors == [f"error: nobody{hub.tag}: not a user of the hub (in students.txt, "
                          f"but the hub started before it was added: restart the hub)"]
        assert "warm: 1 of 2 students ready" in completed.stdout
        print(f"warm-up of 2: {warmed_in:.1f} s; a warm login: {login_s:.1f} s")
    finally:
        problems = hub.close()
    assert not problems, problems


@pytest.mark.parametrize("notebook", [warm_class.FIRST_NOTEBOOK])
def test_the_warm_kernel_imports_what_the_first_cell_imports(notebook):
    """PRELOAD_MODULES are the modules the first code cell of the first notebook imports."""
    import ast
    import json

    cells = json.loads((ROOT / notebook).read_text(encoding="utf-8"))["cells"]
    first = next("".join(cell["source"]) for cell in cells if cell["cell_type"] == "code")

    def module_of(node, alias):
        """The module an import loads: ``from a.b import c`` loads a.b.c when c is one."""
        if isinstance(node, ast.Import):
            return alias.name
        package = importlib.import_module(node.module)
        submodule = f"{node.module}.{alias.name}"
        is_module = hasattr(package, "__path__") and importlib.util.find_spec(submodule)
        return submodule if is_module else node.module

    imported = {module_of(node, alias) for node in ast.walk(ast.parse(first))
                if isinstance(node, (ast.Import, ast.ImportFrom)) for alias in node.names}
    assert imported == set(warm_class.PRELOAD_MODULES)


def starting_servers(uids):
    """{pid: listening?} of the single-user servers of ``uids`` now: a server is starting
    from its launch until its port (in its JUPYTERHUB_SERVICE_URL) accepts a connection."""
    import socket
    from urllib.parse import urlparse

    import psutil
    found = {}
    for process in server_processes(uids):
        try:
            url = process.environ().get("JUPYTERHUB_SERVICE_URL", "")
        except psutil.Error:
            continue
        with socket.socket() as probe:
            probe.settimeout(0.2)
            found[process.pid] = probe.connect_ex(("127.0.0.1", urlparse(url).port or 0)) == 0
    return found


def most_starting_at_once(hub, names):
    """The students ``names`` log in and start their servers all at once; the most servers
    seen starting (launched, port not yet answering) at one moment, polled every 20 ms."""
    import concurrent.futures

    uids = set(hub.uids()[name] for name in names)
    most = 0

    def start(name):
        student = Student(hub, name)
        student.login()
        student.start_server(timeout=240)

    with concurrent.futures.ThreadPoolExecutor(len(names)) as pool:
        futures = [pool.submit(start, name) for name in names]
        while not all(future.done() for future in futures):
            most = max(most, sum(not up for up in starting_servers(uids).values()))
            time.sleep(0.02)
        for future in futures:
            future.result()                     # re-raises a student's error
    return most


@pytest.mark.parametrize("concurrency", [1, 8])
def test_servers_start_one_at_a_time_when_the_class_logs_in_at_once(real_data_dir, hub_env,
                                                                    hub_release, concurrency):
    """workbook_spawner's queue: with WORKBOOK_START_CONCURRENCY=1 no two of three servers
    are ever starting at once (each launched only when the one before answers on its
    port), and every student still gets their server; with 8 (the control) the same three
    logins are seen starting together, so the measure can fail."""
    reason = hub_missing_reason()
    if reason:
        pytest.skip(reason)
    hub = ClassHub(3, handout="copy", env=hub_env, data=real_data_dir, release=hub_release,
                   extra_env={"WORKBOOK_START_CONCURRENCY": str(concurrency)})
    try:
        hub.install()
        hub.start()
        most = most_starting_at_once(hub, hub.names)
    finally:
        problems = hub.close()
    assert not problems, problems
    if concurrency == 1:
        assert most == 1, most
    else:
        assert most >= 2, most
