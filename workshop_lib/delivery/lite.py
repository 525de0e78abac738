"""Build the workbook as a static JupyterLite site: JupyterLab and Python in the browser.

``python -m workshop_lib lite --pyodide DIR --out SITE [--data DIR]`` writes a folder that any
static web server can serve (``python -m http.server``, a university web space, GitHub Pages):
JupyterLab runs in the page and Python runs in it through Pyodide (WebAssembly). Nothing is
installed and, once the page has loaded, nothing leaves the machine.

What goes in:

- the student notebooks, stripped as the release strips them, each with one first code cell
  that installs ipywidgets from the site's own wheel index and puts the site's files on
  ``sys.path``; notebook 00 also says how to hand in ``exercises.py`` from the browser;
- ``workshop_lib/`` as the release bundles it (stubs, baked check reference, no grader), as
  editable files of the site's contents: the student edits ``workshop_lib/exercises.py`` in
  JupyterLab's editor, the browser keeps the edit, and every check and plot reads it;
- the dataset converted to MAT v5 (scipy.io) under the same nine names, which the same loader
  reads without h5py or mat-io (neither exists in the browser);
- the Pyodide folder given with ``--pyodide`` (only the packages the workbook needs, each
  checked against the sha256 of ``pyodide-lock.json``), with ``disablePyPIFallback``.

Atomic: built in a temporary folder beside ``--out``, then renamed into place; an existing
``--out`` must be a previous site (it holds :data:`MARKER_NAME`).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from ..errors import WorkshopError
from ..teaching.notebook_files import strip_notebook
from .pyodide import (
    PYODIDE_VERSION,
    copy_pyodide,
    missing_pyodide_message,
    validate_pyodide,
    wheel_from_installed,
)
from .release import (
    PACKAGE,
    PROJECT_ROOT,
    _check_stubs,
    _copy_package,
    find_leaks,
    solution_body_lines,
)
from .stubs import stale_stubs

#: Written into every site this command builds; an existing --out without it is refused.
MARKER_NAME = "workshop-lite-site.json"
#: Where the kernel sees the site's contents (JupyterLite's drive).
DRIVE = "/drive"
#: Pure-Python wheels the browser kernel installs from the site's own index (piplite), taken
#: from this environment so that they match the JupyterLab extension the site is built with.
SITE_WHEELS = ("ipywidgets", "comm", "jupyterlab_widgets")
#: Pyodide packages loaded when the kernel starts (numpy, scipy, matplotlib and their deps).
KERNEL_PACKAGES = ("numpy", "scipy", "matplotlib")
#: The workbook's JupyterLab settings, the ones `requirements.txt` installs for JupyterLab
#: (autosave every 5 s, so that a check reads the student's edit as in JupyterLab; no news).
WORKBOOK_SETTINGS_FILE = PROJECT_ROOT / "jupyterlab_settings" / "wrist-torque-workbook.json"
#: JupyterLab settings of the site beside the workbook's: every cell rendered (a figure or a
#: slider below the fold is drawn when its cell runs, not when it is scrolled to); closing a
#: notebook's tab shuts its kernel (each is a whole Python in the page, hundreds of MB).
SITE_LAB_SETTINGS = {
    "@jupyterlab/notebook-extension:tracker": {"windowingMode": "none", "kernelShutdown": True},
}


def lab_settings() -> dict:
    """The site's JupyterLab settings: the workbook's file, then the site's own."""
    try:
        workbook = json.loads(WORKBOOK_SETTINGS_FILE.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise LiteError(f"{WORKBOOK_SETTINGS_FILE}: the workbook's JupyterLab settings could "
                        f"not be read ({error})") from None
    return {**workbook, **SITE_LAB_SETTINGS}
#: The line that lets a cell import the workbook from the site's files, in a kernel where
#: nothing ran yet (after Kernel > Restart): the browser's Python has no installed copy. A
#: statement, not an expression: the last line of a cell would show its value ("True").
PATH_LINE = f"import sys\nif {DRIVE!r} not in sys.path:\n    sys.path.append({DRIVE!r})"
#: The first code cell of every notebook of the site. The font-cache warning is silenced:
#: every new kernel builds matplotlib's cache (its files live in the page's memory only),
#: and the warning came as a pink stderr block at the first figure of every notebook.
LITE_CELL = (
    "# In the browser (JupyterLite): ipywidgets from this site, and the workbook's files\n"
    "%pip install -q ipywidgets\n"
    "import logging\n"
    'logging.getLogger("matplotlib.font_manager").setLevel(logging.ERROR)\n'
    f"{PATH_LINE}"
)
#: What a check cell starts with; in the site the path line goes before it.
CHECK_IMPORT = "from workshop_lib.checks import check"
#: Markdown added to the first notebook: handing in from the browser, and resetting.
SUBMIT_TEXT = """\
### Working in the browser, and handing in

This copy of the workbook runs entirely in your browser (JupyterLite): nothing is installed
and nothing you type leaves your computer.

- *Your edits are kept by the browser* (its local storage for this site): save
  `workshop_lib/exercises.py` with Ctrl+S and it is still there after a reload or tomorrow,
  in the same browser on the same computer. Another browser, a private window or clearing the
  site's data starts from the original files.
- *Hand in*: in the file browser on the left, open `workshop_lib/`, right-click
  `exercises.py` and choose **Download** (this site's File menu has no Download). Hand in
  that `exercises.py` as it is: the grader reads it unchanged.
- *A check that never ends* (an endless loop): **Kernel > Interrupt** does nothing in the
  browser. Use **Kernel > Restart Kernel** (or reload the page), fix the loop, save, and run
  the check cell again: it works on its own after a restart.
- *One Python per notebook*: every notebook you open starts its own Python in the page (up to
  a minute or two to start, and several hundred MB of memory each). Keep one or two open;
  closing a notebook's tab shuts its Python.
- *Start again*: right-click `exercises.py` and choose **Delete**, then reload the page: the
  original stubs come back (download your version first if you want to keep it). To reset
  everything, clear this site's data in the browser's settings.
- *Limits*: grading, and OpenSim (notebooks 06, 07 and 08 say so where they would use it),
  need a real Python installation.
"""


class LiteError(WorkshopError):
    """A one-line reason why the site was not built."""


def _convert_dataset(dataset, folder):
    """Write ``dataset`` as the nine files in MAT v5 (scipy.io only, readable in Pyodide)."""
    import scipy.io

    folder.mkdir(parents=True)
    names = np.empty((1, len(dataset.muscles)), dtype=object)
    names[0, :] = list(dataset.muscles)
    files = {
        "Muscle_list.mat": {"Muscle_list": names},
        "Muscle_properties.mat": {"Muscle_properties": np.vstack(
            [dataset.F0M, dataset.l0M, dataset.lsT])},
        "time.mat": {"time": dataset.time.reshape(-1, 1)},
        "lMT.mat": {"LMT_lengths": dataset.lMT},
        "L_flex.mat": {"L_flex": dataset.L_flex},
        "L_dev.mat": {"L_dev": dataset.L_dev},
    }
    for name, emg, labels in (("Raw_EMG.mat", dataset.emg_raw, dataset.labels),
                              ("FlexionMVC.mat", dataset.mvc_flexion_raw, None),
                              ("ExtensionMVC.mat", dataset.mvc_extension_raw, None)):
        record = {"EMGraw": np.asarray(emg, dtype=np.float64)}
        if labels is not None:
            record["Labels"] = np.asarray(labels, dtype=np.float64)
        files[name] = {"RecInfo": record}
    for name, variables in files.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scipy.io.savemat(folder / name, variables, do_compression=True, oned_as="column")


def _lite_notebook(source, target, first):
    """The student notebook (release stripping), with the lite cell; the first says how to
    hand in."""
    import nbformat

    strip_notebook(source, target, for_students=True)
    notebook = nbformat.read(os.fspath(target), as_version=4)
    cells = notebook.cells
    index = next((i for i, cell in enumerate(cells) if cell.cell_type == "code"), len(cells))
    new = [nbformat.v4.new_code_cell(LITE_CELL)]
    if first:
        new.insert(0, nbformat.v4.new_markdown_cell(SUBMIT_TEXT))
    cells[index:index] = new
    for cell in cells:
        if cell.cell_type == "code" and cell.source.startswith(CHECK_IMPORT):
            cell.source = f"{PATH_LINE}\n{cell.source}"
    nbformat.write(notebook, os.fspath(target))


def _write_contents(contents, root, dataset):
    """The site's files: notebooks, workshop_lib (release bundling), converted Input_data."""
    from ..checks.reference import build_reference_bundle, dataset_fingerprint
    from ..data.reading import load_dataset

    stale = stale_stubs(root / "solutions" / "exercises.py", root / PACKAGE / "exercises.py")
    if stale:
        raise LiteError(f"{stale}: not building the site")
    _copy_package(root / PACKAGE, contents / PACKAGE)
    _check_stubs(contents / PACKAGE / "exercises.py")
    _convert_dataset(dataset, contents / "Input_data")
    converted = load_dataset(contents / "Input_data")
    if dataset_fingerprint(converted) != dataset_fingerprint(dataset):
        raise LiteError(f"{contents / 'Input_data'}: the converted dataset differs from "
                        f"{dataset.source}: not building")
    build_reference_bundle(contents / PACKAGE / "_reference.npz", datasets=[converted])
    (contents / "notebooks").mkdir()
    notebooks = sorted((root / "notebooks").glob("*.ipynb"))
    for i, notebook in enumerate(notebooks):
        _lite_notebook(notebook, contents / "notebooks" / notebook.name, first=i == 0)
    leaks = find_leaks(contents, solution_body_lines(root / "solutions" / "exercises.py"))
    if leaks:
        where, line = leaks[0]
        raise LiteError(f"{where}: holds solution code ({line!r}): not building the site")


def _write_lite_config(lite_dir, wheels_dir, pyodide_packages):
    """jupyter_lite_config.json (build) and jupyter-lite.json (the page's settings)."""
    config = {
        "LiteBuildConfig": {"apps": ["lab"], "no_sourcemaps": True, "no_unused_shared_packages":
                            True},
        "PipliteAddon": {"piplite_urls": [str(p) for p in sorted(wheels_dir.glob("*.whl"))]},
    }
    (lite_dir / "jupyter_lite_config.json").write_text(json.dumps(config, indent=2))
    settings = {
        "jupyter-lite-schema-version": 0,
        "jupyter-config-data": {
            "appName": "wrist-torque workbook",
            "litePluginSettings": {
                "@jupyterlite/pyodide-kernel-extension:kernel": {
                    "pyodideUrl": "./static/pyodide/pyodide.js",
                    "disablePyPIFallback": True,
                    "loadPyodideOptions": {"packages": list(pyodide_packages)},
                },
            },
        },
    }
    (lite_dir / "jupyter-lite.json").write_text(json.dumps(settings, indent=2))
    (lite_dir / "overrides.json").write_text(json.dumps(lab_settings(), indent=2))


def _check_out(out):
    if out.exists() and (not out.is_dir() or (any(out.iterdir())
                                              and not (out / MARKER_NAME).is_file())):
        raise LiteError(f"{out}: exists and is not a previous site (no {MARKER_NAME}): "
                        f"choose another --out or remove it")


def _jupyter_lite_build(lite_dir, contents, output):
    """Run ``jupyter lite build`` (from clean: an incremental build once dropped pyodideUrl)."""
    command = [sys.executable, "-m", "jupyterlite_core", "build", "--lite-dir", str(lite_dir),
               "--contents", str(contents), "--output-dir", str(output)]
    try:
        import jupyterlite_core  # noqa: F401
        import jupyterlite_pyodide_kernel  # noqa: F401
    except ImportError as error:
        raise LiteError(f"{error.name} is not installed: python -m pip install -r "
                        f"requirements-lite.txt") from None
    done = subprocess.run(command, cwd=lite_dir, capture_output=True, text=True,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})
    if done.returncode != 0:
        lines = [line for line in (done.stderr + done.stdout).splitlines() if line.strip()]
        raise LiteError(f"jupyter lite build failed: {lines[-1] if lines else 'no output'}")


def build_site(out, pyodide_dir=None, data_dir=None, project_root=None):
    """Build the JupyterLite site in ``out``; return (out, seconds taken).

    Parameters
    ----------
    out : str or Path
        Folder to create; if it exists it must be a previous site (or empty).
    pyodide_dir : str or Path
        A local Pyodide 0.27.7 distribution folder (``pyodide-lock.json``, the runtime and at
        least numpy, scipy, matplotlib and their dependencies). Required.
    data_dir : str or Path, optional
        The dataset (default: load_dataset's default, the demo subject without data).

    Raises
    ------
    LiteError
        One line: no or a wrong Pyodide folder, a file whose sha256 differs from the lock, a
        bad ``--out``, JupyterLite not installed. A bad dataset raises DataError.
    """
    from ..data.reading import load_dataset

    started = time.perf_counter()
    if pyodide_dir is None:
        raise LiteError(missing_pyodide_message())
    root = Path(project_root or PROJECT_ROOT)
    out = Path(out).resolve()
    _check_out(out)
    lock, needed = validate_pyodide(Path(pyodide_dir), KERNEL_PACKAGES, LiteError)
    dataset = load_dataset(data_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.building-"))
    try:
        contents, lite_dir = staging / "contents", staging / "lite"
        (lite_dir / "static").mkdir(parents=True)
        _write_contents(contents, root, dataset)
        copy_pyodide(Path(pyodide_dir), lock, needed, lite_dir / "static" / "pyodide")
        wheels = staging / "wheels"
        wheels.mkdir()
        for name in SITE_WHEELS:
            wheel_from_installed(name, wheels, LiteError)
        _write_lite_config(lite_dir, wheels, KERNEL_PACKAGES)
        site = staging / out.name
        _jupyter_lite_build(lite_dir, contents, site)
        if not (site / "static" / "pyodide" / "pyodide.js").is_file():
            raise LiteError(f"{site}: jupyter lite build left out static/pyodide: not publishing")
        (site / MARKER_NAME).write_text(json.dumps({
            "pyodide": PYODIDE_VERSION, "dataset": dataset.source,
            "notes": list(dataset.notes)}, indent=2) + "\n")
        if out.exists():
            os.replace(out, staging / "previous")
        os.replace(site, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out, time.perf_counter() - started


def register(subparsers):
    lite = subparsers.add_parser(
        "lite", help="build the workbook as a static JupyterLite site (runs in a browser)",
        description="Build a static website that runs the student workbook in the browser "
                    "(JupyterLab + Pyodide): the student notebooks, workshop_lib with the "
                    "exercise stubs as editable files, the dataset converted to MAT v5 and the "
                    "checks' baked reference. Serve it with any static web server, e.g. "
                    "'python -m http.server -d SITE'.")
    lite.add_argument("--out", required=True, metavar="SITE",
                      help="folder to create (replaced if it holds a previous site)")
    lite.add_argument("--pyodide", metavar="DIR",
                      help=f"a local Pyodide {PYODIDE_VERSION} folder (unpacked from "
                           f"pyodide-{PYODIDE_VERSION}.tar.bz2); required")
    lite.add_argument("--data", metavar="DIR",
                      help="dataset to convert into the site (default: $WORKSHOP_DATA, else "
                           "./Input_data, else the synthetic demo subject)")
    lite.set_defaults(handler=command_lite)


def command_lite(args):
    out, seconds = build_site(args.out, pyodide_dir=args.pyodide, data_dir=args.data)
    print(f"wrote:   {out} in {seconds:.1f} s")
    print(f"serve:   python -m http.server --bind 127.0.0.1 --directory {out} 8000, then "
          f"open http://127.0.0.1:8000/lab/index.html")
    return 0
