"""A class of three on a real JupyterHub, end to end (README, "Teaching a class on JupyterHub").

The class is installed with the README's scripts in a temporary folder (temporary system
users, homes under it), the hub runs on 127.0.0.1 with the real proxy; each student logs in
with their own password (the roster), lands on nbgitpuller's link to notebook 00, pulls the
release, runs notebook 01's stub check in a kernel of their own and saves their work; the instructor
publishes an update mid-course and the students' re-pull brings it in without losing their
edited exercises.py; ``collect`` gathers the homes into a class that ``grade`` grades. Users,
processes and folders are removed whatever happens (tests/hub_support.py, ClassHub.close).
Skips, saying why, without root, useradd, git, configurable-http-proxy or bubblewrap.
"""

import csv
import json
import os
import subprocess
import sys
import time
from urllib.parse import quote

import pytest
from hub_support import (
    EXERCISES,
    FIRST_NOTEBOOK,
    NOTEBOOK_01,
    ROOT,
    SOLUTION_FILE,
    ClassHub,
    Student,
    hub_missing_reason,
    is_check_cell,
    processes_pss,
)

pytestmark = pytest.mark.slow

#: A student who did the first exercise only (the solution's body, the other three stubs).
PARTIAL = '''import numpy as np


def activation_increment(emg, a, dt):
    shape = 0.5 + 1.5 * a
    tau = np.where(emg > a, 0.01 * shape, 0.04 / shape)
    return (emg - a) / tau * dt


def normalized_fibre_length(lMT, lsT, l0M):
    raise NotImplementedError("Student exercise: normalized_fibre_length")


def force_length_factor(l_norm, a):
    raise NotImplementedError("Student exercise: force_length_factor")


def muscle_torques(L, F_M):
    raise NotImplementedError("Student exercise: muscle_torques")
'''


#: A line the instructor's update adds to the stubs' file.
FIX = "\n# Update 2: muscle_torques returns one torque per muscle (N·m), not their sum.\n"


def _skip_reason():
    reason = hub_missing_reason()
    if reason is None:
        from workshop_lib.grading.site import SandboxUnavailable, find_bwrap
        try:
            find_bwrap()
        except SandboxUnavailable:
            reason = "bubblewrap is not installed (grade needs it: apt-get install bubblewrap)"
    return reason


def test_a_class_of_three_on_the_hub(real_data_dir, tmp_path, hub_env, hub_release):
    reason = _skip_reason()
    if reason:
        pytest.skip(reason)
    started = time.monotonic()
    hub = ClassHub(3, handout="git", env=hub_env, data=real_data_dir, release=hub_release)
    try:
        hub.install()
        hub.start()
        repo = hub.class_dir / "workbook.git"
        students = [Student(hub, name) for name in hub.names]
        for student in students:
            student.login()
        # The hub's default URL is the nbgitpuller link to notebook 00.
        landing = students[0].http.get(f"{hub.url}/user/{students[0].name}/", timeout=60)
        assert landing.status_code == 200 and "/git-pull?repo=file%3A%2F%2F" in landing.url
        assert f"urlpath=lab/tree/{FIRST_NOTEBOOK}" in landing.url
        # The README's link, for this hub: any logged-in student reaches their own pull page.
        readme = (ROOT / "README.md").read_text(encoding="utf-8")
        link = next(line for line in readme.splitlines()
                    if line.startswith("http://MACHINE:8000/hub/user-redirect/git-pull?"))
        link = link.replace("http://MACHINE:8000", hub.url).replace(
            "%2Fsrv%2Fworkbook", quote(str(hub.class_dir), safe=""))
        landing = students[1].http.get(link, timeout=60)
        assert landing.status_code == 200, landing.status_code
        assert landing.url.startswith(f"{hub.url}/user/{students[1].name}/git-pull?repo=")
        for student in students:
            student.pull(repo)
        home = hub.home(students[0].name)
        assert oct(home.stat().st_mode & 0o777) == "0o700"            # useradd -K UMASK=077
        assert home.joinpath(EXERCISES).stat().st_uid == hub.uids()[students[0].name]

        # Notebook 01 in each student's own kernel: the stub says not implemented, then work.
        works = [SOLUTION_FILE.read_text(encoding="utf-8"), PARTIAL, None]
        assert not {"build", "wrist_torque_workbook.egg-info"} & {
            p.name for p in home.joinpath("workbook").iterdir()}      # pip's leftovers
        for student, work in zip(students, works):
            kernel = student.open_notebook(NOTEBOOK_01)
            connections = list(hub.home(student.name).glob(".kernels/kernel-*.json"))
            assert [json.loads(c.read_text())["transport"] for c in connections] == ["ipc"]
            for code in student.cells(NOTEBOOK_01):
                status, text, error = kernel.execute(code, timeout=120)
                assert status == "ok", error
                if "setup(" in code:
                    # The subject posed as recorded on the hub too, with no OpenSim there
                    # (issue 32): the geometry the release ships.
                    assert "posed by the recording's convention" in text, text
                if is_check_cell(code):
                    break
            assert "not implemented yet" in text
            status, text, error = kernel.execute("import solutions", timeout=60)
            assert error == "ModuleNotFoundError: No module named 'solutions'"
            if work is not None:
                student.save_file(EXERCISES, work)
                status, text, error = kernel.execute('check("activation_increment")', 120)
                assert status == "ok" and text.startswith("✓ activation_increment"), text
            student.close_notebook(NOTEBOOK_01)
        # A closed tab's kernel is gone (only each student's server is left).
        assert all(student.api("GET", "kernels").json() == [] for student in students)

        # Mid-course update: published, pulled, the student's edits kept.
        # The update also touches the stubs' file, as a fix to a docstring would.
        release_2 = hub.build_release(hub.root / "release-2", note="Update 2: notebook 07.")
        stubs = release_2 / "workshop_lib" / "exercises.py"
        stubs.write_text(stubs.read_text(encoding="utf-8") + FIX, encoding="utf-8")
        hub.publish(release_2)
        for student in students:
            student.pull(repo)
        for student, work in zip(students[:2], works):
            assert work in student.read_file(EXERCISES), f"{student.name}'s work was lost"
        assert "Update 2: notebook 07." in students[2].read_file("workbook/README.md")
        untouched = students[2].read_file(EXERCISES)
        assert "raise NotImplementedError" in untouched and untouched.endswith(FIX)

        # Collect from the homes, grade the class.
        # Only the class's students (the hub's students.txt), not every folder of the homes.
        collected, graded = tmp_path / "class", tmp_path / "graded"
        (hub.homes / "not-a-student").mkdir()
        env = dict(os.environ, PYTHONPATH=str(ROOT), WORKSHOP_DATA=str(real_data_dir),
                   WORKBOOK_CLASS_DIR=str(hub.class_dir))
        result = subprocess.run(
            [sys.executable, "-m", "workshop_lib", "collect", "--homes", str(hub.homes),
             "--out", str(collected)], capture_output=True, text=True, env=env, timeout=60)
        assert result.returncode == 0, result.stderr
        assert result.stdout.splitlines()[-1].startswith("collected 3 of 3 homes")
        assert sorted(p.name for p in collected.iterdir() if p.is_dir()) == sorted(hub.names)
        result = subprocess.run(
            [sys.executable, "-m", "workshop_lib", "grade", str(collected), "--out",
             str(graded), "--no-progress"], capture_output=True, text=True, env=env,
            timeout=600)
        assert result.returncode == 0, result.stderr
        assert [oct(p.stat().st_mode & 0o777) for p in (collected, graded)] == ["0o700"] * 2
        with open(graded / "gradebook.csv", newline="", encoding="utf-8") as handle:
            rows = {row["student"]: row for row in csv.DictReader(handle)}
        assert sorted(rows) == sorted(hub.names)
        percents = [float(rows[name]["percent"]) for name in hub.names]
        assert percents[0] == 100.0 and 0 < percents[1] < 100 and percents[2] == 0.0, rows
        assert all(rows[name]["status"] == "ok" for name in hub.names)
    finally:
        uids = set(hub.uids().values())
        problems = hub.close()
    assert problems == []
    assert hub.uids() == {} and not hub.root.exists()
    assert processes_pss(uids) == dict.fromkeys(uids, 0)       # no process of theirs is left
    # A guard against a hang, not a figure (benchmarks/hub_load.py times a class): about
    # 150 s on a quiet 2-core machine, 305 s once at load average 13.
    assert time.monotonic() - started < 600


def test_a_student_in_chromium_lands_on_notebook_00_and_a_closed_tab_shuts_its_kernel(
        real_data_dir, hub_env, hub_release):
    """What a student sees: the hub's login form, then notebook 00 open in JupyterLab (no
    news pop-up); closing its tab shuts its kernel (overrides.json's kernelShutdown)."""
    import browser_support

    reason = hub_missing_reason() or browser_support.chromium_missing_reason()
    if reason:
        pytest.skip(reason)
    hub = ClassHub(1, handout="git", env=hub_env, data=real_data_dir, release=hub_release)
    try:
        hub.install()
        hub.start()
        with browser_support.chromium_browser() as browser:
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(f"{hub.url}/")
            page.fill("#username_input", hub.names[0])
            page.fill("#password_input", hub.passwords[hub.names[0]])
            page.click("#login_submit")
            page.wait_for_selector(".jp-Notebook .jp-Cell", timeout=120_000)
            assert page.url.endswith(f"/lab/tree/{FIRST_NOTEBOOK}")
            tab = page.locator("li.lm-TabBar-tab.jp-mod-current[data-type=document-title]")
            assert "00_introduction.ipynb" in tab.inner_text()
            page.wait_for_selector("text=Python 3 (ipykernel) | Idle", timeout=60_000)
            assert page.query_selector("text=official Jupyter news") is None
            student = Student(hub, hub.names[0])
            student.http.cookies.update({c["name"]: c["value"] for c in page.context.cookies()})
            assert len(student.api("GET", "kernels").json()) == 1
            tab.locator(".lm-TabBar-tabCloseIcon").click()
            discard = page.locator(".jp-Dialog button:has-text('Discard')")
            if discard.count():                   # the kernel's metadata marks it changed
                discard.click()
            deadline = time.monotonic() + 30
            while student.api("GET", "kernels").json() and time.monotonic() < deadline:
                time.sleep(0.5)
            assert student.api("GET", "kernels").json() == []
    finally:
        problems = hub.close()
    assert problems == []
