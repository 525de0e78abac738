"""The one source of what the class's hubs share: the single-user server's arguments (kernel
culling and, per place, the kernel transport), JupyterLab's overrides and the warm-up service.

Read by ``hub/jupyterhub_config.py`` (one machine: ``install.sh`` copies this file beside it)
and by ``hub/kubernetes/generate.py``, which writes the same values into
``hub/kubernetes/config.yaml`` (``tests/test_kubernetes.py`` fails when that file is not what
the generator makes from here). JupyterLab's overrides live in ``hub/overrides.json``: copied
into the one machine's environment by ``install.sh`` and into the Kubernetes image by
``hub/Dockerfile``, never re-typed.
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: JupyterLab's settings overrides (``kernelShutdown``: a closed tab shuts its kernel; no news
#: fetched, no update check), the file both hubs install.
OVERRIDES_FILE = HERE / "overrides.json"

#: Seconds after which a server nobody used stops (the student logs in again to restart it).
SERVER_IDLE_TIMEOUT_S = 3600
#: Seconds after which a kernel nobody used is shut down.
KERNEL_IDLE_TIMEOUT_S = 1200

#: Kernels and servers nobody uses are stopped (jupyter_server's own culling).
CULL_ARGS = (
    # A kernel idle for 20 minutes is shut down, even with its tab open (a student who left);
    # JupyterLab's kernelShutdown (overrides.json) shuts a kernel when its tab closes.
    f"--MappingKernelManager.cull_idle_timeout={KERNEL_IDLE_TIMEOUT_S}",
    "--MappingKernelManager.cull_interval=60",
    "--MappingKernelManager.cull_connected=True",
    "--MappingKernelManager.cull_busy=False",
    f"--ServerApp.shutdown_no_activity_timeout={SERVER_IDLE_TIMEOUT_S}",
)

#: What a class's server does without (every server of a class starts on the same few cores;
#: py-spy over a cold class of 10 put each at a share of a server's CPU):
#: - the read-only extension manager: no student can install into the class's shared
#:   environment, and the default PyPI one builds an HTTP client and an SSL context at every
#:   start (9 %) and queries PyPI when its panel opens;
#: - no jupyter_lsp (5 %: it searches for language servers at start): JupyterLab's language
#:   server features are off by default (@jupyterlab/lsp-extension's "activate") and the class
#:   installs none;
#: - no notebook_shim server extension (2.5 %: it compares the classic notebook's settings
#:   with the server's), which carries over classic notebook configuration: the server reads
#:   none but the environment's (``disable_user_config``).
#: And nbgitpuller behind the workbook's guard: a pull link takes only the class's repository
#: into the class's folder (workshop_lib/teaching/pull_guard.py; the repository and the
#: folder are the server's $WORKBOOK_PULL_REPO and $WORKBOOK_PULL_TARGET).
SERVER_ARGS = (
    "--LabApp.extension_manager=readonly",
    "--ServerApp.jpserver_extensions=jupyter_lsp=False",
    "--ServerApp.jpserver_extensions=notebook_shim=False",
    "--ServerApp.jpserver_extensions=nbgitpuller=False",
    "--ServerApp.jpserver_extensions=workshop_lib.teaching.pull_guard=True",
)

#: One machine: kernels on unix sockets. At 45 students on one host TCP kernels raced for
#: ports ("Address already in use"); the sockets sit beside each kernel's connection file,
#: in a short runtime folder of the mode-700 home (jupyterhub_config.py).
ONE_MACHINE_ARGS = ("--KernelManager.transport=ipc", *SERVER_ARGS, *CULL_ARGS)

#: Kubernetes: one pod per student has no port race, and unix sockets on a network home
#: volume (NFS, SMB, FUSE) can fail: the default TCP on the pod's loopback.
POD_ARGS = (*SERVER_ARGS, *CULL_ARGS)


def lab_overrides() -> dict:
    """JupyterLab's overrides as both hubs install them."""
    return json.loads(OVERRIDES_FILE.read_text(encoding="utf-8"))


#: The hub's service that ``hub/warm_class.py`` starts the students' servers with.
WARM_SERVICE = "workbook-warm-up"
#: What it may do, and nothing more: list and read users, start their servers, and reach
#: those servers (nbgitpuller's pull, before class, as the student's own server runs it).
WARM_SCOPES = ["list:users", "read:users", "read:servers", "servers", "access:servers"]
#: Where its token is kept, in the hub's state folder (root's, mode 700).
WARM_TOKEN_NAME = "warm-up-token"


def warm_token(state_dir) -> str:
    """The warm-up service's API token: read from ``state_dir``, made (mode 600) when absent.

    The hub reads it at start (``jupyterhub_config.py``) and ``hub/warm_class.py`` reads the
    same file as root: it is never typed, printed or passed on a command line.
    """
    path = Path(state_dir) / WARM_TOKEN_NAME
    try:
        return path.read_text(encoding="utf-8").strip()
    except FileNotFoundError:
        pass
    token = secrets.token_hex(32)
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(descriptor, "w", encoding="utf-8") as handle:
        handle.write(token + "\n")
    return token


def warm_service(state_dir) -> tuple[dict, dict]:
    """(the service for ``c.JupyterHub.services``, its role for ``c.JupyterHub.load_roles``)."""
    service = {"name": WARM_SERVICE, "api_token": warm_token(state_dir)}
    role = {"name": WARM_SERVICE, "scopes": list(WARM_SCOPES), "services": [WARM_SERVICE]}
    return service, role
