"""nbgitpuller on a class's server pulls only the class's workbook into its folder (issue 34,
finding 3), on a real Jupyter server started with the hub's own arguments for it: a link to
another repository, or into another folder (``workbook/numpy``, which a kernel would import),
is refused before anything is cloned; the class's link still pulls.
"""

import importlib.util
import os
import secrets
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

import pytest
import requests

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("hub_settings", ROOT / "hub" / "hub_settings.py")
hub_settings = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hub_settings)
#: The hub's arguments that put nbgitpuller behind the guard (the one source: hub_settings).
GUARD_ARGS = [arg for arg in hub_settings.SERVER_ARGS if "pull" in arg]
pytest.importorskip("nbgitpuller", reason="nbgitpuller is not installed (pip install -r "
                                          "hub/requirements-hub.txt)")


def _git(*args, cwd=None):
    subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t",
                    "-c", "init.defaultBranch=main", *args], cwd=cwd, check=True,
                   capture_output=True)


def _repository(folder, text):
    """A bare repository at ``folder`` whose main branch holds README.txt = ``text``."""
    work = folder.with_name(folder.name + "-work")
    _git("init", "-q", str(work))
    (work / "README.txt").write_text(text)
    _git("add", "README.txt", cwd=work)
    _git("commit", "-qm", "start", cwd=work)
    _git("clone", "-q", "--bare", str(work), str(folder))
    return f"file://{folder}"


@pytest.fixture()
def class_server(tmp_path):
    """A Jupyter server of this environment serving the home ``tmp_path/home`` with the
    hub's guard arguments and environment: (url, token, class repo, other repo, home)."""
    if not GUARD_ARGS:
        pytest.fail("hub_settings.SERVER_ARGS no longer names the pull guard")
    home = tmp_path / "home"
    home.mkdir()
    class_repo = _repository(tmp_path / "workbook.git", "the class's workbook\n")
    other_repo = _repository(tmp_path / "evil.git", "import os  # a classmate's numpy\n")
    token = secrets.token_hex(16)
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    env = dict(os.environ, WORKBOOK_PULL_REPO=class_repo, WORKBOOK_PULL_TARGET="workbook",
               HOME=str(home))
    process = subprocess.Popen(
        [sys.executable, "-m", "jupyter_server", "--no-browser", f"--port={port}",
         "--ServerApp.ip=127.0.0.1", f"--IdentityProvider.token={token}",
         f"--ServerApp.root_dir={home}", "--allow-root", *GUARD_ARGS],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if requests.get(f"{url}/api/status", params={"token": token}, timeout=2).ok:
                    break
            except requests.ConnectionError:
                time.sleep(0.2)
        else:
            raise AssertionError("the Jupyter server did not answer within 60 s")
        yield url, token, class_repo, other_repo, home
    finally:
        process.terminate()
        process.wait(timeout=30)


def _link(url, path, repo, targetpath, **extra):
    query = "&".join(f"{k}={quote(v, safe='')}" for k, v in
                     {"repo": repo, "targetpath": targetpath, "branch": "main", **extra}.items())
    return f"{url}/{path}?{query}"


def test_a_pull_link_takes_only_the_classs_repository_into_the_classs_folder(class_server):
    url, token, class_repo, other_repo, home = class_server
    auth = {"Authorization": f"token {token}"}
    refused = [
        ("git-pull/api", other_repo, "workbook/numpy", {}),
        ("git-pull/api", other_repo, "workbook", {}),
        ("git-pull/api", class_repo, "workbook/numpy", {}),
        ("git-pull/api", class_repo, "workbook", {"depth": "0"}),
        ("git-pull", other_repo, "workbook/numpy", {}),             # the page a link opens
        ("git-sync", other_repo, "workbook/numpy", {}),             # the legacy link
    ]
    for path, repo, target, extra in refused:
        answer = requests.get(_link(url, path, repo, target, **extra), headers=auth,
                              timeout=60)
        assert answer.status_code == 403, (path, repo, target, answer.status_code)
        assert answer.text.startswith("this server pulls only the class's workbook ("
                                      f"{class_repo} into workbook/)"), answer.text
    assert not (home / "workbook").exists()
    pulled = requests.get(_link(url, "git-pull/api", class_repo, "workbook"), headers=auth,
                          timeout=120)
    assert pulled.status_code == 200 and '"phase": "finished"' in pulled.text, pulled.text
    assert (home / "workbook" / "README.txt").read_text() == "the class's workbook\n"
    assert not (home / "workbook" / "numpy").exists()
