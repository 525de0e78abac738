"""JupyterHub for one class on one machine (README, "Teaching a class on JupyterHub").

One system user per student (created by ``hub/add_students.sh``: ``useradd -K UMASK=077``, so
no student can read another's home), each logging in with their own password (JupyterHub's
PAM authenticator over those users; the passwords are random, in the roster file only root
reads), one shared environment holding the student release only (``hub/install.sh``:
``/opt/workbook-venv``, outside every home, since other uids cannot run a python under a
mode-700 home), one read-only copy of the data.

What a student controls is their own home and the processes of their uid; nothing of it may
reach the hub, a classmate or the machine. So: the server ignores every configuration file
and package in the home (``disable_user_config``, no user site-packages), each server and
everything it starts runs in a cgroup of its own with a memory, CPU and process limit, and
every process of the student ends when the server stops (``hub/workbook_spawner.py``); logout
stops the server. All servers share the hub's origin unless ``WORKBOOK_SUBDOMAIN_HOST`` gives
each student a subdomain of their own (README: what the shared origin still risks).

Each student's copy of the workbook is ``~/workbook``: cloned and later updated by nbgitpuller
from a bare git clone of the release (``WORKBOOK_HANDOUT=git``, the default: the hub's default
URL is that link, and nbgitpuller's merge keeps the student's edits), or copied from the
release at their first spawn (``WORKBOOK_HANDOUT=copy``: no updates). The kernel imports that
copy (``PYTHONPATH``), so ``check()`` reads the student's own ``workshop_lib/exercises.py``.

Every setting comes from an environment variable with a default for a real class; the load
benchmark and the slow tests use the same file with temporary folders and ports.
"""

import importlib.util
import os
import pwd
import subprocess
import sys
from pathlib import Path
from urllib.parse import quote

c = get_config()  # noqa: F821 (JupyterHub's config loader defines get_config)
# The modules beside this file (hub/install.sh copies them there): the authenticator's
# sessions, the spawner and the grader's cgroup code, the class view's settings.
sys.path.insert(0, str(Path(__file__).resolve().parent))

#: The class's folder: data, release, bare repository, password, hub state.
CLASS_DIR = Path(os.environ.get("WORKBOOK_CLASS_DIR", "/srv/workbook"))
DATA = os.environ.get("WORKSHOP_DATA", str(CLASS_DIR / "data"))
RELEASE = Path(os.environ.get("WORKBOOK_RELEASE", str(CLASS_DIR / "release")))
REPO = Path(os.environ.get("WORKBOOK_REPO", str(CLASS_DIR / "workbook.git")))
HANDOUT = os.environ.get("WORKBOOK_HANDOUT", "git")
STUDENTS_FILE = Path(os.environ.get("WORKBOOK_STUDENTS_FILE", str(CLASS_DIR / "students.txt")))
#: The student's copy inside their home (collect --copy reads the same folder).
COPY = "workbook"
FIRST_NOTEBOOK = f"{COPY}/notebooks/00_introduction.ipynb"
#: The shared environment: the python running the hub.
ENV_BIN = Path(sys.prefix) / "bin"


def _fail(message):
    """Stop the hub with one line (JupyterHub prints a config file's SystemExit as it is)."""
    print(f"error: hub/jupyterhub_config.py: {message}", file=sys.stderr)
    raise SystemExit(2)


if HANDOUT not in ("copy", "git"):
    _fail(f"WORKBOOK_HANDOUT must be 'copy' or 'git', got {HANDOUT!r}")
if not STUDENTS_FILE.is_file():
    _fail(f"{STUDENTS_FILE}: the list of students is missing (one user name a line, as "
          f"hub/add_students.sh creates them; or set WORKBOOK_STUDENTS_FILE)")
if not Path(DATA).is_dir():
    _fail(f"{DATA}: the data folder is missing (set WORKSHOP_DATA)")
if HANDOUT == "copy" and not (RELEASE / "workshop_lib").is_dir():
    _fail(f"{RELEASE}: not a student release (python -m workshop_lib release --out ...)")
if HANDOUT == "git" and not (REPO / "HEAD").is_file():
    _fail(f"{REPO}: not a bare git repository of the release (hub/install.sh makes one)")

# --- where the hub listens, and its state -------------------------------------------------
# Only this machine by default: students reach it through an HTTPS proxy in front (README), or
# WORKBOOK_HUB_URL=https://... with WORKBOOK_SSL_CERT and WORKBOOK_SSL_KEY.
c.JupyterHub.bind_url = os.environ.get("WORKBOOK_HUB_URL", "http://127.0.0.1:8000")
if os.environ.get("WORKBOOK_SSL_CERT"):
    c.JupyterHub.ssl_cert = os.environ["WORKBOOK_SSL_CERT"]
    c.JupyterHub.ssl_key = os.environ.get("WORKBOOK_SSL_KEY", "")
# One origin per student (https://NAME.hub.example.edu, a wildcard DNS name and certificate):
# a page one student's server serves cannot script a classmate's JupyterLab.
if os.environ.get("WORKBOOK_SUBDOMAIN_HOST"):
    c.JupyterHub.subdomain_host = os.environ["WORKBOOK_SUBDOMAIN_HOST"]
c.JupyterHub.hub_bind_url = os.environ.get("WORKBOOK_HUB_API_URL", "http://127.0.0.1:8081")
c.ConfigurableHTTPProxy.api_url = os.environ.get("WORKBOOK_PROXY_API_URL",
                                                 "http://127.0.0.1:8001")
STATE_DIR = Path(os.environ.get("WORKBOOK_STATE_DIR", str(CLASS_DIR / "state")))
c.JupyterHub.db_url = f"sqlite:///{STATE_DIR / 'jupyterhub.sqlite'}"
c.JupyterHub.cookie_secret_file = str(STATE_DIR / "jupyterhub_cookie_secret")
c.ConfigurableHTTPProxy.pid_file = str(STATE_DIR / "jupyterhub-proxy.pid")
# The start of a class is CPU-bound (about 2.6 s more per student on 2 cores): no spawn may
# time out while 30-60 students log in at once.
c.Spawner.start_timeout = 300
c.Spawner.http_timeout = 300
c.JupyterHub.concurrent_spawn_limit = 0
c.JupyterHub.active_server_limit = 0

# --- each student's own password, the listed students ---------------------------------
# PAM checks the system password hub/add_students.sh set (its roster: root's only); the
# instructors are system users of their own, with their own passwords (WORKBOOK_ADMINS).
# Sessions end at logout: every copy of the login cookie and every token of the student is
# void afterwards, and each login gets a new session id (hub/sessions.py, beside this file).
from sessions import ClassPAMAuthenticator  # noqa: E402 (beside this file)

c.JupyterHub.authenticator_class = ClassPAMAuthenticator
c.PAMAuthenticator.check_account = True
ADMINS = set(os.environ.get("WORKBOOK_ADMINS", "").split()) - {""}
c.Authenticator.allowed_users = {
    line.strip() for line in STUDENTS_FILE.read_text(encoding="utf-8").splitlines()
    if line.strip() and not line.startswith("#")} | ADMINS
# Instructors see the class (the admin page's list, each server's state, start and stop it,
# the live class view) but reach no student's server and mint no student's token: JupyterHub's
# admins have access:servers and tokens, so an admin could read any student's files.
# WORKBOOK_INSTRUCTOR_ACCESS=servers makes them admins after all (README: what that opens).
INSTRUCTOR_SCOPES = ["admin-ui", "list:users", "read:users", "read:servers", "servers",
                     "read:groups", "list:groups"]
if os.environ.get("WORKBOOK_INSTRUCTOR_ACCESS", "") == "servers":
    c.Authenticator.admin_users = ADMINS
else:
    c.Authenticator.admin_users = set()
    c.JupyterHub.load_roles.append({"name": "instructor", "scopes": INSTRUCTOR_SCOPES,
                                    "users": sorted(ADMINS)})


def _landing(handler):
    """After login: an instructor on the class view (they have no server of their own), a
    student where JupyterHub sends them (their server, started if needed)."""
    user = handler.current_user
    return "/services/class-view/" if user is not None and user.name in ADMINS else ""


c.JupyterHub.default_url = _landing
c.Authenticator.blocked_users = {"root"}
# Logging out stops the server (and so every process of the student, below); its token goes.
c.JupyterHub.shutdown_on_logout = True

# --- one system user per student, the shared environment --------------------------------
# The spawner and the grader's cgroup code sit beside this file (hub/install.sh copies them).
c.JupyterHub.spawner_class = "workbook_spawner.WorkbookSpawner"
c.Spawner.cmd = [str(ENV_BIN / "jupyterhub-singleuser")]
# The server reads no configuration from the student's home (~/.jupyter: extra static paths,
# server extensions, a different kernel manager): it is the hub's, not the student's.
c.Spawner.disable_user_config = True
# Limits per student: the server and all its kernels together (one cgroup, workbook_spawner).
c.Spawner.mem_limit = os.environ.get("WORKBOOK_MEM_LIMIT", "2G")
c.Spawner.cpu_limit = float(os.environ.get("WORKBOOK_CPU_LIMIT", "1"))
c.WorkbookSpawner.pids_limit = int(os.environ.get("WORKBOOK_PIDS_LIMIT", "512"))
# Servers start a few at a time when a class logs in at once (workbook_spawner's queue).
if os.environ.get("WORKBOOK_START_CONCURRENCY"):
    c.WorkbookSpawner.start_concurrency = int(os.environ["WORKBOOK_START_CONCURRENCY"])
c.Spawner.notebook_dir = "~"
if HANDOUT == "copy":
    c.Spawner.default_url = f"/lab/tree/{FIRST_NOTEBOOK}"
else:
    c.Spawner.default_url = (f"/git-pull?repo={quote(f'file://{REPO}', safe='')}"
                             f"&branch=main&targetpath={COPY}"
                             f"&urlpath={quote(f'lab/tree/{FIRST_NOTEBOOK}')}")
# The server's arguments (kernels on unix sockets, culling) and the warm-up service
# (hub/warm_class.py) come from hub/hub_settings.py, the one source Kubernetes shares.
_spec = importlib.util.spec_from_file_location(   # beside this file: install.sh copies both
    "hub_settings", Path(__file__).resolve().with_name("hub_settings.py"))
hub_settings = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hub_settings)

c.Spawner.args = list(hub_settings.ONE_MACHINE_ARGS)
_warm_service, _warm_role = hub_settings.warm_service(STATE_DIR)
c.JupyterHub.services.append(_warm_service)
c.JupyterHub.load_roles.append(_warm_role)


def _home(spawner):
    return pwd.getpwnam(spawner.user.name).pw_dir


c.Spawner.environment = {
    "PATH": f"{ENV_BIN}:/usr/local/bin:/usr/bin:/bin",
    # No package from ~/.local reaches the server or a kernel (a student's own jupyter_server
    # or extension would run in the server that serves their pages).
    "PYTHONNOUSERSITE": "1",
    "WORKSHOP_DATA": DATA,
    # git refuses a repository owned by another user unless it is a safe.directory.
    "GIT_CONFIG_GLOBAL": str(CLASS_DIR / "gitconfig"),
    "MPLBACKEND": "module://matplotlib_inline.backend_inline",
    # One BLAS thread per kernel, as the command line runs (workshop_lib/__main__.py): the
    # model's matrix products are small, and a second OpenBLAS thread in each of 40 kernels
    # only spins on the cores the class shares (each server has one CPU: workbook_spawner).
    "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
    # The kernel imports the student's copy (its notebooks and library pulled together).
    "PYTHONPATH": lambda spawner: f"{_home(spawner)}/{COPY}",
    # A kernel's unix sockets are named after its connection file (one prefix per kernel, so
    # two kernels starting together cannot pick the same name) and a socket's path must stay
    # under 108 bytes: the runtime folder is a short one in the mode-700 home.
    "JUPYTER_RUNTIME_DIR": lambda spawner: f"{_home(spawner)}/.kernels",
}
if HANDOUT != "copy":
    # What a pull link may take: the class's repository into the copy, nothing else
    # (workshop_lib/teaching/pull_guard.py; without them every pull is refused).
    c.Spawner.environment.update({"WORKBOOK_PULL_REPO": f"file://{REPO}",
                                  "WORKBOOK_PULL_TARGET": COPY})


def pre_spawn_hook(spawner):
    """No server for an instructor (they have no home, and the class's link would pull into
    none); with WORKBOOK_HANDOUT=copy: copy the release into the student's home at first
    spawn."""
    if spawner.user.name in ADMINS:
        from tornado import web

        raise web.HTTPError(403, "instructors have no workbook server: the class is at "
                                 "/hub/admin and /services/class-view/")
    account = pwd.getpwnam(spawner.user.name)
    copy = Path(account.pw_dir) / COPY
    if HANDOUT != "copy" or os.path.lexists(copy):
        return
    # As the student (never root writing into their home): cp makes the copy theirs and
    # refuses to write through a link they planted.
    subprocess.run(["cp", "-R", "--no-dereference", "--no-preserve=ownership",
                    str(RELEASE), str(copy)],
                   user=account.pw_uid, group=account.pw_gid, extra_groups=[], umask=0o077,
                   cwd="/", check=True, timeout=120)


c.Spawner.pre_spawn_hook = pre_spawn_hook

# --- the instructor's live view of the class (hub/class_view.py) -------------------------
# Each check() in a student's kernel posts its outcome with the student's own server token;
# only the admin_users may open /services/class-view/ (README, "The class, live").
from class_view_config import configure_class_view  # noqa: E402 (beside this file)

configure_class_view(c, ADMINS, STATE_DIR / "class_view",
                     roster=STUDENTS_FILE)
