"""The JupyterLite site in a real Chromium page, offline: for tests/test_lite_browser.py and
benchmarks/lite.py.

The site is served by a static file server on 127.0.0.1 (what a student's ``python -m
http.server`` does); the browser refuses every request to any other host twice over: the
browser's resolver knows no other host, and every request the page or its workers make that is
not to 127.0.0.1 is aborted and recorded, so a test can fail on it.
"""

from __future__ import annotations

import ast
import functools
import http.server
import os
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import urlparse

from browser_support import (
    CHROMIUM,
    CHROMIUM_ARGS,
    CURRENT_NOTEBOOK,
    chromium_missing_reason,
    figure_snapshot,
    sliders,
)

ROOT = Path(__file__).resolve().parents[1]
#: The Pyodide folder the tests build with; $WORKSHOP_PYODIDE names another.
PYODIDE_DIR = Path(os.environ.get("WORKSHOP_PYODIDE") or ROOT.parent / "shared" / "pyodide-0.27.7")
NOTEBOOK = "notebooks/01_activation_dynamics.ipynb"
#: No host but the loopback address resolves in the test browser.
OFFLINE_ARGS = ["--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"]
#: The right activation_increment body, as a student would write it.
SOLUTION_BODY = """\
    shape = 0.5 + 1.5 * a
    tau = np.where(emg > a, 0.01 * shape, 0.04 / shape)
    return (emg - a) / tau * dt
"""


def lite_missing_reason():
    """Why the lite browser test cannot run here, or None."""
    if not (PYODIDE_DIR / "pyodide-lock.json").is_file():
        return (f"{PYODIDE_DIR}: no Pyodide 0.27.7 folder (set WORKSHOP_PYODIDE to one) to "
                f"build the JupyterLite site with")
    try:
        import jupyterlite_core  # noqa: F401
        import jupyterlite_pyodide_kernel  # noqa: F401
    except ImportError:
        return "JupyterLite is not installed (python -m pip install -r requirements-lite.txt)"
    return chromium_missing_reason()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map,
                      ".wasm": "application/wasm", ".mjs": "text/javascript",
                      ".js": "text/javascript", ".json": "application/json"}

    #: (path, bytes) of every file sent, when the server was given a list to record in.
    served = None

    def log_message(self, *args):
        pass

    def copyfile(self, source, outputfile):
        if self.served is not None:
            self.served.append((self.path, os.fstat(source.fileno()).st_size))
        super().copyfile(source, outputfile)


@contextmanager
def serve_site(site, served=None):
    """Serve ``site`` on a free port of 127.0.0.1; yield its base URL. With a list as
    ``served``, each file sent is appended to it as (path, bytes): what a visit downloads."""
    handler = functools.partial(type("_Handler", (_QuietHandler,), {"served": served}),
                                directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


@contextmanager
def offline_page(browser_type_launcher):
    """Yield (page, outside): a page whose requests off 127.0.0.1 are aborted into ``outside``."""
    browser = browser_type_launcher.launch(executable_path=CHROMIUM, headless=True,
                                           args=CHROMIUM_ARGS + OFFLINE_ARGS)
    outside = []

    def is_local(url):
        parsed = urlparse(url)
        return parsed.scheme in ("data", "blob") or parsed.hostname == "127.0.0.1"

    def route(route_):
        if is_local(route_.request.url):
            route_.continue_()
        else:
            outside.append(route_.request.url)
            route_.abort()

    try:
        context = browser.new_context(viewport={"width": 1400, "height": 1000})
        context.route("**/*", route)
        context.on("request", lambda request: None if is_local(request.url)
                   else outside.append(request.url))
        page = context.new_page()
        page.on("worker", lambda worker: None)
        yield page, outside
    finally:
        browser.close()


def wait_for_kernel_idle(page, timeout_ms):
    """Wait until the status bar says the kernel is idle and no cell shows ``[*]``.

    (The notebook's execution indicator is no use here: after a cell fails in Run All, the
    Pyodide kernel never answers the cells left queued, and the indicator stays busy.)
    """
    page.wait_for_function(
        r"""panelSelector => {
            const status = [...document.querySelectorAll('.jp-StatusBar-TextItem')]
                .map(e => e.textContent).find(t => t.includes('Pyodide'));
            if (!status || !/\|\s*Idle/.test(status)) return false;
            return ![...document.querySelectorAll(panelSelector + ' .jp-InputPrompt')]
                .some(p => p.textContent.includes('*'));
        }""", arg=CURRENT_NOTEBOOK, timeout=timeout_ms, polling=100)


def drag_slider(page, slider, pixels=60):
    """Drag a slider's handle ``pixels`` to the right with the mouse."""
    handle = slider.locator(".noUi-handle").first
    handle.scroll_into_view_if_needed()
    box = handle.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + pixels, y, steps=8)
    page.mouse.up()


def solved_exercises(stub_text):
    """exercises.py with activation_increment's ``raise NotImplementedError`` replaced."""
    tree = ast.parse(stub_text)
    function = next(node for node in tree.body if isinstance(node, ast.FunctionDef)
                    and node.name == "activation_increment")
    raise_ = next(node for node in function.body if isinstance(node, ast.Raise))
    lines = stub_text.splitlines(keepends=True)
    return "".join(lines[:raise_.lineno - 1] + [SOLUTION_BODY] + lines[raise_.end_lineno:])


def cell_with(page, text):
    """The notebook cell whose input contains ``text``."""
    return page.locator(f"{CURRENT_NOTEBOOK} .jp-Cell").filter(
        has=page.locator(".jp-InputArea", has_text=text)).first


#: The text of a cell's outputs (without the prompts), in the page.
OUTPUT_TEXT_JS = """cell => [...cell.querySelectorAll('.jp-OutputArea-output')]
    .map(o => o.innerText).join('\\n')"""


def output_text(cell):
    """The cell's output as the student reads it (the check's running line, emptied when it
    ends, leaves blank lines: left out)."""
    return cell.evaluate(OUTPUT_TEXT_JS).strip()


def run_cell(page, cell):
    """Select ``cell`` and run it with Shift+Enter (the keyboard, as a student does)."""
    cell.locator(".jp-InputPrompt").first.click()
    page.keyboard.press("Shift+Enter")


def run_all(page):
    page.locator(".lm-MenuBar-itemLabel", has_text="Run").first.click()
    page.locator(".lm-Menu-item:not(.lm-mod-disabled) .lm-Menu-itemLabel",
                 has_text="Run All Cells").first.click()


def wait_for_output(page, code, pattern, timeout_ms):
    """Wait until the output of the cell whose input holds ``code`` matches ``pattern`` (a
    regular expression); the cell is looked up at each poll, as JupyterLab re-renders."""
    page.wait_for_function(
        f"""([panel, code, pattern]) => [...document.querySelectorAll(panel + ' .jp-CodeCell')]
            .filter(c => (c.querySelector('.jp-InputArea') || {{}}).innerText?.includes(code))
            .some(c => new RegExp(pattern, 'm').test(({OUTPUT_TEXT_JS})(c)))""",
        arg=[CURRENT_NOTEBOOK, code, pattern], timeout=timeout_ms, polling=100)


def write_exercises_in_editor(page, text, timeout_ms=60_000, save=True):
    """File > Open from Path... workshop_lib/exercises.py in the site's editor, select all,
    paste ``text`` (as a student pastes: no auto-indent), File > Save (Ctrl+S); with
    ``save=False`` no Ctrl+S: the edit is left to the site's autosave. Returns when the tab
    is no longer dirty (saved either way)."""
    page.locator(".lm-MenuBar-itemLabel", has_text="File").first.click()
    page.locator(".lm-Menu-item:not(.lm-mod-disabled) .lm-Menu-itemLabel",
                 has_text="Open from Path").first.click()
    page.locator(".jp-Dialog input").first.fill("workshop_lib/exercises.py")
    page.locator(".jp-Dialog .jp-mod-accept").first.click()
    editor = page.locator(".jp-FileEditor:not(.lm-mod-hidden) .cm-content").first
    editor.wait_for(timeout=timeout_ms)
    editor.click()
    page.keyboard.press("Control+a")
    page.keyboard.insert_text(text)
    if save:
        page.keyboard.press("Control+s")
    page.wait_for_function(
        """() => !document.querySelector('.lm-TabBar-tab.lm-mod-current.jp-mod-dirty')""",
        timeout=timeout_ms, polling=200)
    return editor.evaluate("e => e.innerText")


def student_loop(page, base_url, site, screenshots=None, timeout_ms=180_000):
    """Exercise 1 end to end in the site; return the timings (s) and what was seen.

    Opens notebook 01, runs it with the stub (the check says "not implemented"), writes the
    right function into workshop_lib/exercises.py in the site's editor, runs the check again
    (✓), runs the notebook (the activation figure appears) and moves a slider (its figure
    changes).
    """
    seen, times = {}, {}

    def shot(name):
        if screenshots is not None:
            Path(screenshots).mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(Path(screenshots) / f"lite_{name}.png"))

    started = time.perf_counter()
    page.goto(f"{base_url}/lab/index.html?path={NOTEBOOK}", wait_until="domcontentloaded")
    page.locator(f"{CURRENT_NOTEBOOK} .jp-Cell").first.wait_for(timeout=timeout_ms)
    wait_for_kernel_idle(page, timeout_ms)
    times["page_open_to_kernel_idle_s"] = time.perf_counter() - started

    check_code = 'check("activation_increment")'
    check_cell = cell_with(page, check_code)
    idle = time.perf_counter()
    run_all(page)
    wait_for_output(page, check_code, r"^[✓✗] activation_increment", timeout_ms)
    times["kernel_idle_to_first_check_s"] = time.perf_counter() - idle
    wait_for_kernel_idle(page, timeout_ms)
    seen["stub_check"] = output_text(check_cell)
    seen["setup_line"] = output_text(cell_with(page, "dataset, model = setup()"))
    shot("1_stub_check")

    stub = (Path(site) / "files" / "workshop_lib" / "exercises.py").read_text(encoding="utf-8")
    seen["editor_text"] = write_exercises_in_editor(page, solved_exercises(stub))
    shot("2_editor")
    page.locator(".lm-TabBar-tab", has_text="01_activation_dynamics").first.click()

    run_cell(page, check_cell)
    begun = time.perf_counter()
    wait_for_output(page, check_code, r"^✓ activation_increment", timeout_ms)
    times["check_after_fix_s"] = time.perf_counter() - begun
    wait_for_kernel_idle(page, timeout_ms)
    seen["fixed_check"] = output_text(check_cell)

    run_all(page)
    figure_cell = cell_with(page, "plots.activations(results)")
    figure_cell.locator(".jp-OutputArea-output img").first.wait_for(timeout=timeout_ms)
    wait_for_kernel_idle(page, timeout_ms)
    seen["activation_figures"] = figure_cell.locator(".jp-OutputArea-output img").count()
    slider = sliders(page).first
    slider.wait_for(timeout=timeout_ms)
    slider.scroll_into_view_if_needed()
    shot("3_explorer")
    before = figure_snapshot(slider)
    value_before = slider.locator(".widget-readout").first.inner_text()
    drag_slider(page, slider)
    moved = time.perf_counter()
    seen["slider_values"] = (value_before, slider.locator(".widget-readout").first.inner_text())
    deadline = moved + 60
    after = before
    while time.perf_counter() < deadline:
        after = figure_snapshot(slider)
        if after and None not in after and after != before:
            break
        page.wait_for_timeout(200)
    times["slider_to_new_figure_s"] = time.perf_counter() - moved
    seen["figure_changed"] = bool(before) and after != before
    shot("4_after_slider")
    return times, seen
