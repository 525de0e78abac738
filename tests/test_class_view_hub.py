"""The live class view on a real hub (issue 26): a student's failing check, its diagnosis and
then its pass appear on the instructor's page in Chromium within seconds; a student cannot
open the page, and cannot write another student's record.

Real parts: the hub installed by hub/install.sh with real system users, their servers and
kernels, the class-view service the hub starts, Chromium logged in through the hub's form.
Needs root, useradd, configurable-http-proxy and Chromium; says which is missing.
"""

import time

import pytest
from hub_support import (
    EXERCISES,
    NOTEBOOK_01,
    SOLUTION_FILE,
    ClassHub,
    Student,
    hub_missing_reason,
    is_check_cell,
)

pytestmark = pytest.mark.slow

#: Within how long a check must show on the page (s): the page polls every 2 s.
SHOWS_WITHIN_S = 10


def _with_tau_in_ms(solution):
    """The solution with the time constants typed in ms (a mistake the checks name)."""
    wrong = solution.replace("0.010", "10.0").replace("0.040", "40.0")
    assert wrong != solution
    return wrong


def _run_setup_cells(kernel, student):
    for code in student.cells(NOTEBOOK_01):
        if is_check_cell(code):
            return
        status, _, error = kernel.execute(code, timeout=180)
        assert status == "ok", error


def test_the_instructor_sees_a_students_check_live_and_students_are_refused(
        real_data_dir, tmp_path, hub_env, hub_release):
    import browser_support

    reason = hub_missing_reason() or browser_support.chromium_missing_reason()
    if reason:
        pytest.skip(reason)
    hub = ClassHub(2, handout="git", env=hub_env, data=real_data_dir, instructors=1,
                   release=hub_release)
    try:
        hub.install()
        hub.start()
        repo = hub.class_dir / "workbook.git"
        student, classmate = (Student(hub, name) for name in hub.names)
        for someone in (student, classmate):
            someone.login()
            someone.pull(repo)
        kernel = student.open_notebook(NOTEBOOK_01)
        _run_setup_cells(kernel, student)
        solution = SOLUTION_FILE.read_text(encoding="utf-8")

        with browser_support.chromium_browser() as browser:
            page = browser.new_page(viewport={"width": 1300, "height": 900})
            page.goto(f"{hub.url}/hub/login?next=/services/class-view/")
            instructor = hub.admins[0]
            page.fill("#username_input", instructor)
            page.fill("#password_input", hub.passwords[instructor])
            page.click("#login_submit")
            page.wait_for_selector("text=The class, live", timeout=60_000)
            try:
                page.wait_for_selector("#status:has-text('checks recorded')", timeout=30_000)
            except Exception:  # noqa: BLE001 - playwright's timeout: say what the page shows
                page.screenshot(path=str(tmp_path / "class_view_not_updating.png"))
                raise AssertionError(f"the page does not update: "
                                     f"{page.inner_text('#status')!r} at {page.url}") from None

            # A failing check: its diagnosis appears on the page.
            student.save_file(EXERCISES, _with_tau_in_ms(solution))
            status, text, error = kernel.execute('check("activation_increment")', 180)
            assert status == "ok", error
            assert text.startswith("✗"), text
            shown = time.monotonic()
            row = page.locator("#diagnoses tbody tr", has_text="activation_increment")
            row.first.wait_for(timeout=SHOWS_WITHIN_S * 1000)
            assert time.monotonic() - shown < SHOWS_WITHIN_S
            exercise = page.locator("#exercises tbody tr", has_text="activation_increment")
            assert exercise.locator("td").nth(1).inner_text() == "0"      # none passed yet
            page.screenshot(path=str(tmp_path / "class_view_failing.png"))

            # Then the fix: the pass appears.
            student.save_file(EXERCISES, solution)
            status, text, error = kernel.execute('check("activation_increment")', 180)
            assert status == "ok" and text.startswith("✓"), text
            shown = time.monotonic()
            page.wait_for_function(
                """() => [...document.querySelectorAll('#exercises tbody tr')].some(
                       tr => tr.cells[0].textContent === 'activation_increment'
                             && tr.cells[1].textContent === '1')""",
                timeout=SHOWS_WITHIN_S * 1000)
            assert time.monotonic() - shown < SHOWS_WITHIN_S
            page.screenshot(path=str(tmp_path / "class_view_passed.png"))

            # A student's token cannot write another's record: the hub names the poster.
            status, token, error = kernel.execute(
                "import os; print(os.environ['JUPYTERHUB_API_TOKEN'])", 60)
            assert status == "ok", error
            import requests
            records = f"http://127.0.0.1:{hub.class_view_port}/services/class-view/api/records"
            forged = requests.post(records, headers={"Authorization": f"token {token.strip()}"},
                                   json=[{"exercise": "muscle_torques", "status": "failed",
                                          "points": 0, "max_points": 5, "student":
                                          classmate.name, "diagnosis": "forged"}], timeout=30)
            assert forged.status_code == 204
            page.wait_for_selector("#diagnoses td:has-text('forged')", timeout=10_000)
            rows = page.locator("#students tbody tr")
            classmate_row = rows.filter(has_text=classmate.name)
            # The classmate never checked: on the class list, with no check and no exercise.
            assert classmate_row.count() == 1
            assert "not yet" in classmate_row.inner_text()
            assert "muscle_torques" not in classmate_row.inner_text()
            assert classmate.name in page.inner_text("#not-started")
            # Without a token (a classmate's browser cookie only): refused.
            by_cookie = classmate.http.post(
                f"{hub.url}/services/class-view/api/records", json=[], timeout=30,
                allow_redirects=False)
            assert by_cookie.status_code in (302, 403)
            # A student opening the page or the summary: 403.
            for path in ("", "api/summary"):
                response = classmate.http.get(f"{hub.url}/services/class-view/{path}",
                                              timeout=60)
                assert response.status_code == 403, (path, response.status_code)
        student.close_notebook(NOTEBOOK_01)
    finally:
        problems = hub.close()
    assert problems == []
