"""nbval set-up for a notebook's run: tests/test_notebooks.py copies this file, as
``conftest.py``, with the two sanitizers into the temporary folder that holds the notebook with
its expected outputs merged in (``teaching/notebook_files.with_expected_outputs``), then runs
``pytest --nbval-lax`` there. It is not a conftest of tests/ (pytest never loads it there).

* Kernels start in solution mode (``WORKSHOP_MODEL=solution``) with matplotlib's inline
  backend, whatever the caller's environment says (CI exports ``MPLBACKEND=Agg``); the
  variables are set only while nbval starts a notebook's kernel, so tests elsewhere in the
  same session keep their own defaults.
* Data: the real workshop dataset, as the repository's root conftest.py found it
  (``./Input_data``, ``$WORKSHOP_DATA``, ``../shared/Input_data``) and exported it, which
  ``setup()`` poses by the recording's convention (with the wrist model's geometry shipped
  with the workbook, as on a fresh clone; msk's OpenSim copy where one was built). The stored
  outputs of the ``# NBVAL_CHECK_OUTPUT`` cells were computed on that posed subject, so there
  they are compared strictly (only memory addresses are sanitized, ``nbval_sanitize.cfg``).
  The copy's kernel reads the data folder from ``WORKSHOP_DATA``, which the session's root
  conftest.py exported.
* Without the real data the loader falls back on the synthetic demo subject: every cell must
  still run without error and the checked cells must print the same lines, but their numbers
  are masked (``nbval_sanitize_demo_data.cfg`` is added) and the run says so.
"""

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
SANITIZE_FILE = HERE / "nbval_sanitize.cfg"
DEMO_SANITIZE_FILE = HERE / "nbval_sanitize_demo_data.cfg"
#: Environment of every notebook kernel that nbval starts.
KERNEL_ENVIRONMENT = {
    "WORKSHOP_MODEL": "solution",
    "MPLBACKEND": "module://matplotlib_inline.backend_inline",
}
DEMO_MESSAGE = ("notebooks: the workshop's dataset is absent, so they run on the synthetic demo "
                "subject; every cell must run, but the numbers of the checked cells are masked "
                "(their stored outputs hold the real data's values)")



def real_data_for_kernels():
    """True when the kernels' setup() reads the real workshop files: it poses them by the
    recording's convention (msk's OpenSim copy where one was built, else the geometry shipped
    with the workbook), the subject the stored outputs were made on."""
    from workshop_lib.data import PROJECT_DATA_DIR, REQUIRED_FILES

    folder = Path(os.environ.get("WORKSHOP_DATA") or PROJECT_DATA_DIR)
    return all((folder / name).is_file() for name in REQUIRED_FILES)


def pytest_configure(config):
    if not hasattr(config.option, "nbval_sanitize_with"):
        return  # nbval is not installed: no notebook is collected anyway
    config.stash[_REAL_DATA] = real = real_data_for_kernels()
    if config.option.nbval_sanitize_with is not None:
        return  # the caller chose a sanitizer on the command line
    if real:
        config.option.nbval_sanitize_with = str(SANITIZE_FILE)
        return
    # nbval reads a single sanitizer file: join them into a temporary one.
    # (The demo file's keys continue the section before it: it goes right after the first.)
    parts = [SANITIZE_FILE, DEMO_SANITIZE_FILE]
    handle, combined = tempfile.mkstemp(prefix="nbval_sanitize_", suffix=".cfg")
    with os.fdopen(handle, "w") as out:
        out.write("\n".join(part.read_text() for part in parts))
    config.option.nbval_sanitize_with = combined
    config.add_cleanup(lambda: os.unlink(combined))


_REAL_DATA = pytest.StashKey[bool]()


def pytest_report_header(config):
    if _REAL_DATA in config.stash and not config.stash[_REAL_DATA]:
        return DEMO_MESSAGE


def pytest_terminal_summary(terminalreporter, config):
    if _REAL_DATA in config.stash and not config.stash[_REAL_DATA]:
        terminalreporter.write_line(DEMO_MESSAGE)


@contextmanager
def _environment(variables):
    saved = {name: os.environ.get(name) for name in variables}
    os.environ.update(variables)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item):
    # nbval starts a notebook's kernel while setting up its first cell: give it our variables.
    with _environment(KERNEL_ENVIRONMENT):
        yield
