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
    PYODIDE_DIR,
    ROOT,
    lite_missing_reason,
    offline_page,
    serve_site,
    student_loop,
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
    from playwright.sync_api import sync_playwright

    out, _ = site
    with sync_playwright() as playwright, serve_site(out) as url:
        with offline_page(playwright.chromium) as (page, outside):
            times, seen = student_loop(page, url, out, screenshots=ROOT / "screenshots")
    print("\n" + ", ".join(f"{name} {value:.1f}" for name, value in times.items()))
    assert outside == [], f"the page asked for something off 127.0.0.1: {outside[:5]}"
    assert "not implemented" in seen["stub_check"], seen["stub_check"]
    assert seen["fixed_check"].startswith("✓ activation_increment"), seen["fixed_check"]
    assert seen["activation_figures"] >= 1
    assert seen["slider_values"][0] != seen["slider_values"][1], seen["slider_values"]
    assert seen["figure_changed"], "moving the slider did not change its figure"
    assert times["page_open_to_kernel_idle_s"] <= KERNEL_IDLE_TARGET_S, times
    assert times["check_after_fix_s"] <= CHECK_TARGET_S, times
