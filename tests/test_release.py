"""The student release: built by the real ``python -m workshop_lib release``, then run from a
clean copy in a Python that cannot see this tree (no solutions/, no editable install).
"""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from workshop_lib.delivery.release import find_leaks, solution_body_lines

REPO_ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((REPO_ROOT / "notebooks").glob("*.ipynb"))

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def release(tmp_path_factory, data_dir):
    out = tmp_path_factory.mktemp("release") / "student"
    result = subprocess.run([sys.executable, "-m", "workshop_lib", "release", "--out", str(out)],
                            capture_output=True, text=True, cwd=REPO_ROOT, timeout=600)
    assert result.returncode == 0, result.stderr
    assert "student release" in result.stdout
    return out


def test_release_leaves_out_the_instructor_side(release):
    files = {p.relative_to(release).as_posix() for p in release.rglob("*") if p.is_file()}
    assert not any(f.startswith(("solutions/", "tests/", "benchmarks/", ".ci/")) for f in files)
    assert not any(f.startswith("workshop_lib/grading/") for f in files)
    assert not any("hidden" in f for f in files)
    for needed in ("README.md", "requirements.txt", "pyproject.toml", "Input_data/README.md",
                   "workshop_lib/exercises.py", "workshop_lib/_reference.npz",
                   "workshop_lib/checks/report.py", "MANIFEST.txt", "requirements-msk.txt",
                   # the wrist model's geometry without OpenSim, and the model's notice
                   "workshop_lib/data/wrist_geometry.npz",
                   "workshop_lib/data/WRIST_MODEL_LICENSE.txt"):
        assert needed in files, needed
    assert sorted(files) == (release / "MANIFEST.txt").read_text().split()
    assert {p.name for p in NOTEBOOKS} == {Path(f).name for f in files
                                           if f.startswith("notebooks/")}
    readme = (release / "README.md").read_text()
    assert "For instructors" not in readme and "solutions" not in readme
    assert "!workshop_lib/_reference.npz" in (release / ".gitignore").read_text()
    assert "!workshop_lib/data/wrist_geometry.npz" in (release / ".gitignore").read_text()


def test_release_is_for_students(release):
    """Its own requirements (no test tools), files every user can read, no instructor words."""
    import stat

    requirements = (release / "requirements.txt").read_text()
    for tool in ("pytest", "nbval", "playwright", "ruff"):
        assert tool not in requirements, tool
    assert "jupyterlab" in requirements and "-e ." in requirements
    for path in [release, *release.rglob("*")]:
        mode = stat.S_IMODE(path.stat().st_mode)
        assert mode == (0o755 if path.is_dir() else 0o644), (path, oct(mode))
    for path in [release / "README.md", *(release / "notebooks").glob("*.ipynb")]:
        text = path.read_text()
        for word in ("WORKSHOP_MODEL", "solution mode", "NBVAL", "For instructors", "solutions/"):
            assert word not in text, (path.name, word)


def test_student_requirements_pin_what_the_workbook_pins():
    import tomllib

    pinned = set(tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"][
        "dependencies"])
    template = REPO_ROOT / "workshop_lib" / "delivery" / "requirements_students.txt"
    lines = {line.strip() for line in template.read_text().splitlines()
             if line.strip() and not line.startswith(("#", "-e", "./"))}
    assert lines <= pinned


def test_release_holds_no_solution_source(release, tmp_path):
    lines = solution_body_lines()
    assert len(lines) >= 6
    assert find_leaks(release, lines) == []
    # An independent byte-level grep for the return expressions (the heart of each answer).
    returns = [line for line in lines if line.startswith("return ")]
    assert len(returns) == 4
    for path in release.rglob("*"):
        if path.is_file():
            data = path.read_bytes()
            assert not any(line.encode() in data for line in returns), path
    # The detector does find a planted leak (in a .py file and in a notebook).
    planted = tmp_path / "planted"
    shutil.copytree(release / "notebooks", planted / "notebooks")
    (planted / "helper.py").write_text(f"def f(L, F_M):\n    {returns[-1]}\n")
    notebook = json.loads(NOTEBOOKS[1].read_text())
    notebook["cells"].append({"cell_type": "code", "metadata": {}, "outputs": [],
                              "execution_count": None,
                              "source": ["def g(lMT, lsT, l0M):\n", f"    {returns[1]}\n"]})
    (planted / "notebooks" / "leak.ipynb").write_text(json.dumps(notebook, indent=1))
    assert {where for where, _ in find_leaks(planted, lines)} == {"helper.py",
                                                                 "notebooks/leak.ipynb"}


def test_released_notebooks_have_no_outputs(release):
    for path in sorted((release / "notebooks").glob("*.ipynb")):
        notebook = json.loads(path.read_text())
        for cell in notebook["cells"]:
            if cell["cell_type"] == "code":
                assert cell["outputs"] == [] and cell["execution_count"] is None, path.name
        assert "widgets" not in notebook.get("metadata", {})


#: Added after a notebook's first cells: where workshop_lib comes from, and no solutions/.
PROBE_CELL = ("import importlib.util, workshop_lib\n"
              "print('workshop_lib from', workshop_lib.__file__)\n"
              "print('solutions importable:', importlib.util.find_spec('solutions') is not None)")


def clean_kernel(tmp_path, clean):
    """A kernelspec whose Python (-S, explicit PYTHONPATH) sees the clean copy only.

    -S skips the site-packages .pth files, so neither the editable install of this tree nor
    its solutions/ are importable; the installed libraries come in through PYTHONPATH.
    """
    paths = sysconfig.get_paths()
    spec_dir = tmp_path / "jupyter" / "kernels" / "release-clean"
    spec_dir.mkdir(parents=True)
    (spec_dir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-S", "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "student release (clean copy)", "language": "python",
        "env": {"PYTHONPATH": os.pathsep.join([str(clean), paths["purelib"],
                                               paths["platlib"]]),
                "WORKSHOP_MODEL": "student", "MPLBACKEND": "Agg"},
    }))
    return tmp_path / "jupyter"


def first_cells_with_check(path):
    """The notebook up to its first check(...) cell (or its first code cell, the setup)."""
    import nbformat

    notebook = nbformat.read(path, as_version=4)
    code = [i for i, c in enumerate(notebook.cells) if c.cell_type == "code"]
    checks = [i for i in code if "check(" in notebook.cells[i].source]
    last = checks[0] if checks else code[0]
    notebook.cells = notebook.cells[: last + 1]
    notebook.cells.append(nbformat.v4.new_code_cell(PROBE_CELL))
    return notebook, bool(checks)


def cell_text(cell):
    parts = []
    for output in cell.get("outputs", []):
        if output.get("output_type") == "stream":
            parts.append(output.get("text", ""))
        elif output.get("output_type") == "error":
            parts.append(f"{output.get('ename')}: {output.get('evalue')}")
        else:
            parts.append(output.get("data", {}).get("text/plain", ""))
    return "".join(parts)


def test_clean_copy_runs_first_cells_and_checks_say_not_implemented(release, tmp_path,
                                                                    monkeypatch):
    from nbclient import NotebookClient

    clean = tmp_path / "clean"
    shutil.copytree(release, clean)
    monkeypatch.setenv("JUPYTER_PATH", str(clean_kernel(tmp_path, clean)))
    monkeypatch.delenv("WORKSHOP_MODEL", raising=False)
    checked = 0
    for path in sorted((clean / "notebooks").glob("*.ipynb")):
        notebook, has_check = first_cells_with_check(path)
        NotebookClient(notebook, kernel_name="release-clean", timeout=300, allow_errors=True,
                       resources={"metadata": {"path": str(path.parent)}}).execute()
        code_cells = [c for c in notebook.cells if c.cell_type == "code"]
        for cell in code_cells:
            assert not any(o.get("output_type") == "error" for o in cell.outputs), (
                path.name, cell.source[:80], cell_text(cell))
        probe = cell_text(code_cells[-1])
        assert f"workshop_lib from {clean}" in probe, (path.name, probe)
        assert "solutions importable: False" in probe, (path.name, probe)
        if has_check:
            checked += 1
            verdict = cell_text(code_cells[-2])
            assert "not implemented yet" in verdict, (path.name, verdict)
            assert "Traceback" not in verdict, (path.name, verdict)
    assert checked >= 4

    # The command line of the release works without the instructor's sub-commands.
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(clean), sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]))
    help_text = subprocess.run([sys.executable, "-S", "-m", "workshop_lib", "--help"],
                               cwd=clean, env=env, capture_output=True, text=True, timeout=120)
    assert help_text.returncode == 0, help_text.stderr
    assert "run" in help_text.stdout and "grade" not in help_text.stdout


def test_release_refuses_to_overwrite_a_folder_that_is_not_a_release(tmp_path):
    target = tmp_path / "precious"
    target.mkdir()
    (target / "thesis.tex").write_text("months of work")
    result = subprocess.run([sys.executable, "-m", "workshop_lib", "release", "--out",
                             str(target)], capture_output=True, text=True, cwd=REPO_ROOT,
                            timeout=120)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "not a previous release" in result.stderr
    assert (target / "thesis.tex").read_text() == "months of work"
    assert sorted(p.name for p in target.iterdir()) == ["thesis.tex"]
