"""The student's loop as a student works it: edit exercises.py, save, re-run a cell out of
order; every run reads the file as saved, and no mistake of theirs shows a traceback.

The fast tests drive :class:`workshop_lib.model.functions.StudentModel` on a real file; the
slow one runs cells in a real Jupyter kernel (nbclient) in student mode.
"""

import os
import re
import textwrap
from pathlib import Path

import nbformat
import numpy as np
import pytest

from workshop_lib import simulate
from workshop_lib.errors import ExerciseError
from workshop_lib.model.functions import StudentModel

REPO_ROOT = Path(__file__).resolve().parents[1]
SOLUTION = (REPO_ROOT / "solutions" / "exercises.py").read_text()


def write(path, text):
    path.write_text(text)
    # The same second and the same size must still count as a change: StudentModel compares
    # the bytes, not the time stamp.
    os.utime(path, (1_000_000_000, 1_000_000_000))


def test_a_saved_fix_is_used_by_the_next_run(tmp_path, dataset):
    student_file = tmp_path / "exercises.py"
    write(student_file, SOLUTION.replace("return L * F_M", "return -L * F_M"))
    model = StudentModel(student_file)
    wrong = simulate(dataset, model, "torque").torque_flexion
    write(student_file, SOLUTION)
    right = simulate(dataset, model, "torque").torque_flexion
    np.testing.assert_array_equal(wrong, -right)
    assert np.abs(right).max() > 0


def test_a_stub_then_its_solution_without_restarting(tmp_path, dataset):
    stub = (REPO_ROOT / "workshop_lib" / "exercises.py").read_text()
    student_file = tmp_path / "exercises.py"
    write(student_file, stub)
    model = StudentModel(student_file)
    with pytest.raises(ExerciseError, match="not implemented yet"):
        simulate(dataset, model, "fibre_length")
    write(student_file, SOLUTION)
    assert simulate(dataset, model, "fibre_length").l_norm.shape == dataset.lMT.shape


@pytest.mark.parametrize("source, words", [
    ("def activation_increment(emg, a, dt)\n    return 0\n",
     "workshop_lib/exercises.py has a syntax error on line 1: expected ':'"),
    ("import not_a_module_anyone_has\n",
     "workshop_lib/exercises.py fails on import: raised ModuleNotFoundError"),
    ("x = 1\n", "no function named activation_increment"),
    (SOLUTION.replace("def force_length_factor(", "def force_lenght_factor("),
     "no function named force_length_factor (section 3): is `force_lenght_factor` a typo of "
     "force_length_factor?"),
])
def test_a_broken_file_is_one_line(tmp_path, source, words):
    student_file = tmp_path / "exercises.py"
    write(student_file, source)
    with pytest.raises(ExerciseError) as raised:
        StudentModel(student_file).activation_increment  # noqa: B018  (the access loads it)
    message = str(raised.value)
    assert words in message and "\n" not in message, message


def _copy_of_the_workbook(tmp_path):
    """The committed files of this workbook, copied (the kernel imports the copy)."""
    import shutil
    import subprocess

    listed = subprocess.run(["git", "ls-files"], cwd=REPO_ROOT, capture_output=True,
                            text=True, check=True).stdout.split()
    copy = tmp_path / "workbook"
    for name in listed:
        (copy / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO_ROOT / name, copy / name)
    return copy


def _run_cells(workbook, sources, timeout_s=300):
    """Execute ``sources`` as the cells of a notebook in notebooks/ of ``workbook``, in a real
    kernel in student mode that imports that workbook's package; return the executed cells
    (errors allowed, as a student runs on past them)."""
    from nbclient import NotebookClient

    notebook = nbformat.v4.new_notebook()
    notebook.cells = [nbformat.v4.new_code_cell(source) for source in sources]
    env = {k: v for k, v in os.environ.items() if k != "WORKSHOP_MODEL"}
    env["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
    # Ahead of the editable install's finder, which comes after the path entries.
    env["PYTHONPATH"] = str(workbook)
    NotebookClient(notebook, timeout=timeout_s, kernel_name="python3", allow_errors=True,
                   resources={"metadata": {"path": str(workbook / "notebooks")}}
                   ).execute(env=env)
    return notebook.cells


def _shown(cell):
    """Everything a cell shows: streams, results and error lines (ANSI colours removed)."""
    parts = []
    for output in cell.outputs:
        if output.output_type == "stream":
            parts.append(output.text)
        elif output.output_type == "error":
            parts.extend(output.traceback)
        else:
            parts.append(str(output.get("data", {}).get("text/plain", "")))
    return re.sub(r"\x1b\[[0-9;]*m", "", "\n".join(parts))


@pytest.mark.slow
def test_in_a_kernel_out_of_order_cells_and_edits_never_show_a_traceback(dataset, tmp_path):
    """Stub, then a missing result, then a syntax error, then the fix: in one kernel, with the
    student's file edited between cells as JupyterLab's editor saves it."""
    workbook = _copy_of_the_workbook(tmp_path)
    student_file = workbook / "workshop_lib" / "exercises.py"
    original = student_file.read_text()
    broken = original.replace("def normalized_fibre_length(lMT, lsT, l0M):",
                              "def normalized_fibre_length(lMT, lsT, l0M)")
    edit = textwrap.dedent("""\
        from pathlib import Path
        import workshop_lib
        Path(workshop_lib.__file__).with_name("exercises.py").write_text({text!r})
        """)
    cells = _run_cells(workbook, [
            "from workshop_lib.teaching.notebook import run, setup\n"
            "from workshop_lib.checks import check\ndataset, model = setup()\n"
            "import workshop_lib\nprint('package:', workshop_lib.__file__)",
            'results = run(dataset, model, until="fibre_length")',      # the stub
            "print(results.l_norm.shape)",                              # never made
            edit.format(text=broken),
            'check("normalized_fibre_length")',                          # syntax error
            'results = run(dataset, model, until="fibre_length")',
            edit.format(text=original.replace(
                '    raise NotImplementedError(\n        "Student exercise: '
                'normalized_fibre_length', '    return (lMT - lsT) / l0M\n    raise '
                'NotImplementedError(\n        "Student exercise: normalized_fibre_length')),
            'results = run(dataset, model, until="fibre_length")\nprint(results.l_norm.shape)',
        ])
    shown = [_shown(cell) for cell in cells]
    assert f"package: {workbook}" in shown[0], shown[0]
    assert "Traceback" not in "\n".join(shown), "\n---\n".join(shown)
    assert ("✗ not implemented yet: edit workshop_lib/exercises.py, function "
            "normalized_fibre_length") in shown[1]
    assert "`results` is not defined yet: run the cells above" in shown[2]
    assert "has a syntax error on line" in shown[4] and "has a syntax error" in shown[5]
    assert f"({dataset.n_samples}, 43)" in shown[7], shown[7]


# --- in-place mistakes cannot poison the session (issue 24, item 1) ---------------------------

#: Each exercise written as a student who changes an input in place would write it: the values
#: are right, the caller's array is not.
IN_PLACE = {
    "activation_increment": ("    tau = np.where(emg > a, 0.01 * (0.5 + 1.5 * a), "
                             "0.04 / (0.5 + 1.5 * a))\n    emg -= a\n"
                             "    return emg / tau * dt\n"),
    "normalized_fibre_length": "    lMT -= lsT\n    lMT /= l0M\n    return lMT\n",
    "force_length_factor": ("    l_norm -= 1 + 0.15 * (1 - a)\n    l_norm /= 0.45\n"
                            "    return np.exp(-l_norm ** 2)\n"),
    "muscle_torques": "    L *= F_M\n    return L\n",
}


def in_place_exercises(names=tuple(IN_PLACE)):
    """The solution's exercises.py with the functions ``names`` changing an input in place."""
    import ast

    lines = SOLUTION.splitlines(keepends=True)
    for node in sorted((node for node in ast.parse(SOLUTION).body
                        if isinstance(node, ast.FunctionDef) and node.name in names),
                       key=lambda node: -node.lineno):
        body_start = node.body[1].lineno if ast.get_docstring(node) else node.body[0].lineno
        lines[body_start - 1:node.end_lineno] = [IN_PLACE[node.name]]
    return "".join(lines)


def test_in_place_mistakes_then_the_fix_at_every_entry_point(tmp_path, dataset):
    """check, run, both explorers and check_all, each after the in-place versions ran in the
    same process: the fix then passes everything, and every result equals the solution's."""
    from workshop_lib.checks import check, check_all
    from workshop_lib.model.functions import solution_functions
    from workshop_lib.teaching.explorers import ActivationExplorer, ForceLengthExplorer
    from workshop_lib.teaching.notebook import run

    student_file = tmp_path / "exercises.py"
    write(student_file, in_place_exercises())
    model = StudentModel(student_file)
    for name in IN_PLACE:
        report = check(name, model, dataset)
        assert f"inputs unchanged: modifies its input `{_first(name)}` in place" in \
            str(report), str(report)
    run(dataset, model)
    ActivationExplorer(dataset, model).update(0.02, 0.05, 1.0)
    ForceLengthExplorer(dataset, model).update(0.5, 0.1, 0.7)
    assert not check_all(model, dataset).passed

    write(student_file, SOLUTION)
    report = check_all(model, dataset)
    assert report.passed, str(report)
    for name in IN_PLACE:
        assert check(name, model, dataset).passed
    expected = simulate(dataset, solution_functions())
    got = run(dataset, model)
    for stage in ("activation", "l_norm", "force_length", "torque_flexion", "torque_deviation"):
        np.testing.assert_array_equal(getattr(got, stage), getattr(expected, stage))
    activation, torque = ActivationExplorer(dataset, model).compute(0.01, 0.04, 1.5)
    np.testing.assert_array_equal(activation, expected.activation)
    np.testing.assert_allclose(torque, expected.torque_flexion, rtol=1e-12)


def _first(name):
    """The parameter the in-place version of ``name`` changes."""
    return {"activation_increment": "emg", "normalized_fibre_length": "lMT",
            "force_length_factor": "l_norm", "muscle_torques": "L"}[name]


def test_a_direct_call_of_a_loaded_function_gets_copies(tmp_path):
    """Plots and the stiffness call the functions directly: the loaded function itself hands
    the student copies, so the caller's array is unchanged."""
    student_file = tmp_path / "exercises.py"
    write(student_file, in_place_exercises())
    arms, forces = np.full((3, 2), 0.02), np.full((3, 2), 100.0)
    torques = StudentModel(student_file).muscle_torques(arms, forces)
    np.testing.assert_array_equal(arms, 0.02)
    np.testing.assert_allclose(torques, 2.0)
