"""The notebooks: committed without any output, their checked cells' expected outputs kept in
tests/notebook_outputs/, stop at the first exercise in student mode, and nbval really compares
the checked numbers (strictly on the real data, masked on the demo subject).

nbval runs each notebook in a temporary copy with the expected outputs merged in
(``test_nbval``, slow: ``python -m pytest -m slow tests/test_notebooks.py -k "nbval and 03"``
runs one), so outputs that JupyterLab autosaved into a student's notebook never reach it.
"""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = REPO_ROOT / "notebooks"

#: Each notebook, the exercise function it is about (None: none), and the function at which it
#: must stop in student mode with untouched stubs (None: it runs to the end).
NOTEBOOKS = {
    "00_introduction.ipynb": (None, None),
    "01_activation_dynamics.ipynb": ("activation_increment", "activation_increment"),
    "02_fibre_length.ipynb": ("normalized_fibre_length", "normalized_fibre_length"),
    "03_force_length.ipynb": ("force_length_factor", "force_length_factor"),
    "04_muscle_force.ipynb": (None, "activation_increment"),
    "05_joint_torque.ipynb": ("muscle_torques", "muscle_torques"),
    "06_stiffness.ipynb": (None, "activation_increment"),
    "07_own_recording.ipynb": (None, "activation_increment"),
    "08_how_good_is_the_model.ipynb": (None, "activation_increment"),
}
MATLAB_FILES = {
    "activation_increment": "activation_function.m",
    "normalized_fibre_length": "get_muscle_length_function.m",
    "force_length_factor": "F_L_function.m",
    "muscle_torques": "get_Torque_function.m",
}
KERNEL_ENV = {"MPLBACKEND": "module://matplotlib_inline.backend_inline"}


def read(name):
    return nbformat.read(NOTEBOOK_DIR / name, as_version=4)


def code_cells(notebook):
    return [cell for cell in notebook.cells if cell.cell_type == "code"]


CHECK_IMPORT = "from workshop_lib.checks import check"


def is_check_cell(cell, function):
    """The check cell of ``function``: it imports check itself, so after Kernel > Restart
    running it alone prints the check's line, not a NameError."""
    return cell.cell_type == "code" and cell.source.strip() == \
        f'{CHECK_IMPORT}\n\ncheck("{function}")'


def test_every_notebook_is_there():
    assert sorted(path.name for path in NOTEBOOK_DIR.glob("*.ipynb")) == sorted(NOTEBOOKS)


def test_the_students_folder_holds_only_notebooks():
    """The file browser opens in notebooks/: no test set-up there (it is in tests/nbval/)."""
    committed = subprocess.run(["git", "ls-files", "notebooks"], cwd=REPO_ROOT,
                               capture_output=True, text=True)
    names = (committed.stdout.split() if committed.returncode == 0 else
             [f"notebooks/{path.name}" for path in NOTEBOOK_DIR.iterdir()])
    assert sorted(names) == sorted(f"notebooks/{name}" for name in NOTEBOOKS)


@pytest.mark.parametrize("name", sorted(NOTEBOOKS))
def test_opens_with_objectives_and_time(name):
    first = read(name).cells[0]
    assert first.cell_type == "markdown" and "objectives" in first.metadata.get("tags", [])
    assert re.match(r"\*\*In this notebook\*\* \(about \d+ min\)\. You will:\n\n\* ",
                    first.source), first.source
    assert first.source.count("\n* ") >= 2


@pytest.mark.parametrize("name", sorted(NOTEBOOKS))
def test_each_check_is_followed_by_what_right_looks_like(name):
    """After the check of each exercise: the reference's figure on the notebook's dataset,
    made by teaching/expected.py (numbers of the reference, not its code)."""
    from workshop_lib.teaching.expected import SHOWN

    cells = read(name).cells
    for index, cell in enumerate(cells):
        for function in SHOWN:
            if is_check_cell(cell, function):
                note, figure = cells[index + 1], cells[index + 2]
                assert note.cell_type == "markdown" and "What right looks like" in note.source
                assert figure.source.endswith(f'expected_output(dataset, "{function}")')


def committed_text(name):
    """The notebook as committed: git's index when this is a git checkout (a student's
    JupyterLab autosaves outputs into the working copy), else the file."""
    relative = f"notebooks/{name}"
    result = subprocess.run(["git", "show", f":{relative}"], cwd=REPO_ROOT,
                            capture_output=True, text=True)
    return result.stdout if result.returncode == 0 else (NOTEBOOK_DIR / name).read_text()


@pytest.mark.parametrize("name", sorted(NOTEBOOKS))
def test_committed_without_any_output(name):
    """What a student opens shows no answer: no output, no execution count, no widget state."""
    notebook = nbformat.reads(committed_text(name), as_version=4)
    for cell in code_cells(notebook):
        assert cell.outputs == [] and cell.execution_count is None, \
            f"{name}: a cell carries outputs (python -m workshop_lib.teaching.notebook_files " \
            f"strip notebooks/{name}):\n{cell.source}"
    assert "widgets" not in notebook.metadata
    assert not any("execution" in cell.metadata for cell in code_cells(notebook)), \
        f"{name}: execution timestamps stored in cell metadata"


@pytest.mark.parametrize("name", sorted(NOTEBOOKS))
def test_every_checked_cell_has_its_expected_output(name):
    """tests/notebook_outputs/NAME.json holds one expected output per checked cell, and none
    for a cell that no longer exists (store-outputs rewrites it whole)."""
    from workshop_lib.teaching.notebook_files import (
        is_checked_cell,
        read_expected_outputs,
        with_expected_outputs,
    )

    notebook = with_expected_outputs(NOTEBOOK_DIR / name)
    checked = [cell for cell in code_cells(notebook) if is_checked_cell(cell)]
    assert checked, f"{name}: no cell marked # NBVAL_CHECK_OUTPUT"
    for cell in checked:
        assert any(output.get("text") for output in cell.outputs), cell.source
        assert all(output.output_type == "stream" for output in cell.outputs), cell.source
    assert sorted(read_expected_outputs(NOTEBOOK_DIR / name)) == \
        sorted(cell.source for cell in checked), f"{name}: stale expected outputs"


def test_autosaved_outputs_do_not_reach_nbval(tmp_path):
    """After a session in JupyterLab the working notebook holds whatever the student ran: the
    copy nbval runs has only the expected outputs, in the checked cells."""
    from workshop_lib.teaching.notebook_files import (
        expected_outputs_path,
        is_checked_cell,
        read_expected_outputs,
        with_expected_outputs,
    )

    (tmp_path / "notebooks").mkdir()
    target = tmp_path / "notebooks" / PROBE
    notebook = read(PROBE)
    for cell in code_cells(notebook):
        cell.outputs = [nbformat.v4.new_output("stream", name="stdout", text="student's run\n")]
        cell.execution_count = 7
    nbformat.write(notebook, target)
    expected_outputs_path(target).parent.mkdir(parents=True)
    shutil.copy(expected_outputs_path(NOTEBOOK_DIR / PROBE), expected_outputs_path(target))

    merged = with_expected_outputs(target)
    expected = read_expected_outputs(target)
    for cell in code_cells(merged):
        if is_checked_cell(cell):
            assert [dict(o) for o in cell.outputs] == expected[cell.source]
            assert cell.execution_count == 1
        else:
            assert cell.outputs == [] and cell.execution_count is None


def test_a_changed_checked_cell_is_named(tmp_path):
    from workshop_lib.errors import WorkshopError
    from workshop_lib.teaching.notebook_files import expected_outputs_path, with_expected_outputs

    (tmp_path / "notebooks").mkdir()
    target = tmp_path / "notebooks" / PROBE
    notebook = read(PROBE)
    for cell in code_cells(notebook):
        cell.source = cell.source.replace('"ECRL"', '"ECRU"')
    nbformat.write(notebook, target)
    with pytest.raises(WorkshopError, match="no expected outputs for 02_fibre_length"):
        with_expected_outputs(target)   # no tests/notebook_outputs/ beside it either
    expected_outputs_path(target).parent.mkdir(parents=True)
    shutil.copy(expected_outputs_path(NOTEBOOK_DIR / PROBE), expected_outputs_path(target))
    with pytest.raises(WorkshopError, match=r"ECRU.*store-outputs"):
        with_expected_outputs(target)


@pytest.mark.parametrize("name", sorted(NOTEBOOKS))
def test_structure_follows_the_workshop(name):
    """No autoreload, setup first, the equation, the exercise with a link to the student's
    file, its check, a question."""
    notebook = read(name)
    cells = code_cells(notebook)
    # autoreload prints tracebacks on a syntax error and keeps stale copies: the live model
    # reads exercises.py at every use instead.
    assert not any("autoreload" in cell.source for cell in cells)
    # The first cell is the imports and setup(): no %matplotlib (it imports pyplot, half a
    # second); the first figure switches the inline display on (teaching/plots.py).
    assert not any("%matplotlib" in cell.source for cell in cells)
    assert "dataset, model = setup()" in cells[0].source
    links = "(../workshop_lib/exercises.py)"
    markdown = "\n".join(cell.source for cell in notebook.cells if cell.cell_type == "markdown")
    if name != "00_introduction.ipynb":
        assert "$$" in markdown and "| symbol | meaning | unit |" in markdown, \
            f"{name}: no displayed equation with its table of symbols and units"
    assert "## Questions" in markdown
    function, _ = NOTEBOOKS[name]
    if function is not None:
        assert f"`{function}`" in markdown and MATLAB_FILES[function] in markdown
        exercise_text = next(cell.source for cell in notebook.cells
                             if cell.cell_type == "markdown" and f"**`{function}`**" in cell.source)
        assert links in exercise_text, f"{name}: the exercise has no link to exercises.py"
        assert any(is_check_cell(cell, function) for cell in cells)
    # Plotting lives in workshop_lib.teaching.plots, not in the notebooks.
    assert not any("plt." in cell.source or "matplotlib.pyplot" in cell.source
                   for cell in cells)


def run_with_nbclient(name, extra_env):
    """Execute a notebook in a real kernel; return (notebook, CellExecutionError or None)."""
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    notebook = read(name)
    client = NotebookClient(notebook, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOK_DIR)}})
    try:
        client.execute(env=dict(os.environ, **extra_env))  # the kernel's environment
    except CellExecutionError as error:
        return notebook, error
    return notebook, None


def test_student_stubs_are_untouched():
    """The student-mode test below needs the stubs as shipped."""
    from workshop_lib.model.functions import student_functions

    functions = student_functions()
    arguments = {"activation_increment": (0.5, 0.1, 0.001),
                 "normalized_fibre_length": (0.3, 0.2, 0.1),
                 "force_length_factor": (1.0, 0.5), "muscle_torques": (0.01, 100.0)}
    for name, args in arguments.items():
        with pytest.raises(NotImplementedError):
            functions.get(name)(*args)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(NOTEBOOKS))
def test_student_mode_stops_at_the_first_exercise(name):
    _, stop_at = NOTEBOOKS[name]
    notebook, error = run_with_nbclient(name, {"WORKSHOP_MODEL": "student", **KERNEL_ENV})
    cells = code_cells(notebook)
    setup_output = "".join(output.get("text", "") for output in cells[0].outputs)
    assert "model: student" in setup_output and "data: " in setup_output
    if stop_at is None:
        assert error is None, f"{name} failed in student mode: {error}"
        return
    assert error is not None, f"{name} ran to the end with untouched stubs"
    assert error.ename == "ExerciseNotReady", error
    expected = f"not implemented yet: edit workshop_lib/exercises.py, function {stop_at}"
    assert expected in error.evalue
    failing = [cell for cell in cells
               if any(output.output_type == "error" for output in cell.outputs)]
    assert len(failing) == 1
    (output,) = [o for o in failing[0].outputs if o.output_type == "error"]
    shown = "\n".join(output.traceback)
    # The student sees the message and a hint, not the frames of the pipeline.
    assert len(output.traceback) <= 3 and expected in shown
    assert "Traceback" not in shown and "pipeline.py" not in shown and "File " not in shown
    # The check cell before it (when there is one) already said so, without a traceback.
    function, _ = NOTEBOOKS[name]
    if function is not None:
        (check_cell,) = [cell for cell in cells if is_check_cell(cell, function)]
        text = "".join(str(o.get("data", {}).get("text/plain", "")) for o in check_cell.outputs)
        assert "not implemented yet" in text and "Traceback" not in text


# ---------------------------------------------------------------------------------------------
# Where the student is: without OpenSim, its model or the teams' recordings, notebooks 06-08
# run to the end, and each cell that needs what is missing says so in one line.

#: Each notebook run without what it can do without, and the line its cells must print.
WITHOUT_OPTIONAL = {
    "06_stiffness.ipynb": ("no-opensim", "opensim is not installed: pip install -r "
                                         "requirements-msk.txt"),
    "07_own_recording.ipynb": ("no-model", "the OpenSim wrist model is missing: "
                                           "$WORKSHOP_OSIM_MODEL is "),
    "08_how_good_is_the_model.ipynb": ("no-opensim", "opensim is not installed: pip install "
                                                     "-r requirements-msk.txt"),
}


def without_optional_env(tmp_path, kind):
    """A kernel's environment with the model file missing, no recordings and, for
    ``no-opensim``, ``import opensim`` failing as it does where it is not installed."""
    env = {key: value for key, value in os.environ.items()
           if key not in ("WORKSHOP_RECORDINGS", "WORKSHOP_OSIM_MODEL")}
    env.update(KERNEL_ENV, WORKSHOP_MODEL="solution",
               WORKSHOP_OSIM_MODEL=str(tmp_path / "absent" / "Wrist_Model.osim"))
    if kind == "no-opensim":
        blocker = tmp_path / "no_opensim"
        blocker.mkdir()
        # None in sys.modules makes `import opensim` raise ImportError, as without the wheel.
        (blocker / "sitecustomize.py").write_text('import sys\nsys.modules["opensim"] = None\n')
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(blocker),
                                                          env.get("PYTHONPATH")]))
    return env


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(WITHOUT_OPTIONAL))
def test_runs_to_the_end_without_opensim_or_its_files(tmp_path, name):
    kind, line = WITHOUT_OPTIONAL[name]
    notebook, error = run_with_nbclient(name, without_optional_env(tmp_path, kind))
    assert error is None, f"{name} stopped without {kind}: {error}"
    guarded = [cell for cell in code_cells(notebook) if "reason" in cell.source]
    assert guarded, f"{name}: no cell checks what is missing"
    for cell in guarded:
        text = "".join(output.get("text", "") for output in cell.outputs)
        said = [row for row in text.splitlines() if line in row]
        assert len(said) == 1 and "Traceback" not in text, \
            f"{name}: a cell that needs OpenSim or its files did not say so in one line:\n" \
            f"{cell.source}\n---\n{text}"
    # Where the model is looked for is named: the variable, the file, what was expected.
    if kind == "no-model":
        assert "which is not a file" in said[0] and str(tmp_path / "absent") in said[0]


# ---------------------------------------------------------------------------------------------
# nbval: each notebook, with its expected outputs merged in, in a temporary folder with the
# nbval set-up of tests/nbval/ as its conftest.py; and proof that it really compares.

PROBE = "02_fibre_length.ipynb"
NBVAL_SUPPORT = REPO_ROOT / "tests" / "nbval"


def nbval_copy(tmp_path, name, change=None):
    """``tmp_path/notebooks/NAME`` with its expected outputs (``change`` applied to the first
    checked cell's text), beside the nbval set-up; returns the folder."""
    from workshop_lib.teaching.notebook_files import is_checked_cell, with_expected_outputs

    folder = tmp_path / "notebooks"
    folder.mkdir(parents=True)
    shutil.copy(NBVAL_SUPPORT / "nbval_conftest.py", folder / "conftest.py")
    for path in NBVAL_SUPPORT.glob("*.cfg"):
        shutil.copy(path, folder / path.name)
    notebook = with_expected_outputs(NOTEBOOK_DIR / name)
    if change is not None:
        checked = next(cell for cell in code_cells(notebook) if is_checked_cell(cell))
        checked.outputs[0].text = change(checked.outputs[0].text)
    nbformat.write(notebook, folder / name)
    return folder


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(NOTEBOOKS))
def test_nbval(tmp_path, name):
    """Every cell runs in solution mode; the checked cells print their expected outputs."""
    folder = nbval_copy(tmp_path, name)
    result = run_nbval(folder, dict(os.environ), name)
    assert result.returncode == 0, result.stdout[-6000:]


def run_nbval(folder, env, name=PROBE):
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "--nbval-lax",
         "--nbval-current-env", "-q", str(folder / name)],
        cwd=folder, env=env, capture_output=True, text=True, timeout=900)


def change_first_number(text):
    head, _, tail = text.partition("max ")
    digit = tail[0]
    return head + "max " + str((int(digit) + 1) % 10) + tail[1:]


@pytest.mark.slow
def test_nbval_fails_when_a_checked_number_changes_on_real_data(tmp_path, real_data_dir):
    folder = nbval_copy(tmp_path, PROBE, change_first_number)
    result = run_nbval(folder, dict(os.environ, WORKSHOP_DATA=str(real_data_dir)))
    assert result.returncode == 1, result.stdout[-3000:]
    assert "1 failed" in result.stdout and "EDCL l_norm" in result.stdout


@pytest.mark.slow
def test_demo_subject_masks_numbers_but_still_checks_lines(tmp_path):
    """No data at hand (no WORKSHOP_DATA, no ../shared beside the copy): demo subject."""
    from workshop_lib.data import PROJECT_DATA_DIR, REQUIRED_FILES

    if any((PROJECT_DATA_DIR / name).exists() for name in REQUIRED_FILES):
        pytest.skip("Input_data/ holds the workshop's files, so the demo subject is not used")
    env = {key: value for key, value in os.environ.items() if key != "WORKSHOP_DATA"}
    folder = nbval_copy(tmp_path, PROBE, change_first_number)
    result = run_nbval(folder, env)
    assert result.returncode == 0, result.stdout[-3000:]
    assert "synthetic demo subject" in result.stdout and "masked" in result.stdout

    renamed = nbval_copy(tmp_path / "renamed", PROBE, lambda text: text.replace("EDCL", "EDCX", 1))
    result = run_nbval(renamed, env)
    assert result.returncode == 1 and "1 failed" in result.stdout, result.stdout[-3000:]


def test_the_introduction_says_why_a_model_and_where_it_comes_from():
    notebook = read("00_introduction.ipynb")
    markdown = "\n".join(c.source for c in notebook.cells if c.cell_type == "markdown")
    code = "\n".join(c.source for c in notebook.cells if c.cell_type == "code")
    assert "## Why a model at all?" in markdown
    assert "cannot be measured in a living person" in markdown
    assert "one generic muscle model" in markdown and "Zajac 1989" in markdown
    assert "Delp et al. 2007" in markdown and "plots.physiology_chain()" in code


def test_jupyterlab_starts_at_the_root_so_the_students_file_is_reachable():
    """JupyterLab serves only the folder it starts in: started in notebooks/, it cannot open
    ../workshop_lib/exercises.py. Both READMEs start it at the root, on the first notebook."""
    for readme in (REPO_ROOT / "README.md",
                   REPO_ROOT / "workshop_lib" / "delivery" / "README_students.md"):
        text = readme.read_text()
        # Given a notebook alone, JupyterLab serves only its folder: --notebook-dir=. is needed.
        assert "jupyter lab --notebook-dir=. notebooks/00_introduction.ipynb" in text, readme
        assert "jupyter lab notebooks/\n" not in text and "--allow-root" in text, readme
    for path in sorted((REPO_ROOT / "notebooks").glob("*.ipynb")):
        for link in re.findall(r"\]\((\.\./[^)]+)\)", path.read_text()):
            assert (path.parent / link).resolve().is_file(), (path.name, link)
        # A link whose text is `code` renders as code, not as something to click.
        assert not re.findall(r"\[`[^\]]*`\]\(", path.read_text()), path.name
