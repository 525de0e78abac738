"""The class cache (issue 25, finding 6): built once by the instructor into the data folder,
read by every kernel (no MAT parsing, no scipy.signal), never served stale, never served from
a folder or an entry another user could have changed, never written by a student.

Every test uses its own copy of the data and its own user cache folder (``XDG_CACHE_HOME`` in
a tmp folder), so neither the user's cache nor the shared data is used or changed.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hub_support import is_check_cell

from workshop_lib.data import caches
from workshop_lib.data.formats import REQUIRED_FILES
from workshop_lib.data.reading import load_dataset
from workshop_lib.model import class_cache
from workshop_lib.model.chain import dataset_geometry

PROJECT_ROOT = Path(__file__).resolve().parents[1]
FIELDS = ("F0M", "l0M", "lsT", "time", "lMT", "L_flex", "L_dev", "emg_raw", "mvc_flexion_raw",
          "mvc_extension_raw", "labels")
#: What a hit must not import: the MAT readers and the filters.
READERS = ("scipy.io", "scipy.signal", "h5py", "matio")
NOBODY = 65534
#: A kernel's (or a python's) report of what it loaded: which readers were imported, and the
#: arrays, saved for the test to compare bit for bit.
PROBE = """
import sys, numpy as np
{prelude}
from workshop_lib import load_dataset
from workshop_lib.model.chain import dataset_geometry
dataset = load_dataset()
geometry = dataset_geometry(dataset)
np.savez({out!r}, emg=geometry["emg"], wrist_angle=geometry["wrist_angle"],
         **{{name: getattr(dataset, name) for name in {fields!r}}})
print("IMPORTED:" + ",".join(m for m in {readers!r} if m in sys.modules))
"""


@pytest.fixture
def cache_home(tmp_path, monkeypatch):
    home = tmp_path / "cache-home"
    monkeypatch.setenv("XDG_CACHE_HOME", str(home))
    monkeypatch.delenv(caches.CACHE_SWITCH, raising=False)
    return home


@pytest.fixture
def class_data(tmp_path, data_dir):
    """A copy of the nine files, root's (or the tester's) and 755, as install.sh leaves it."""
    folder = tmp_path / "class-data"
    folder.mkdir(mode=0o755)
    for name in REQUIRED_FILES:
        shutil.copy2(Path(data_dir) / name, folder / name)
        (folder / name).chmod(0o444)
    return folder


def user_entries(home):
    root = home / caches.CACHE_FOLDER_NAME
    return sorted(p for p in root.rglob("*.npy")) if root.is_dir() else []


def fresh(folder):
    """The dataset parsed and its signals computed with every cache off: the reference."""
    os.environ[caches.CACHE_SWITCH] = "0"
    try:
        dataset = load_dataset(folder)
        return dataset, dataset_geometry(dataset)
    finally:
        del os.environ[caches.CACHE_SWITCH]


def assert_same(dataset, geometry, reference, reference_geometry):
    for name in FIELDS:
        x, y = getattr(dataset, name), getattr(reference, name)
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), name
    assert dataset.muscles == reference.muscles
    assert dataset.angle_convention == reference.angle_convention
    for name in ("emg", "wrist_angle"):
        assert np.array_equal(geometry[name], reference_geometry[name]), name


def loaded(folder):
    dataset = load_dataset(folder)
    return dataset, dataset_geometry(dataclasses.replace(dataset, derived={}))


def test_the_class_cache_serves_the_same_arrays_and_writes_nothing_home(cache_home,
                                                                        class_data):
    target = class_cache.build_class_cache(class_data)
    assert target == class_data / caches.CLASS_CACHE_FOLDER
    modes = {path.relative_to(target).parts[0]: oct(path.stat().st_mode & 0o777)
             for path in target.rglob("*.npy")}
    assert modes == {"datasets": "0o444", "signals": "0o444"}
    assert oct(target.stat().st_mode & 0o777) == "0o755"
    reference = fresh(class_data)
    assert_same(*loaded(class_data), *reference)
    assert user_entries(cache_home) == []        # served from the class cache: nothing kept


def run_probe(folder, cache_home, tmp_path, prelude=""):
    out = tmp_path / "probe.npz"
    code = PROBE.format(prelude=prelude, out=str(out), fields=FIELDS, readers=READERS)
    completed = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
        timeout=180, env={**os.environ, "XDG_CACHE_HOME": str(cache_home),
                          "WORKSHOP_DATA": str(folder), "PYTHONPATH": str(PROJECT_ROOT)})
    assert completed.returncode == 0, completed.stderr[-2000:]
    imported = completed.stdout.split("IMPORTED:")[-1].strip()
    return (imported.split(",") if imported else []), np.load(out)


def assert_probe_same(arrays, reference, reference_geometry):
    for name in FIELDS:
        assert np.array_equal(arrays[name], getattr(reference, name)), name
    for name in ("emg", "wrist_angle"):
        assert np.array_equal(arrays[name], reference_geometry[name]), name


@pytest.mark.slow
def test_a_fresh_process_with_the_class_cache_imports_no_reader(cache_home, class_data,
                                                               tmp_path):
    class_cache.build_class_cache(class_data)
    imported, arrays = run_probe(class_data, cache_home, tmp_path)
    assert imported == []
    assert_probe_same(arrays, *fresh(class_data))
    assert user_entries(cache_home) == []


@pytest.mark.slow
def test_without_the_class_cache_the_same_process_parses(cache_home, class_data, tmp_path):
    """The control: the probe does see the readers when nothing is cached."""
    imported, arrays = run_probe(class_data, cache_home, tmp_path)
    assert "scipy.signal" in imported and "scipy.io" in imported
    assert_probe_same(arrays, *fresh(class_data))


def test_a_changed_data_file_is_never_served_its_old_entry(cache_home, class_data):
    class_cache.build_class_cache(class_data)
    lmt = class_data / "lMT.mat"
    lmt.chmod(0o644)
    import scipy.io
    values = scipy.io.loadmat(lmt)["LMT_lengths"]
    values[100, 5] *= 1.01
    scipy.io.savemat(lmt, {"LMT_lengths": values})
    dataset, geometry = loaded(class_data)
    assert dataset.lMT[100, 5] == values[100, 5]
    assert_same(dataset, geometry, *fresh(class_data))
    # The student's own cache took over the dataset; the signals, computed from the EMG
    # alone (unchanged), are still the class cache's, rightly.
    assert [path.parent.name for path in user_entries(cache_home)] == ["datasets"]


def plant(class_data, scale=2.0):
    """The class cache's dataset entry rewritten with lMT scaled (what an attacker would
    write), under the key a kernel looks for."""
    target = class_cache.build_class_cache(class_data)
    # The raw files' entry (the posed subject's is beside it: data/posing.py).
    (entry,) = [path for path in (target / "datasets").glob("*.npy")
                if "-posed-" not in path.name]
    stored = caches.read_cached_arrays(entry, shared=True)
    stored["lMT"] = stored["lMT"] * scale
    entry.chmod(0o644)
    caches.write_atomically(entry, caches.arrays_writer(stored))
    entry.chmod(0o444)
    return target, entry


def test_a_planted_entry_in_a_trusted_folder_is_served(cache_home, class_data):
    """The control of the next test: the key names the entry, the folder's trust is what
    keeps a planted one out."""
    plant(class_data)
    assert np.array_equal(load_dataset(class_data).lMT, 2 * fresh(class_data)[0].lMT)


@pytest.mark.parametrize("how", ["folder writable by others", "entry writable by others",
                                 "folder of another user", "folder is a link"])
def test_a_class_cache_others_could_change_is_not_trusted(cache_home, class_data, how,
                                                          tmp_path):
    target, entry = plant(class_data)
    if how == "folder writable by others":
        (target / "datasets").chmod(0o777)
    elif how == "entry writable by others":
        entry.chmod(0o666)
    elif how == "folder of another user":
        if os.geteuid() != 0:
            pytest.skip("needs root to give the folder to another user")
        os.chown(target, NOBODY, NOBODY)
    else:
        moved = tmp_path / "elsewhere"
        os.replace(target / "datasets", moved)
        (target / "datasets").symlink_to(moved)
    dataset, geometry = loaded(class_data)
    assert_same(dataset, geometry, *fresh(class_data))


def test_the_switch_turns_the_class_cache_off(cache_home, class_data, monkeypatch):
    plant(class_data)
    monkeypatch.setenv(caches.CACHE_SWITCH, "0")
    assert np.array_equal(load_dataset(class_data).lMT, fresh(class_data)[0].lMT)


@pytest.mark.slow
@pytest.mark.skipif(os.name != "posix" or os.geteuid() != 0,
                    reason="needs root to act as another user (uid 65534)")
def test_a_student_cannot_write_the_class_cache(class_data):
    target = class_cache.build_class_cache(class_data)
    script = ("import sys, pathlib\n"
              "target = pathlib.Path(sys.argv[1])\n"
              "attempts = [lambda: open(next(target.glob('datasets/*.npy')), 'ab'),\n"
              "            lambda: (target / 'datasets' / 'x.npy').write_bytes(b'x'),\n"
              "            lambda: (target / 'signals').rename(target / 's2'),\n"
              "            lambda: (target.parent / 'class-cache.x').mkdir()]\n"
              "for attempt in attempts:\n"
              "    try:\n"
              "        attempt()\n"
              "        print('WROTE')\n"
              "    except PermissionError:\n"
              "        print('refused')\n")
    completed = subprocess.run(["/usr/bin/python3", "-c", script, str(target)],
                               user=NOBODY, group=NOBODY, extra_groups=[], cwd="/",
                               capture_output=True, text=True, timeout=60)
    assert completed.stdout.split() == ["refused"] * 4, completed.stderr


def test_a_rebuild_replaces_the_folder_whole(cache_home, class_data):
    target = class_cache.build_class_cache(class_data)
    (target / "datasets").chmod(0o755)
    stray = target / "datasets" / "0123456789abcdef01234567.npy"
    stray.write_bytes(b"old")
    class_cache.build_class_cache(class_data)
    assert not stray.exists()
    assert sorted(p.name for p in class_data.iterdir() if p.name.startswith(".")) == []
    assert_same(*loaded(class_data), *fresh(class_data))


def test_the_command_builds_and_says_where(class_data, run_cli):
    completed = run_cli("class-cache", "--data", str(class_data))
    assert completed.returncode == 0, completed.stderr
    assert f"wrote:   {class_data / 'class-cache'}" in completed.stdout
    assert (class_data / "class-cache" / "signals").is_dir()


@pytest.mark.parametrize("problem", ["missing", "writable by others", "another user's",
                                     "not a dataset"])
def test_the_command_refuses_in_one_line(class_data, tmp_path, problem, run_cli):
    folder = class_data
    if problem == "missing":
        folder = tmp_path / "nowhere"
    elif problem == "writable by others":
        class_data.chmod(0o777)
    elif problem == "another user's":
        if os.geteuid() != 0:
            pytest.skip("needs root to give the folder to another user")
        os.chown(class_data, NOBODY, NOBODY)
    else:
        folder = tmp_path / "empty"
        folder.mkdir(mode=0o755)
    completed = run_cli("class-cache", "--data", str(folder))
    assert completed.returncode == 2
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {folder}"), completed.stderr
    if problem == "writable by others":
        assert f"chmod go-w {folder}" in lines[0]
    if problem == "another user's":
        assert f"belongs to uid {NOBODY}" in lines[0] and f"chown root {folder}" in lines[0]
    assert not (folder / "class-cache").exists()


@pytest.mark.slow
def test_a_kernel_with_the_class_cache_never_imports_the_readers(cache_home, class_data,
                                                                tmp_path):
    """A real ipykernel, as a student's notebook starts one on the hub: notebook 01's first
    cell and its check, then what it imported and the arrays it holds."""
    from jupyter_client.manager import start_new_kernel

    class_cache.build_class_cache(class_data)
    out = tmp_path / "kernel.npz"
    env = {**os.environ, "XDG_CACHE_HOME": str(cache_home), "WORKSHOP_DATA": str(class_data),
           "PYTHONPATH": str(PROJECT_ROOT), "MPLBACKEND": "module://matplotlib_inline."
           "backend_inline"}
    # The class's data alone, as on the hub (CI also builds the posed subject elsewhere and
    # names it in $WORKSHOP_POSED_DATA: not part of this class).
    env.pop("WORKSHOP_POSED_DATA", None)
    manager, client = start_new_kernel(kernel_name="python3", env=env, cwd=str(tmp_path))
    try:
        notebook = json.loads((PROJECT_ROOT / "notebooks" /
                               "01_activation_dynamics.ipynb").read_text(encoding="utf-8"))
        cells = ["".join(cell["source"]) for cell in notebook["cells"]
                 if cell["cell_type"] == "code"]
        first_check = next(i for i, code in enumerate(cells) if is_check_cell(code))
        printed = []

        def keep(message):
            content = message["content"]
            printed.append(content.get("text", "") + content.get("data", {}).get(
                "text/plain", ""))

        for code in cells[:first_check + 1] + [PROBE.format(
                prelude="", out=str(out), fields=FIELDS, readers=READERS)]:
            reply = client.execute_interactive(code, timeout=180, output_hook=keep)
            assert reply["content"]["status"] == "ok", reply["content"]
    finally:
        client.stop_channels()
        manager.shutdown_kernel(now=True)
    text = "".join(printed)
    assert "not implemented" in text or "✓" in text, text[-500:]
    assert text.split("IMPORTED:")[-1].strip() == ""
    assert_probe_same(np.load(out), *fresh(class_data))
    assert user_entries(cache_home) == []
