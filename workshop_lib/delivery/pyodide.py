"""What the JupyterLite site needs from outside the project: a Pyodide folder and a few wheels.

- :func:`validate_pyodide` checks a local Pyodide distribution folder (the runtime files, the
  lock of version :data:`PYODIDE_VERSION`, the package files the workbook needs and their
  sha256 against the lock); :func:`copy_pyodide` copies exactly those into the site.
- :func:`wheel_from_installed` re-packs an installed pure-Python distribution (ipywidgets and
  friends) as a wheel for the site's own index, so the browser's version is the one the site's
  JupyterLab extension was built with, and nothing is downloaded.
"""

from __future__ import annotations

import base64
import csv
import hashlib
import io
import json
import re
import shutil
import zipfile
from pathlib import Path

#: The Pyodide release jupyterlite-pyodide-kernel 0.6.1 runs.
PYODIDE_VERSION = "0.27.7"
PYODIDE_URL = f"https://github.com/pyodide/pyodide/releases/tag/{PYODIDE_VERSION}"
#: The runtime files of a Pyodide distribution (besides the lock and the package files).
RUNTIME_FILES = ("pyodide.js", "pyodide.mjs", "pyodide.asm.js", "pyodide.asm.wasm",
                 "python_stdlib.zip", "package.json")
#: Packages jupyterlite-pyodide-kernel installs itself when a kernel starts (from the lock).
KERNEL_OWN_PACKAGES = ("micropip", "packaging", "ssl", "sqlite3", "jedi", "ipython")
LOCK_NAME = "pyodide-lock.json"


def missing_pyodide_message():
    return (f"--pyodide DIR is required: the site runs Python with Pyodide {PYODIDE_VERSION}; "
            f"download pyodide-{PYODIDE_VERSION}.tar.bz2 from {PYODIDE_URL}, unpack it and "
            f"pass its pyodide/ folder")


def _normalise(name):
    return re.sub(r"[-_.]+", "-", name).lower()


def _sha256(path):
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def validate_pyodide(folder, wanted, error):
    """Check ``folder`` and return (lock dict, sorted lock keys of the packages needed).

    ``wanted`` are the packages the workbook loads; their dependencies (by the lock) and the
    kernel's own packages are added. ``error`` is the exception class to raise (one line).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise error(f"{folder}: Pyodide folder not found; {missing_pyodide_message()}")
    lock_path = folder / LOCK_NAME
    if not lock_path.is_file():
        raise error(f"{lock_path}: not found: {folder} is not a Pyodide distribution folder "
                    f"(expected {LOCK_NAME} beside pyodide.js)")
    try:
        lock = json.loads(lock_path.read_text(encoding="utf-8"))
        version = lock["info"]["version"]
        packages = lock["packages"]
    except (ValueError, KeyError, TypeError) as problem:
        raise error(f"{lock_path}: not a Pyodide lock file ({type(problem).__name__}: "
                    f"{problem})") from None
    if version != PYODIDE_VERSION:
        raise error(f"{lock_path}: Pyodide {version}, expected {PYODIDE_VERSION} (the version "
                    f"jupyterlite-pyodide-kernel 0.6.1 runs; {PYODIDE_URL})")
    for name in RUNTIME_FILES:
        if not (folder / name).is_file():
            raise error(f"{folder / name}: not found: an incomplete Pyodide {PYODIDE_VERSION} "
                        f"folder")
    by_name = {_normalise(key): key for key in packages}
    needed, todo = set(), [*wanted, *KERNEL_OWN_PACKAGES]
    while todo:
        name = _normalise(todo.pop())
        key = by_name.get(name)
        if key is None:
            raise error(f"{lock_path}: has no package {name!r}, which the workbook needs "
                        f"(numpy, scipy, matplotlib and their dependencies)")
        if key in needed:
            continue
        needed.add(key)
        todo.extend(packages[key].get("depends", []))
    for key in sorted(needed):
        entry = packages[key]
        path = folder / entry["file_name"]
        if not path.is_file():
            raise error(f"{path}: not found ({key}, listed in {LOCK_NAME})")
        if _sha256(path) != entry.get("sha256"):
            raise error(f"{path}: sha256 differs from {LOCK_NAME}: a damaged or altered file; "
                        f"download Pyodide {PYODIDE_VERSION} again ({PYODIDE_URL})")
    return lock, sorted(needed)


def copy_pyodide(folder, lock, needed, target):
    """Copy the runtime and the ``needed`` packages; write the lock trimmed to them."""
    target.mkdir(parents=True)
    for name in RUNTIME_FILES:
        shutil.copyfile(folder / name, target / name)
    trimmed = dict(lock, packages={key: lock["packages"][key] for key in needed})
    for entry in trimmed["packages"].values():
        shutil.copyfile(folder / entry["file_name"], target / entry["file_name"])
    (target / LOCK_NAME).write_text(json.dumps(trimmed), encoding="utf-8")


def _record_hash(data):
    return "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(
        b"=").decode()


def wheel_from_installed(name, target, error):
    """Write ``<name>-<version>-py3-none-any.whl`` into ``target`` from the installed files.

    Only what lies inside site-packages is packed (not data files such as the JupyterLab
    extension of jupyterlab_widgets, which the site gets from its build), without bytecode.
    """
    from importlib import metadata

    try:
        distribution = metadata.distribution(name)
    except metadata.PackageNotFoundError:
        raise error(f"{name} is not installed: python -m pip install -r "
                    f"requirements-lite.txt") from None
    version = distribution.version
    stem = f"{re.sub(r'[-.]+', '_', distribution.metadata['Name'])}-{version}"
    dist_info = f"{stem}.dist-info"
    members = {}
    for file in distribution.files or ():
        posix = file.as_posix()
        if posix.startswith("..") or "__pycache__" in posix or posix.endswith(".pyc"):
            continue
        top = posix.split("/", 1)[0]
        if top.endswith(".dist-info"):
            base = posix.split("/", 1)[1]
            if base in ("RECORD", "INSTALLER", "REQUESTED", "direct_url.json"):
                continue
            posix = f"{dist_info}/{base}"
        path = Path(str(distribution.locate_file(file)))
        if path.is_file():
            members[posix] = path.read_bytes()
    members[f"{dist_info}/WHEEL"] = (b"Wheel-Version: 1.0\nGenerator: workshop_lib lite\n"
                                     b"Root-Is-Purelib: true\nTag: py3-none-any\n")
    record = io.StringIO()
    writer = csv.writer(record, lineterminator="\n")
    for member, data in sorted(members.items()):
        writer.writerow([member, _record_hash(data), len(data)])
    writer.writerow([f"{dist_info}/RECORD", "", ""])
    members[f"{dist_info}/RECORD"] = record.getvalue().encode()
    path = Path(target) / f"{stem}-py3-none-any.whl"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for member, data in sorted(members.items()):
            info = zipfile.ZipInfo(member, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, data)
    return path
