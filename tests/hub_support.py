"""A class on a real JupyterHub, for tests/test_hub.py and benchmarks/hub_load.py.

:class:`ClassHub` installs a class with the README's own scripts (``hub/install.sh``,
``hub/add_students.sh``, ``hub/publish.sh``) into a temporary folder, with temporary system
users (homes under that folder), and starts ``jupyterhub -f hub/jupyterhub_config.py`` on
127.0.0.1 with free ports and the real configurable-http-proxy. :class:`Student` is one
student in front of it, speaking HTTP and the kernel websocket protocol as JupyterLab does:
the login form, the spawn's progress stream, the oauth hop to their server, nbgitpuller's
pull, a notebook session, cells executed on the kernel, a file saved through the contents
API, the tab closed. Everything it starts is stopped in ``close()`` (the hub's process group,
then every process of the temporary users, by pid), the users are deleted and the folder
removed, each step bounded in time.
"""

from __future__ import annotations

import json
import os
import pwd
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path
from urllib.parse import quote

ROOT = Path(__file__).resolve().parents[1]
HUB_DIR = ROOT / "hub"
FIRST_NOTEBOOK = "workbook/notebooks/00_introduction.ipynb"
NOTEBOOK_01 = "workbook/notebooks/01_activation_dynamics.ipynb"
EXERCISES = "workbook/workshop_lib/exercises.py"
#: The instructor's reference, which a student's corrected file is taken from.
SOLUTION_FILE = ROOT / "solutions" / "exercises.py"
SYSTEM_PYTHON = "/usr/bin/python3"


def is_check_cell(code):
    """True for a notebook cell that runs a check (its last line is ``check("...")``; the cell
    may import check first, as the notebooks' check cells do)."""
    lines = [line for line in code.strip().splitlines() if line.strip()]
    return bool(lines) and lines[-1].startswith("check(")


def hub_missing_reason():
    """Why a class hub cannot run here, or None."""
    if os.name != "posix" or os.geteuid() != 0:
        return "the hub needs root (one system user per student, useradd)"
    for tool in ("useradd", "userdel", "configurable-http-proxy", "git"):
        if shutil.which(tool) is None:
            hint = " (npm install -g configurable-http-proxy)" if "proxy" in tool else ""
            return f"{tool} is not installed{hint}"
    usable = os.access(SYSTEM_PYTHON, os.X_OK) and subprocess.run(
        [SYSTEM_PYTHON, "-c", "import ensurepip, venv"], capture_output=True,
        timeout=60).returncode == 0
    if not usable:
        return (f"{SYSTEM_PYTHON} with venv is missing (the class's shared environment needs "
                f"a python every user can run: apt-get install python3-venv)")
    try:
        import requests  # noqa: F401
        import websocket  # noqa: F401
    except ImportError as error:
        return f"{error.name} is not installed (python -m pip install -r hub/requirements-hub.txt)"
    return None


def _free_port():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _run(command, timeout, env=None, **kwargs):
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=timeout,
                            stdin=subprocess.DEVNULL, **kwargs)
    if result.returncode != 0:
        lines = (result.stderr or result.stdout).strip().splitlines() or ["(no output)"]
        raise RuntimeError(f"{Path(command[0]).name} failed ({result.returncode}): {lines[-1]}")
    return result.stdout


def build_release(out, data, note=None):
    """The student release of this checkout, made on ``data`` (``note``: a line added to its
    README)."""
    env = dict(os.environ, WORKSHOP_DATA=str(data), PYTHONPATH=str(ROOT))
    _run([sys.executable, "-m", "workshop_lib", "release", "--out", str(out)], 300, env,
         cwd=ROOT)
    if note:
        readme = Path(out) / "README.md"
        readme.write_text(readme.read_text(encoding="utf-8") + f"\n{note}\n",
                          encoding="utf-8")
    return Path(out)


class ClassHub:
    """One class installed in a temporary folder and its hub on 127.0.0.1.

    ``env``: an existing shared environment to reuse (install.sh still installs into it),
    else one is built in the temporary folder (about 40 s with pip's cache). The tests pass
    the session's environment and release (``hub_env``, ``hub_release`` in conftest.py).
    """

    def __init__(self, students, handout="git", env=None, data=None, extra_env=None,
                 instructors=0, release=None):
        self.count, self.handout = students, handout
        #: A student release to install (the session's, tests/conftest.py), else built.
        self.release = Path(release) if release else None
        self.extra_env = dict(extra_env or {})     # more of the hub's variables, for a test
        self.data = Path(data or os.environ.get("WORKSHOP_DATA") or ROOT / "Input_data")
        self.root = Path(tempfile.mkdtemp(prefix="wtb-hub-", dir="/tmp"))
        os.chmod(self.root, 0o755)
        self.env = Path(env) if env else self.root / "venv"
        self.class_dir, self.homes = self.root / "class", self.root / "homes"
        self.tag = secrets.token_hex(2)
        self.names = [f"wtb{self.tag}s{i:02d}" for i in range(students)]
        #: Instructors (WORKBOOK_ADMINS, the hub's admin_users): system users with a password
        #: of their own (PAM), no home, never a server of their own.
        self.admins = [f"wtb{self.tag}t{i:02d}" for i in range(instructors)]
        self.passwords = {}        # {name: password}: the roster add_students.sh writes
        self.port = _free_port()
        self.class_view_port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.process = None
        self.created_users = []
        self.log_path = self.root / "hub.log"

    # --- set-up -------------------------------------------------------------------------
    def environ(self):
        env = {"PATH": f"{self.env / 'bin'}:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:"
                       f"/sbin:/bin",
               "HOME": str(self.root), "LANG": "C.UTF-8",
               "WORKBOOK_ENV": str(self.env), "WORKBOOK_CLASS_DIR": str(self.class_dir),
               "WORKBOOK_HOMES": str(self.homes), "WORKBOOK_HANDOUT": self.handout,
               "WORKSHOP_DATA": str(self.class_dir / "data"),
               "WORKBOOK_HUB_URL": self.url,
               "WORKBOOK_HUB_API_URL": f"http://127.0.0.1:{_free_port()}",
               "WORKBOOK_PROXY_API_URL": f"http://127.0.0.1:{_free_port()}",
               "WORKBOOK_CLASS_VIEW_PORT": str(self.class_view_port),
               "WORKBOOK_ADMINS": " ".join(self.admins)}
        if "PIP_INDEX_URL" in os.environ:
            env["PIP_INDEX_URL"] = os.environ["PIP_INDEX_URL"]
        env.update(self.extra_env)
        return env

    def build_release(self, out, note=None):
        """The student release of this checkout (``note``: a line added to its README)."""
        return build_release(out, self.data, note)

    def install(self):
        release = self.release or self.build_release(self.root / "release-1")
        _run([str(HUB_DIR / "install.sh"), str(release), str(self.data)], 600, self.environ())
        self.homes.mkdir(mode=0o755)
        names = self.root / "students.txt"
        names.write_text("\n".join(self.names) + "\n", encoding="utf-8")
        # Users first recorded, then created: close() deletes whatever exists of them.
        self.created_users = list(self.names)
        _run([str(HUB_DIR / "add_students.sh"), str(names)], 120, self.environ())
        self.read_roster()
        self.created_users += self.admins
        for name in self.admins:
            password = secrets.token_urlsafe(12)
            _run(["useradd", "-M", "-s", "/usr/sbin/nologin", name], 60)
            subprocess.run(["chpasswd"], input=f"{name}:{password}\n", text=True, check=True,
                           timeout=60)
            self.passwords[name] = password

    roster = property(lambda self: self.class_dir / "roster.txt")

    def read_roster(self):
        """Each student's password, as the instructor reads them from the roster."""
        for line in self.roster.read_text(encoding="utf-8").splitlines():
            name, _, password = line.partition(" ")
            self.passwords[name] = password
        return self.passwords

    def publish(self, release):
        _run([str(HUB_DIR / "publish.sh"), str(release)], 120, self.environ())

    def start(self, timeout=120):
        state = self.class_dir / "state"
        log = open(self.log_path, "wb")
        self.process = subprocess.Popen(
            [str(self.env / "bin" / "jupyterhub"), "-f", str(self.class_dir /
                                                            "jupyterhub_config.py")],
            cwd=state, env=self.environ(), stdout=log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, start_new_session=True)
        log.close()
        import requests
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"the hub exited ({self.process.returncode}): "
                                   f"{self.log_tail()}")
            try:
                if requests.get(f"{self.url}/hub/api/", timeout=2).status_code == 200:
                    return
            except requests.RequestException:
                pass
            time.sleep(0.3)
        raise RuntimeError(f"the hub did not answer within {timeout} s: {self.log_tail()}")

    def log_tail(self, lines=3):
        try:
            text = self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return "(no hub log)"
        return " | ".join(text.strip().splitlines()[-lines:])

    def uids(self):
        found = {}
        for name in self.created_users:
            try:
                found[name] = pwd.getpwnam(name).pw_uid
            except KeyError:
                pass
        return found

    def home(self, name):
        return Path(pwd.getpwnam(name).pw_dir)

    # --- tear-down ----------------------------------------------------------------------
    def stop_hub(self, timeout=20):
        if self.process is None or self.process.poll() is not None:
            return
        try:
            os.killpg(self.process.pid, signal.SIGTERM)   # the hub stops its users' servers
            self.process.wait(timeout=timeout)
        except (subprocess.TimeoutExpired, ProcessLookupError):
            pass
        try:
            os.killpg(self.process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.process.wait(timeout=10)

    def kill_user_processes(self):
        import psutil
        uids = set(self.uids().values())
        for _ in range(3):
            victims = [p for p in psutil.process_iter(["uids"])
                       if p.info["uids"] and p.info["uids"].real in uids]
            if not victims:
                return
            for process in victims:
                try:
                    process.kill()
                except psutil.Error:
                    pass
            psutil.wait_procs(victims, timeout=5)

    def close(self):
        """Stop everything started, delete the users and the folder (errors: one line)."""
        problems = []
        for step in (self.stop_hub, self.kill_user_processes, self._delete_users):
            try:
                step()
            except Exception as error:                 # noqa: BLE001 (clean up the rest)
                problems.append(f"{step.__name__}: {error}")
        shutil.rmtree(self.root, ignore_errors=True)
        return problems

    def _delete_users(self):
        for name in list(self.uids()):
            subprocess.run(["userdel", "-r", "-f", name], capture_output=True, timeout=30)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class StudentError(Exception):
    """A step of a student's flow failed; the message is one line."""


class Student:
    """One student's browser, as far as the hub and JupyterLab's requests go."""

    def __init__(self, hub, name):
        import requests
        self.hub, self.name = hub, name
        self.http = requests.Session()
        self.base = f"{hub.url}/user/{name}"
        self.sessions = {}

    def _xsrf(self, path):
        for cookie in self.http.cookies:
            if cookie.name == "_xsrf" and path.startswith(cookie.path.rstrip("/")):
                return cookie.value
        return ""

    def _check(self, response, what):
        if response.status_code >= 400:
            raise StudentError(f"{self.name}: {what}: HTTP {response.status_code} "
                               f"{response.text[:120]!r}")
        return response

    def login(self, timeout=120, password=None):
        """The login form (their roster password unless given); returns with the server up."""
        if not self.submit_login(password, timeout):
            raise StudentError(f"{self.name}: the hub refused the login")
        self.start_server(timeout)

    def submit_login(self, password=None, timeout=120):
        """The login form alone: True when the hub let the student in."""
        url = f"{self.hub.url}/hub/login"
        self._check(self.http.get(url, timeout=timeout), "login page")
        password = self.hub.passwords[self.name] if password is None else password
        response = self.http.post(url, data={"username": self.name, "password": password,
                                             "_xsrf": self._xsrf("/hub/")},
                                  timeout=timeout, allow_redirects=False)
        if response.status_code == 403:
            return False
        self._check(response, "login")
        return response.is_redirect        # in: to the next page; refused: the form again

    def start_server(self, timeout=120):
        """The hub's spawn page and its progress stream, until the server is ready."""
        # The hub's spawn page starts the server and follows its progress, as a browser does.
        self.http.get(f"{self.hub.url}/hub/spawn/{self.name}", timeout=timeout,
                      allow_redirects=False)
        progress = self.http.get(f"{self.hub.url}/hub/api/users/{self.name}/server/progress",
                                 headers={"X-XSRFToken": self._xsrf("/hub/")}, stream=True,
                                 timeout=timeout)
        self._check(progress, "spawn progress")
        for line in progress.iter_lines(decode_unicode=True):
            if line and line.startswith("data:"):
                event = json.loads(line[5:])
                if event.get("failed"):
                    raise StudentError(f"{self.name}: spawn failed: {event.get('message')}")
                if event.get("ready"):
                    break
        else:
            raise StudentError(f"{self.name}: the spawn's progress ended without 'ready'")
        # The oauth hop into the student's own server (a browser follows the redirects).
        self._check(self.http.get(f"{self.base}/lab", timeout=timeout), "JupyterLab page")

    def stop_server(self, timeout=60):
        """The hub home page's "Stop My Server" (its REST call); returns when it has stopped."""
        response = self.http.delete(f"{self.hub.url}/hub/api/users/{self.name}/server",
                                    headers={"X-XSRFToken": self._xsrf("/hub/")},
                                    timeout=timeout)
        self._check(response, "stop server")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            model = self._check(self.http.get(
                f"{self.hub.url}/hub/api/users/{self.name}",
                headers={"X-XSRFToken": self._xsrf("/hub/")}, timeout=timeout), "user").json()
            if not model.get("servers"):
                return
            time.sleep(0.3)
        raise StudentError(f"{self.name}: the server did not stop within {timeout} s")

    def logout(self, timeout=60):
        """The hub's logout page, as the File > Log Out menu opens it."""
        self._check(self.http.get(f"{self.hub.url}/hub/logout", timeout=timeout), "logout")

    def pull(self, repo, timeout=120):
        """nbgitpuller's pull, as its page's event stream runs it."""
        url = (f"{self.base}/git-pull/api?repo={quote(f'file://{repo}', safe='')}"
               f"&branch=main&targetpath=workbook")
        response = self._check(self.http.get(url, stream=True, timeout=timeout), "git-pull")
        last, said = "", []
        for line in response.iter_lines(decode_unicode=True):
            if line and line.startswith("data:"):
                event = json.loads(line[5:])
                if event.get("phase") == "finished":
                    return
                if event.get("phase") == "error":
                    # What git printed before the error is what the student's page shows.
                    raise StudentError(f"{self.name}: git-pull: {event.get('message')} "
                                       f"(git said: {' | '.join(said[-3:])})")
                last = event.get("output", last)
                if last.strip():
                    said.append(last.strip())
        raise StudentError(f"{self.name}: git-pull ended without finishing: {last.strip()}")

    def api(self, method, path, timeout=60, **kwargs):
        headers = {"X-XSRFToken": self._xsrf(f"/user/{self.name}/")}
        response = self.http.request(method, f"{self.base}/api/{path}", headers=headers,
                                     timeout=timeout, **kwargs)
        return self._check(response, f"{method} api/{path}")

    def save_file(self, path, text):
        self.api("PUT", f"contents/{quote(path)}",
                 json={"type": "file", "format": "text", "content": text})

    def read_file(self, path):
        return self.api("GET", f"contents/{quote(path)}?content=1").json()["content"]

    def open_notebook(self, path, timeout=180):
        """A notebook tab: its session, its kernel, connected and answering."""
        reply = self.api("POST", "sessions", timeout=timeout,
                         json={"path": path, "name": Path(path).name, "type": "notebook",
                               "kernel": {"name": "python3"}}).json()
        kernel = Kernel(self, reply["kernel"]["id"], timeout)
        self.sessions[path] = (reply["id"], kernel)
        return kernel

    def close_notebook(self, path):
        """The tab closed with JupyterLab's kernelShutdown: the session and kernel go."""
        session_id, kernel = self.sessions.pop(path)
        kernel.close()
        self.api("DELETE", f"sessions/{session_id}")

    def cells(self, path):
        notebook = json.loads(json.dumps(self.api("GET", f"contents/{quote(path)}")
                                         .json()["content"]))
        return ["".join(cell["source"]) if isinstance(cell["source"], list)
                else cell["source"] for cell in notebook["cells"]
                if cell["cell_type"] == "code"]


class Kernel:
    """A kernel's websocket channels (jupyter_server's JSON protocol)."""

    def __init__(self, student, kernel_id, timeout):
        import websocket
        self.student, self.session = student, uuid.uuid4().hex
        url = (f"{student.base.replace('http', 'ws', 1)}/api/kernels/{kernel_id}/channels"
               f"?session_id={self.session}")
        cookies = "; ".join(f"{c.name}={c.value}" for c in student.http.cookies)
        deadline = time.monotonic() + timeout
        self.ws = websocket.create_connection(url, header=[f"Cookie: {cookies}"],
                                              timeout=timeout)
        while True:       # a kernel still starting does not answer the first kernel_info
            try:
                self.request("kernel_info_request", {}, "shell", min(10, timeout))
                return
            except TimeoutError:
                if time.monotonic() > deadline:
                    raise StudentError(f"{student.name}: the kernel did not answer within "
                                       f"{timeout} s") from None

    def _receive(self):
        """The next message; a binary frame (one with buffers, e.g. a widget's) unpacked."""
        data = self.ws.recv()
        if isinstance(data, bytes):       # jupyter_server: count, offsets, JSON, buffers
            count = int.from_bytes(data[:4], "big")
            offsets = [int.from_bytes(data[4 + 4 * i:8 + 4 * i], "big") for i in range(count)]
            data = data[offsets[0]:offsets[1] if count > 1 else None]
        return json.loads(data)

    def _send(self, msg_type, content, channel):
        msg_id = uuid.uuid4().hex
        self.ws.send(json.dumps({
            "header": {"msg_id": msg_id, "username": self.student.name,
                       "session": self.session, "msg_type": msg_type, "version": "5.3",
                       "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())},
            "parent_header": {}, "metadata": {}, "content": content, "channel": channel,
            "buffers": []}))
        return msg_id

    def request(self, msg_type, content, channel, timeout):
        msg_id = self._send(msg_type, content, channel)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.ws.settimeout(max(0.1, deadline - time.monotonic()))
            try:
                message = self._receive()
            except Exception as error:          # noqa: BLE001 (websocket's timeout classes)
                if "timed out" in str(error).lower():
                    break
                raise
            if message.get("parent_header", {}).get("msg_id") == msg_id and \
                    message["msg_type"].endswith("_reply"):
                return message
        raise TimeoutError(msg_type)

    def execute(self, code, timeout=300):
        """Run one cell; return (status, printed text, error name)."""
        msg_id = self._send("execute_request", {
            "code": code, "silent": False, "store_history": True, "user_expressions": {},
            "allow_stdin": False, "stop_on_error": True}, "shell")
        text, status, error, idle = [], None, "", False
        deadline = time.monotonic() + timeout
        while status is None or not idle:
            left = deadline - time.monotonic()
            if left <= 0:
                raise StudentError(f"{self.student.name}: a cell ran past {timeout} s: "
                                   f"{code.splitlines()[0][:60]!r}")
            self.ws.settimeout(left)
            message = self._receive()
            if message.get("parent_header", {}).get("msg_id") != msg_id:
                continue
            kind, content = message["msg_type"], message["content"]
            if kind == "stream":
                text.append(content["text"])
            elif kind == "display_data" and content.get("transient", {}).get("display_id"):
                continue    # a line updated in place (the check's running line): gone at the end
            elif kind in ("execute_result", "display_data"):
                text.append(content.get("data", {}).get("text/plain", ""))
            elif kind == "error":
                error = f"{content['ename']}: {content['evalue']}"
            elif kind == "status" and content["execution_state"] == "idle":
                idle = True
            elif kind == "execute_reply":
                status = content["status"]
        return status, "".join(text), error

    def close(self):
        try:
            self.ws.close()
        except Exception:                                # noqa: BLE001 (already closed)
            pass


def processes_memory(uids):
    """{uid: (PSS, RSS) bytes of its processes now}.

    PSS splits each shared page among the processes that map it (the fair share of a
    student); RSS counts it in full for each (what ``top`` shows; sums overcount).
    """
    import psutil
    totals = {uid: [0, 0] for uid in uids}
    for process in psutil.process_iter(["uids"]):
        try:
            uid = process.info["uids"].real
            if uid in totals:
                info = process.memory_full_info()
                totals[uid][0] += info.pss
                totals[uid][1] += info.rss
        except (psutil.Error, AttributeError, TypeError):
            pass
    return {uid: tuple(values) for uid, values in totals.items()}


def processes_pss(uids):
    """{uid: PSS bytes of its processes now}."""
    return {uid: pss for uid, (pss, _) in processes_memory(uids).items()}
