"""Warm the class before the bell: every listed student's server started, their copy of the
workbook pulled and the class cache built, so that the bell's logins start nothing.

    hub/warm.sh [--students FILE] [--hub-url URL] [--parallel N] [--timeout S] [--no-pull]
                 [--no-kernel]

(``hub/warm.sh`` runs this with the class's shared python, as root, while the hub runs.) In
order: the class cache is rebuilt (``python -m workshop_lib class-cache``, by this python:
the kernels' own, so its keys are theirs); then, ``--parallel`` students at a time (the
spawns are CPU-bound: more at once only makes each slower), each student's server is started
through JupyterHub's REST API (``POST /hub/api/users/{name}/server``, as the hub's
``workbook-warm-up`` service, whose token ``jupyterhub_config.py`` keeps in the hub's state
folder and whose role can start and reach servers and nothing else), waited for until the hub
says it is ready, and nbgitpuller's pull of the release run on it, as the link does at a
login (with ``WORKBOOK_HANDOUT=copy`` the spawn itself copied the release), their copy
compiled to bytecode, as them, and the kernel of the notebook the class opens first
(:data:`FIRST_NOTEBOOK`) started with the workbook's modules imported (``--no-kernel``: not).
A student who then logs in lands on a running server with the workbook in place, and the
notebook's tab joins that kernel: the bell starts no server and no kernel.

Run it within 20 minutes of the bell for the kernels to be there (an idle kernel is shut
down after 20 minutes: the student's tab then starts a new one, as without the warm-up), and
within the hour for the servers (a server nobody uses stops after an hour;
``hub_settings.CULL_ARGS``). One line per student that could not be warmed; the exit status
is 1 when any could not, 2 when nothing could be tried (no hub, no token).
"""

from __future__ import annotations

import argparse
import json
import os
import pwd
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from urllib.parse import quote, urlsplit, urlunsplit

import hub_settings  # this folder's (a script's folder is on its path): the hub's own

CLASS_DIR = Path(os.environ.get("WORKBOOK_CLASS_DIR", "/srv/workbook"))
STATE_DIR = Path(os.environ.get("WORKBOOK_STATE_DIR", str(CLASS_DIR / "state")))
#: The student's copy in their home and the repository the link pulls (jupyterhub_config.py).
COPY = "workbook"
#: The notebook a class opens first (the first with a check), in the student's copy: the
#: warm-up starts its kernel, which JupyterLab then joins (a notebook's tab takes the session
#: that exists for its path), so the bell's first cell starts no kernel.
FIRST_NOTEBOOK = "notebooks/01_activation_dynamics.ipynb"
#: The modules that notebook's first cell imports (tests/test_hub_warm.py checks the list
#: against the cell), imported by the warm kernel silently: no name bound in the student's
#: namespace, no execution count, nothing in the history; only sys.modules holds them, as
#: the student's first cell would.
PRELOAD_MODULES = ("workshop_lib.teaching.plots", "workshop_lib.checks",
                   "workshop_lib.teaching.notebook")


class WarmError(Exception):
    """One student (or the whole warm-up) could not be warmed; the message is one line."""


def local_url(bind_url: str) -> str:
    """The hub's public URL as this machine reaches it (``http://:8000`` -> 127.0.0.1)."""
    parts = urlsplit(bind_url)
    host = parts.hostname or "127.0.0.1"
    if host in ("0.0.0.0", "::", ""):
        host = "127.0.0.1"
    netloc = f"{host}:{parts.port}" if parts.port else host
    return urlunsplit((parts.scheme or "http", netloc, "", "", ""))


def read_students(path: Path) -> list[str]:
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as error:
        raise WarmError(f"{path}: cannot read the list of students ({error.strerror})"
                        ) from None
    return [line.strip() for line in lines if line.strip() and not line.startswith("#")]


class Hub:
    """The hub's REST API and the students' servers, as the warm-up service."""

    def __init__(self, url, token, timeout):
        import requests
        self.url, self.timeout = url.rstrip("/"), timeout
        self.http = requests.Session()
        self.http.headers["Authorization"] = f"token {token}"

    def api(self, method, path, **kwargs):
        return self.http.request(method, f"{self.url}/hub/api/{path}", timeout=60, **kwargs)

    def check(self):
        import requests
        try:
            response = self.api("GET", "user")
        except requests.RequestException as error:
            raise WarmError(f"{self.url}: the hub does not answer ({type(error).__name__}); "
                            f"start it first, or give --hub-url") from None
        if response.status_code != 200:
            raise WarmError(f"{self.url}: the hub refused the warm-up service's token (HTTP "
                            f"{response.status_code}); restart the hub after installing "
                            f"this version of hub/jupyterhub_config.py")

    def start(self, name):
        """Start ``name``'s server and wait until the hub says it is ready; seconds taken."""
        started = time.monotonic()
        response = self.api("POST", f"users/{quote(name)}/server")
        if response.status_code == 404:
            raise WarmError(f"{name}: not a user of the hub (in students.txt, but the hub "
                            f"started before it was added: restart the hub)")
        if response.status_code not in (201, 202, 400):   # 400: already running or pending
            raise WarmError(f"{name}: the hub did not start the server (HTTP "
                            f"{response.status_code} {response.text[:100]!r})")
        deadline = started + self.timeout
        while time.monotonic() < deadline:
            model = self.api("GET", f"users/{quote(name)}").json()
            server = (model.get("servers") or {}).get("", {})
            if server.get("ready"):
                return time.monotonic() - started
            if not server and model.get("pending") is None:
                raise WarmError(f"{name}: the server stopped while starting (see the hub's "
                                f"log)")
            time.sleep(0.5)
        raise WarmError(f"{name}: the server was not ready within {self.timeout:g} s")

    def pull(self, name, repo):
        """nbgitpuller's pull into ``~/workbook`` on ``name``'s running server."""
        url = (f"{self.url}/user/{quote(name)}/git-pull/api?repo={quote(repo, safe='')}"
               f"&branch=main&targetpath={COPY}")
        response = self.http.get(url, stream=True, timeout=self.timeout)
        if response.status_code != 200:
            raise WarmError(f"{name}: the pull was refused (HTTP {response.status_code})")
        last = ""
        for line in response.iter_lines(decode_unicode=True):
            if line and line.startswith("data:"):
                event = json.loads(line[5:])
                if event.get("phase") == "finished":
                    return
                if event.get("phase") == "error":
                    raise WarmError(f"{name}: the pull failed: "
                                    f"{str(event.get('message')).strip()[:150]}")
                last = event.get("output", last)
        raise WarmError(f"{name}: the pull ended without finishing: {last.strip()[:150]}")


class WarmKernel:
    """The kernel of :data:`FIRST_NOTEBOOK` on a student's running server, started through
    the server's REST API and its channels (jupyter_server's JSON websocket protocol)."""

    def __init__(self, hub, name):
        self.hub, self.base = hub, f"{hub.url}/user/{quote(name)}"
        self.name = name

    def start(self):
        path = f"{COPY}/{FIRST_NOTEBOOK}"
        response = self.hub.http.post(f"{self.base}/api/sessions", timeout=self.hub.timeout,
                                      json={"path": path, "name": Path(path).name,
                                            "type": "notebook", "kernel": {"name": "python3"}})
        if response.status_code not in (200, 201):
            raise WarmError(f"{self.name}: the server did not start the kernel of {path} "
                            f"(HTTP {response.status_code})")
        self.preload(response.json()["kernel"]["id"])

    def preload(self, kernel_id):
        import uuid

        import websocket
        url = f"{self.base.replace('http', 'ws', 1)}/api/kernels/{kernel_id}/channels"
        socket = websocket.create_connection(
            url, header=[f"Authorization: {self.hub.http.headers['Authorization']}"],
            timeout=self.hub.timeout)
        try:
            msg_id = uuid.uuid4().hex
            code = "; ".join(f"__import__({module!r})" for module in PRELOAD_MODULES)
            socket.send(json.dumps({
                "header": {"msg_id": msg_id, "username": "workbook-warm-up",
                           "session": uuid.uuid4().hex, "msg_type": "execute_request",
                           "version": "5.3"},
                "parent_header": {}, "metadata": {}, "channel": "shell", "buffers": [],
                "content": {"code": code, "silent": True, "store_history": False,
                            "user_expressions": {}, "allow_stdin": False,
                            "stop_on_error": True}}))
            while True:                  # the kernel answers once it has started
                data = socket.recv()
                if isinstance(data, bytes):
                    continue             # a binary frame (buffers): never the reply
                message = json.loads(data)
                if message.get("parent_header", {}).get("msg_id") == msg_id and \
                        message.get("msg_type") == "execute_reply":
                    break
        finally:
            socket.close()
        content = message.get("content", {})
        if content.get("status") != "ok":
            raise WarmError(f"{self.name}: the warm kernel could not import the workbook: "
                            f"{content.get('ename')}: {str(content.get('evalue'))[:100]}")


def precompile(name):
    """The student's copy of the package compiled to bytecode, as the student (isolated
    python: nothing of theirs is imported): their first kernel then compiles nothing."""
    account = pwd.getpwnam(name)
    package = Path(account.pw_dir) / COPY / "workshop_lib"
    completed = subprocess.run([sys.executable, "-I", "-m", "compileall", "-q", str(package)],
                               user=account.pw_uid, group=account.pw_gid, extra_groups=[],
                               umask=0o077, cwd="/", env={"PATH": "/usr/bin:/bin"},
                               capture_output=True, text=True, timeout=300,
                               stdin=subprocess.DEVNULL)
    if completed.returncode != 0:
        lines = (completed.stdout + completed.stderr).strip().splitlines() or ["no output"]
        raise WarmError(f"{name}: compiling {package} failed: {lines[-1][:150]}")


def build_class_cache(data):
    """``python -m workshop_lib class-cache`` by this python (the kernels'), from ``/`` so
    that the installed release is imported, never a checkout in the current folder."""
    env = {key: value for key, value in os.environ.items()
           if key not in ("PYTHONPATH", "WORKSHOP_CACHE")}
    completed = subprocess.run([sys.executable, "-m", "workshop_lib", "class-cache",
                                "--data", str(data)], cwd="/", env=env, capture_output=True,
                               text=True, timeout=600, stdin=subprocess.DEVNULL)
    if completed.returncode != 0:
        lines = (completed.stderr or completed.stdout).strip().splitlines() or ["no output"]
        raise WarmError(f"class cache: {lines[-1]}")
    return completed.stdout.strip().splitlines()[0]


def warm(args) -> dict:
    """Warm every student; {"ready_s": {name: s}, "errors": [lines], "seconds": total}."""
    token_file = STATE_DIR / hub_settings.WARM_TOKEN_NAME
    try:
        token = token_file.read_text(encoding="utf-8").strip()
    except OSError as error:
        raise WarmError(f"{token_file}: the warm-up service's token is not readable "
                        f"({error.strerror}); run as root, after the hub's first start"
                        ) from None
    names = read_students(Path(args.students))
    hub = Hub(args.hub_url, token, args.timeout)
    hub.check()
    began = time.monotonic()
    if not args.no_class_cache:
        print(build_class_cache(args.data), flush=True)
    repo = None if args.no_pull or args.handout == "copy" else f"file://{args.repo}"

    def one(name):
        seconds = hub.start(name)
        if repo:
            hub.pull(name, repo)
        if os.geteuid() == 0:
            precompile(name)
        if not args.no_kernel:
            WarmKernel(hub, name).start()
        return seconds

    ready, errors = {}, []
    with ThreadPoolExecutor(max_workers=max(1, args.parallel)) as pool:
        for name, future in [(name, pool.submit(one, name)) for name in names]:
            try:
                ready[name] = future.result()
            except WarmError as error:
                errors.append(str(error))
            except Exception as error:               # noqa: BLE001 (one line per student)
                errors.append(f"{name}: {type(error).__name__}: {str(error)[:150]}")
    return {"ready_s": ready, "errors": errors, "seconds": time.monotonic() - began}


def parser():
    cpus = os.cpu_count() or 2
    # The docstring's first paragraph (its first sentence spans two lines).
    parser = argparse.ArgumentParser(prog="hub/warm.sh",
                                     description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--students", default=os.environ.get(
        "WORKBOOK_STUDENTS_FILE", str(CLASS_DIR / "students.txt")), metavar="FILE",
        help="one user name a line (default: the hub's students.txt)")
    parser.add_argument("--hub-url", default=local_url(os.environ.get(
        "WORKBOOK_HUB_URL", "http://:8000")), metavar="URL",
        help="the hub (default: from WORKBOOK_HUB_URL, else http://127.0.0.1:8000)")
    parser.add_argument("--parallel", type=int, default=2 * cpus, metavar="N",
                        help=f"servers started at once (default: twice the cores, {2 * cpus})")
    parser.add_argument("--timeout", type=float, default=300.0, metavar="S",
                        help="seconds for one server to become ready (default: 300)")
    parser.add_argument("--handout", default=os.environ.get("WORKBOOK_HANDOUT", "git"),
                        choices=("git", "copy"), help="as the hub's WORKBOOK_HANDOUT")
    parser.add_argument("--repo", default=os.environ.get(
        "WORKBOOK_REPO", str(CLASS_DIR / "workbook.git")), help="the release's repository")
    parser.add_argument("--data", default=os.environ.get(
        "WORKSHOP_DATA", str(CLASS_DIR / "data")), help="the class's data folder")
    parser.add_argument("--no-pull", action="store_true",
                        help="start the servers only (no nbgitpuller pull)")
    parser.add_argument("--no-kernel", action="store_true",
                        help=f"do not start the kernel of {FIRST_NOTEBOOK} (it is shut down "
                             f"after {hub_settings.KERNEL_IDLE_TIMEOUT_S // 60} idle minutes)")
    parser.add_argument("--no-class-cache", action="store_true",
                        help="do not rebuild the class cache first")
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    return parser


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        result = warm(args)
    except WarmError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    for line in result["errors"]:
        print(f"error: {line}", file=sys.stderr)
    times = sorted(result["ready_s"].values())
    slowest = f", slowest server {times[-1]:.1f} s" if times else ""
    print(f"warm: {len(times)} of {len(times) + len(result['errors'])} students ready in "
          f"{result['seconds']:.1f} s{slowest}"
          f"{'' if args.no_pull or args.handout == 'copy' else ', workbook pulled'}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    return 1 if result["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
