"""Benchmark: the workbook as a static JupyterLite site (issue 15).

    python benchmarks/lite.py [--json] [--data DIR] [--runs N]

Figures: building the site (target 60 s), page open to kernel idle in headless Chromium
(target 30 s), kernel idle to the first check result (Run All on notebook 01 with the stub:
ipywidgets from the site, the imports, loading the data, the check), and the check after the
fix (target 2 s), each over --runs fresh browser profiles (nothing cached). Needs a Pyodide
0.27.7 folder (../shared/pyodide-0.27.7 or $WORKSHOP_PYODIDE), requirements-lite.txt and
Debian's chromium; without them it exits with code 3 and says why (report.py: not run).
"""

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from _common import NOT_RUN_EXIT, Figure, report  # noqa: E402
from lite_support import (  # noqa: E402
    PYODIDE_DIR,
    lite_missing_reason,
    offline_page,
    serve_site,
    student_loop,
)


def _figure(name, samples, target, unit="s", note=""):
    return Figure(name, statistics.median(samples), min(samples), max(samples), len(samples),
                  unit, target, note)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="dataset to put in the site (default: the loader's own)")
    parser.add_argument("--runs", type=int, default=2, help="browser runs (default: 2)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    reason = lite_missing_reason()
    if reason:
        print(f"skipped: {reason}", file=sys.stderr)
        sys.exit(NOT_RUN_EXIT)
    from playwright.sync_api import sync_playwright

    from workshop_lib.delivery.lite import build_site

    with tempfile.TemporaryDirectory() as scratch:
        site = Path(scratch) / "site"
        started = time.perf_counter()
        build_site(site, pyodide_dir=PYODIDE_DIR, data_dir=args.data)
        build = [time.perf_counter() - started]
        runs = {}
        with sync_playwright() as playwright, serve_site(site) as url:
            for _ in range(args.runs):
                with offline_page(playwright.chromium) as (page, outside):
                    times, seen = student_loop(page, url, site)
                if outside:
                    sys.exit(f"error: the page asked for something off 127.0.0.1: {outside[0]}")
                for name, value in times.items():
                    runs.setdefault(name, []).append(value)
    figures = [
        _figure("build the site (python -m workshop_lib lite)", build, 60.0),
        _figure("page open to kernel idle (Chromium, empty profile)",
                runs["page_open_to_kernel_idle_s"], 30.0),
        _figure("kernel idle to first check result (Run All, notebook 01, stub)",
                runs["kernel_idle_to_first_check_s"], None,
                note="ipywidgets install, imports, data, the check"),
        _figure("check after the fix, in the browser", runs["check_after_fix_s"], 2.0),
        _figure("slider move to new figure, in the browser", runs["slider_to_new_figure_s"],
                None),
    ]
    report(figures)


if __name__ == "__main__":
    main()
