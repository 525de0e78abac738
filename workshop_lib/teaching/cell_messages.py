"""A notebook cell's NameError as one line saying which cell to run first, in every kernel of
the workbook's environment from its start (before any cell ran), not only after ``setup()``.

Loaded as an IPython extension by the kernel configuration that the README's install puts in
the environment (``jupyterlab_settings/ipython_kernel_config.json``, installed to
``{sys.prefix}/etc/ipython/``, which IPython reads for every kernel of that environment);
``setup()`` installs it too, for kernels started elsewhere (the browser's Pyodide kernel, a
kernel of another environment). Only the standard library is imported here: the extension
costs a kernel's start next to nothing.
"""

from __future__ import annotations

import os
import sys
import traceback


def _in_library(filename: str) -> bool:
    """True for a frame of an installed module or of this package (not a notebook cell)."""
    package_dir = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    return (filename.startswith(package_dir) or "site-packages" in filename
            or filename.startswith(sys.prefix) or filename.startswith(sys.base_prefix))


def _name_not_defined(shell, etype, value, tb, tb_offset=None):
    """IPython handler for a NameError raised in a notebook cell: one line saying which cell
    to run first. A NameError raised inside a library is a real bug: its full traceback."""
    frames = traceback.extract_tb(tb)
    if not frames or _in_library(frames[-1].filename):
        return shell.showtraceback((etype, value, tb), tb_offset=tb_offset)
    name = getattr(value, "name", None) or str(value)
    message = (f"`{name}` is not defined yet: run the cells above this one first (Run > Run "
               f"All Above Selected Cell); if one of them stopped with ✗, fix what it says "
               f"and run it again")
    shell._showtraceback(etype, value, [f"✗ {message}"])
    return None


def install_cell_messages(shell=None) -> bool:
    """In a notebook kernel, show a NameError of a cell (a result an earlier cell did not
    make) as one line instead of a traceback. Returns False outside IPython."""
    if shell is None:
        try:
            from IPython import get_ipython
        except ImportError:
            return False
        shell = get_ipython()
    if shell is None or not hasattr(shell, "set_custom_exc"):
        return False
    shell.set_custom_exc((NameError,), _name_not_defined)
    return True


def load_ipython_extension(shell) -> None:
    """IPython's entry point (``InteractiveShellApp.extensions``)."""
    install_cell_messages(shell)
