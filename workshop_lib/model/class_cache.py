"""``python -m workshop_lib class-cache --data DIR``: the class cache, built once by the
instructor so that no student's kernel parses the MAT files or imports scipy.signal.

It writes ``DIR/class-cache/`` (:data:`workshop_lib.data.caches.CLASS_CACHE_FOLDER`): the
dataset's entry (``datasets/``, :mod:`workshop_lib.data.dataset_cache`) and the signals'
entry (``signals/``: the EMG envelopes and the cue's angle, :mod:`.signal_cache`), under the
very keys a kernel computes from the files' bytes, the reader's code and the libraries'
versions. A kernel reads an entry there only when its key matches and no other user can have
changed it (:func:`workshop_lib.data.caches.trusted_folder`): built by root, folders 755 and
entries 444, it serves every student; anything else is a miss, and each student's own cache
serves as before.

Run it with the python the kernels run (the class's shared environment: the key holds the
libraries' versions and the reader's source) and again after every release or data change
(``hub/publish.sh`` does both). The folder appears whole or not at all: it is built beside,
then renamed into place.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

from ..data.caches import (
    ARRAYS_SUFFIX,
    CLASS_CACHE_FOLDER,
    arrays_writer,
    class_cache_dir,
    read_cached_arrays,
    write_atomically,
)
from ..data.dataset_cache import dataset_arrays, dataset_key, posed_key
from ..data.posing import load_posed_dataset
from ..data.reading import load_dataset
from ..errors import WorkshopError
from .signal_cache import compute_signals, signals_key

#: The kinds of entry the class cache holds (sub-folders), each read by one module.
KINDS = ("datasets", "signals")


def build_class_cache(data_folder) -> Path:
    """Write ``data_folder/class-cache`` afresh (see the module docstring); returns it.

    Raises
    ------
    WorkshopError
        One line: the folder is missing or not a dataset, others could write it (a kernel
        would not trust what is built there), or it cannot be written.
    """
    folder = Path(data_folder).resolve()
    if not folder.is_dir():
        raise WorkshopError(f"{folder}: --data is not a folder")
    status = folder.stat()
    if status.st_mode & 0o022:
        raise WorkshopError(f"{folder}: others can write this data folder, so no kernel would "
                            f"trust a cache in it (run: chmod go-w {folder})")
    if status.st_uid not in (0, os.getuid()):
        raise WorkshopError(f"{folder}: this data folder belongs to uid {status.st_uid}, so no "
                            f"other user's kernel would trust a cache in it (run: chown root "
                            f"{folder})")
    dataset = load_dataset(folder, cache=False)     # parsed here, never from any cache
    key = dataset_key(folder)
    if key is None:
        raise WorkshopError(f"{folder}: its files changed while they were read; run again")
    entries = {"datasets": {key: dataset_arrays(dataset)},
               "signals": {signals_key(dataset): compute_signals(dataset)}}
    # The subject posed as recorded too, as every kernel's setup() loads it (data/posing.py).
    posed, _ = load_posed_dataset(folder, cache=False)
    if posed.angle_convention != dataset.angle_convention and Path(posed.source) == folder:
        entries["datasets"][posed_key(key)] = dataset_arrays(posed)
        entries["signals"][signals_key(posed)] = compute_signals(posed)
    target = folder / CLASS_CACHE_FOLDER
    try:
        building = Path(tempfile.mkdtemp(prefix=f".{CLASS_CACHE_FOLDER}.", dir=folder))
    except OSError as error:
        raise WorkshopError(f"{folder}: cannot write the class cache here ({error.strerror})"
                            ) from None
    try:
        for kind, kept in entries.items():
            (building / kind).mkdir()
            for entry_key, arrays in kept.items():
                write_atomically(building / kind / f"{entry_key}{ARRAYS_SUFFIX}",
                                 arrays_writer(arrays))
        for path in building.rglob("*"):
            path.chmod(0o755 if path.is_dir() else 0o444)
        building.chmod(0o755)
        _swap_into_place(building, target)
    except OSError as error:
        shutil.rmtree(building, ignore_errors=True)
        raise WorkshopError(f"{target}: cannot write the class cache ({error})") from None
    return target


def _swap_into_place(built, target):
    """``built`` renamed to ``target``; the previous folder (if any) removed after."""
    old = None
    if target.exists() or target.is_symlink():
        old = target.with_name(f".{target.name}.old.{os.getpid()}")
        os.replace(target, old)
    os.replace(built, target)
    if old is not None and old.is_dir() and not old.is_symlink():
        shutil.rmtree(old)
    elif old is not None:
        old.unlink()


def served_entries(data_folder) -> dict:
    """{kind: True when a kernel here would read that entry of the class cache}: the check
    after building, as the kernels will see it (trust, keys)."""
    folder = Path(data_folder).resolve()
    dataset = load_dataset(folder, cache=False)
    keys = {"datasets": dataset_key(folder), "signals": signals_key(dataset)}
    served = {}
    for kind in KINDS:
        root = class_cache_dir(folder, kind)
        served[kind] = root is not None and read_cached_arrays(
            root / f"{keys[kind]}{ARRAYS_SUFFIX}", shared=True) is not None
    return served


def register(subparsers):
    """Add the ``class-cache`` sub-command."""
    parser = subparsers.add_parser(
        "class-cache", help="build the class's dataset and signal cache once (hub, as root)",
        description="Parse the data folder's files and filter the EMG once, into "
                    "DIR/class-cache/ (folders 755, entries 444), which every kernel of the "
                    "class reads instead of parsing the MAT files and importing scipy.signal. "
                    "Run it with the python the kernels use, as root, after every release "
                    "or data change (hub/publish.sh does).")
    parser.add_argument("--data", required=True, metavar="DIR",
                        help="the class's read-only data folder (e.g. /srv/workbook/data)")
    parser.set_defaults(handler=command_class_cache)


def command_class_cache(args):
    target = build_class_cache(args.data)
    served = served_entries(args.data)
    missing = [kind for kind, ok in served.items() if not ok]
    if missing:
        raise WorkshopError(f"{target}: built, but a kernel here would not read its "
                            f"{' and '.join(missing)} entry (is caching off: WORKSHOP_CACHE?)")
    print(f"wrote:   {target} (the dataset and the EMG envelopes, for {sys.executable})")
    if os.getuid() != 0:
        print(f"note:    built by uid {os.getuid()}: only that user's kernels trust it; the "
              f"students' kernels trust a class cache owned by root (run it as root)")
    return 0
