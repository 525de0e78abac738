"""``grade --release-feedback``'s writer (issue 36, item 1): each student's feedback into the
home collect took their work from, as that student (a real fork with their uid), 0600; a link
planted anywhere on the way is refused and followed nowhere; a submission collect did not
record gets one line; writing again gives the same file.
"""

import os
import shutil
import stat
import tempfile
from pathlib import Path

import pytest

from workshop_lib.grading.collect import collect
from workshop_lib.grading.feedback_release import FEEDBACK_FILE, release_feedback

#: The student's uid and gid here: nobody's, which every Debian machine has.
STUDENT_UID = STUDENT_GID = 65534

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="writing as each student needs root "
                                                          "(grade runs as root on a hub)")


@pytest.fixture
def class_homes():
    """Homes under a folder every user may enter, owned by the student (nobody)."""
    root = Path(tempfile.mkdtemp(prefix="wtb-feedback-", dir="/tmp"))
    os.chmod(root, 0o755)
    try:
        homes = root / "homes"
        for name in ("ada", "bob"):
            copy = homes / name / "workbook" / "workshop_lib"
            copy.mkdir(parents=True)
            (copy / "exercises.py").write_text(f"# {name}'s work\n")
        for path in [homes, *homes.rglob("*")]:
            os.chown(path, STUDENT_UID, STUDENT_GID)
        os.chmod(homes / "ada", 0o700)
        yield root, homes
    finally:
        shutil.rmtree(root)


def test_feedback_goes_home_as_the_student_and_never_through_a_link(class_homes):
    root, homes = class_homes
    out = root / "submissions"
    collect(homes, out)
    victim = root / "victim.txt"
    victim.write_text("root's file\n")
    (homes / "bob" / "workbook" / FEEDBACK_FILE).symlink_to(victim)
    feedback = {"ada": b"# Feedback for ada\n\n**20 / 20 points**\n",
                "bob": b"# Feedback for bob\n", "zoe": b"# Feedback for zoe\n"}
    lines = [line for line, _ in release_feedback(out, feedback)]
    ada = homes / "ada" / "workbook" / FEEDBACK_FILE
    assert lines == [
        f"ada: feedback released to {homes / 'ada'}/workbook/{FEEDBACK_FILE}",
        f"bob: feedback not released to {homes / 'bob'}/workbook/{FEEDBACK_FILE}: Too many "
        f"levels of symbolic links",
        "zoe: feedback not released: collect recorded no home for it (hand it over yourself)"]
    assert ada.read_bytes() == feedback["ada"]
    info = ada.stat()
    assert (info.st_uid, info.st_gid, stat.S_IMODE(info.st_mode)) == (STUDENT_UID,
                                                                     STUDENT_GID, 0o600)
    assert victim.read_text() == "root's file\n"
    # Again, with a shorter text: the same one file, nothing of the longer left.
    (line, released), = release_feedback(out, {"ada": b"# again\n"})
    assert released and line.startswith("ada: feedback released")
    assert ada.read_bytes() == b"# again\n"
    # A copy folder swapped for a link to a classmate's: refused, the classmate untouched.
    shutil.rmtree(homes / "bob" / "workbook")
    (homes / "bob" / "workbook").symlink_to(homes / "ada" / "workbook")
    (line, released), = release_feedback(out, {"bob": b"# bob's\n"})
    assert not released
    assert line.endswith("Too many levels of symbolic links") or "Not a directory" in line
    assert ada.read_bytes() == b"# again\n"
