"""The student's loop as a student works it, in JupyterLab in a real (headless) Chromium.

Student mode (no ``WORKSHOP_MODEL``), real kernels, the workshop's real dataset. The workbook's
committed files are copied into a temporary folder, whose ``workshop_lib/exercises.py`` holds
the solutions of the first three exercises and the stub of ``muscle_torques``; JupyterLab is
started from the copy's root with the README's command (``jupyter lab --notebook-dir=.
notebooks/00_introduction.ipynb``, plus ``--no-browser --allow-root``, a token and a port).

* ``test_edit_check_replot_loop``: notebook 05, Run All; the exercise cell's link opens
  ``exercises.py`` in JupyterLab's editor, where the test *types* a sign-flipped
  ``muscle_torques``, saves with Ctrl+S, goes back to the notebook and re-runs the check cell
  and the ``run`` + plot cell: the check names the mistake ("wrong sign") and the plot changes;
  then the right version: ✓ and the plot changes again; then a syntax error: the check says so
  in one line, and no output anywhere shows a traceback.
* ``test_every_slider_redraws``: notebooks 01 and 03 (all four exercises solved), every
  slider moved with the arrow keys: its image changes each time. The time each move takes to
  reach the screen is measured with the same code by ``benchmarks/slider_latency.py``; it is
  printed here, never asserted (the machine is shared).

Screenshots land in ``screenshots/`` (gitignored). Skipped, with the reason, without Debian's
chromium, the playwright package or the real dataset.
"""

import ast
import statistics
import sys
from pathlib import Path

import browser_support as lab
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SCREENSHOTS = REPO_ROOT / "screenshots"
EXERCISES = "workshop_lib/exercises.py"
TORQUE_NOTEBOOK = "notebooks/05_joint_torque.ipynb"
SLIDER_NOTEBOOKS = ["notebooks/01_activation_dynamics.ipynb", "notebooks/03_force_length.ipynb"]
SOLVED_FIRST = ("activation_increment", "normalized_fibre_length", "force_length_factor")
RUN_ALL_TIMEOUT_MS = 240_000
CELL_TIMEOUT_MS = 180_000
SLIDER_MOVES = 3

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(lab.chromium_missing_reason() is not None,
                       reason=lab.chromium_missing_reason() or ""),
]


def solved_exercises(stub_source, solution_source, names):
    """``exercises.py`` with the solution's body in place of the stub's ``raise`` for each
    function in ``names`` (and the solution's module-level constants after the imports)."""
    solution = ast.parse(solution_source)
    solution_lines = solution_source.splitlines()
    bodies = {}
    for node in solution.body:
        if isinstance(node, ast.FunctionDef) and node.name in names:
            statements = node.body[1:] if ast.get_docstring(node) else node.body
            bodies[node.name] = solution_lines[statements[0].lineno - 1:node.end_lineno]
    constants = [line for node in solution.body if isinstance(node, ast.Assign)
                 for line in solution_lines[node.lineno - 1:node.end_lineno]]
    stub_lines = stub_source.splitlines()
    replacements = []            # (first line index, end index, new lines), bottom-up below
    last_import = 0
    for node in ast.parse(stub_source).body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            last_import = node.end_lineno
        if isinstance(node, ast.FunctionDef) and node.name in names:
            stub_raise = node.body[-1]
            assert isinstance(stub_raise, ast.Raise), f"{node.name} is not a stub"
            replacements.append((stub_raise.lineno - 1, stub_raise.end_lineno,
                                 bodies[node.name]))
    assert len(replacements) == len(names), "a solved function is missing from the stub file"
    for first, end, new in sorted(replacements, reverse=True):
        stub_lines[first:end] = new
    stub_lines[last_import:last_import] = ["", *constants]
    return "\n".join(stub_lines) + "\n"


def statement_position(source, function_name):
    """(lines between the last statement of ``function_name`` and the file's last line, how
    many lines that statement spans): where a person moves the cursor to type over it."""
    node = next(node for node in ast.parse(source).body
                if isinstance(node, ast.FunctionDef) and node.name == function_name)
    last = node.body[-1]
    return len(source.rstrip("\n").splitlines()) - last.end_lineno, \
        last.end_lineno - last.lineno + 1


@pytest.fixture(scope="module")
def workbook(tmp_path_factory, real_data_dir):
    """A copy of the workbook's committed files, the first three exercises solved."""
    root = lab.copy_workbook(REPO_ROOT, tmp_path_factory.mktemp("workbook") / "wrist-torque")
    stub = (root / EXERCISES).read_text()
    (root / EXERCISES).write_text(solved_exercises(
        stub, (root / "solutions" / "exercises.py").read_text(), SOLVED_FIRST))
    return root


@pytest.fixture(scope="module")
def server(workbook, real_data_dir, tmp_path_factory):
    # Student mode: WORKSHOP_MODEL removed; the copy has no Input_data files, so the dataset
    # comes from WORKSHOP_DATA, as a student who keeps the data elsewhere would set it.
    with lab.readme_jupyterlab_server(workbook, tmp_path_factory.mktemp("lab-state"),
                                      {"WORKSHOP_DATA": str(real_data_dir)},
                                      remove_env=("WORKSHOP_MODEL",)) as running:
        yield running


# `browser` and `page`: tests/conftest.py's fixtures, on this module's `server`.


def screenshot(page, name):
    SCREENSHOTS.mkdir(exist_ok=True)
    path = SCREENSHOTS / name
    page.screenshot(path=str(path))
    return path


def all_output_text(page):
    return "\n".join(page.locator(
        f"{lab.CURRENT_NOTEBOOK} .jp-OutputArea-output").all_inner_texts())


def test_edit_check_replot_loop(page, server, workbook):
    # The README's command serves the workbook's root, so the student's file is reachable.
    served = {item["name"] for item in server.api("contents")["content"]}
    assert {"notebooks", "workshop_lib"} <= served, (
        f"JupyterLab started as the README says serves only {sorted(served)}: "
        f"{EXERCISES} is out of reach")
    # What the command opens in a browser: JupyterLab on the first notebook.
    launch = server.launch_url()
    assert "/lab/tree/notebooks/00_introduction.ipynb" in launch, launch
    page.goto(launch, wait_until="domcontentloaded")
    lab.switch_to_tab(page, "00_introduction.ipynb", timeout_ms=90_000)
    page.locator(f"{lab.CURRENT_NOTEBOOK} .jp-Cell").first.wait_for(timeout=90_000)
    # The file browser's root (its home crumb) holds the student's folder.
    page.locator(".jp-FileBrowser .jp-BreadCrumbs-home").first.click()
    page.locator(".jp-FileBrowser .jp-DirListing-item", has_text="workshop_lib").first.wait_for(
        timeout=30_000)
    lab.dismiss_notifications(page)
    screenshot(page, "loop-launch.png")

    lab.open_notebook(page, server, TORQUE_NOTEBOOK)
    lab.run_all_cells(page, RUN_ALL_TIMEOUT_MS)
    lab.dismiss_notifications(page)
    check_cell = lab.cell_with_source(page, 'check("muscle_torques")')
    plot_cell = lab.cell_with_source(page, "results = run(dataset, model)")
    stub_says = lab.cell_output_text(check_cell)
    shot = screenshot(page, "loop-0-stub.png")
    assert "not implemented yet" in stub_says, f"the stub's check says {stub_says!r} ({shot})"
    stub_plot = lab.cell_images(plot_cell)

    # The exercise cell's link opens the student's file in JupyterLab's editor.
    exercise_cell = lab.cell_with_source(page, "Exercise (section 5)")
    lab.open_link_in_cell(page, exercise_cell, "workshop_lib/exercises.py")
    assert lab.main_tab(page, "exercises.py").is_visible()

    def edit_and_rerun(new_body, name):
        """Type ``new_body`` over muscle_torques's body, save, back to the notebook, re-run
        the check and the plot cells; what the check says and the plot's images."""
        lab.switch_to_tab(page, "exercises.py")
        below, lines = statement_position((workbook / EXERCISES).read_text(), "muscle_torques")
        lab.type_over_statement(page, below, lines, new_body)
        saved = lab.save_editor(page, server, EXERCISES, f"\n    {new_body}\n")
        screenshot(page, f"loop-{name}-editor.png")
        assert (workbook / EXERCISES).read_text() == saved
        lab.switch_to_tab(page, "05_joint_torque.ipynb")
        lab.run_cell(page, check_cell, CELL_TIMEOUT_MS)
        lab.run_cell(page, plot_cell, CELL_TIMEOUT_MS)
        check_cell.scroll_into_view_if_needed()
        screenshot(page, f"loop-{name}-check.png")
        plot_cell.scroll_into_view_if_needed()
        screenshot(page, f"loop-{name}-plot.png")
        return lab.cell_output_text(check_cell), lab.cell_images(plot_cell)

    wrong_says, wrong_plot = edit_and_rerun("return -L * F_M", "1-wrong-sign")
    assert wrong_says.startswith("✗ muscle_torques"), wrong_says
    assert "wrong sign" in wrong_says and "expected T = 1.5 N·m, got -1.5 N·m" in wrong_says, \
        wrong_says
    assert len(wrong_plot) == 1 and wrong_plot != stub_plot, "no new torque plot"

    right_says, right_plot = edit_and_rerun("return L * F_M", "2-right")
    assert right_says.startswith("✓ muscle_torques"), right_says
    assert "✗" not in right_says
    assert len(right_plot) == 1 and right_plot != wrong_plot, "the plot kept the wrong torques"

    broken_says, _ = edit_and_rerun("return (L * F_M", "3-syntax-error")
    # Python names the line where the unclosed "(" opens: muscle_torques's return line.
    broken_line = next(number for number, line in enumerate(
        (workbook / EXERCISES).read_text().splitlines(), start=1)
        if line.strip() == "return (L * F_M")
    problem_lines = [line for line in broken_says.splitlines() if line.startswith("✗")]
    assert len(problem_lines) == 1, broken_says
    assert problem_lines[0].endswith(f"{EXERCISES} has a syntax error on line {broken_line}: "
                                     "'(' was never closed"), broken_says
    everything = all_output_text(page)
    assert "Traceback" not in everything and "Error:" not in everything, everything
    assert page.js_errors == [], page.js_errors


@pytest.mark.parametrize("notebook", SLIDER_NOTEBOOKS, ids=lambda n: Path(n).stem)
def test_every_slider_redraws(page, server, workbook, notebook):
    # All four exercises solved: the explorers run the student's (right) functions.
    (workbook / EXERCISES).write_text(solved_exercises(
        (REPO_ROOT / EXERCISES).read_text(), (workbook / "solutions/exercises.py").read_text(),
        SOLVED_FIRST + ("muscle_torques",)))
    lab.open_notebook(page, server, notebook)
    lab.run_all_cells(page, RUN_ALL_TIMEOUT_MS)
    lab.dismiss_notifications(page)
    stem = Path(notebook).stem
    sliders = lab.sliders(page)
    shot = screenshot(page, f"latency-{stem}-after-run.png")
    assert sliders.count() == 3, f"{notebook}: {sliders.count()} sliders, expected 3 ({shot})"
    assert lab.error_outputs(page) == [], lab.error_outputs(page)
    for index in range(sliders.count()):
        slider = sliders.nth(index)
        name = slider.locator(".widget-label").first.inner_text()
        before = lab.figure_snapshot(slider)
        # Raises, naming the slider's values, when a move brings no new image.
        latencies = lab.measure_slider_latency(page, slider, moves=SLIDER_MOVES)
        shot = screenshot(page, f"latency-{stem}-slider-{index + 1}.png")
        # An odd number of moves (right, left, right): one step away from where it started.
        assert lab.figure_snapshot(slider) != before, f"{name}: the picture is unchanged ({shot})"
        print(f"{stem} slider {name!r}: {statistics.median(latencies):.0f} ms median "
              f"({', '.join(f'{t:.0f}' for t in latencies)} ms)")
    assert lab.error_outputs(page) == [], lab.error_outputs(page)
    assert page.js_errors == [], page.js_errors


ACTIVATION_NOTEBOOK = "notebooks/01_activation_dynamics.ipynb"
SETTINGS_FILE = (Path(sys.prefix) / "share/jupyter/lab/settings/overrides.d"
                 / "wrist-torque-workbook.json")
AUTOSAVE_S = 5


@pytest.mark.skipif(not SETTINGS_FILE.is_file(),
                    reason=f"the workbook's JupyterLab settings are not installed in this "
                           f"environment ({SETTINGS_FILE}): pip install -r requirements.txt")
def test_mistakes_as_a_student_makes_them(page, server, workbook):
    """Issue 24 in JupyterLab, typed into exercises.py in its editor, in notebook 01: an
    in-place mistake then the fix (check, run and a slider), a mistake named right, an
    endless loop stopped with the ■ button, and an edit left unsaved that the autosave of the
    workbook's settings saves."""
    assert lab.lab_setting(server, "@jupyterlab/docmanager-extension:plugin",
                           "autosaveInterval") == AUTOSAVE_S
    # All four solved, whatever the tests before this one left in the file.
    (workbook / EXERCISES).write_text(solved_exercises(
        (REPO_ROOT / EXERCISES).read_text(), (workbook / "solutions/exercises.py").read_text(),
        SOLVED_FIRST + ("muscle_torques",)))
    lab.open_notebook(page, server, ACTIVATION_NOTEBOOK)
    lab.run_all_cells(page, RUN_ALL_TIMEOUT_MS)
    lab.dismiss_notifications(page)
    check_cell = lab.cell_with_source(page, 'check("activation_increment")')
    run_cell = lab.cell_with_source(page, 'results = run(dataset, model, until="activation")')
    check_cell.scroll_into_view_if_needed()
    shot = screenshot(page, "mistakes-0-solved.png")
    # .strip(): the check's running line stays as an empty first output.
    assert lab.cell_output_text(check_cell).strip().startswith("✓ activation_increment"), shot
    lab.open_link_in_cell(page, lab.cell_with_source(page, "Exercise (section 1.2)"),
                          "workshop_lib/exercises.py")

    def type_body(statements, text, name, save=True):
        """Type ``text`` over the last ``statements`` lines of activation_increment."""
        lab.switch_to_tab(page, "exercises.py")
        below, lines = statement_position((workbook / EXERCISES).read_text(),
                                          "activation_increment")
        lab.type_over_statement(page, below, lines + statements - 1, text)
        if save:
            lab.save_editor(page, server, EXERCISES, text.split("\n")[-1])
        screenshot(page, f"mistakes-{name}-editor.png")
        lab.switch_to_tab(page, "01_activation_dynamics.ipynb")

    def check(name):
        lab.run_cell(page, check_cell, CELL_TIMEOUT_MS)
        check_cell.scroll_into_view_if_needed()
        screenshot(page, f"mistakes-{name}-check.png")
        return lab.cell_output_text(check_cell).strip()

    slider = lab.sliders(page).first

    # 1. An in-place mistake, then the fix: the fix passes everywhere (nothing was poisoned).
    type_body(1, "emg -= a\nreturn emg / tau * dt", "1-in-place")
    says = check("1-in-place")
    assert "modifies its input `emg` in place" in says, says
    lab.run_cell(page, run_cell, CELL_TIMEOUT_MS)
    lab.measure_slider_latency(page, slider, moves=1)
    type_body(2, "return (emg - a) / tau * dt", "2-fixed")
    says = check("2-fixed")
    assert says.startswith("✓ activation_increment matches the reference on 8240×2 samples"), \
        says
    assert "checked exercises.py as saved" in says
    lab.measure_slider_latency(page, slider, moves=1)
    assert lab.error_outputs(page) == []

    # 2. A mistake that was named wrong: a typo'd name gets "did you mean".
    type_body(1, "return (emg - a) / tua * dt", "3-typo")
    says = check("3-typo")
    assert "`tua` is not defined" in says and "did you mean `tau`?" in says, says

    # 3. An endless loop: the cell says so and how to stop it; the ■ button stops it.
    type_body(1, "while True:\npass", "4-endless")
    lab.start_cell(page, check_cell)
    says = lab.wait_for_output(check_cell, "running for", 30_000)
    check_cell.scroll_into_view_if_needed()
    screenshot(page, "mistakes-4-endless-running.png")
    assert "checking activation_increment: running for" in says and \
        "Kernel > Interrupt (the ■ button" in says, says
    lab.interrupt_button(page).click()
    says = lab.wait_for_output(check_cell, "the check was interrupted", 30_000)
    lab.wait_for_kernel_idle(page, CELL_TIMEOUT_MS)
    screenshot(page, "mistakes-4-endless-interrupted.png")
    assert "running for" not in lab.cell_output_text(check_cell)

    # 4. An edit typed but not saved: the check says when the file was saved; the autosave
    # (every 5 s, from the workbook's settings) saves it with no Ctrl+S, and the next check
    # sees it.
    type_body(1, "return (a - emg) / tau * dt", "5-unsaved", save=False)   # over the loop
    says = check("5-unsaved-first")
    assert "checked exercises.py as saved" in says, says
    lab.wait_until_saved(page, "exercises.py", (AUTOSAVE_S + 10) * 1000)
    says = check("5-unsaved-autosaved")
    assert "wrong sign" in says and "checked exercises.py as saved" in says, says
    everything = all_output_text(page)
    assert "Traceback" not in everything, everything
    assert page.js_errors == [], page.js_errors
