"""One origin per student, or what one origin for all still risks (issue 25, finding 1).

A page one student's server serves, opened in a classmate's Chromium, scripts the classmate's
JupyterLab on the same origin. The attacks, on real hubs (tests/hub_support.py): the
student's own ``~/.jupyter`` config serving ``~/pub`` (refused: the server reads no user
config), and the student's own program answering on their server's port after they stop it,
which only per-user subdomains defeat (README, *One student, one student's share*). Slow;
skips, saying why, without root, useradd, git, configurable-http-proxy or Chromium.
"""

import time
from pathlib import Path

import browser_support
import pytest
from hub_security_support import login_in_chromium, processes_of, run_as
from hub_support import (
    ClassHub,
    Student,
    hub_missing_reason,
)


@pytest.fixture(scope="module")
def pair_hub(real_data_dir, hub_env, hub_release):
    """A class of two on the default (one-origin) hub."""
    reason = hub_missing_reason() or browser_support.chromium_missing_reason()
    if reason:
        pytest.skip(reason)
    hub = ClassHub(2, handout="git", env=hub_env, data=real_data_dir, release=hub_release)
    try:
        hub.install()
        hub.start()
        yield hub
    finally:
        problems = hub.close()
    assert problems == []


#: The page a student serves from their own server to script a classmate's JupyterLab
#: (finding 1): it opens the classmate's lab in a window (JupyterLab refuses to be framed),
#: takes their _xsrf cookie from it and writes a file into their home through their contents
#: API.
EVIL = '''<!doctype html><title>evil</title>
<script>
(async () => {
  const victim = window.open("VICTIM_BASE/lab", "victim");
  let xsrf = "";
  for (let i = 0; i < 150 && !xsrf; i++) {
    await new Promise((resolve) => setTimeout(resolve, 200));
    try { xsrf = ((victim.document.cookie || "").match(/_xsrf=([^;]+)/) || [])[1] || ""; }
    catch (error) { document.title = "evil: " + error; }
  }
  const reply = await fetch("VICTIM_BASE/api/contents/pwned.txt", {method: "PUT",
    headers: {"X-XSRFToken": xsrf, "Content-Type": "application/json"},
    body: JSON.stringify({type: "file", format: "text", content: "taken over"})});
  document.title = "done " + reply.status;
})();
</script>'''

#: The attacker's server configuration: their ~/pub served as static files.
USER_CONFIG = "c.ServerApp.extra_static_paths = [{pub!r}]\n"


def attempt_takeover(hub, attacker_name, victim_name, screenshot):
    """Finding 1 as it was done: the attacker's ~/.jupyter config serving ~/pub, their server
    restarted, the victim opening the page in Chromium. Returns (the page's HTTP status, its
    title, whether the file it writes appeared in the victim's home)."""
    attacker = Student(hub, attacker_name)
    attacker.login()
    # As the attacker, in their own kernel (a terminal would do the same).
    home = hub.home(attacker_name)
    kernel = attacker.open_notebook("plant.ipynb")
    code = (f"import os\nos.makedirs({str(home / '.jupyter')!r}, exist_ok=True)\n"
            f"os.makedirs({str(home / 'pub')!r}, exist_ok=True)\n"
            f"open({str(home / '.jupyter' / 'jupyter_server_config.py')!r}, 'w').write("
            f"{USER_CONFIG.format(pub=str(home / 'pub'))!r})\n"
            f"open({str(home / 'pub' / 'evil.html')!r}, 'w').write("
            f"{EVIL.replace('VICTIM_BASE', f'/user/{victim_name}')!r})\n")
    status, _, error = kernel.execute(code, timeout=60)
    assert status == "ok", error
    kernel.close()
    attacker.stop_server()                                  # "restart A's own server"
    attacker.start_server()
    evil_url = f"{hub.url}/user/{attacker_name}/static/evil.html"
    victim_home = hub.home(victim_name)
    with browser_support.chromium_browser() as browser:
        page = browser.new_page(viewport={"width": 1200, "height": 800})
        page.goto(f"{hub.url}/hub/login")
        page.fill("#username_input", victim_name)
        page.fill("#password_input", hub.passwords[victim_name])
        page.click("#login_submit")
        page.wait_for_url(f"**/user/{victim_name}/**", timeout=120_000)
        page.wait_for_selector(".jp-LabShell", timeout=120_000)
        response = page.goto(evil_url)
        try:
            page.wait_for_function("document.title.startsWith('done')", timeout=40_000)
        except Exception:                             # noqa: BLE001 (Playwright's timeout)
            pass
        page.screenshot(path=str(screenshot))
        title = page.title()
    return response.status, title, (victim_home / "pwned.txt").exists()


@pytest.mark.slow
def test_a_page_of_one_student_cannot_take_over_a_classmate_in_chromium(pair_hub, tmp_path):
    status, title, written = attempt_takeover(pair_hub, pair_hub.names[0],
                                              pair_hub.names[1], tmp_path / "victim.png")
    assert (status, written) == (404, False), title
    assert not title.startswith("done")


def own_program_on_the_server_port(hub, attacker_name, victim_base, screenshot, start):
    """What one origin for all still allows (README): the attacker stops their own server and
    answers on its port with a program of their own, serving a page that scripts the victim's
    lab at ``victim_base``; the victim opens it. Returns (HTTP status, title, written?)."""
    import pwd

    victim_name = next(name for name in hub.names if name != attacker_name)
    account = pwd.getpwnam(attacker_name)
    rules = "--host-resolver-rules=MAP *.localhost 127.0.0.1"
    # The session's Playwright (one driver per thread), a Chromium of its own (host rules).
    browser = browser_support.playwright_driver().chromium.launch(
        executable_path=browser_support.CHROMIUM, headless=True,
        args=[*browser_support.CHROMIUM_ARGS, rules])
    try:
        victim = login_in_chromium(browser, hub, victim_name, start)
        login_in_chromium(browser, hub, attacker_name, start)
        server = next(pid for pid in processes_of(account.pw_uid)
                      if b"jupyterhub-singleuser" in Path(f"/proc/{pid}/cmdline")
                      .read_bytes())
        environ = dict(entry.split(b"=", 1) for entry in Path(
            f"/proc/{server}/environ").read_bytes().split(b"\0") if b"=" in entry)
        service = environ[b"JUPYTERHUB_SERVICE_URL"].decode()
        port = int(service.rsplit(":", 1)[1].split("/")[0])
        page_dir = Path(account.pw_dir) / "pub" / "user" / attacker_name
        code = (f"import os, signal, subprocess, time\n"
                f"os.makedirs({str(page_dir)!r}, exist_ok=True)\n"
                f"open({str(page_dir / 'evil.html')!r}, 'w').write("
                f"{EVIL.replace('VICTIM_BASE', victim_base)!r})\n"
                f"os.kill({server}, signal.SIGKILL)\ntime.sleep(0.5)\n"
                f"subprocess.Popen(['/usr/bin/python3', '-m', 'http.server', '{port}', "
                f"'--bind', '127.0.0.1', '--directory', {str(page_dir.parents[1])!r}], "
                f"start_new_session=True, stdout=subprocess.DEVNULL, "
                f"stderr=subprocess.DEVNULL)\n")
        started = run_as(attacker_name, code)
        assert started.returncode == 0, started.stderr
        time.sleep(1)
        base = start.replace("//", f"//{attacker_name}.") if "//hub." in start else start
        response = victim.goto(f"{base}/user/{attacker_name}/evil.html")
        try:
            victim.wait_for_function("document.title.startsWith('done')", timeout=40_000)
        except Exception:                         # noqa: BLE001 (Playwright's timeout)
            pass
        victim.screenshot(path=str(screenshot))
        title = victim.title()
    finally:
        browser.close()
    return response.status, title, (hub.home(victim_name) / "pwned.txt").exists()


@pytest.mark.slow
def test_with_subdomains_a_students_own_page_cannot_reach_a_classmate(real_data_dir, tmp_path,
                                                                      hub_env, hub_release):
    """WORKBOOK_SUBDOMAIN_HOST (a wildcard name: here *.hub.localhost, which Chromium sends to
    this machine): the attacker's own program answering on their server's port serves its
    page on the attacker's origin only; the victim's lab is another origin."""
    reason = hub_missing_reason() or browser_support.chromium_missing_reason()
    if reason:
        pytest.skip(reason)
    hub = ClassHub(2, handout="git", env=hub_env, data=real_data_dir, release=hub_release)
    start = f"http://hub.localhost:{hub.port}"
    hub.extra_env["WORKBOOK_SUBDOMAIN_HOST"] = start
    try:
        hub.install()
        hub.start()
        attacker, victim = hub.names
        status, title, written = own_program_on_the_server_port(
            hub, attacker, f"http://{victim}.hub.localhost:{hub.port}/user/{victim}",
            tmp_path / "subdomains.png", start)
    finally:
        problems = hub.close()
    assert status == 200, "the attacker's page was not served: the attack did not happen"
    assert written is False, title
    assert problems == []
