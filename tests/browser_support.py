"""A real JupyterLab server and a real Chromium page, for tests/test_browser.py,
tests/test_student_loop_browser.py and benchmarks/slider_latency.py.

The server is ``python -m jupyter lab`` from this interpreter's environment, on a free loopback
port with a random token, with its own settings, workspace and runtime folders so a developer's
JupyterLab state neither leaks in nor gets written to; :func:`readme_jupyterlab_server` starts
it instead with the README's own command from a copy of the workbook. The browser is Debian's
``chromium`` driven by Playwright (no browser download). Everything here acts on the page the
way a person does: the Run menu, the keyboard, what the DOM shows.
"""

from __future__ import annotations

import html
import json
import os
import re
import secrets
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from contextlib import contextmanager
from pathlib import Path

import psutil

#: Debian's chromium; $WORKSHOP_CHROMIUM names another Chromium-family executable.
CHROMIUM = os.environ.get("WORKSHOP_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run",
]
SERVER_START_TIMEOUT = 90.0     # s; JupyterLab builds its page config on the first start

# JupyterLab user settings for the test server: no news/update toasts, and every cell kept in
# the DOM (windowing would leave off-screen outputs unrendered, hiding their errors).
LAB_SETTINGS = {
    "@jupyterlab/apputils-extension/notification.jupyterlab-settings": {
        "fetchNews": "false", "checkForUpdates": False},
    "@jupyterlab/notebook-extension/tracker.jupyterlab-settings": {"windowingMode": "none"},
}

# JupyterLab renders a raised exception and a stderr stream alike, with this mime type.
ERROR_OUTPUT = '.jp-OutputArea-output[data-mime-type="application/vnd.jupyter.stderr"]'
WIDGET_ERROR_TEXT = ("Error displaying widget", "Error rendering", "model not found")


def chromium_missing_reason():
    """Why the browser test cannot run here, or None when it can."""
    if not Path(CHROMIUM).is_file():
        return (f"{CHROMIUM} not found: install Debian's chromium (apt-get install -y "
                "chromium) or set WORKSHOP_CHROMIUM to run the browser test")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return ("the playwright package is not installed "
                "(python -m pip install -r requirements-dev.txt)")
    return None


def free_loopback_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class LabServer:
    """A running JupyterLab subprocess: its base URL, token and log file."""

    def __init__(self, process, url, token, log_path):
        self.process, self.url, self.token, self.log_path = process, url, token, log_path

    def notebook_url(self, relative_path):
        # ?reset: an empty workspace, so tabs from an earlier test are not restored beside it.
        return f"{self.url}/lab/tree/{relative_path}?reset&token={self.token}"

    def api(self, path, method="GET"):
        """Call the server's REST API; the decoded JSON answer (None when it has no body)."""
        request = urllib.request.Request(f"{self.url}/api/{path}", method=method,
                                         headers={"Authorization": f"token {self.token}"})
        with urllib.request.urlopen(request, timeout=10) as response:
            body = response.read()
        return json.loads(body) if body else None

    def shut_down_kernels(self):
        """End every notebook session and its kernel (between tests, to spare the memory)."""
        for session in self.api("sessions"):
            self.api(f"sessions/{session['id']}", method="DELETE")

    def launch_url(self, timeout_s=30.0):
        """The address the command would have opened in a browser: ``--no-browser`` still
        writes it to the runtime folder, as ``jpserver-file-to-run-<pid>-open.html`` when a
        file was named on the command line (``/lab/tree/<that file>?token=...``), else
        ``jpserver-<pid>-open.html``."""
        pattern = re.compile(r'<a href="([^"]+)"')
        names = [f"jpserver-file-to-run-{self.process.pid}-open.html",
                 f"jpserver-{self.process.pid}-open.html"]
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for path in [self.runtime_dir / name for name in names]:
                if not path.is_file():
                    continue
                found = pattern.search(path.read_text(errors="replace"))
                if found:
                    return html.unescape(found.group(1))
            time.sleep(0.2)
        raise RuntimeError(f"JupyterLab wrote no jpserver-{self.process.pid}-open.html in "
                           f"{self.runtime_dir}")

    def log_tail(self, lines=40):
        text = self.log_path.read_text(errors="replace") if self.log_path.exists() else ""
        return "\n".join(text.splitlines()[-lines:])


def _lab_environment(state_dir, extra_env=None, remove_env=()):
    """The server's environment: its own config, settings, workspaces and runtime folders
    under ``state_dir``, no news toasts, windowing off; ``extra_env`` added, ``remove_env``
    names taken out."""
    state_dir = Path(state_dir)
    settings_dir = state_dir / "lab-settings"
    for name, values in LAB_SETTINGS.items():
        path = settings_dir / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(values))
    env = dict(os.environ)
    # ipykernel shows figures inline only when MPLBACKEND is unset (CI sets Agg for pytest).
    env.pop("MPLBACKEND", None)
    for name in remove_env:
        env.pop(name, None)
    env.update({
        "JUPYTER_CONFIG_DIR": str(state_dir / "config"),
        "JUPYTER_RUNTIME_DIR": str(state_dir / "runtime"),
        "JUPYTERLAB_SETTINGS_DIR": str(settings_dir),
        "JUPYTERLAB_WORKSPACES_DIR": str(state_dir / "workspaces"),
        "IPYTHONDIR": str(state_dir / "ipython"),
    })
    env.update(extra_env or {})
    return env


@contextmanager
def _serve(command, env, state_dir, token, port, cwd=None):
    log_path = Path(state_dir) / "jupyterlab.log"
    with open(log_path, "wb") as log:
        process = subprocess.Popen(command, env=env, cwd=cwd, stdout=log,
                                   stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                   start_new_session=True)
    server = LabServer(process, f"http://127.0.0.1:{port}", token, log_path)
    server.runtime_dir = Path(env["JUPYTER_RUNTIME_DIR"])
    try:
        _wait_until_ready(server)
        yield server
    finally:
        _stop(process)


@contextmanager
def jupyterlab_server(root_dir, state_dir, extra_env=None):
    """Start JupyterLab on ``root_dir``; yield a :class:`LabServer`; stop it whatever happens.

    ``state_dir`` receives the server's config, settings, workspaces, runtime files and log.
    ``extra_env`` is added to the server's environment (its kernels inherit it).
    """
    env = _lab_environment(state_dir, extra_env)
    token, port = secrets.token_hex(16), free_loopback_port()
    command = [
        sys.executable, "-m", "jupyter", "lab", "--no-browser", "--allow-root",
        f"--ServerApp.token={token}", "--ServerApp.ip=127.0.0.1", f"--ServerApp.port={port}",
        "--ServerApp.port_retries=0", f"--ServerApp.root_dir={root_dir}",
        "--ServerApp.terminals_enabled=False",
        # A safety net should this process die without its teardown (SIGKILL): idle kernels
        # are culled and the server then stops by itself instead of lingering.
        "--MappingKernelManager.cull_idle_timeout=600", "--MappingKernelManager.cull_interval=60",
        "--ServerApp.shutdown_no_activity_timeout=900",
    ]
    with _serve(command, env, state_dir, token, port) as server:
        yield server


def readme_lab_words(readme_path):
    """The README's command that starts JupyterLab (its first line that starts with
    ``jupyter lab``, in a code block), as words."""
    for line in Path(readme_path).read_text(encoding="utf-8").splitlines():
        if line.startswith("jupyter lab"):
            return shlex.split(line.split(" #")[0])
    raise AssertionError(f"{readme_path} has no line that starts with `jupyter lab`")


def readme_lab_command(readme_path, token, port):
    """The README's JupyterLab command, plus only what a test needs: no browser of its own,
    root allowed (containers), a known token and port; ``jupyter`` is this environment's."""
    words = readme_lab_words(readme_path)
    jupyter = Path(sys.executable).with_name("jupyter")
    program = str(jupyter) if jupyter.is_file() else words[0]
    return [program, *words[1:], "--no-browser", "--allow-root",
            f"--ServerApp.token={token}", "--ServerApp.ip=127.0.0.1", f"--port={port}",
            "--ServerApp.port_retries=0"]


@contextmanager
def readme_jupyterlab_server(workbook_root, state_dir, extra_env=None, remove_env=()):
    """Start JupyterLab as ``workbook_root``'s README says, from ``workbook_root`` (a copy of
    the workbook); yield a :class:`LabServer`; stop it whatever happens.

    The kernels import ``workshop_lib`` from ``workbook_root`` (``PYTHONPATH``: a copy made
    for a test is not the one this environment installed in editable mode), which
    :func:`kernel_imports_from` confirms before the server starts.
    """
    workbook_root = Path(workbook_root).resolve()
    env = _lab_environment(state_dir, {"PYTHONPATH": str(workbook_root), **(extra_env or {})},
                           remove_env)
    imported_from = kernel_imports_from(env, workbook_root / "notebooks")
    if imported_from != workbook_root / "workshop_lib" / "__init__.py":
        raise RuntimeError(f"the kernels would import workshop_lib from {imported_from}, not "
                           f"from the copy in {workbook_root}")
    token, port = secrets.token_hex(16), free_loopback_port()
    command = readme_lab_command(workbook_root / "README.md", token, port)
    with _serve(command, env, state_dir, token, port,
                cwd=workbook_root) as server:
        yield server


def kernel_imports_from(env, cwd):
    """Where a kernel started with ``env`` in ``cwd`` (a notebook's folder) finds
    ``workshop_lib/__init__.py``."""
    found = subprocess.run(
        [sys.executable, "-c", "import workshop_lib; print(workshop_lib.__file__)"],
        env=env, cwd=cwd, capture_output=True, text=True, timeout=60, check=True)
    return Path(found.stdout.strip()).resolve()


def _wait_until_ready(server):
    deadline = time.monotonic() + SERVER_START_TIMEOUT
    while time.monotonic() < deadline:
        if server.process.poll() is not None:
            raise RuntimeError(f"JupyterLab exited with code {server.process.returncode}:\n"
                               f"{server.log_tail()}")
        try:
            server.api("status")
            return
        except (urllib.error.URLError, ConnectionError, OSError):
            time.sleep(0.5)
    raise RuntimeError(f"JupyterLab did not answer /api/status within {SERVER_START_TIMEOUT:.0f} s:"
                       f"\n{server.log_tail()}")


def _stop(process):
    """SIGTERM the server's process group (it shuts its kernels down), then kill what is left.

    Kernels run in sessions of their own (jupyter_client starts them so), so they are found as
    the server's descendants before it stops and killed by pid if they outlive it.
    """
    try:
        descendants = psutil.Process(process.pid).children(recursive=True)
    except psutil.NoSuchProcess:
        descendants = []
    try:
        os.killpg(process.pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    try:
        process.wait(timeout=15)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
    _, alive = psutil.wait_procs(descendants, timeout=5)
    for leftover in alive:
        try:
            leftover.kill()
        except psutil.NoSuchProcess:
            pass


#: The process's one Playwright driver and Chromium (the sync API allows one driver per
#: thread: a second ``sync_playwright()`` inside the first fails), started on first use.
_SHARED: dict = {}


def playwright_driver():
    """The process's Playwright (``.chromium`` launches a browser with other arguments, as
    the offline and host-mapping tests do); stopped by :func:`stop_chromium` or at exit."""
    if "driver" not in _SHARED:
        import atexit

        from playwright.sync_api import sync_playwright

        _SHARED["driver"] = sync_playwright().start()
        atexit.register(stop_chromium)
    return _SHARED["driver"]


def shared_chromium():
    """The session's one Chromium (headless Debian chromium, CHROMIUM_ARGS), launched on
    first use and again if it died."""
    browser = _SHARED.get("browser")
    if browser is None or not browser.is_connected():
        browser = _SHARED["browser"] = playwright_driver().chromium.launch(
            executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
    return browser


def stop_chromium():
    """Close the shared Chromium and stop the driver (the test session's end calls it)."""
    browser, driver = _SHARED.pop("browser", None), _SHARED.pop("driver", None)
    if browser is not None and browser.is_connected():
        browser.close()
    if driver is not None:
        driver.stop()


@contextmanager
def chromium_browser():
    """Yield the session's Chromium; every context (each page's own cookies and storage)
    opened inside the block is closed after it, so each caller starts with an empty
    profile, as with a browser of its own."""
    browser = shared_chromium()
    before = list(browser.contexts)
    try:
        yield browser
    finally:
        for context in browser.contexts:
            if all(context is not kept for kept in before):
                context.close()


# --- acting on a notebook in JupyterLab -----------------------------------------------------

#: The notebook on screen (other open tabs are hidden panels; their widgets must not count).
CURRENT_NOTEBOOK = ".jp-NotebookPanel:not(.lm-mod-hidden)"


def open_notebook(page, server, relative_path, timeout_ms=90_000):
    """Open ``relative_path`` in a fresh workspace and wait until its kernel is idle."""
    page.goto(server.notebook_url(relative_path), wait_until="domcontentloaded")
    page.locator(f"{CURRENT_NOTEBOOK} .jp-Cell").first.wait_for(timeout=timeout_ms)
    _accept_kernel_choice(page)
    wait_for_kernel_idle(page, timeout_ms)
    dismiss_notifications(page)


def _accept_kernel_choice(page):
    """A notebook without kernelspec metadata asks which kernel to start: take the default."""
    dialog = page.locator(".jp-Dialog .jp-Dialog-button.jp-mod-accept")
    try:
        dialog.wait_for(timeout=3000)
    except Exception:  # noqa: BLE001  (no dialog: nothing to dismiss)
        return
    dialog.click()


def wait_for_kernel_idle(page, timeout_ms):
    """Wait until the kernel is idle and no cell is queued or running (prompt ``[*]``)."""
    page.wait_for_function(
        """panelSelector => {
            const panel = document.querySelector(panelSelector);
            if (!panel) return false;
            const indicator = panel.querySelector('.jp-Notebook-ExecutionIndicator');
            if (!indicator || indicator.getAttribute('data-status') !== 'idle') return false;
            return ![...panel.querySelectorAll('.jp-InputPrompt')]
                .some(p => p.textContent.includes('*'));
        }""", arg=CURRENT_NOTEBOOK, timeout=timeout_ms, polling=250)


def run_all_cells(page, timeout_ms):
    """Run > Run All Cells from the menu bar, then wait for every cell to finish.

    On a busy machine the menu's first click can come before the notebook takes it: when no
    prompt shows ``[*]`` or a number after 10 s, it is clicked once more."""
    for _attempt in range(2):
        page.locator(".lm-MenuBar-itemLabel", has_text="Run").first.click()
        page.locator(".lm-Menu-item:not(.lm-mod-disabled) .lm-Menu-itemLabel",
                     has_text="Run All Cells").first.click()
        # The first prompts turn to [*] as soon as the cells are queued; wait for that, so
        # that an idle kernel seen next means the run is over, not that it has not started.
        try:
            page.wait_for_function(
                r"""panelSelector => [...document.querySelectorAll(
                        panelSelector + ' .jp-InputPrompt')]
                    .some(p => /[*\d]/.test(p.textContent))""",
                arg=CURRENT_NOTEBOOK, timeout=10_000, polling=100)
            break
        except Exception:  # noqa: BLE001 - not started: try the menu once more
            page.keyboard.press("Escape")
    wait_for_kernel_idle(page, timeout_ms)


def dismiss_notifications(page):
    """Close any JupyterLab toast (the news question and the like) so screenshots are clean."""
    for button in page.locator(".Toastify__toast .jp-toast-button, .Toastify__close-button").all():
        try:
            button.click(timeout=1000)
        except Exception:  # noqa: BLE001  (the button may be gone already)
            pass


def error_outputs(page):
    """Texts of outputs on the page that show a failure, in cell order: a traceback or an
    exception's last line, the workbook's one-line "✗ …" message, anything on stderr inside a
    widget (a slider callback that raised), or a widget that could not be displayed."""
    return page.evaluate(
        r"""([panelSelector, stderrSelector, widgetErrors]) => {
            const found = [];
            for (const out of document.querySelectorAll(
                    panelSelector + ' .jp-OutputArea-output')) {
                if (out.querySelector('.jp-OutputArea-output')) continue;  // leaves only
                const text = out.innerText;
                // Warnings start with a file name and do not count.
                const raised = /Traceback \(most recent call last\)|^\w*(Error|Exception)\b/m;
                if ((out.matches(stderrSelector)
                         && (raised.test(text) || out.closest('.jupyter-widgets')))
                        || /^✗ /m.test(text)
                        || widgetErrors.some(w => text.includes(w)))
                    found.push(text);
            }
            return found;
        }""", [CURRENT_NOTEBOOK, ERROR_OUTPUT, list(WIDGET_ERROR_TEXT)])


def sliders(page):
    """The slider widgets of the notebook on screen."""
    return page.locator(f"{CURRENT_NOTEBOOK} .widget-slider")


def save_notebook(page, timeout_ms=30_000):
    """File > Save (Ctrl+S) and wait until the tab no longer shows unsaved changes.

    Only ever used on the temporary copy the test serves: the saved file is how the test reads
    exactly what JupyterLab's notebook model holds (output types, execution counts).
    """
    page.locator(f"{CURRENT_NOTEBOOK} .jp-Notebook").first.click(
        position={"x": 5, "y": 5})
    page.keyboard.press("Control+s")
    page.wait_for_function(
        """() => !document.querySelector('.jp-mod-current.jp-mod-dirty, '
                 + '.lm-TabBar-tab.lm-mod-current.jp-mod-dirty')""",
        timeout=timeout_ms, polling=200)


def saved_notebook_problems(server, relative_path):
    """(code cells, cells that ran, error outputs as 'cell N: ename: evalue') of the saved file."""
    notebook = server.api(f"contents/{relative_path}?content=1&type=notebook")["content"]
    code = [cell for cell in notebook["cells"] if cell["cell_type"] == "code"]
    errors = [f"cell {index + 1}: {output.get('ename')}: {output.get('evalue')}"
              for index, cell in enumerate(notebook["cells"]) if cell["cell_type"] == "code"
              for output in cell.get("outputs", []) if output.get("output_type") == "error"]
    ran = sum(1 for cell in code if cell.get("execution_count") is not None)
    return len(code), ran, errors


def text_widget_reprs(page):
    """Outputs that show a widget as plain text, e.g. ``FloatSlider(value=0.5, …)``."""
    return page.evaluate(
        r"""panelSelector => [...document.querySelectorAll(
                panelSelector + ' .jp-OutputArea-output')]
            .map(o => o.innerText)
            .filter(t => /(Float|Int)(Log)?(Range)?Slider\(|[VH]Box\(children/.test(t))""",
        CURRENT_NOTEBOOK)


def figure_snapshot(slider):
    """What the figures in the cell holding ``slider`` show: a SHA-256 of each image's bytes
    (inline PNGs are data: URLs, an ``ipywidgets.Image`` a fresh blob: URL per update, so the
    bytes, not the src, tell whether the picture changed) and the markup of any SVG.
    None stands for an image replaced while it was read.
    """
    cell = slider.locator("xpath=ancestor::div[contains(concat(' ', @class, ' '), ' jp-Cell ')][1]")
    return cell.evaluate(
        """async cell => {
            const hex = buffer => [...new Uint8Array(buffer)]
                .map(b => b.toString(16).padStart(2, '0')).join('');
            const images = await Promise.all([...cell.querySelectorAll('img')].map(async img => {
                try {
                    const bytes = await (await fetch(img.src)).arrayBuffer();
                    return hex(await crypto.subtle.digest('SHA-256', bytes));
                } catch (error) {   // a blob: URL revoked by an update in between
                    return null;
                }
            }));
            return images.concat(
                [...cell.querySelectorAll('.jp-RenderedSVG svg')].map(s => s.outerHTML));
        }""")


def slider_value(slider):
    return slider.locator(".widget-readout").first.evaluate(
        "e => e.value !== undefined && e.tagName !== 'DIV' ? e.value : e.textContent")


def nudge_slider(slider, presses=5, key="ArrowRight"):
    """Move a slider the way a keyboard user does: focus its handle and press ``key``."""
    handle = slider.locator(".noUi-handle").first
    handle.scroll_into_view_if_needed()
    handle.focus()
    for _ in range(presses):
        handle.press(key)


def copy_tree(source, destination):
    shutil.copytree(source, destination, ignore=shutil.ignore_patterns(".ipynb_checkpoints"))


def copy_workbook(source_root, destination):
    """Copy the workbook's committed files (``git ls-files``; every file where ``source_root``
    is not a git checkout) into ``destination``, as a fresh clone would hold them."""
    source_root, destination = Path(source_root), Path(destination)
    try:
        listed = subprocess.run(["git", "ls-files", "-z"], cwd=source_root, check=True,
                                capture_output=True, timeout=60).stdout.decode().split("\0")
        files = [name for name in listed if name and (source_root / name).is_file()]
    except (OSError, subprocess.SubprocessError):
        files = None
    if not files:
        shutil.copytree(source_root, destination, dirs_exist_ok=True, ignore=shutil.ignore_patterns(
            ".git", ".venv", "__pycache__", ".ipynb_checkpoints", "screenshots", ".cache"))
        return destination
    for name in files:
        target = destination / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source_root / name, target)
    return destination


# --- the file editor, tabs and single cells ---------------------------------------------------

#: The file editor on screen.
CURRENT_EDITOR = ".jp-FileEditor:not(.lm-mod-hidden)"


def main_tab(page, title):
    """The main area's tab called ``title`` (e.g. ``exercises.py``)."""
    return page.locator(".jp-MainAreaWidget-tabBar .lm-TabBar-tab, #jp-main-dock-panel "
                        ".lm-TabBar-tab").filter(
        has=page.locator(".lm-TabBar-tabLabel", has_text=title)).first


def switch_to_tab(page, title, timeout_ms=10_000):
    """Click the main area's tab ``title`` and wait until it is the current one."""
    tab = main_tab(page, title)
    tab.click()
    page.wait_for_function(
        """title => [...document.querySelectorAll('#jp-main-dock-panel .lm-TabBar-tab')]
            .some(t => t.classList.contains('lm-mod-current')
                   && t.querySelector('.lm-TabBar-tabLabel').textContent.trim() === title)""",
        arg=title, timeout=timeout_ms, polling=100)


def cell_with_source(page, text):
    """The code or markdown cell of the notebook on screen whose source contains ``text``.

    A rendered markdown cell shows its text, a code cell its source; outputs are not searched.
    """
    cells = page.locator(f"{CURRENT_NOTEBOOK} .jp-Cell").filter(
        has=page.locator(".jp-InputArea", has_text=text))
    if cells.count() != 1:
        raise AssertionError(f"{cells.count()} cells show {text!r}, expected one")
    return cells.first


def open_link_in_cell(page, cell, link_text, timeout_ms=30_000):
    """Click the link ``link_text`` of a rendered markdown cell; wait for the file editor."""
    link = cell.locator(".jp-RenderedMarkdown a", has_text=link_text).first
    link.scroll_into_view_if_needed()
    link.click()
    page.locator(f"{CURRENT_EDITOR} .cm-content").first.wait_for(timeout=timeout_ms)


def run_cell(page, cell, timeout_ms):
    """Select ``cell`` by its prompt and run it with Ctrl+Enter; wait for it to finish.

    Returns the cell's new execution count (its prompt ``[n]``).
    """
    before = cell.locator(".jp-InputPrompt").first.inner_text()
    cell.locator(".jp-InputPrompt").first.click()
    page.keyboard.press("Control+Enter")
    prompt = cell.locator(".jp-InputPrompt").first
    # A new number in the prompt means it ran (it shows [*] meanwhile).
    page.wait_for_function(
        r"""([prompt, before]) => { const t = prompt.textContent;
            return !t.includes('*') && t !== before && /\d/.test(t); }""",
        arg=[prompt.element_handle(), before], timeout=timeout_ms, polling=100)
    wait_for_kernel_idle(page, timeout_ms)
    return prompt.inner_text()


def cell_output_text(cell):
    """Every output of ``cell`` as the page shows it (an emptied one, such as a check's
    running line once the check is done, shows nothing and is left out)."""
    return "\n".join(text for text in cell.locator(".jp-OutputArea-output").all_inner_texts()
                     if text.strip())


def cell_images(cell):
    """The src of each <img> among the cell's outputs (inline PNGs are data: URLs)."""
    return cell.locator(".jp-OutputArea-output img").evaluate_all("imgs => imgs.map(i => i.src)")


def type_over_statement(page, lines_below, statement_lines, text):
    """In the file editor on screen, select a statement (its ``statement_lines`` lines, from
    after their indentation; ``lines_below`` lines above the file's last line) and type
    ``text`` over it, as a person does with the keyboard: Ctrl+End, ←, ↑ to the statement's
    last line, End, Shift+↑…, Shift+Home, then type."""
    editor = page.locator(f"{CURRENT_EDITOR} .cm-content").first
    editor.click()
    page.keyboard.press("Control+End")
    page.keyboard.press("ArrowLeft")      # the file ends with a newline: to its last line's end
    for _ in range(lines_below):
        page.keyboard.press("ArrowUp")
    page.keyboard.press("End")
    for _ in range(statement_lines - 1):
        page.keyboard.press("Shift+ArrowUp")
    page.keyboard.press("Shift+Home")      # CodeMirror: to the end of the line's indentation
    page.keyboard.type(text)


def save_editor(page, server, relative_path, expected_text, timeout_ms=30_000):
    """Ctrl+S in the file editor on screen; wait until the tab is clean and the server's copy
    of ``relative_path`` holds ``expected_text``; return that text. Raises AssertionError,
    with the file's end, when it never does."""
    page.locator(f"{CURRENT_EDITOR} .cm-content").first.click()
    page.keyboard.press("Control+s")
    page.wait_for_function(
        """() => !document.querySelector('#jp-main-dock-panel .lm-TabBar-tab.lm-mod-current'
                                          + '.jp-mod-dirty')""",
        timeout=timeout_ms, polling=100)
    deadline = time.monotonic() + timeout_ms / 1000
    while True:
        text = server.api(f"contents/{relative_path}?content=1&type=file&format=text")["content"]
        if expected_text in text:
            return text
        if time.monotonic() > deadline:
            raise AssertionError(f"{relative_path} as saved ends with {text[-200:]!r}, "
                                 f"expected it to hold {expected_text!r}")
        time.sleep(0.2)


# --- slider latency as a person sees it ---------------------------------------------------------

_ARM_LATENCY_PROBE = r"""cell => {
    // One measurement: from the key's event (its timeStamp, the moment the browser received
    // it) to the first frame after the cell's <img> got a new src and decoded it.
    const probe = {keyAt: null, srcAt: null, decodedAt: null, paintedAt: null, src: null};
    window.__sliderLatency = probe;
    const onKey = event => { if (probe.keyAt === null) probe.keyAt = event.timeStamp; };
    document.addEventListener('keydown', onKey, {capture: true, once: true});
    const observer = new MutationObserver(records => {
        for (const record of records) {
            const img = record.target;
            if (img.tagName !== 'IMG' || record.attributeName !== 'src') continue;
            observer.disconnect();
            probe.srcAt = performance.now();
            probe.src = img.src;
            img.decode().catch(() => null).then(() => {
                probe.decodedAt = performance.now();
                requestAnimationFrame(() => { probe.paintedAt = performance.now(); });
            });
            return;
        }
    });
    observer.observe(cell, {subtree: true, attributes: true, attributeFilter: ['src']});
    probe.cancel = () => observer.disconnect();
}"""


def slider_cell(slider):
    return slider.locator(
        "xpath=ancestor::div[contains(concat(' ', @class, ' '), ' jp-Cell ')][1]")


def measure_slider_latency(page, slider, moves=10, timeout_ms=20_000):
    """Move ``slider`` ``moves`` times with the arrow keys (right, left, right, … so it stays
    near its value; left first at its maximum), each time waiting for the new image on screen.

    Returns the latencies in ms, one per move: from the key press to the first frame after
    the cell's <img> got its new src and finished decoding it. Raises AssertionError when a
    move gives no new image within ``timeout_ms``.
    """
    cell = slider_cell(slider)
    handle = slider.locator(".noUi-handle").first
    handle.scroll_into_view_if_needed()
    handle.focus()
    keys = ["ArrowRight", "ArrowLeft"]
    if handle.get_attribute("aria-valuenow") == handle.get_attribute("aria-valuemax"):
        keys.reverse()
    latencies = []
    for move in range(moves):
        before = slider_value(slider)
        cell.evaluate(_ARM_LATENCY_PROBE)
        page.keyboard.press(keys[move % 2])
        try:
            page.wait_for_function("() => window.__sliderLatency.paintedAt !== null",
                                   timeout=timeout_ms, polling="raf")
        except Exception as error:  # noqa: BLE001 - reported with what the page showed
            page.evaluate("() => window.__sliderLatency.cancel()")
            raise AssertionError(
                f"moving the slider from {before} to {slider_value(slider)} gave no new image "
                f"within {timeout_ms / 1000:.0f} s") from error
        probe = page.evaluate("() => window.__sliderLatency")
        latencies.append(probe["paintedAt"] - probe["keyAt"])
    return latencies


# --- JupyterLab's settings, the running cell, the kernel's stop button ---------------------------

def lab_setting(server, plugin, key):
    """The value JupyterLab's settings (defaults, installed overrides, the user's) give
    ``key`` of ``plugin`` on ``server``, from its settings API."""
    request = urllib.request.Request(f"{server.url}/lab/api/settings/{plugin}",
                                     headers={"Authorization": f"token {server.token}"})
    with urllib.request.urlopen(request, timeout=10) as response:
        answer = json.loads(response.read())
    # The user's own value, else the default as the installed overrides set it in the schema.
    return answer["settings"].get(key, answer["schema"]["properties"][key]["default"])


def start_cell(page, cell):
    """Run ``cell`` (Ctrl+Enter on its prompt) without waiting for it to finish."""
    cell.locator(".jp-InputPrompt").first.click()
    page.keyboard.press("Control+Enter")


def wait_for_output(cell, text, timeout_ms):
    """Wait until one of ``cell``'s outputs shows ``text``; return everything it shows."""
    cell.locator(".jp-OutputArea-output", has_text=text).first.wait_for(timeout=timeout_ms)
    return cell_output_text(cell)


def interrupt_button(page):
    """The ■ (interrupt the kernel) button of the notebook on screen's toolbar."""
    return page.locator(f"{CURRENT_NOTEBOOK} .jp-Toolbar [data-jp-item-name='interrupt']"
                        ).first


def wait_until_saved(page, title, timeout_ms):
    """Wait until the tab ``title`` has no unsaved changes (its ● is gone)."""
    page.wait_for_function(
        """title => [...document.querySelectorAll('#jp-main-dock-panel .lm-TabBar-tab')]
            .some(t => !t.classList.contains('jp-mod-dirty')
                   && t.querySelector('.lm-TabBar-tabLabel').textContent.trim() === title)""",
        arg=title, timeout=timeout_ms, polling=100)


def tab_is_dirty(page, title):
    return main_tab(page, title).evaluate("t => t.classList.contains('jp-mod-dirty')")
