"""The trust boundary on its own (issue 23, findings 3 and 6; THREAT_MODEL.md, "Trust
boundary" and "Bytes and names"): a submission's bytes are read and compiled only in the
limited inspection child, so what a hostile zip or source costs the grader process itself
stays bounded; every entry of SUBMISSIONS is one row, whatever its name or kind.

Each memory test has its control: the same bytes handled the old way (``ast.parse`` or
``zipfile`` in the process itself) cost what the issue measured, so the bound is not met
by an attack that costs nothing.
"""

import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import pytest
from bytes_attack_support import LONG_LIST, long_list_zip, many_entries_zip, measure

from workshop_lib.grading.statuses import Status
from workshop_lib.grading.submissions import (
    MAX_ZIP_ENTRIES,
    Submission,
    find_submissions,
    locate_source,
)
from workshop_lib.grading.untrusted import (
    INSPECT_MEMORY_MB,
    INSPECT_WALL_S,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
SOLUTION = (REPO_ROOT / "solutions" / "exercises.py").read_bytes()
#: How much the grader process may grow while a hostile submission is inspected (MB).
GRADER_GROWTH_MB = 30
LOCATE = ("from pathlib import Path\n"
          "from workshop_lib.grading.submissions import Submission, locate_source\n")


def _located(path):
    return (f"found = locate_source(Submission('attacker', Path({str(path)!r})))\n"
            f"result = (str(found.status), found.problem[:200], len(found.source or b''))")


#: The same, with the child confined as ``grade`` runs it (a sandbox site of its own).
LOCATE_CONFINED = LOCATE + ("from workshop_lib.grading.site import SandboxSite\n"
                            "site = SandboxSite()\n")


def _located_confined(path):
    return (f"found = locate_source(Submission('attacker', Path({str(path)!r})), site, "
            f"site.next_uid())\nsite.close()\n"
            f"result = (str(found.status), found.problem[:200], len(found.source or b''))")


@pytest.mark.slow
@pytest.mark.parametrize("confined", [False, True], ids=["rlimits-only", "confined"])
def test_long_lists_cost_the_child_not_the_grader(tmp_path, confined):
    if confined and not shutil.which("bwrap"):
        pytest.skip("the confined child needs bubblewrap")
    archive = long_list_zip(tmp_path / "attacker.zip")
    assert archive.stat().st_size < 70 * 1024
    figures = (measure(LOCATE_CONFINED, _located_confined(archive)) if confined
               else measure(LOCATE, _located(archive)))
    status, problem, size = eval(figures["result"])
    assert status == Status.SYNTAX_ERROR and "too deeply nested or too large" in problem
    assert size == len(LONG_LIST)
    assert figures["peak_mb"] - figures["setup_peak_mb"] < GRADER_GROWTH_MB, figures
    assert figures["children_peak_mb"] <= INSPECT_MEMORY_MB + 10, figures
    assert figures["seconds"] < INSPECT_WALL_S, figures


@pytest.mark.slow
def test_control_the_parser_in_the_grader_would_cost_hundreds_of_mb():
    """The old grader's ast.parse of one of those files: past 400 MB (stopped there)."""
    figures = measure("import ast\nsource = b'x = [' + b'1,' * (1024 * 1024 - 8) + b']'",
                      "ast.parse(source)", memory_limit_mb=600)
    assert figures["peak_mb"] - figures["setup_peak_mb"] > 300, figures


@pytest.mark.slow
def test_a_zip_listing_600000_entries_is_refused_from_its_end_record(tmp_path):
    archive = many_entries_zip(tmp_path / "attacker.zip")
    figures = measure(LOCATE, _located(archive))
    status, problem, _ = eval(figures["result"])
    assert status == Status.MISSING_FILE
    assert f"lists 600000 entries (at most {MAX_ZIP_ENTRIES})" in problem
    assert figures["peak_mb"] - figures["setup_peak_mb"] < GRADER_GROWTH_MB, figures
    assert figures["children_peak_mb"] < 100 and figures["seconds"] < 10, figures
    # A zip whose end record understates its directory: the directory's size says it.
    liar = many_entries_zip(tmp_path / "liar.zip", claimed=5)
    found = locate_source(Submission("liar", liar))
    assert found.status == Status.MISSING_FILE and "central directory is" in found.problem


@pytest.mark.slow
def test_a_zip_that_understates_its_entries_is_counted_again(tmp_path):
    """50 000 entries in a 3 MB directory whose end records claim 5: zipfile reads it in
    the child (within its limits), and the list is refused by its own length."""
    liar = many_entries_zip(tmp_path / "liar.zip", entries=50_000, claimed=5)
    found = locate_source(Submission("liar", liar))
    assert found.status == Status.MISSING_FILE, found
    assert "lists 50000 entries" in found.problem


@pytest.mark.slow
def test_control_zipfile_in_the_grader_would_read_the_whole_directory(tmp_path):
    archive = many_entries_zip(tmp_path / "attacker.zip", entries=200_000)
    figures = measure("import zipfile", f"result = len(zipfile.ZipFile({str(archive)!r})"
                                        f".infolist())")
    assert figures["result"] == "200000"
    assert figures["peak_mb"] - figures["setup_peak_mb"] > 80, figures


def _entries(root):
    """A class of one of each kind of bad entry beside two good ones."""
    (root / "alice").mkdir()
    (root / "alice" / "exercises.py").write_bytes(SOLUTION)
    with zipfile.ZipFile(root / "alice.Zip", "w") as archive:
        archive.writestr("exercises.py", SOLUTION)
    os.mkdir(os.fsencode(root) + b"/caf\xe9")
    os.mkfifo(root / "piped.zip")
    os.symlink(root / "alice", root / "linked")
    (root / "=HYPERLINK(1)").mkdir()
    (root / "=HYPERLINK(1)" / "exercises.py").write_bytes(SOLUTION)
    (root / "bob").mkdir()
    (root / "bob" / "exercises.py").write_bytes(SOLUTION)
    (root / "notes.txt").write_text("not a submission")


def test_every_bad_entry_is_one_row(tmp_path):
    _entries(tmp_path)
    rows = {s.student: s for s in find_submissions(tmp_path)}
    assert {name: (str(s.not_graded) if s.not_graded else "") for name, s in rows.items()} == {
        # Each keyed by its raw name (the byte 0xe9 as os.listdir gives it: a surrogate).
        "alice": "not-graded: duplicate", "caf\udce9": "not-graded: name-not-utf8",
        "piped": "not-graded: special-file", "linked": "not-graded: symlink",
        "=HYPERLINK(1)": "", "bob": ""}
    assert "alice/ and alice.Zip" in rows["alice"].note
    started = time.monotonic()
    found = locate_source(rows["bob"])
    assert found.status is None and found.source == SOLUTION and found.where == "exercises.py"
    assert time.monotonic() - started < INSPECT_WALL_S


def test_an_unreadable_submission_is_a_row():
    """As a user who cannot read it (the grader opens the submission for its inspection
    child). Root reads everything, so there the grader's side runs as nobody."""
    tmp_path = Path(tempfile.mkdtemp(prefix="unreadable-"))    # not under pytest's 0700 root
    try:
        (tmp_path / "locked").mkdir()
        (tmp_path / "locked" / "exercises.py").write_bytes(SOLUTION)
        os.chmod(tmp_path / "locked", 0)
        os.chmod(tmp_path, 0o755)
        if os.geteuid() != 0:
            found = locate_source(Submission("locked", tmp_path / "locked"))
            assert found.status == Status.NOT_GRADED_UNREADABLE
            assert found.problem == "locked could not be read (Permission denied)"
            return
        code = (f"import sys\nsys.path.insert(0, {str(REPO_ROOT)!r})\n{LOCATE}"
                f"{_located(tmp_path / 'locked')}\nprint(repr(result))")
        done = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups",
                               sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=120, cwd="/", check=False)
        last_line = (done.stderr.strip().splitlines() or [""])[-1]
        if done.returncode != 0 and ("Permission denied" in last_line
                                     or "No module named 'workshop_lib'" in last_line):
            # A checkout or an interpreter inside a folder only root can enter (a fresh
            # clone in a mode-700 temporary folder): nobody cannot run this test's side.
            pytest.skip(f"nobody cannot run this interpreter or read this checkout "
                        f"({REPO_ROOT}): {last_line[-200:]}")
        assert done.returncode == 0, done.stderr[-2000:]
        assert eval(done.stdout.strip().splitlines()[-1]) == (
            str(Status.NOT_GRADED_UNREADABLE), "locked could not be read (Permission denied)",
            0)
    finally:
        os.chmod(tmp_path / "locked", 0o700)
        shutil.rmtree(tmp_path)
