"""The notebooks as a student meets them: JupyterLab in a real (headless) Chromium.

A JupyterLab server from this environment serves a temporary copy of ``notebooks/`` (so no
output is ever written into the committed files), its kernels in solution mode
(``WORKSHOP_MODEL=solution``) on the data the loader finds (the real dataset when
WORKSHOP_DATA points at it, else the synthetic demo subject). For each notebook the test runs
Run > Run All Cells, waits for the kernel to go idle, and checks that every code cell ran,
that no cell shows an exception, that the sliders are live ipywidgets (not a text repr), and
that moving each slider with the keyboard redraws its plot. Screenshots go to
``screenshots/`` (gitignored).

A generated probe notebook first shows that these checks catch what they look for: a raised
exception, a failed check's "✗" line and a slider printed as text are reported, a warning is
not, and a slider's plot is seen to change.

Skipped, with the reason, where Debian's chromium or the playwright package is missing.
"""

import time
from pathlib import Path

import browser_support as lab
import nbformat
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SCREENSHOTS = REPO_ROOT / "screenshots"
NOTEBOOKS = ["01_activation_dynamics.ipynb", "03_force_length.ipynb"]
RUN_ALL_TIMEOUT_MS = 240_000     # the notebooks simulate the full recording
REDRAW_TIMEOUT_S = 20.0

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(lab.chromium_missing_reason() is not None,
                       reason=lab.chromium_missing_reason() or ""),
]


@pytest.fixture(scope="module")
def lab_root(tmp_path_factory):
    """A served folder: a copy of notebooks/ and a generated probe notebook."""
    root = tmp_path_factory.mktemp("lab-root")
    if (REPO_ROOT / "notebooks").is_dir():
        lab.copy_tree(REPO_ROOT / "notebooks", root / "notebooks")
    write_probe_notebook(root / "probe.ipynb")
    return root


@pytest.fixture(scope="module")
def server(lab_root, tmp_path_factory):
    with lab.jupyterlab_server(lab_root, tmp_path_factory.mktemp("lab-state"),
                               {"WORKSHOP_MODEL": "solution"}) as running:
        yield running


# `browser` and `page`: tests/conftest.py's fixtures, on this module's `server`.


def write_probe_notebook(path):
    slider_cell = "\n".join([
        "import ipywidgets as widgets, matplotlib.pyplot as plt, numpy as np",
        "frequency = widgets.FloatSlider(value=1.0, min=0.5, max=3.0, step=0.1,",
        "                                description='frequency')",
        "plot = widgets.Output()",
        "def redraw(change=None):",
        "    with plot:",
        "        plot.clear_output(wait=True)",
        "        x = np.linspace(0, 6, 200)",
        "        plt.figure(figsize=(4, 3)); plt.plot(x, np.sin(frequency.value * x)); plt.show()",
        "frequency.observe(redraw, 'value'); redraw()",
        "widgets.VBox([frequency, plot])",
    ])
    notebook = nbformat.v4.new_notebook(metadata={"kernelspec": {
        "name": "python3", "display_name": "Python 3", "language": "python"}})
    notebook.cells = [
        nbformat.v4.new_code_cell(slider_cell),
        nbformat.v4.new_code_cell("import warnings; warnings.warn('a warning is not an error')"),
        nbformat.v4.new_code_cell("print(repr(frequency))  # what a slider shows without widgets"),
        nbformat.v4.new_code_cell("print('✗ a check that fails, as the workbook prints it')"),
        nbformat.v4.new_code_cell("raise ValueError('the probe fails here on purpose')"),
        nbformat.v4.new_code_cell("print('never reached')"),
    ]
    nbformat.write(notebook, path)


def run_notebook(page, server, relative_path):
    """Open, Run All Cells, wait for idle, save (the temporary copy); return what the saved
    file holds: (code cells, cells that ran, error outputs)."""
    lab.open_notebook(page, server, relative_path)
    lab.run_all_cells(page, RUN_ALL_TIMEOUT_MS)
    lab.dismiss_notifications(page)
    lab.save_notebook(page)
    return lab.saved_notebook_problems(server, relative_path)


def wait_until(condition, timeout_s, page):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        page.wait_for_timeout(250)
    return False


def move_and_wait_for_redraw(page, slider):
    """Nudge ``slider`` with the keyboard (leftwards if it sits at its maximum).

    Returns its value before and after, and whether its cell's figure changed within
    REDRAW_TIMEOUT_S.
    """
    def readable_snapshot():
        snapshot = lab.figure_snapshot(slider)
        return snapshot if snapshot and None not in snapshot else None

    before_value = lab.slider_value(slider)
    wait_until(lambda: readable_snapshot() is not None, REDRAW_TIMEOUT_S, page)
    before_plot = readable_snapshot()
    # One press first, repeated until the slider answers: on a loaded machine the first
    # presses can reach the handle before the widget listens (CI saw five presses and the
    # fallback's five all lost); then the other four, so that the step is still five presses.
    deadline = time.monotonic() + REDRAW_TIMEOUT_S
    key = "ArrowRight"
    while lab.slider_value(slider) == before_value and time.monotonic() < deadline:
        lab.nudge_slider(slider, presses=1, key=key)
        if not wait_until(lambda: lab.slider_value(slider) != before_value, 2.0, page):
            key = "ArrowLeft" if key == "ArrowRight" else "ArrowRight"   # at its maximum?
    if lab.slider_value(slider) != before_value:
        lab.nudge_slider(slider, presses=4, key=key)
    redrawn = wait_until(lambda: readable_snapshot() not in (None, before_plot),
                         REDRAW_TIMEOUT_S, page)
    return before_value, lab.slider_value(slider), redrawn


def screenshot(page, name):
    SCREENSHOTS.mkdir(exist_ok=True)
    path = SCREENSHOTS / name
    page.screenshot(path=str(path))
    return path


def test_probe_notebook_proves_the_checks(page, server):
    code_cells, ran, saved_errors = run_notebook(page, server, "probe.ipynb")

    assert (code_cells, ran) == (6, 5)    # Run All stops at the failing cell
    assert saved_errors == ["cell 5: ValueError: the probe fails here on purpose"]
    warning = page.locator(f"{lab.CURRENT_NOTEBOOK} {lab.ERROR_OUTPUT}",
                           has_text="UserWarning: a warning is not an error")
    assert warning.count() == 1        # shown on stderr, yet not counted below
    shown = lab.error_outputs(page)
    assert len(shown) == 2, shown
    assert shown[0].startswith("✗ a check that fails")
    assert "the probe fails here on purpose" in shown[1]
    assert [text.split("(")[0] for text in lab.text_widget_reprs(page)] == ["FloatSlider"]
    sliders = lab.sliders(page)
    assert sliders.count() == 1
    old, new, redrawn = move_and_wait_for_redraw(page, sliders.first)
    assert (old, new, redrawn) == ("1.00", "1.50", True)


@pytest.mark.parametrize("notebook", NOTEBOOKS)
def test_notebook_runs_with_live_sliders(page, server, notebook):
    assert (REPO_ROOT / "notebooks" / notebook).is_file(), f"notebooks/{notebook} is missing"
    stem = Path(notebook).stem
    code_cells, executed, saved_errors = run_notebook(page, server, f"notebooks/{notebook}")

    errors = saved_errors + lab.error_outputs(page)
    sliders = lab.sliders(page)
    if sliders.count():
        sliders.first.scroll_into_view_if_needed()
    shot = screenshot(page, f"{stem}-after-run.png")
    assert executed == code_cells > 0, (
        f"{notebook}: only {executed} of {code_cells} code cells ran (see {shot})")
    assert errors == [], f"{notebook} shows errors (see {shot}):\n" + "\n\n".join(errors)
    assert lab.text_widget_reprs(page) == [], f"{notebook}: a widget is shown as text"
    assert sliders.count() > 0, f"{notebook}: no slider widget rendered (see {shot})"

    for index in range(sliders.count()):
        slider = sliders.nth(index)
        old, new, redrawn = move_and_wait_for_redraw(page, slider)
        shot = screenshot(page, f"{stem}-slider-{index + 1}-moved.png")
        assert new != old, f"{notebook}: slider {index + 1} did not move (see {shot})"
        assert redrawn, (f"{notebook}: moving slider {index + 1} from {old} to {new} did not "
                         f"change its plot within {REDRAW_TIMEOUT_S:.0f} s (see {shot})")
    assert lab.error_outputs(page) == [], f"{notebook}: moving the sliders raised an error"
    assert page.js_errors == [], f"{notebook}: JavaScript errors: {page.js_errors}"
