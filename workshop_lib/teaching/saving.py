"""JupyterLab's saves of the student's files, each written whole: a reader (the kernel's
check, reading ``exercises.py``) sees the file as it was or as it is saved, never half of it,
and two saves at once (the 5 s autosave and Ctrl+S, or two autosaves on a loaded machine)
each leave one whole version.

Why: jupyter_server's own "atomic" writing truncates the file and writes it in place, keeping
a backup only to restore on an error, and its asynchronous manager awaits between the two.
A check that read the file in between saw a half-written line ("'(' was never closed" while
the editor showed it closed); two saves in flight wrote over each other through two
descriptors, which left the tail of the longer version after the shorter one, and JupyterLab
then said the file had changed on disk (issue 35).

Here every save goes to a new file beside the target (a dot-file, so the file browser does
not list it), synced, given the target's permission bits, and renamed over it (``os.replace``:
atomic on POSIX and on Windows). The workbook's environment uses it for every JupyterLab it
serves: ``jupyterlab_settings/jupyter_server_config.json``, installed into
``{sys.prefix}/etc/jupyter/`` by ``requirements.txt`` (jupyter_server reads the
``jupyter_server_config.d/`` files beside it for extensions only).
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
from typing import IO, Any, Iterator

from jupyter_server.services.contents.largefilemanager import AsyncLargeFileManager

#: Permission bits of a new file before the umask, as ``open()`` gives them.
_NEW_FILE_MODE = 0o666


@contextlib.contextmanager
def written_whole(path: str, text: bool = True, encoding: str = "utf-8",
                  log: Any = None, **kwargs: Any) -> Iterator[IO]:
    """A file object whose contents replace ``path`` in one rename when the block ends
    without an error (and leave ``path`` untouched when it raises); a symlink's target is
    replaced, not the link. ``log`` is jupyter_server's, accepted and unused."""
    if os.path.islink(path):
        path = os.path.join(os.path.dirname(path), os.readlink(path))
    directory, name = os.path.split(os.path.abspath(path))
    partial = os.path.join(directory, f".~{name}.{secrets.token_hex(4)}.saving")
    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
    except FileNotFoundError:
        mode = None
    descriptor = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL,
                         _NEW_FILE_MODE if mode is None else 0o600)
    try:
        if text:
            kwargs.setdefault("newline", "\n")       # Unix line ends, as jupyter_server's
            handle = open(descriptor, "w", encoding=encoding, **kwargs)  # noqa: SIM115
        else:
            handle = open(descriptor, "wb", **kwargs)  # noqa: SIM115
        with handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        if mode is not None:
            os.chmod(partial, mode)
        os.replace(partial, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(partial)
        raise


class WholeFileContentsManager(AsyncLargeFileManager):
    """JupyterLab's default contents manager, with every save written whole
    (:func:`written_whole`)."""

    @contextlib.contextmanager
    def atomic_writing(self, os_path: str, *args: Any, **kwargs: Any) -> Iterator[IO]:
        directory = os.path.dirname(os.path.abspath(os_path))
        if not os.access(directory, os.W_OK):
            # A writable file in a folder the user cannot write (a shared read-only
            # folder): no file can be made beside it, so jupyter_server's own way.
            with super().atomic_writing(os_path, *args, **kwargs) as handle:
                yield handle
            return
        with self.perm_to_403(os_path), written_whole(os_path, *args, **kwargs) as handle:
            yield handle
