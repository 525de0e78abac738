"""JupyterLab's saves of exercises.py under load, on a real Jupyter server of this environment
with its installed configuration (issue 35, item 2): a reader never sees half a file, and
saves that overlap each leave one whole version.

The server is started as ``jupyter lab`` starts it, with no option about contents: what it
uses is what the README's install put into the environment
(``jupyterlab_settings/jupyter_server_config.json``).
"""

import os
import secrets
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
import requests

pytestmark = pytest.mark.slow

#: Two versions of the student's file: a long one and a short one, so that a save written
#: over another through two descriptors leaves the long one's tail after the short one.
LONG = "def muscle_torques(L, F_M):\n" + "    # a long comment line\n" * 40000 + \
    "    return L * F_M\n"
SHORT = "def muscle_torques(L, F_M):\n    return L * F_M\n"
#: Saves sent at once, as autosaves and Ctrl+S pile up on a loaded machine.
SAVES = 40


def _free_port():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture()
def server(tmp_path):
    """A Jupyter server of this environment serving ``tmp_path``: (base URL, token)."""
    token, port = secrets.token_hex(16), _free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "jupyter_server", "--no-browser", f"--port={port}",
         "--ServerApp.ip=127.0.0.1", f"--IdentityProvider.token={token}",
         f"--ServerApp.root_dir={tmp_path}", "--allow-root"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if requests.get(f"{url}/api/status", params={"token": token},
                                timeout=2).ok:
                    break
            except requests.ConnectionError:
                time.sleep(0.2)
        else:
            raise AssertionError("the Jupyter server did not answer within 60 s")
        yield url, token
    finally:
        process.terminate()
        process.wait(timeout=30)


def test_overlapping_saves_leave_one_whole_version_and_no_reader_sees_half(server, tmp_path):
    url, token = server
    target = tmp_path / "exercises.py"
    target.write_text(LONG)
    os.chmod(target, 0o640)
    session = requests.Session()
    session.headers["Authorization"] = f"token {token}"
    manager = session.get(f"{url}/api/contents/exercises.py", params={"content": 0},
                          timeout=30)
    assert manager.ok, manager.text

    torn, reads, stop = [], [0], threading.Event()

    def read_as_the_check_does():
        while not stop.is_set():
            try:
                text = target.read_text()
            except FileNotFoundError:                 # between two renames: never
                torn.append("<no file>")
                continue
            reads[0] += 1
            if text not in (LONG, SHORT):
                torn.append(f"{len(text)} characters")

    def save(index):
        body = {"type": "file", "format": "text", "content": SHORT if index % 2 else LONG}
        return session.put(f"{url}/api/contents/exercises.py", json=body, timeout=120)

    reader = threading.Thread(target=read_as_the_check_does)
    reader.start()
    try:
        with ThreadPoolExecutor(max_workers=8) as pool:
            answers = list(pool.map(save, range(SAVES)))
    finally:
        stop.set()
        reader.join()
    assert all(answer.ok for answer in answers), [a.text for a in answers if not a.ok][:1]
    assert reads[0] > 0
    assert not torn, f"{len(torn)} of {reads[0]} reads saw a partial file: {torn[:3]}"
    assert target.read_text() in (LONG, SHORT)
    assert (target.stat().st_mode & 0o777) == 0o640       # the file keeps its permissions
    assert not [p.name for p in tmp_path.iterdir() if p.name != "exercises.py"]
