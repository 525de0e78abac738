"""The student's loop as a student works it: edit exercises.py, save, re-run a cell out of
order; every run reads the file as saved, and no mistake of theirs shows a traceback.

The fast tests drive :class:`workshop_lib.model.functions.StudentModel` on a real file; the
slow one runs cells in a real Jupyter kernel (nbclient) in student mode.
"""

import os
import re
import sys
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
    """A cell before the setup cell, a stub, then a missing result, then a syntax error, then
    the fix: in one kernel, with the student's file edited between cells as JupyterLab's
    editor saves it."""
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
            # A plot cell before the setup cell (issue 35): the environment's kernel
            # configuration says which cell to run, before setup() ever ran.
            'results = run(dataset, model, until="activation")',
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
    before_setup, *shown = [_shown(cell) for cell in cells]
    assert before_setup.startswith("✗ `run` is not defined yet: run the cells above this one "
                                   "first"), before_setup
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


class _Kernel:
    """A real IPython kernel (jupyter_client) in ``workbook/notebooks``, in student mode,
    importing that workbook's package: every iopub message of each execution is kept."""

    def __init__(self, workbook):
        from jupyter_client.manager import start_new_kernel

        env = {k: v for k, v in os.environ.items() if k != "WORKSHOP_MODEL"}
        env.update(MPLBACKEND="module://matplotlib_inline.backend_inline",
                   PYTHONPATH=str(workbook))
        self.manager, self.client = start_new_kernel(
            kernel_name="python3", cwd=str(workbook / "notebooks"), env=env)

    def execute(self, code, timeout_s=300, on_message=None):
        """The iopub messages of one execution, in order, until the kernel is idle again."""
        import time

        msg_id = self.client.execute(code, store_history=False)
        messages, deadline = [], time.monotonic() + timeout_s
        while True:
            message = self.client.get_iopub_msg(timeout=max(deadline - time.monotonic(), 1))
            if message["parent_header"].get("msg_id") != msg_id:
                continue
            messages.append(message)
            if on_message is not None:
                on_message(message)
            if message["msg_type"] == "status" and \
                    message["content"]["execution_state"] == "idle":
                return messages

    def stop(self):
        self.client.stop_channels()
        self.manager.shutdown_kernel(now=True)


def _texts(messages, kinds=("stream", "display_data", "update_display_data",
                            "execute_result", "error")):
    """What the messages show, as plain text, one string per message."""
    out = []
    for message in messages:
        content = message["content"]
        if message["msg_type"] not in kinds:
            continue
        if message["msg_type"] == "stream":
            out.append(content["text"])
        elif message["msg_type"] == "error":
            out.append(re.sub(r"\x1b\[[0-9;]*m", "", "\n".join(content["traceback"])))
        else:
            out.append(content.get("data", {}).get("text/plain", ""))
    return out


def _edit(text):
    return ("from pathlib import Path\nimport workshop_lib\n"
            f"Path(workshop_lib.__file__).with_name('exercises.py').write_text({text!r})\n")


@pytest.mark.slow
def test_in_a_kernel_in_place_mistakes_then_the_fix_pass_everywhere(dataset, tmp_path):
    """Issue 24, item 1, in a real kernel as a student works: the in-place versions run
    through check, run, both explorers' sliders and check_all; then the fix, and check_all,
    check, run and a slider all give the solution's answers (the envelopes, the dataset and
    the reference were never changed)."""
    from workshop_lib.data.posing import load_posed_dataset
    from workshop_lib.model.functions import solution_functions

    # The dataset the kernel's setup() takes: the posed subject where it is built (CI).
    notebook_dataset, _ = load_posed_dataset(dataset.source)
    expected_peak = float(np.abs(simulate(notebook_dataset, solution_functions())
                                 .torque_flexion).max())
    workbook = _copy_of_the_workbook(tmp_path)
    kernel = _Kernel(workbook)
    try:
        def shown(code):
            return "\n".join(_texts(kernel.execute(code)))

        shown("from workshop_lib.teaching.notebook import run, setup\n"
              "from workshop_lib.checks import check, check_all\n"
              "from workshop_lib.teaching.explorers import activation_explorer, "
              "force_length_explorer\ndataset, model = setup()")
        shown(_edit(in_place_exercises()))
        text = shown('check("activation_increment")')
        assert "modifies its input `emg` in place" in text, text
        shown("results = run(dataset, model)")
        text = shown("explorer = activation_explorer(dataset, model)\n"
                     "explorer.sliders['tau_act'].value = 0.02\n"
                     "fl = force_length_explorer(dataset, model)\n"
                     "fl.sliders['width'].value = 0.6\nprint(explorer.status.value, "
                     "fl.status.value, 'moved')")
        assert "moved" in text and "✗" not in text, text
        text = shown("check_all()")
        assert all(f"modifies its input `{_first(name)}` in place" in text
                   for name in IN_PLACE), text

        shown(_edit(SOLUTION))
        text = shown("check_all()")
        assert text.count("✓") == 4 and "✗" not in text, text
        text = shown('print(check("activation_increment").passed)')
        assert "True" in text, text
        text = shown("import numpy as np\nresults = run(dataset, model)\n"
                     "print(repr(float(np.abs(results.torque_flexion).max())))")
        assert repr(expected_peak) in text, (expected_peak, text)
        text = shown("explorer.sliders['tau_act'].value = 0.01\n"
                     "a, _ = explorer.compute(0.01, 0.04, 1.5)\n"
                     "print(bool(np.array_equal(a, results.activation)))")
        assert "True" in text, text
    finally:
        kernel.stop()


@pytest.mark.slow
def test_in_a_kernel_an_endless_loop_says_it_runs_and_how_to_stop_it(tmp_path):
    """Issue 24, item 5: the check's cell says at once that it runs, after 2 s for how long
    and how to stop it, naming the function; Kernel > Interrupt (a real SIGINT from the
    kernel manager) ends it with one line; left alone, the 15 s limit ends it."""
    import threading

    from workshop_lib.checks.exercise_checks import CHECK_TIME_LIMIT_S

    workbook = _copy_of_the_workbook(tmp_path)
    kernel = _Kernel(workbook)
    endless = SOLUTION.replace("    return L * F_M", "    while True:\n        pass")
    assert endless != SOLUTION
    try:
        kernel.execute("from workshop_lib.checks import check\n" + _edit(endless))
        interrupted = threading.Event()

        def interrupt_once_told(message):
            texts = _texts([message])
            if texts and "running for" in texts[0] and not interrupted.is_set():
                interrupted.set()
                kernel.manager.interrupt_kernel()

        messages = kernel.execute('check("muscle_torques")', timeout_s=60,
                                  on_message=interrupt_once_told)
        texts = _texts(messages)
        assert "checking muscle_torques …" in texts[:3], texts   # at once, after the loading
        told = [t for t in texts if "running for" in t]
        assert told and "checking muscle_torques: running for 2 s; the check stops it at " \
            f"{CHECK_TIME_LIMIT_S:.0f} s" in told[0], texts
        assert "Kernel > Interrupt (the ■ button" in told[0]
        report = [t for t in texts if "✗" in t]
        assert report and "the check was interrupted" in report[0], texts
        assert not any("Traceback" in t or "KeyboardInterrupt" in t for t in texts), texts

        messages = kernel.execute('check("muscle_torques")', timeout_s=60)
        texts = _texts(messages)
        report = [t for t in texts if "✗" in t]
        assert report and (f"muscle_torques: did not finish within {CHECK_TIME_LIMIT_S:.0f} s: "
                           "is there a loop that never ends?") in report[0], texts
        assert "checked exercises.py as saved" in report[0]
        assert "" in texts, texts   # the running line emptied when the check returned
    finally:
        kernel.stop()


def test_the_check_says_when_the_file_was_saved(tmp_path, dataset):
    """Issue 24, item 6: every check of the student's file ends with the time it was saved;
    a save during the check (an autosave) is said too."""
    import time

    from workshop_lib.checks import check
    from workshop_lib.model.student_code import saved_note

    student_file = tmp_path / "exercises.py"
    student_file.write_text(SOLUTION)
    saved = time.time() - 42
    os.utime(student_file, (saved, saved))
    text = str(check("muscle_torques", StudentModel(student_file), dataset))
    clock = time.strftime("%H:%M:%S", time.localtime(saved))
    assert re.search(rf"note: checked exercises.py as saved 4[2-9] s ago \({clock}\); an edit "
                     r"not saved yet \(● on its tab\) is not checked$", text), text
    os.utime(student_file, (saved + 30, saved + 30))
    note = saved_note(student_file, checked=saved, now=saved + 40)
    assert note.startswith(f"checked exercises.py as saved 40 s ago ({clock})")
    assert note.endswith("it was saved again while the check ran: run the check again to "
                         "check that"), note


def test_mistakes_once_misread_are_not_told_the_old_words(dataset):
    """Issue 24, item 2: each planted mistake that used to be named wrong is not told it."""
    from mistakes import MISREAD

    from workshop_lib.checks import CheckReport, run_checks

    for name, implementation, words in MISREAD:
        text = str(CheckReport(run_checks(name, implementation, dataset)))
        assert "✗" in text and words not in text, (implementation.__name__, text)


def test_an_endless_loop_stops_where_no_interval_timer_exists(tmp_path, dataset):
    """Issue 35, item 3: in the JupyterLite site (Pyodide: no setitimer, no interrupt) the
    check's time limit comes from a trace function. An endless loop in the student's saved
    file becomes the one-line verdict after the limit, and the trace is gone afterwards."""
    import time

    from workshop_lib.checks import run_checks
    from workshop_lib.model.student_code import traced_time_limit

    student_file = tmp_path / "exercises.py"
    write(student_file, SOLUTION.replace("    return L * F_M\n",
                                         "    while True:\n        L = L + 0\n"))
    endless = StudentModel(student_file).muscle_torques
    before = sys.gettrace()
    started = time.monotonic()
    with traced_time_limit(0.5):
        results = run_checks("muscle_torques", endless, dataset)
    elapsed = time.monotonic() - started
    assert 0.5 <= elapsed < 5, elapsed
    assert sys.gettrace() is before
    assert all(not result.passed for result in results)
    assert "did not finish within 0.5 s: is there a loop that never ends?" in results[0].message
    # A right answer passes under the trace, the activation's Euler loop (one call per
    # sample) included.
    from solutions import exercises

    with traced_time_limit(15.0):
        results = run_checks("activation_increment", exercises.activation_increment, dataset)
    assert all(result.passed for result in results), results
