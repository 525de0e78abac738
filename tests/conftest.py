"""Shared fixtures: the real workshop dataset when it is at hand, else the demo subject.

The dataset is found by the repository's root conftest.py (./Input_data, $WORKSHOP_DATA,
../shared/Input_data, in that order; ``real_data_dir`` skips saying where it looked). Tests
that hold on any dataset in the workshop's format take ``dataset`` / ``data_dir`` /
``results`` (the real data when it is at hand, else the synthetic demo subject); tests of
the real subject's own numbers take the ``real_*`` fixtures and skip, saying why, without it.
"""

import os
import shutil
import tempfile
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def real_dataset(real_data_dir):
    from workshop_lib import load_dataset

    return load_dataset(real_data_dir)


@pytest.fixture(scope="session")
def solution_functions():
    from workshop_lib import get_model_functions

    return get_model_functions("solution")


@pytest.fixture(scope="session")
def real_results(real_dataset, solution_functions):
    from workshop_lib import simulate

    return simulate(real_dataset, solution_functions)


@pytest.fixture(scope="session")
def demo_dataset():
    """The synthetic demo subject, loaded from its cached files by load_dataset."""
    from workshop_lib import load_dataset
    from workshop_lib.data.demo import demo_data_dir

    return load_dataset(demo_data_dir())


@pytest.fixture(scope="session")
def dataset(request, real_data_found):
    """The real dataset when it is at hand, else the demo subject (tests that hold on both)."""
    if real_data_found:
        return request.getfixturevalue("real_dataset")
    return request.getfixturevalue("demo_dataset")


@pytest.fixture(scope="session")
def data_dir(request, real_data_found):
    """The real data folder when it is at hand, else the demo subject's cached folder."""
    if real_data_found:
        return request.getfixturevalue("real_data_dir")
    from workshop_lib.data.demo import demo_data_dir

    return demo_data_dir()


@pytest.fixture(scope="session")
def results(dataset, solution_functions):
    """The solution model on ``dataset``."""
    from workshop_lib import simulate

    return simulate(dataset, solution_functions)


@pytest.fixture
def run_cli(capsys):
    """``cli.main(argv)`` as the command line calls it, in this process: ``run_cli(*argv)``
    returns a ``subprocess.CompletedProcess`` with its exit code and what it printed."""
    import subprocess

    from workshop_lib import cli

    def run(*args):
        code = cli.main(list(args))
        captured = capsys.readouterr()
        return subprocess.CompletedProcess(list(args), code, captured.out, captured.err)
    return run


# --- the browser tests' Chromium (one per session) and pages (each test module defines its
# own `server`) ------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def browser():
    """The session's one Chromium (tests/browser_support.py: tests that call
    ``chromium_browser()`` get the same one), closed at the session's end."""
    import browser_support

    try:
        yield browser_support.shared_chromium()
    finally:
        browser_support.stop_chromium()


@pytest.fixture
def page(browser, server):
    """A fresh browser context (own cookies and storage) per test; its JS errors are kept;
    the server's kernels are shut down after it."""
    context = browser.new_context(viewport={"width": 1400, "height": 1100})
    page = context.new_page()
    page.js_errors = []
    page.on("pageerror", lambda error: page.js_errors.append(str(error)))
    try:
        yield page
    finally:
        context.close()
        server.shut_down_kernels()


# --- the class hub's shared environment and student release: one of each per session -------


def _public_folder(prefix):
    """A new folder under /tmp that every user may enter (the hub's users read from it)."""
    folder = tempfile.mkdtemp(prefix=prefix, dir="/tmp")
    os.chmod(folder, 0o755)
    return folder


@pytest.fixture(scope="session")
def hub_env():
    """The class's shared environment for every hub of the session: $WORKBOOK_HUB_ENV when
    set (kept), else a folder outside every home that the session's first hub/install.sh
    builds (about 40 s) and the others reuse, removed at the end."""
    if os.environ.get("WORKBOOK_HUB_ENV"):
        yield os.environ["WORKBOOK_HUB_ENV"]
        return
    folder = _public_folder("wtb-env-")
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="session")
def hub_release(real_data_dir):
    """The student release of this checkout, built once on the real data for every hub of
    the session (hub/install.sh copies it; nothing writes into it)."""
    from hub_support import build_release

    folder = Path(_public_folder("wtb-release-"))
    try:
        yield build_release(folder / "release", real_data_dir)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
