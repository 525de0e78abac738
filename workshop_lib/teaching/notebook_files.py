"""The notebooks as committed carry no output; the expected outputs of the checked cells live
beside the tests.

A student who opens a notebook must not see the answers (the checked numbers, OpenSim results
they cannot reproduce) before doing the work, so every committed notebook is stripped of all
outputs. nbval still compares the cells marked ``# NBVAL_CHECK_OUTPUT``: their expected
outputs are kept in ``tests/notebook_outputs/NAME.json`` (keyed by the cell's source, so a
changed cell has no stale expectation) and merged into a temporary copy that nbval runs.

One stripper for every use (the committed notebooks, the student release, the nbval copy):
:func:`clean_outputs`, built on nbconvert's own ``ClearOutputPreprocessor``.

    python -m workshop_lib.teaching.notebook_files store-outputs notebooks/03_force_length.ipynb
    python -m workshop_lib.teaching.notebook_files strip notebooks/*.ipynb
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from ..data.caches import write_atomically
from ..data.demo import DEMO_NOTE
from ..errors import WorkshopError
from ..model.functions import MODEL_ENV_VAR

#: Comment that marks a cell whose output nbval compares with the stored one.
CHECKED_MARKER = "# NBVAL_CHECK_OUTPUT"
#: Cell metadata that records a run (timings, collapsed state), dropped with the outputs.
RUN_METADATA = {"collapsed", "scrolled", "execution", "ExecuteTime"}
#: Where the expected outputs are kept, relative to the project folder of the notebooks.
EXPECTED_RELATIVE = Path("tests") / "notebook_outputs"
#: Format of an expected-outputs file; a different number is refused, not misread.
EXPECTED_FORMAT = 1


def is_checked_cell(cell: Any) -> bool:
    """True for a code cell marked ``# NBVAL_CHECK_OUTPUT`` on a line of its own."""
    return cell.cell_type == "code" and any(
        line.strip() == CHECKED_MARKER for line in cell.source.splitlines())


def clean_outputs(notebook: Any) -> Any:
    """Drop every output, execution count, run metadata and saved widget state, in place."""
    from nbconvert.preprocessors import ClearOutputPreprocessor

    clear = ClearOutputPreprocessor(remove_metadata_fields=RUN_METADATA)
    for index, cell in enumerate(notebook.cells):
        clear.preprocess_cell(cell, {}, index)
    notebook.metadata.pop("widgets", None)
    return notebook


def _write_notebook(notebook: Any, path: str | os.PathLike) -> None:
    import nbformat

    write_atomically(path, lambda out: out.write(nbformat.writes(notebook).encode() + b"\n"))


def strip_notebook(source_path: str | os.PathLike, target_path: str | os.PathLike, *,
                   for_students: bool = False) -> None:
    """Copy a notebook with every output removed.

    ``for_students`` (the release, the JupyterLite site) also drops the
    ``# NBVAL_CHECK_OUTPUT`` lines: they are the instructor's test markers, not the lesson.
    """
    import nbformat

    notebook = clean_outputs(nbformat.read(os.fspath(source_path), as_version=4))
    if for_students:
        for cell in notebook.cells:
            if is_checked_cell(cell):
                cell.source = "\n".join(line for line in cell.source.splitlines()
                                        if line.strip() != CHECKED_MARKER)
    _write_notebook(notebook, target_path)


def expected_outputs_path(notebook_path: str | os.PathLike) -> Path:
    """``<project>/tests/notebook_outputs/<name>.json`` for ``<project>/notebooks/<name>.ipynb``."""
    path = Path(notebook_path).resolve()
    return path.parent.parent / EXPECTED_RELATIVE / f"{path.stem}.json"


def read_expected_outputs(notebook_path: str | os.PathLike) -> dict[str, list]:
    """The stored expected outputs of a notebook's checked cells: {cell source: outputs}."""
    path = expected_outputs_path(notebook_path)
    try:
        stored = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise WorkshopError(f"{path}: no expected outputs for {Path(notebook_path).name}; run "
                            f"python -m workshop_lib.teaching.notebook_files store-outputs "
                            f"{notebook_path}") from None
    except (OSError, ValueError) as error:
        raise WorkshopError(f"{path}: not an expected-outputs file ({error})") from None
    if not isinstance(stored, dict) or stored.get("format") != EXPECTED_FORMAT:
        raise WorkshopError(f"{path}: expected \"format\": {EXPECTED_FORMAT}, the layout that "
                            f"store-outputs writes")
    return {cell["source"]: cell["outputs"] for cell in stored["cells"]}


def with_expected_outputs(notebook_path: str | os.PathLike) -> Any:
    """The notebook, cleaned of whatever a session left in it (autosaved outputs), with the
    stored expected output in every checked cell: the copy nbval runs.

    Raises WorkshopError naming the cell when a checked cell has no stored output (a new or
    changed cell: run store-outputs).
    """
    import nbformat

    notebook = clean_outputs(nbformat.read(os.fspath(notebook_path), as_version=4))
    expected = read_expected_outputs(notebook_path)
    for cell in notebook.cells:
        if not is_checked_cell(cell):
            continue
        if cell.source not in expected:
            first_lines = " | ".join(cell.source.splitlines()[:3])
            raise WorkshopError(
                f"{notebook_path}: the checked cell [{first_lines}] has no stored expected "
                f"output in {expected_outputs_path(notebook_path)}; run python -m "
                f"workshop_lib.teaching.notebook_files store-outputs {notebook_path}")
        cell.outputs = [nbformat.from_dict(output) for output in expected[cell.source]]
        # nbval treats a cell without an execution count as never run and ignores its outputs.
        cell.execution_count = 1
    return notebook


def store_checked_outputs(path: str | os.PathLike, timeout_s: float = 600) -> Path:
    """Run a notebook in solution mode on the real data; write its checked cells' outputs to
    ``tests/notebook_outputs/NAME.json`` and the notebook itself back without any output.

    Refuses to store outputs computed on the synthetic demo subject. Both files are written
    through temporary files. Returns the expected-outputs file.
    """
    import nbformat
    from nbclient import NotebookClient

    path = os.fspath(path)
    notebook = nbformat.read(path, as_version=4)
    NotebookClient(notebook, timeout=timeout_s, kernel_name="python3",
                   resources={"metadata": {"path": os.path.dirname(os.path.abspath(path))}}
                   ).execute(env=dict(os.environ, **{MODEL_ENV_VAR: "solution"}))
    printed = "".join(output.get("text", "") for cell in notebook.cells
                      for output in cell.get("outputs", []))
    if DEMO_NOTE in printed:
        raise WorkshopError(f"{path}: ran on the synthetic demo subject; set WORKSHOP_DATA to "
                            f"the real Input_data folder before storing expected outputs")
    cells = []
    for cell in notebook.cells:
        if is_checked_cell(cell):
            outputs = [dict(output) for output in cell.outputs]
            for output in outputs:
                output.pop("execution_count", None)
            cells.append({"source": cell.source, "outputs": outputs})
    target = expected_outputs_path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"format": EXPECTED_FORMAT, "notebook": Path(path).name, "cells": cells},
                      indent=1, ensure_ascii=False, sort_keys=True) + "\n"
    write_atomically(target, lambda out: out.write(text.encode("utf-8")))
    _write_notebook(clean_outputs(notebook), path)
    return target


def main(argv: list[str] | None = None) -> None:
    """``python -m workshop_lib.teaching.notebook_files store-outputs|strip NOTEBOOK...``"""
    parser = argparse.ArgumentParser(prog="python -m workshop_lib.teaching.notebook_files",
                                     description=main.__doc__)
    parser.add_argument("action", choices=("store-outputs", "strip"),
                        help="store-outputs: rerun, keep the checked cells' outputs in "
                             "tests/notebook_outputs/ and strip the notebook; "
                             "strip: remove every output")
    parser.add_argument("notebooks", nargs="+")
    options = parser.parse_args(argv)
    for path in options.notebooks:
        if options.action == "store-outputs":
            print(f"store-outputs: {path} -> {store_checked_outputs(path)}")
        else:
            strip_notebook(path, path)
            print(f"strip: {path}")


if __name__ == "__main__":
    main()
