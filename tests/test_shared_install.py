"""The student release on a shared install, as a class server runs it (issue 17).

Built by the real ``release`` (under a strict umask), installed non-editably (``pip install``)
into a venv under a world-readable folder, the data in a read-only copy, then used by a second,
unprivileged user (``useradd -K UMASK=077``: a mode-700 home) who holds a copy of the release
in their home: the shared venv imports site-packages' workshop_lib, not solutions/; check()
reads the student's own exercises.py (stub: "not implemented yet"; correct: passes); the first
notebook runs in a real kernel; nothing is written into the package or the data; and with no
data and an unwritable cache folder the demo subject still works.

The venv borrows this environment's libraries (numpy, ipykernel, ...) through a ``.pth`` line
rather than downloading them: a plain path line, so this environment's editable install of the
instructor's tree (a .pth *import* hook) is not active there. Its Python must be one other
users can run (not under a mode-700 home): this interpreter's base if every folder above it
lets others through, else ``/usr/bin/pythonX.Y`` of the same version.
"""

from __future__ import annotations

import functools
import json
import os
import pwd
import shutil
import stat
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
STUDENT = f"wtstudent{os.getpid() % 100000}"


def _others_can_enter(path):
    """Every folder above ``path`` and ``path`` itself let other users through (o+x)."""
    path = Path(path).resolve()
    return all(p.stat().st_mode & 0o001 for p in [path, *path.parents])


@functools.lru_cache(maxsize=None)
def shared_python():
    """A Python of this version that an unprivileged user can run, or None."""
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    for candidate in (getattr(sys, "_base_executable", None), sys.executable,
                      f"/usr/bin/python{version}"):
        if candidate and Path(candidate).is_file() and _others_can_enter(candidate):
            probe = subprocess.run([candidate, "-c", "import sys, venv; print(sys.version_info"
                                    "[:2])"], capture_output=True, text=True, timeout=60)
            if probe.returncode == 0 and probe.stdout.strip() == str(sys.version_info[:2]):
                return candidate
    return None


def _why_not_possible():
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        return "needs root (useradd, runuser) to run the release as a second user"
    for tool in ("useradd", "userdel", "runuser"):
        if shutil.which(tool) is None:
            return f"{tool} not found: cannot create the second, unprivileged user"
    if shared_python() is None:
        return (f"no Python {sys.version_info.major}.{sys.version_info.minor} that other "
                f"users can run ({sys.executable} lies under a folder they cannot enter)")
    libraries = sysconfig.get_paths()["purelib"]
    if not _others_can_enter(libraries):
        return f"{libraries}: other users cannot enter it, so the test venv cannot borrow it"
    return None


_REASON = _why_not_possible()
#: The end-to-end tests: slow, and skipped (saying why) where a second user cannot be made.
shared_install_test = pytest.mark.skipif(_REASON is not None, reason=_REASON or "")


#: Run by the second user with the shared venv's Python, in their copy's notebooks/ folder.
PROBE = r'''
import importlib.util, json, os, sys
import workshop_lib
from workshop_lib.checks import check
from workshop_lib.model.functions import get_model_functions

out = {"package": os.path.dirname(workshop_lib.__file__),
       "solutions": importlib.util.find_spec("solutions") is not None,
       "student_file": str(get_model_functions("student").path)}
from workshop_lib.data import load_dataset
dataset = load_dataset()
out["data"] = str(dataset.source)
report = check("all")
out["stub_statuses"] = sorted({r.status for r in report.results})
out["stub_text"] = str(report)
answer = sys.argv[1] if len(sys.argv) > 1 else ""
if answer:
    with open(answer, encoding="utf-8") as source, \
            open("../workshop_lib/exercises.py", "w", encoding="utf-8") as target:
        target.write(source.read())
    report = check("all")
    out["answer_passed"] = report.passed
    out["answer_text"] = str(report)
print("PROBE " + json.dumps(out))
'''

#: Run by the second user: notebook 01 of their copy in a real kernel (nbclient).
RUN_NOTEBOOK = r'''
import sys, nbformat
from nbclient import NotebookClient
path = sys.argv[1]
notebook = nbformat.read(path, as_version=4)
notebook.cells.append(nbformat.v4.new_code_cell(
    "import importlib.util, sys, workshop_lib\n"
    "print('KERNEL', sys.executable, workshop_lib.__file__, "
    "importlib.util.find_spec('solutions') is not None)"))
NotebookClient(notebook, timeout=300, kernel_name="python3",
               resources={"metadata": {"path": "."}}).execute()
errors = [o for c in notebook.cells if c.cell_type == "code" for o in c.outputs
          if o.get("output_type") == "error"]
print("NOTEBOOK", len(notebook.cells), "cells,", len(errors), "errors")
print(notebook.cells[-1].outputs[0]["text"] if notebook.cells[-1].outputs else "KERNEL ?")
'''


def snapshot(folder):
    """Every path under ``folder`` with its size, mtime and mode (to prove nothing changed)."""
    found = {}
    for path in [Path(folder), *Path(folder).rglob("*")]:
        info = path.lstat()
        found[str(path)] = (info.st_size, info.st_mtime_ns, stat.S_IMODE(info.st_mode))
    return found


def as_student(home, *command, cwd=None, env=None, timeout=300):
    """Run ``command`` as the second user, in a clean environment."""
    environment = {"HOME": str(home), "USER": STUDENT, "LOGNAME": STUDENT,
                   "PATH": "/usr/local/bin:/usr/bin:/bin", "MPLBACKEND": "Agg",
                   "LANG": "C.UTF-8", **(env or {})}
    assignments = [f"{key}={value}" for key, value in environment.items()]
    return subprocess.run(["runuser", "-u", STUDENT, "--", "env", "-i", *assignments,
                           *map(str, command)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)


def probe_result(result):
    lines = [line for line in result.stdout.splitlines() if line.startswith("PROBE ")]
    assert result.returncode == 0 and lines, (result.stdout[-2000:], result.stderr[-2000:])
    return json.loads(lines[-1][len("PROBE "):])


@pytest.fixture(scope="module")
def shared(data_dir):
    """The shared install: release, venv, read-only data, and the second user's home."""
    timings = {}
    root = Path(tempfile.mkdtemp(prefix="wrist-shared-", dir="/tmp"))
    os.chmod(root, 0o755)
    created_user = False
    try:
        started = time.perf_counter()
        release = root / "release"
        built = subprocess.run(
            [sys.executable, "-m", "workshop_lib", "release", "--out", str(release)],
            cwd=REPO_ROOT, capture_output=True, text=True, timeout=600,
            preexec_fn=lambda: os.umask(0o077))
        assert built.returncode == 0, built.stderr
        timings["release"] = time.perf_counter() - started

        started = time.perf_counter()
        venv = root / "venv"
        python = shared_python()
        subprocess.run([python, "-m", "venv", "--without-pip", str(venv)], check=True,
                       timeout=120, preexec_fn=lambda: os.umask(0o022))
        venv_python = venv / "bin" / "python"
        site = Path(subprocess.run([venv_python, "-c", "import sysconfig; print(sysconfig."
                                    "get_paths()['purelib'])"], capture_output=True,
                                   text=True, check=True).stdout.strip())
        borrowed = dict.fromkeys([sysconfig.get_paths()["purelib"],
                                  sysconfig.get_paths()["platlib"]])
        (site / "_borrowed_libraries.pth").write_text("\n".join(borrowed) + "\n")
        os.chmod(site / "_borrowed_libraries.pth", 0o644)
        # pip builds in the source folder (build/, *.egg-info): from a throwaway copy.
        source = root / "build-copy"
        shutil.copytree(release, source)
        installed = subprocess.run(
            [venv_python, "-m", "pip", "install", "--no-deps", "--disable-pip-version-check",
             "--quiet", str(source)], capture_output=True, text=True, timeout=300,
            preexec_fn=lambda: os.umask(0o022))
        shutil.rmtree(source)
        if installed.returncode != 0:
            last = (installed.stderr.strip().splitlines() or ["?"])[-1]
            pytest.skip(f"pip could not build the release here (its build backend, "
                        f"setuptools>=68, comes from the package index): {last}")
        package = site / "workshop_lib"
        timings["venv_and_pip"] = time.perf_counter() - started

        data = root / "data"
        shutil.copytree(data_dir, data)
        for path in [data, *data.rglob("*")]:
            os.chmod(path, 0o555 if path.is_dir() else 0o444)

        subprocess.run(["useradd", "-m", "-K", "UMASK=077", "-s", "/bin/sh", STUDENT],
                       check=True, capture_output=True, timeout=60)
        created_user = True
        home = Path(pwd.getpwnam(STUDENT).pw_dir)
        copied = as_student(home, "cp", "-r", release, home / "workbook")
        assert copied.returncode == 0, copied.stderr
        # The answer the "student" saves later: readable by them, beside the probe.
        (root / "answer.py").write_bytes((REPO_ROOT / "solutions" / "exercises.py")
                                         .read_bytes())
        (root / "probe.py").write_text(PROBE)
        (root / "run_notebook.py").write_text(RUN_NOTEBOOK)
        for name in ("answer.py", "probe.py", "run_notebook.py"):
            os.chmod(root / name, 0o644)
        yield {"root": root, "release": release, "venv_python": venv_python, "site": site,
               "package": package, "data": data, "home": home, "timings": timings}
    finally:
        if created_user:
            subprocess.run(["userdel", "-r", STUDENT], capture_output=True, timeout=60)
        shutil.rmtree(root, ignore_errors=True)


@pytest.mark.slow
@shared_install_test
def test_the_install_holds_the_student_release_only(shared):
    package, site = shared["package"], shared["site"]
    release = shared["release"]            # built under umask 077, yet readable by all
    wrong = [(str(p), oct(stat.S_IMODE(p.stat().st_mode))) for p in [release, *release.rglob(
        "*")] if stat.S_IMODE(p.stat().st_mode) != (0o755 if p.is_dir() else 0o644)]
    assert wrong == []
    names = {p.relative_to(site).parts[0] for p in site.iterdir()}
    assert "solutions" not in names and "tests" not in names, names
    assert not (package / "grading").exists()
    assert not any("hidden" in p.name for p in package.rglob("*"))
    reference = package / "_reference.npz"
    assert reference.is_file(), "the baked reference is not installed as package data"
    assert stat.S_IMODE(reference.stat().st_mode) == 0o644
    unreadable = [p for p in [package, *package.rglob("*")]
                  if not p.stat().st_mode & (0o005 if p.is_dir() else 0o004)]
    assert unreadable == []
    home_mode = stat.S_IMODE(shared["home"].stat().st_mode)
    assert home_mode == 0o700, oct(home_mode)
    print(f"timings: {shared['timings']}")


@pytest.mark.slow
@shared_install_test
def test_a_second_user_checks_and_runs_their_own_copy(shared):
    home, package, data = shared["home"], shared["package"], shared["data"]
    before = {**snapshot(package), **snapshot(data)}
    notebooks = home / "workbook" / "notebooks"
    env = {"WORKSHOP_DATA": str(data)}

    started = time.perf_counter()
    result = probe_result(as_student(home, shared["venv_python"], shared["root"] / "probe.py",
                                     shared["root"] / "answer.py", cwd=notebooks, env=env))
    probe_s = time.perf_counter() - started
    assert result["package"] == str(package)
    assert result["solutions"] is False
    assert result["student_file"] == str(home / "workbook" / "workshop_lib" / "exercises.py")
    assert result["stub_statuses"] == ["not_implemented"], result["stub_text"]
    assert "not implemented yet" in result["stub_text"]
    assert result["answer_passed"], result["answer_text"]
    assert "Traceback" not in result["stub_text"] + result["answer_text"]

    started = time.perf_counter()
    notebook = as_student(home, shared["venv_python"], shared["root"] / "run_notebook.py",
                          "01_activation_dynamics.ipynb", cwd=notebooks, env=env)
    notebook_s = time.perf_counter() - started
    assert notebook.returncode == 0, (notebook.stdout[-2000:], notebook.stderr[-3000:])
    assert ", 0 errors" in notebook.stdout, notebook.stdout
    kernel = next(line for line in notebook.stdout.splitlines() if line.startswith("KERNEL"))
    assert kernel.split()[1:] == [str(shared["venv_python"]), str(package / "__init__.py"),
                                  "False"], kernel

    assert {**snapshot(package), **snapshot(data)} == before, "files changed in the package " \
                                                              "or the data"
    print(f"probe {probe_s:.1f} s, notebook 01 {notebook_s:.1f} s")


@pytest.mark.slow
@shared_install_test
def test_no_data_and_an_unwritable_cache_still_check(shared):
    """Without data the demo subject is cached in the user's XDG cache, never the package;
    where that folder cannot be written either, it is made for the process and not kept (and
    the checks still run on it, against the reference baked into the release)."""
    home, package = shared["home"], shared["package"]
    before = snapshot(package)
    notebooks = home / "workbook" / "notebooks"
    locked = shared["root"] / "locked-cache"
    locked.mkdir(exist_ok=True)
    os.chmod(locked, 0o555)
    for cache, kept in ((locked, False), (home / ".cache", True)):
        result = probe_result(as_student(
            home, shared["venv_python"], shared["root"] / "probe.py", shared["root"] /
            "answer.py", cwd=notebooks,
            env={"XDG_CACHE_HOME": str(cache)}))     # no WORKSHOP_DATA, no Input_data
        assert result["package"] == str(package)
        assert "demo" in result["data"], result["data"]
        assert result["answer_passed"], result["answer_text"]
        assert "full dataset" in result["answer_text"], result["answer_text"]
        demo = cache / "wrist-torque-workbook" / "demo_subject"
        assert demo.is_dir() is kept, (cache, kept)
    assert list(locked.iterdir()) == []
    assert snapshot(package) == before


def test_the_instructor_is_stopped_when_students_could_read_the_answers():
    # Not pytest's tmp_path: that lies in a mode-700 folder, which already hides everything.
    tmp_path = Path(tempfile.mkdtemp(prefix="wrist-instructor-", dir="/tmp"))
    try:
        _refused_when_readable(tmp_path)
    finally:
        shutil.rmtree(tmp_path)


def _refused_when_readable(tmp_path):
    from workshop_lib.grading.hidden import GradingError
    from workshop_lib.grading.private_files import (
        open_private_folders,
        refuse_if_private_files_are_readable,
    )

    project = tmp_path / "course"
    (project / "solutions").mkdir(parents=True)
    (project / "tests" / "hidden").mkdir(parents=True)
    for folder in (tmp_path, project, project / "tests"):
        os.chmod(folder, 0o755)
    os.chmod(project / "solutions", 0o755)
    os.chmod(project / "tests" / "hidden", 0o700)
    assert open_private_folders(project) == [str(project / "solutions")]
    with pytest.raises(GradingError) as refused:
        refuse_if_private_files_are_readable(project, command="grade")
    line = str(refused.value)
    assert line.count("\n") == 0 and line.endswith(f"chmod -R go-rwx {project / 'solutions'}")
    os.chmod(project, 0o700)              # a private instructor tree: nothing to say
    assert open_private_folders(project) == []
    refuse_if_private_files_are_readable(project, command="grade")
