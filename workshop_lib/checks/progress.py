"""While the workbook runs a student's code in a notebook: one line that says so at once and,
past a couple of seconds, for how long and how to stop it, so an endless loop is never a
silent ``[*]``.

The line is a Jupyter display with an id, updated in place from a background thread while the
kernel's main thread runs the student's code (JupyterLab, Jupyter Notebook and nbclient all
apply ``update_display_data``); when the code returns, the line is emptied. Outside a Jupyter
kernel (the grader, the command line, tests) it does nothing; where no thread can start
(Pyodide in the JupyterLite site) it shows one line that says how the code will stop.
"""

from __future__ import annotations

import html
import sys
import threading
import time
from types import TracebackType
from typing import Any

#: After how many seconds the line starts to say how long the code has run (s).
SHOW_ELAPSED_AFTER_S = 2.0
#: How often the line is updated after that (s).
TICK_S = 1.0
#: How to stop a running cell in JupyterLab (the toolbar's square button is Interrupt).
HOW_TO_STOP = "Kernel > Interrupt (the ■ button above the notebook)"


def _kernel_shell() -> Any:
    """The IPython shell of a Jupyter kernel, or None (plain Python, IPython in a terminal)."""
    ipython = sys.modules.get("IPython")
    shell = getattr(ipython, "get_ipython", lambda: None)() if ipython else None
    return shell if getattr(shell, "kernel", None) is not None else None


class RunningNotice:
    """A context manager: the line ``<what> …`` in the cell while the block runs.

    Parameters
    ----------
    what : str
        What is running, e.g. "checking activation_increment".
    limit_s : float or None
        The time after which the workbook stops the code itself (s), or None when nothing
        stops it but the student.
    """

    def __init__(self, what: str, limit_s: float | None = None) -> None:
        self.what, self.limit_s = what, limit_s
        self._handle: Any = None
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = 0.0

    def text(self, elapsed_s: float) -> str:
        """The line after ``elapsed_s`` seconds."""
        if elapsed_s < SHOW_ELAPSED_AFTER_S:
            return f"{self.what} …"
        limit = (f"; the check stops it at {self.limit_s:.0f} s" if self.limit_s is not None
                 else "")
        return (f"{self.what}: running for {elapsed_s:.0f} s{limit}. A loop that never "
                f"ends? Stop it with {HOW_TO_STOP}")

    def unattended_text(self) -> str:
        """The one line shown where it cannot be updated (no threads: Pyodide, in the
        JupyterLite site, where Kernel > Interrupt cannot stop Python either)."""
        if self.limit_s is not None:
            return f"{self.what} … (the check stops it at {self.limit_s:.0f} s if it runs on)"
        return (f"{self.what} … (if it never ends: Kernel > Restart Kernel, then run the "
                f"cells again)")

    def _show(self, text: str) -> None:
        bundle = {"text/plain": text,
                  "text/html": f"<div style='font-family:monospace;color:#57606a'>"
                               f"{html.escape(text)}</div>" if text else ""}
        try:
            if self._handle is None:
                from IPython.display import display

                self._handle = display(bundle, raw=True, display_id=True)
            else:
                self._handle.update(bundle, raw=True)
        except Exception:  # noqa: BLE001  (a notice must never break the check it announces)
            self._handle = None

    def _tick(self) -> None:
        while not self._done.wait(TICK_S if self.elapsed() >= SHOW_ELAPSED_AFTER_S
                                  else SHOW_ELAPSED_AFTER_S - self.elapsed()):
            self._show(self.text(self.elapsed()))

    def elapsed(self) -> float:
        return time.monotonic() - self._started

    def __enter__(self) -> RunningNotice:
        self._started = time.monotonic()
        if _kernel_shell() is None:
            return self
        self._show(self.text(0.0))
        if self._handle is not None:
            self._thread = threading.Thread(target=self._tick, name="running-notice",
                                            daemon=True)
            try:
                self._thread.start()
            except RuntimeError:   # no threads (Pyodide): one line, which stays until the end
                self._thread = None
                self._show(self.unattended_text())
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self._handle is not None:
            self._show("")
