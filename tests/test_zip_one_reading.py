"""A zip is read one way only (issue 33, finding 6): a zip in which two entries would be
written to one file by ``unzip`` (the same name twice, or names that differ only in case) is
refused with a note naming both; in any other zip the graded source is, byte for byte, the
file ``unzip`` writes at the path the feedback names.

Through the real inspection child (``locate_source``, its rlimits; the sandboxed run confines
it the same way, tests/test_inspector_confinement.py), on zips written with ``zipfile``.
"""

import shutil
import subprocess
import warnings
import zipfile
from pathlib import Path

import pytest

from workshop_lib.grading.statuses import Status
from workshop_lib.grading.submissions import Submission, locate_source

REPO_ROOT = Path(__file__).resolve().parents[1]
SOLUTION = (REPO_ROOT / "solutions" / "exercises.py").read_bytes()
STUBS = (REPO_ROOT / "workshop_lib" / "exercises.py").read_bytes()


def _zip(path, entries):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")            # zipfile warns of a duplicate name
        with zipfile.ZipFile(path, "w") as archive:
            for name, data in entries:
                archive.writestr(name, data)
    return path


@pytest.mark.parametrize("entries, named", [
    # The finding: the solution first, the stubs second (unzip and zipfile.read give these).
    ([("work/exercises.py", SOLUTION), ("work/exercises.py", STUBS)],
     "'work/exercises.py' and 'work/exercises.py'"),
    ([("Work/exercises.py", SOLUTION), ("work/exercises.py", STUBS)],
     "'Work/exercises.py' and 'work/exercises.py'"),
    ([("a/exercises.py", SOLUTION), ("a/EXERCISES.PY", STUBS)], "'a/EXERCISES.PY'"),
    # unzip writes both to work/exercises.py: a backslash is a separator, ../ is dropped.
    ([("work/exercises.py", SOLUTION), ("work\\exercises.py", STUBS)], "work\\\\exercises"),
    ([("exercises.py", SOLUTION), ("../exercises.py", STUBS)], "'../exercises.py'"),
    # Elsewhere in the zip too: the rule is about the zip, not only its candidates.
    ([("exercises.py", SOLUTION), ("notes.txt", b"a"), ("NOTES.txt", b"b")], "NOTES.txt"),
], ids=["twice", "case", "case-of-the-file", "backslash", "dot-dot", "other-files"])
def test_a_zip_with_two_entries_for_one_file_is_refused(tmp_path, entries, named):
    path = _zip(tmp_path / "student.zip", entries)
    found = locate_source(Submission("student", path))
    assert found.status == Status.MISSING_FILE and found.source is None, found
    assert "two entries that unzip would write to one file" in found.problem, found.problem
    assert named in found.problem, found.problem


def test_control_the_two_readings_differ(tmp_path):
    """What the refusal prevents: zipfile.read (and unzip) give the last of two entries of one
    name, while the first is what a reader going through the list takes."""
    path = _zip(tmp_path / "student.zip", [("work/exercises.py", SOLUTION),
                                          ("work/exercises.py", STUBS)])
    with zipfile.ZipFile(path) as archive:
        first = archive.open(archive.infolist()[0]).read()
        assert first == SOLUTION and archive.read("work/exercises.py") == STUBS


@pytest.mark.skipif(shutil.which("unzip") is None, reason="needs Info-ZIP's unzip to compare")
def test_the_graded_source_is_what_unzip_writes(tmp_path):
    deeper = SOLUTION + b"\n# the deeper copy\n"
    path = _zip(tmp_path / "student.zip", [
        ("backup/old/exercises.py", STUBS), ("my work\\workbook\\exercises.py", deeper),
        ("../top/exercises.py", SOLUTION), ("notes.txt", b"nothing")])
    found = locate_source(Submission("student", path))
    assert found.status is None, found
    unpacked = tmp_path / "unpacked"
    subprocess.run(["unzip", "-qq", "-o", str(path), "-d", str(unpacked)], check=False,
                   capture_output=True, timeout=60)
    assert found.where == "top/exercises.py", found.where
    assert (unpacked / found.where).read_bytes() == found.source == SOLUTION
