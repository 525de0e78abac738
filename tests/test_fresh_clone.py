"""The workbook on a fresh clone with no data (tests/fresh_clone.sh): the README's students'
install alone (JupyterLab and the workbook, no test tool), ``run`` on the demo subject, the
JupyterLite build from its own install command, and the fast tests, all with no ../shared
and no WORKSHOP_DATA.

Slow: one new virtual environment (the students' install, then the JupyterLite one) and the
fast set on the clone. What .ci/run already is (a fresh clone, the README's dev install, the
whole suite with the data) it does not repeat. Inside the clone WORKBOOK_FRESH_CLONE=1 is
set, and this test skips there rather than cloning again.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from workshop_lib.data.demo import DEMO_NOTE

SCRIPT = Path(__file__).resolve().parent / "fresh_clone.sh"
TIMEOUT_S = 1800


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("WORKBOOK_FRESH_CLONE") == "1",
                    reason="already inside tests/fresh_clone.sh's clone: not cloning again")
@pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")
def test_readme_commands_work_on_a_fresh_clone_without_data():
    # The fast set runs with this interpreter's test tools (requirements-dev.txt).
    completed = subprocess.run(["bash", str(SCRIPT)], capture_output=True, text=True,
                               timeout=TIMEOUT_S, env=dict(os.environ, TEST_PYTHON=sys.executable))
    # pip's index warnings would fill the message: keep the lines that say what failed.
    stderr = "\n".join(line for line in completed.stderr.splitlines()
                       if not line.startswith("WARNING: Location"))
    assert completed.returncode == 0, (f"stdout (end):\n{completed.stdout[-8000:]}\n"
                                       f"stderr (end):\n{stderr[-3000:]}")
    assert DEMO_NOTE in completed.stdout
    assert "fresh-clone: passed" in completed.stdout
