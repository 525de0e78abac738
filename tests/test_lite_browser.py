"""The workbook as a static JupyterLite site, offline in Chromium (issue 15).

Builds the site from ../shared/pyodide-0.27.7 (or $WORKSHOP_PYODIDE), serves it on 127.0.0.1,
opens notebook 01 in headless Chromium with every request off 127.0.0.1 refused, and does
exercise 1 end to end: the stub's check says "not implemented", the right function written in
the site's editor turns it to ✓, the activation figure appears and a slider changes its image.
Screenshots land in screenshots/ (not committed).
"""

import time

import pytest
from lite_support import (
    NOTEBOOK,
    PYODIDE_DIR,
    ROOT,
    cell_with,
    lite_missing_reason,
    offline_page,
    output_text,
    run_all,
    run_cell,
    serve_site,
    student_loop,
    wait_for_kernel_idle,
    wait_for_output,
    write_exercises_in_editor,
)

pytestmark = pytest.mark.slow

#: Bounds (s) that catch a hang or a broken cache, not the issue's targets (60, 30 and 2 s):
#: those are figures of benchmarks/lite.py on an idle machine, and a test that times itself
#: fails whenever other work shares the two cores (page open to kernel idle took 54 s with
#: two other jobs running).
BUILD_TARGET_S, KERNEL_IDLE_TARGET_S, CHECK_TARGET_S = 180.0, 120.0, 10.0


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    reason = lite_missing_reason()
    if reason:
        pytest.skip(reason)
    from workshop_lib.delivery.lite import build_site

    out = tmp_path_factory.mktemp("lite") / "site"
    started = time.perf_counter()
    build_site(out, pyodide_dir=PYODIDE_DIR)
    seconds = time.perf_counter() - started
    print(f"\nlite site built in {seconds:.1f} s")
    return out, seconds


def test_lite_site_builds_within_target(site):
    _, seconds = site
    assert seconds <= BUILD_TARGET_S, f"building the site took {seconds:.1f} s"


def test_exercise_1_end_to_end_offline(site):
    from browser_support import playwright_driver

    out, _ = site
    with serve_site(out) as url:
        with offline_page(playwright_driver().chromium) as (page, outside):
            times, seen = student_loop(page, url, out, screenshots=ROOT / "screenshots")
    print("\n" + ", ".join(f"{name} {value:.1f}" for name, value in times.items()))
    assert outside == [], f"the page asked for something off 127.0.0.1: {outside[:5]}"
    assert "not implemented" in seen["stub_check"], seen["stub_check"]
    # The subject posed as recorded in the browser too, by the geometry the site carries.
    assert "posed by the recording's convention" in seen["setup_line"], seen["setup_line"]
    assert "shipped with the workbook" in seen["setup_line"], seen["setup_line"]
    assert seen["fixed_check"].startswith("✓ activation_increment"), seen["fixed_check"]
    assert seen["activation_figures"] >= 1
    assert seen["slider_values"][0] != seen["slider_values"][1], seen["slider_values"]
    assert seen["figure_changed"], "moving the slider did not change its figure"
    assert times["page_open_to_kernel_idle_s"] <= KERNEL_IDLE_TARGET_S, times
    assert times["check_after_fix_s"] <= CHECK_TARGET_S, times


#: What the README says the first visit downloads (bytes the server sent until notebook 01's
#: kernel is idle): 62 MB when measured. A site that grows or shrinks by more than this
#: fraction makes the README's figure wrong.
FIRST_VISIT_BYTES, FIRST_VISIT_SPREAD = 62e6, 0.12
#: What the site must never show a student (it came at the first figure of every kernel).
FONT_CACHE_WARNING = "building the font cache"


def open_workbook_file(page, folder, name):
    """In the file browser: go to the site's root, open ``folder``, select ``name``."""
    page.locator(".jp-BreadCrumbs-home").first.click()
    page.locator(".jp-DirListing-item", has_text=folder).first.dblclick()
    item = page.locator(".jp-DirListing-item", has_text=name).first
    item.wait_for(timeout=60_000)
    return item


def running_kernels(page):
    """The number of running kernels the status bar shows (its running-sessions item)."""
    return page.evaluate("""() => {
        const bar = '.jp-StatusBar-Item';
        const item = [...document.querySelectorAll(bar + ' [title], ' + bar)]
            .find(e => /kernel/i.test(e.getAttribute('title') || ''));
        return item ? parseInt(item.innerText.replace(/\\D+/g, ' ').trim().split(' ').pop()) : -1;
    }""")


def test_hand_in_restart_and_closing_offline(site, tmp_path):
    """As a student in the site: the first visit's size, the whole exercises.py written in
    the editor, Kernel > Restart then the check cell alone (one line), hand-in by
    right-click > Download graded by the real grader, no font-cache warning, and closing the
    notebook's tab shuts its kernel."""
    import subprocess
    import sys

    from browser_support import playwright_driver
    from lite_support import (
        NOTEBOOK,
        cell_with,
        output_text,
        run_all,
        run_cell,
        wait_for_kernel_idle,
        wait_for_output,
        write_exercises_in_editor,
    )

    out, _ = site
    timeout_ms = 600_000      # two shared cores: a kernel took up to 220 s to start here
    served = []
    solved = (ROOT / "solutions" / "exercises.py").read_text(encoding="utf-8")
    shots = ROOT / "screenshots"
    shots.mkdir(exist_ok=True)
    with serve_site(out, served) as url:
        with offline_page(playwright_driver().chromium) as (page, outside):
            page.goto(f"{url}/lab/index.html?path={NOTEBOOK}", wait_until="domcontentloaded")
            page.locator(".jp-Notebook .jp-Cell").first.wait_for(timeout=timeout_ms)
            wait_for_kernel_idle(page, timeout_ms)
            first_visit = sum(size for _, size in served)

            write_exercises_in_editor(page, solved)
            page.locator(".lm-TabBar-tab", has_text="01_activation_dynamics").first.click()
            page.locator(".lm-MenuBar-itemLabel", has_text="Kernel").first.click()
            page.locator(".lm-Menu-item:not(.lm-mod-disabled) .lm-Menu-itemLabel",
                         has_text="Restart Kernel").first.click()
            page.locator(".jp-Dialog .jp-mod-accept").first.click()
            page.wait_for_timeout(2000)
            wait_for_kernel_idle(page, timeout_ms)
            code = 'check("activation_increment")'
            check_cell = cell_with(page, code)
            run_cell(page, check_cell)           # nothing else ran in this kernel
            wait_for_output(page, code, r"^[✓✗] activation_increment", timeout_ms)
            wait_for_kernel_idle(page, timeout_ms)
            after_restart = output_text(check_cell)
            page.screenshot(path=str(shots / "lite_5_check_after_restart.png"))

            run_all(page)
            figure_cell = cell_with(page, "plots.activations(results)")
            figure_cell.locator(".jp-OutputArea-output img").first.wait_for(timeout=timeout_ms)
            wait_for_kernel_idle(page, timeout_ms)
            notebook_text = page.locator(".jp-Notebook").first.inner_text()

            item = open_workbook_file(page, "workshop_lib", "exercises.py")
            item.click(button="right")
            page.screenshot(path=str(shots / "lite_6_download_menu.png"))
            with page.expect_download(timeout=60_000) as download:
                page.locator(".lm-Menu-item:not(.lm-mod-disabled) .lm-Menu-itemLabel",
                             has_text="Download").first.click()
            handed_in = tmp_path / "submissions" / "student_a" / "exercises.py"
            handed_in.parent.mkdir(parents=True)
            download.value.save_as(handed_in)

            kernels_open = running_kernels(page)
            page.locator(".lm-TabBar-tab", has_text="01_activation_dynamics").locator(
                ".lm-TabBar-tabCloseIcon").first.click()
            dialog = page.locator(".jp-Dialog")
            page.wait_for_timeout(1000)
            if dialog.count():                   # unsaved outputs: the student discards them
                dialog.locator("button", has_text="Discard").first.click()
            deadline = time.monotonic() + 60
            while running_kernels(page) != 0 and time.monotonic() < deadline:
                page.wait_for_timeout(500)
            kernels_closed = running_kernels(page)
            page.screenshot(path=str(shots / "lite_7_tab_closed.png"))

    print(f"\nfirst visit {first_visit / 1e6:.1f} MB; check after restart: {after_restart!r}")
    assert outside == [], f"the page asked for something off 127.0.0.1: {outside[:5]}"
    assert abs(first_visit - FIRST_VISIT_BYTES) <= FIRST_VISIT_SPREAD * FIRST_VISIT_BYTES, \
        f"the first visit downloads {first_visit / 1e6:.1f} MB; the README says 62 MB"
    lines = after_restart.strip().splitlines()
    # The verdict, and the check's note of when exercises.py was saved: no NameError.
    assert lines[0].startswith("✓ activation_increment"), after_restart
    assert all(line.startswith("note: ") for line in lines[1:]), after_restart
    assert FONT_CACHE_WARNING not in notebook_text
    assert handed_in.read_text(encoding="utf-8") == solved
    graded = tmp_path / "graded"
    result = subprocess.run([sys.executable, "-m", "workshop_lib", "grade",
                             str(handed_in.parents[1]), "--out", str(graded), "--no-progress"],
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    import csv

    with open(graded / "gradebook.csv", newline="") as handle:
        (row,) = list(csv.DictReader(handle))
    assert row["student"] == "student_a" and float(row["percent"]) == 100, row
    assert kernels_open == 1 and kernels_closed == 0, (kernels_open, kernels_closed)


def test_a_loop_in_the_site_stops_at_the_checks_limit_and_edits_autosave(site):
    """Issue 35, items 3 and 8, in the site as a student works: the first cell shows no
    stray value, an edit of exercises.py not saved with Ctrl+S is autosaved (the site has
    JupyterLab's 5 s autosave), and an endless loop in it becomes the check's one line after
    its 15 s limit (the browser's Python cannot be interrupted: the check stops it itself)."""
    from browser_support import playwright_driver

    out, _ = site
    timeout_ms = 600_000
    stub = (out / "files" / "workshop_lib" / "exercises.py").read_text(encoding="utf-8")
    endless = stub.replace("def activation_increment(emg, a, dt):",
                           "def activation_increment(emg, a, dt):\n    while True:\n"
                           "        pass", 1)
    assert endless != stub
    with serve_site(out) as url:
        with offline_page(playwright_driver().chromium) as (page, outside):
            page.goto(f"{url}/lab/index.html?path={NOTEBOOK}", wait_until="domcontentloaded")
            page.locator(".jp-Notebook .jp-Cell").first.wait_for(timeout=timeout_ms)
            wait_for_kernel_idle(page, timeout_ms)
            check_code = 'check("activation_increment")'
            run_all(page)
            wait_for_output(page, check_code, r"^[✓✗] activation_increment", timeout_ms)
            wait_for_kernel_idle(page, timeout_ms)
            first = page.locator(".jp-Notebook .jp-CodeCell").first
            assert "True" not in output_text(first).splitlines(), output_text(first)
            # The edit, typed and not saved: the site's autosave writes it within seconds
            # (the helper waits until the tab is no longer dirty, 30 s at most).
            write_exercises_in_editor(page, endless, timeout_ms=30_000, save=False)
            page.locator(".lm-TabBar-tab", has_text="01_activation_dynamics").first.click()
            check_cell = cell_with(page, check_code)
            started = time.perf_counter()
            run_cell(page, check_cell)
            wait_for_output(page, check_code, r"did not finish within 15 s", 180_000)
            stopped_after = time.perf_counter() - started
            text = output_text(check_cell)
            page.screenshot(path=str(ROOT / "screenshots" / "lite_loop_stopped.png"))
    assert outside == [], outside[:5]
    assert text.startswith("✗ activation_increment"), text
    assert stopped_after >= 15, stopped_after
