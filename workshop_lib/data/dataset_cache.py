"""The parsed dataset, kept once per content: loading a dataset seen before reads one file
instead of parsing nine MAT files (and imports neither scipy.io, h5py nor mat-io).

An entry's key is a digest of the nine files' names and bytes (and of ``msk_provenance.json``
when it is there), of the source of the code that parses them and of the installed readers'
versions (:func:`workshop_lib.data.caches.library_stamp`): editing one byte of one file, the
reader or a library makes a new key, so a stale entry is never read. Entries live in the
class cache of the data folder when the instructor built one (``class-cache/datasets``, read
first, never written by a student's kernel) and in the user's cache folder (``datasets``; see
:mod:`workshop_lib.data.caches` for both), are written atomically, and are skipped with
``WORKSHOP_CACHE=0`` or ``load_dataset(..., cache=False)``.

The files' digest costs about 5 ms. For a folder never seen before it is computed on a
second thread while the files are parsed (hashlib releases the GIL), so a first load costs
the parse alone; which case applies is told by a hint keyed by the files' sizes, times and
inodes. The hint only picks that order: what is served is always chosen by the digest.
"""

from __future__ import annotations

import functools
import hashlib
import threading
from pathlib import Path
from typing import Callable

import numpy as np

from .caches import (
    ARRAYS_SUFFIX,
    class_cache_dir,
    content_key,
    keep_arrays,
    keep_in_cache,
    library_stamp,
    read_cached_arrays,
    source_stamp,
    user_cache_dir,
)
from .dataset import Dataset
from .formats import PROVENANCE_FILE, REQUIRED_FILES

#: Bumped when an entry's layout changes (the code's own edits change the key anyway).
CACHE_VERSION = "dataset-1"
#: The numeric fields of a Dataset, stored as they are.
ARRAY_FIELDS = ("F0M", "l0M", "lsT", "time", "lMT", "L_flex", "L_dev", "emg_raw",
                "mvc_flexion_raw", "mvc_extension_raw")


def cache_root() -> Path:
    """The datasets' cache folder (see :mod:`workshop_lib.data.caches`)."""
    return user_cache_dir("datasets")


#: The source files (beside this one) whose code turns the files into a Dataset.
READER_SOURCES = tuple(Path(__file__).with_name(name) for name in
                       ("reading.py", "dataset.py", "formats.py", "kinematics.py"))


def dataset_key(folder) -> str | None:
    """The cache key of the data in ``folder``, or None when a required file is missing
    (the reader then says which, in its own words)."""
    files = _files(Path(folder))
    if files is None:
        return None
    try:
        return content_key(files, CACHE_VERSION, source_stamp(*READER_SOURCES),
                           library_stamp("numpy", "scipy", "h5py", "matio"))
    except OSError:           # unreadable now: the reader will say so
        return None


def _files(folder):
    """The files behind a dataset of ``folder``, or None when a required one is missing."""
    files = [folder / name for name in REQUIRED_FILES]
    if not all(path.is_file() for path in files):
        return None
    provenance = folder / PROVENANCE_FILE
    return files + [provenance] if provenance.is_file() else files


def _stat_hint(folder) -> str | None:
    """A digest of the files' names, sizes, modification times and inodes (no bytes read)."""
    files = _files(folder)
    if files is None:
        return None
    digest = hashlib.sha256(CACHE_VERSION.encode())
    try:
        for path in files:
            status = path.stat()
            digest.update(f"{path.resolve()}:{status.st_size}:{status.st_mtime_ns}:"
                          f"{status.st_ino}:{status.st_dev}\0".encode())
    except OSError:
        return None
    return digest.hexdigest()[:24]


def _hint_path(hint):
    return cache_root() / "hints" / f"{hint}.txt"


def load_through_cache(folder, parse: Callable[[Path], Dataset]) -> Dataset:
    """The dataset of ``folder``: from its entry when one holds these bytes, else
    ``parse(folder)``, then kept (see the module docstring for the order of the work)."""
    folder = Path(folder)
    hint = _stat_hint(folder)
    if hint is None:                  # a file missing or unreadable: the reader says which
        return parse(folder)
    shared = class_cache_dir(folder, "datasets")
    if shared is not None:            # the instructor's entry, under the key computed here
        key = dataset_key(folder)
        dataset = cached_dataset(folder, key, shared) if key else None
        if dataset is not None:
            return dataset
    if _hint_path(hint).is_file():    # seen before, probably unchanged: the entry, verified
        key = dataset_key(folder)
        dataset = cached_dataset(folder, key) if key else None
        if dataset is not None:
            return dataset
        dataset = parse(folder)
    else:                             # probably new: digest and parse at the same time
        dataset, key = _parse_and_digest(folder, parse)
    if key:
        keep_dataset(dataset, key)
        keep_in_cache(_hint_path(hint), lambda handle: handle.write(key.encode()))
    return dataset


def _parse_and_digest(folder, parse):
    """(parse(folder), dataset_key(folder)), the digest on a second thread where there are
    threads (the browser's Pyodide has none: one after the other there)."""
    found: dict[str, str | None] = {}
    thread = threading.Thread(target=lambda: found.update(key=dataset_key(folder)),
                              name="dataset-digest", daemon=True)
    try:
        thread.start()
    except RuntimeError:              # "can't start new thread"
        return parse(folder), dataset_key(folder)
    try:
        dataset = parse(folder)
    finally:
        thread.join()
    return dataset, found.get("key")


def _entry(key, root=None):
    return (root or cache_root()) / f"{key}{ARRAYS_SUFFIX}"


def cached_dataset(folder, key, shared_root=None) -> Dataset | None:
    """The Dataset of entry ``key`` with ``source`` set to ``folder``, or None on a miss;
    ``shared_root``: that entry in a class cache folder instead of the user's."""
    stored = read_cached_arrays(_entry(key, shared_root), shared=shared_root is not None)
    if stored is None or not all(name in stored for name in ARRAY_FIELDS):
        return None
    labels = stored.get("labels") if bool(stored.get("has_labels", False)) else None
    return Dataset(muscles=tuple(str(name) for name in stored["muscles"]),
                   labels=labels, source=str(folder),
                   angle_convention=str(stored["angle_convention"]),
                   **{name: stored[name] for name in ARRAY_FIELDS})


def dataset_arrays(dataset: Dataset) -> dict:
    """The named arrays of an entry (what :func:`cached_dataset` reads back)."""
    arrays = {name: getattr(dataset, name) for name in ARRAY_FIELDS}
    arrays.update(muscles=np.array(dataset.muscles), angle_convention=dataset.angle_convention,
                  has_labels=dataset.labels is not None)
    if dataset.labels is not None:
        arrays["labels"] = dataset.labels
    return arrays


def keep_dataset(dataset: Dataset, key: str) -> bool:
    """Store ``dataset`` as entry ``key``; False when the cache folder cannot be written."""
    return keep_arrays(_entry(key), dataset_arrays(dataset))


# ---------------------------------------------------------------------------------------------
# The dataset posed by the recording's convention with the shipped geometry (data/posing.py)


@functools.lru_cache(maxsize=1)
def _geometry_digest() -> str:
    """The shipped geometry file's digest, read once per process (it is package data)."""
    from .wrist_geometry import GEOMETRY_FILE

    return hashlib.sha256(GEOMETRY_FILE.read_bytes()).hexdigest()[:16]


def posed_key(key: str) -> str:
    """The entry of ``key``'s dataset posed with the shipped geometry: the raw files' key and
    the geometry file's own digest (a refitted geometry is a new entry)."""
    return f"{key}-posed-{_geometry_digest()}"


def cached_posed_dataset(folder) -> tuple[Dataset | None, str | None]:
    """(the posed dataset of ``folder`` from the class cache or the user's, or None; the
    entry's key, None when the folder's files cannot be digested)."""
    key = dataset_key(folder)
    if key is None:
        return None, None
    entry = posed_key(key)
    shared = class_cache_dir(Path(folder), "datasets")
    for root in ([shared] if shared is not None else []) + [None]:
        dataset = cached_dataset(folder, entry, root)
        if dataset is not None:
            return dataset, entry
    return None, entry
