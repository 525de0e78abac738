"""Session-wide test settings, for tests/ and the notebooks alike: where the workshop's
dataset is, and which tests are slow.

The dataset is looked for where the README puts it: ``./Input_data`` first, then
``$WORKSHOP_DATA``, then ``../shared/Input_data`` beside the repository (developer machines and
CI). The first folder holding all nine files is exported as ``WORKSHOP_DATA`` for the whole
session, so kernels and subprocesses read the same data. Tests that need it and find none skip
with :data:`DATA_MISSING`, which says where it looked.

Slow tests (nbval of every notebook, the browser, the fresh clone, the release, grading a
class, OpenSim) are marked ``slow``; ``python -m pytest`` leaves them out (``-m "not slow"``
in pyproject.toml) and ``python -m pytest -m slow`` runs them; ``.ci/run`` runs both.
"""

import os
import sys
from pathlib import Path

import pytest

# jsonschema, which nbformat and Jupyter's packages import, builds about 35 Earley parsers of
# the optional rfc3987-syntax package at import (3 s on this project's 2-core machines), for
# the "iri" string format that no notebook or Jupyter schema uses (python-jsonschema/jsonschema
# issue 1428). The test process goes without it: jsonschema then leaves that one format
# unchecked. nbval's plugin, which imports nbformat at start-up, is loaded only by the nbval
# runs that need it (pyproject.toml's addopts: -p no:nbval).
sys.modules.setdefault("rfc3987_syntax", None)
# One BLAS thread, as the command line runs (workshop_lib/__main__.py says why: the model's
# matrix products are small), set before any test module imports numpy: OpenBLAS's second
# thread only spun, and its CPU counted in the default run's minute.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

REPO_ROOT = Path(__file__).resolve().parent
#: The nine files of a data folder (workshop_lib.data.formats.REQUIRED_FILES, without
#: importing the package before pytest has set up).
REQUIRED_FILES = ("Muscle_list.mat", "Muscle_properties.mat", "time.mat", "lMT.mat",
                  "L_flex.mat", "L_dev.mat", "Raw_EMG.mat", "FlexionMVC.mat",
                  "ExtensionMVC.mat")


def _holds_dataset(folder):
    return folder is not None and all((folder / name).is_file() for name in REQUIRED_FILES)


def _candidates():
    env = os.environ.get("WORKSHOP_DATA")
    return [("./Input_data", REPO_ROOT / "Input_data"),
            ("$WORKSHOP_DATA", Path(env) if env else None),
            ("../shared/Input_data", REPO_ROOT.parent / "shared" / "Input_data")]


def _describe(label, folder):
    if folder is None:
        return f"{label} (unset)"
    return f"{label} ({folder}: {'incomplete' if folder.exists() else 'absent'})"


CANDIDATES = _candidates()
REAL_DATA_DIR = next((folder for _, folder in CANDIDATES if _holds_dataset(folder)), None)
#: The skip message of a test that needs the real dataset.
DATA_MISSING = ("the workshop's dataset was not found: looked in "
                + ", ".join(_describe(label, folder) for label, folder in CANDIDATES)
                + " for its nine files")
if REAL_DATA_DIR is not None:
    os.environ["WORKSHOP_DATA"] = str(REAL_DATA_DIR)


#: Where the fast set's temporary folders go when the machine has a memory file system: its
#: tests write about 850 MB (copies of the dataset, cache entries) and the next run deletes
#: them, which on a disk mounted with ``discard`` (as this project's machines are) took
#: seconds of the default run's minute. In memory both cost next to nothing.
MEMORY_TEMP_ROOT = Path("/dev/shm")
#: The free space it must have (bytes): a container's /dev/shm is often 64 MB.
MEMORY_TEMP_NEEDED = 2 * 1024 ** 3


def _memory_temp_root_usable():
    try:
        status = os.statvfs(MEMORY_TEMP_ROOT)
    except OSError:
        return False
    return (os.access(MEMORY_TEMP_ROOT, os.W_OK)
            and status.f_bavail * status.f_frsize >= MEMORY_TEMP_NEEDED)


def pytest_configure(config):
    """The default run (``-m 'not slow'``, no ``--basetemp`` given) keeps its temporary
    folders in memory (:data:`MEMORY_TEMP_ROOT`, where it has 2 GB free), one folder per
    run, removed when every test passed and kept, with a line saying where, when one failed.
    The slow set (kernels, the release, the JupyterLite site, copies of whole environments)
    stays on disk."""
    if (config.option.basetemp or config.option.markexpr != "not slow"
            or not _memory_temp_root_usable()):
        return
    import tempfile

    config.option.basetemp = tempfile.mkdtemp(prefix=f"pytest-{os.getuid()}-",
                                              dir=MEMORY_TEMP_ROOT)
    config._workbook_memory_basetemp = config.option.basetemp


def pytest_sessionfinish(session, exitstatus):
    folder = getattr(session.config, "_workbook_memory_basetemp", None)
    if folder is None:
        return
    import shutil

    if exitstatus != 0:
        print(f"\nthe failed tests' temporary folders are kept in {folder}", file=sys.stderr)
    else:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """The notebooks' nbval cells are slow end-to-end tests (a kernel per notebook)."""
    for item in items:
        if item.path.suffix == ".ipynb":
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def real_data_found():
    """True when the workshop's dataset was found (see the module docstring)."""
    return REAL_DATA_DIR is not None


@pytest.fixture(scope="session")
def real_data_dir():
    """The workshop's data folder; skips, saying where it looked, when there is none."""
    if REAL_DATA_DIR is None:
        pytest.skip(DATA_MISSING)
    return REAL_DATA_DIR
