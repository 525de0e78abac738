"""The dataset and signal caches (issue 16): a stale entry is impossible, two writers at once
are safe, the switches turn them off, and a hit imports no file reader or filter.

Every test here uses its own cache folder (``XDG_CACHE_HOME`` in a tmp folder) and its own copy
of the data, so the user's cache is neither used nor changed.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from workshop_lib import cli
from workshop_lib.data import caches, dataset_cache
from workshop_lib.data.formats import REQUIRED_FILES
from workshop_lib.data.reading import load_dataset
from workshop_lib.errors import DataError
from workshop_lib.model import signal_cache
from workshop_lib.model.chain import dataset_geometry

PROJECT_ROOT = Path(__file__).resolve().parents[1]
FIELDS = ("F0M", "l0M", "lsT", "time", "lMT", "L_flex", "L_dev", "emg_raw", "mvc_flexion_raw",
          "mvc_extension_raw", "labels")


@pytest.fixture
def cache_home(tmp_path, monkeypatch):
    home = tmp_path / "cache-home"
    monkeypatch.setenv("XDG_CACHE_HOME", str(home))
    monkeypatch.delenv(caches.CACHE_SWITCH, raising=False)
    return home


@pytest.fixture
def data_copy(tmp_path, data_dir):
    """A private copy of the nine files (real data when at hand, else the demo subject)."""
    folder = tmp_path / "data"
    folder.mkdir()
    for name in REQUIRED_FILES:
        shutil.copy2(Path(data_dir) / name, folder / name)
    return folder


def entries(home, kind):
    folder = home / caches.CACHE_FOLDER_NAME / kind
    return sorted(path for path in folder.iterdir() if path.is_file()) if folder.is_dir() else []


def assert_same_dataset(a, b):
    assert a.muscles == b.muscles and a.angle_convention == b.angle_convention
    assert a.source == b.source
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x, y), name


def test_a_hit_gives_the_same_dataset_bit_for_bit(cache_home, data_copy):
    parsed = load_dataset(data_copy, cache=False)
    assert entries(cache_home, "datasets") == []               # cache=False writes nothing
    first = load_dataset(data_copy)                            # a miss: parsed, then kept
    assert len(entries(cache_home, "datasets")) == 1
    second = load_dataset(data_copy)                           # a hit
    assert_same_dataset(parsed, first)
    assert_same_dataset(parsed, second)


def test_editing_one_byte_of_one_file_is_never_served_from_the_cache(cache_home, data_copy):
    load_dataset(data_copy)
    key_before = dataset_cache.dataset_key(data_copy)
    # One byte of the middle of lMT.mat (compressed data): whatever it decodes to now, the
    # loader must answer as if there were no cache.
    path = data_copy / "lMT.mat"
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0x01
    path.write_bytes(bytes(raw))
    assert dataset_cache.dataset_key(data_copy) != key_before
    try:
        uncached = load_dataset(data_copy, cache=False)
    except DataError as error:
        with pytest.raises(DataError) as cached_error:
            load_dataset(data_copy)
        assert str(cached_error.value) == str(error)
    else:
        assert_same_dataset(uncached, load_dataset(data_copy))


def test_an_edit_that_keeps_size_and_time_is_still_seen(cache_home, data_copy):
    """The entry is chosen by the bytes: an edit with the file's size and modification time
    put back (what the stat-based hint looks at) is not served from the old entry."""
    path = data_copy / "Muscle_properties.mat"
    before = load_dataset(data_copy, cache=False)
    properties = np.vstack([before.F0M, before.l0M, before.lsT])
    scipy.io.savemat(path, {"Muscle_properties": properties})  # uncompressed: a fixed size
    load_dataset(data_copy)
    load_dataset(data_copy)                                    # an entry and its hint
    status = path.stat()
    properties[0, 0] *= 2.0                                    # F0M of the first muscle
    scipy.io.savemat(path, {"Muscle_properties": properties})
    assert path.stat().st_size == status.st_size
    os.utime(path, ns=(status.st_atime_ns, status.st_mtime_ns))
    assert load_dataset(data_copy).F0M[0] == 2.0 * before.F0M[0]


def test_a_changed_value_is_read_not_the_old_entry(cache_home, data_copy):
    before = load_dataset(data_copy)
    properties = np.vstack([before.F0M, before.l0M, before.lsT])
    properties[0, 5] += 1.0                                    # one muscle's F0M, +1 N
    scipy.io.savemat(data_copy / "Muscle_properties.mat", {"Muscle_properties": properties})
    after = load_dataset(data_copy)
    assert after.F0M[5] == before.F0M[5] + 1.0
    assert len(entries(cache_home, "datasets")) == 2           # a new entry, the old one kept


def test_provenance_file_is_part_of_the_key(cache_home, data_copy):
    assert load_dataset(data_copy).angle_convention == "workshop"
    (data_copy / "msk_provenance.json").write_text('{"angle_convention": "recording"}')
    assert load_dataset(data_copy).angle_convention == "recording"


def test_a_truncated_entry_is_a_miss_and_is_made_again(cache_home, data_copy):
    parsed = load_dataset(data_copy)
    (entry,) = entries(cache_home, "datasets")
    entry.write_bytes(entry.read_bytes()[:1000])
    assert_same_dataset(parsed, load_dataset(data_copy))
    assert entry.stat().st_size > 1000


def test_switches_turn_the_caches_off(cache_home, data_copy, monkeypatch, tmp_path, capsys):
    monkeypatch.setenv(caches.CACHE_SWITCH, "0")
    dataset_geometry(load_dataset(data_copy))
    assert entries(cache_home, "datasets") == [] and entries(cache_home, "signals") == []
    monkeypatch.delenv(caches.CACHE_SWITCH)
    out = tmp_path / "run.npz"
    # The command line's own code, in this process (cache_home's monkeypatch puts the switch
    # that --no-cache sets back afterwards).
    code = cli.main(["run", "--data", str(data_copy), "--no-cache", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    assert out.is_file()
    assert entries(cache_home, "datasets") == [] and entries(cache_home, "signals") == []


def test_an_unwritable_cache_folder_still_loads(tmp_path, monkeypatch, data_copy):
    blocked = tmp_path / "not-a-folder"
    blocked.write_text("a file where the cache folder would be")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocked))
    dataset = load_dataset(data_copy)
    assert dataset_geometry(dataset)["emg"].shape == (dataset.n_samples, 2)


@pytest.mark.slow
def test_two_processes_writing_the_same_entry_at_once(cache_home, data_copy):
    """Four processes load the same new data at the same time (all miss, all write): each
    gets the right dataset, one valid entry is left and no temporary file."""
    script = (
        "import sys, hashlib, numpy as np\n"
        "from workshop_lib.data.reading import load_dataset\n"
        "from workshop_lib.model.chain import dataset_geometry\n"
        "d = load_dataset(sys.argv[1]); g = dataset_geometry(d)\n"
        "h = hashlib.sha256(); [h.update(np.ascontiguousarray(a).tobytes()) for a in\n"
        "    (d.lMT, d.L_flex, d.L_dev, d.emg_raw, g['emg'])]\n"
        "print(h.hexdigest())\n")
    environment = {**os.environ, "XDG_CACHE_HOME": str(cache_home)}
    processes = [subprocess.Popen([sys.executable, "-c", script, str(data_copy)],
                                  cwd=PROJECT_ROOT, env=environment, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for _ in range(4)]
    outputs = [process.communicate(timeout=300) for process in processes]
    assert all(process.returncode == 0 for process in processes), [e for _, e in outputs]
    digests = {out.strip() for out, _ in outputs}
    assert len(digests) == 1
    for kind in ("datasets", "signals"):
        names = [path.name for path in entries(cache_home, kind)]
        assert len(names) == 1 and names[0].endswith(caches.ARRAYS_SUFFIX), names   # no .tmp left
    # ...and the entry they left is the dataset, read back.
    assert_same_dataset(load_dataset(data_copy, cache=False), load_dataset(data_copy))


def test_signals_key_follows_the_arrays_and_the_code(cache_home, data_copy, monkeypatch,
                                                    tmp_path):
    dataset = load_dataset(data_copy)
    key = signal_cache.signals_key(dataset)
    louder = dataclasses.replace(dataset, emg_raw=dataset.emg_raw * 2.0, derived={})
    assert signal_cache.signals_key(louder) != key
    edited = tmp_path / "emg.py"
    edited.write_bytes(Path(signal_cache.SIGNAL_SOURCES[0]).read_bytes() + b"\n# edited\n")
    monkeypatch.setattr(signal_cache, "SIGNAL_SOURCES",
                        (edited,) + tuple(signal_cache.SIGNAL_SOURCES[1:]))
    assert signal_cache.signals_key(dataset) != key


def test_cached_signals_equal_the_computed_ones(cache_home, data_copy, monkeypatch):
    dataset = load_dataset(data_copy)
    monkeypatch.setenv(caches.CACHE_SWITCH, "0")
    computed = dataset_geometry(dataclasses.replace(dataset, derived={}))
    monkeypatch.delenv(caches.CACHE_SWITCH)
    dataset_geometry(dataclasses.replace(dataset, derived={}))            # writes the entry
    assert len(entries(cache_home, "signals")) == 1
    served = dataset_geometry(dataclasses.replace(dataset, derived={}))   # reads it
    for name in ("emg", "wrist_angle", "dL_flex_dtheta_driven"):
        assert np.array_equal(computed[name], served[name]), name


@pytest.mark.slow
def test_a_hit_imports_no_reader_and_no_filter(cache_home, data_copy):
    """What makes `run` fast: with both entries there, neither scipy.io, scipy.signal, h5py
    nor mat-io is imported."""
    load_dataset(data_copy)
    dataset_geometry(load_dataset(data_copy))
    script = ("import sys\n"
              "from workshop_lib import load_dataset\n"
              "from workshop_lib.model.chain import dataset_geometry\n"
              "dataset_geometry(load_dataset(sys.argv[1]))\n"
              "print(' '.join(m for m in ('scipy.io', 'scipy.signal', 'h5py', 'matio')\n"
              "               if m in sys.modules))\n")
    completed = subprocess.run([sys.executable, "-c", script, str(data_copy)],
                               cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=120,
                               env={**os.environ, "XDG_CACHE_HOME": str(cache_home)})
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.strip() == ""


def test_the_least_recently_used_entries_are_removed(cache_home, monkeypatch):
    monkeypatch.setattr(caches, "MAX_ENTRIES", 3)
    folder = cache_home / "entries"

    def entry(index):
        return folder / f"{index}{caches.ARRAYS_SUFFIX}"

    for index in range(3):                    # three old entries, used 1970-01-01 00:00:0i
        assert caches.keep_arrays(entry(index), {"value": np.arange(index + 1)})
        os.utime(entry(index), ns=(index * 10**9,) * 2)
    assert caches.read_cached_arrays(entry(0))["value"].tolist() == [0]   # 0: used now
    for index in (3, 4):                      # each new entry pushes out the oldest
        assert caches.keep_arrays(entry(index), {"value": np.arange(index + 1)})
    assert sorted(path.stem for path in folder.iterdir()) == ["0", "3", "4"]


def test_without_threads_the_first_load_still_works(cache_home, data_copy, monkeypatch):
    """The browser's Pyodide cannot start a thread: the digest then follows the parse."""
    import threading

    def refuse(self):
        raise RuntimeError("can't start new thread")

    monkeypatch.setattr(threading.Thread, "start", refuse)
    parsed = load_dataset(data_copy)
    assert len(entries(cache_home, "datasets")) == 1
    assert_same_dataset(parsed, load_dataset(data_copy))
