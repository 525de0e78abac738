"""Helpers of the hub's security tests (tests/test_hub_security.py, tests/test_hub_origin.py):
a student's own command as their uid, their processes, their login in Chromium."""

import pwd
import subprocess

from hub_support import SYSTEM_PYTHON


def login_in_chromium(browser, hub, name, start):
    """A new browser profile logged in as ``name`` at ``start`` (the hub's address), on their
    JupyterLab; returns its page."""
    page = browser.new_context(viewport={"width": 1200, "height": 800}).new_page()
    page.goto(f"{start}/hub/login")
    page.fill("#username_input", name)
    page.fill("#password_input", hub.passwords[name])
    page.click("#login_submit")
    page.wait_for_selector(".jp-LabShell", timeout=120_000)
    return page


def run_as(name, code, timeout=60):
    """``python3 -c code`` as the student ``name`` (their uid and group only), in their home."""
    account = pwd.getpwnam(name)
    return subprocess.run([SYSTEM_PYTHON, "-c", code], user=account.pw_uid,
                          group=account.pw_gid, extra_groups=[], cwd=account.pw_dir,
                          capture_output=True, text=True, timeout=timeout)


def processes_of(uid):
    """The pids of every process of ``uid`` now (its real uid)."""
    import psutil
    found = []
    for process in psutil.process_iter(["uids"]):
        try:
            if process.info["uids"] and process.info["uids"].real == uid:
                found.append(process.pid)
        except psutil.Error:
            pass
    return found
