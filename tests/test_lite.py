"""python -m workshop_lib lite: its one-line refusals, and the converted dataset read without
h5py or mat-io (issue 15). The build itself and the browser: tests/test_lite_browser.py."""

import hashlib
import json
import shutil
import subprocess
import sys

import pytest
from lite_support import PYODIDE_DIR, ROOT

from workshop_lib import cli
from workshop_lib.delivery.lite import LiteError, _convert_dataset, build_site
from workshop_lib.delivery.pyodide import validate_pyodide


def test_without_pyodide_says_where_to_get_it(tmp_path):
    with pytest.raises(LiteError, match=r"--pyodide DIR is required.*pyodide-0\.27\.7\.tar\.bz2"):
        build_site(tmp_path / "site")
    assert not (tmp_path / "site").exists()


def test_missing_or_wrong_pyodide_folder(tmp_path):
    with pytest.raises(LiteError, match="Pyodide folder not found"):
        build_site(tmp_path / "site", pyodide_dir=tmp_path / "nowhere")
    with pytest.raises(LiteError, match="is not a Pyodide distribution folder"):
        build_site(tmp_path / "site", pyodide_dir=tmp_path)
    (tmp_path / "pyodide-lock.json").write_text(json.dumps(
        {"info": {"version": "0.26.0"}, "packages": {}}))
    with pytest.raises(LiteError, match="Pyodide 0.26.0, expected 0.27.7"):
        build_site(tmp_path / "site", pyodide_dir=tmp_path)
    assert not (tmp_path / "site").exists()


@pytest.mark.skipif(not (PYODIDE_DIR / "pyodide-lock.json").is_file(),
                    reason=f"{PYODIDE_DIR}: no Pyodide 0.27.7 folder")
def test_a_file_whose_sha256_differs_from_the_lock(tmp_path):
    copy = tmp_path / "pyodide"
    shutil.copytree(PYODIDE_DIR, copy)
    lock, needed = validate_pyodide(copy, ("numpy", "scipy", "matplotlib"), LiteError)
    assert {"numpy", "scipy", "matplotlib", "micropip"} <= set(needed)
    wheel = copy / lock["packages"]["scipy"]["file_name"]
    with open(wheel, "r+b") as handle:
        handle.seek(100)
        handle.write(b"x")
    assert hashlib.sha256(wheel.read_bytes()).hexdigest() != lock["packages"]["scipy"]["sha256"]
    with pytest.raises(LiteError, match=r"scipy-1\.14\.1.*sha256 differs from pyodide-lock\.json"):
        build_site(tmp_path / "site", pyodide_dir=copy)


def test_an_output_folder_that_is_not_a_site(tmp_path):
    (tmp_path / "site").mkdir()
    (tmp_path / "site" / "notes.txt").write_text("mine")
    with pytest.raises(LiteError, match="exists and is not a previous site"):
        build_site(tmp_path / "site", pyodide_dir=PYODIDE_DIR)
    assert (tmp_path / "site" / "notes.txt").read_text() == "mine"


def test_the_command_line_is_one_line(tmp_path, capsys):
    code = cli.main(["lite", "--out", str(tmp_path / "site")])
    stderr = capsys.readouterr().err
    assert code == 2
    assert stderr.count("\n") == 1 and stderr.startswith("error: --pyodide DIR")


@pytest.mark.slow
def test_converted_dataset_loads_without_h5py_or_matio(tmp_path):
    from workshop_lib import load_dataset
    from workshop_lib.checks.reference import dataset_fingerprint

    dataset = load_dataset()
    _convert_dataset(dataset, tmp_path / "Input_data")
    code = (
        "import sys; sys.modules['h5py'] = None; sys.modules['matio'] = None\n"
        "from workshop_lib import load_dataset\n"
        "from workshop_lib.checks.reference import dataset_fingerprint\n"
        f"d = load_dataset({str(tmp_path / 'Input_data')!r})\n"
        "print(dataset_fingerprint(d), sys.modules['h5py'] is not None)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [dataset_fingerprint(dataset), "False"]


@pytest.mark.skipif(not (PYODIDE_DIR / "pyodide-lock.json").is_file(),
                    reason=f"{PYODIDE_DIR}: no Pyodide 0.27.7 folder (the build checks it "
                           f"before the data)")
def test_missing_dataset_file_is_one_line(tmp_path):
    from workshop_lib import DataError, load_dataset

    _convert_dataset(load_dataset(), tmp_path / "data")
    (tmp_path / "data" / "L_dev.mat").unlink()
    with pytest.raises(DataError, match=r"L_dev\.mat: file not found"):
        build_site(tmp_path / "site", pyodide_dir=PYODIDE_DIR, data_dir=tmp_path / "data")
    assert not (tmp_path / "site").exists()


def test_the_opensim_notebooks_import_where_there_are_no_process_pools():
    """Pyodide has no _multiprocessing, so no concurrent.futures.process: notebooks 06 and 07
    import the osim modules anyway (the pool is imported where it is used), and what needs
    OpenSim says in one line that the browser has none."""
    code = (
        "import sys\n"
        "sys.modules['_multiprocessing'] = None\n"
        "sys.modules['concurrent.futures.process'] = None\n"
        "from workshop_lib.osim import msk, slopes\n"
        "from workshop_lib.teaching import opensim_comparison\n"
        "from workshop_lib.data import places\n"
        "sys.platform = 'emscripten'\n"
        "print(places.missing(opensim=True, model=True))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    from workshop_lib.data.places import OPENSIM_NOT_IN_BROWSER

    assert done.stdout.strip() == OPENSIM_NOT_IN_BROWSER
