"""Keep freed memory in the process for reuse, so the model's large arrays do not page-fault.

One run of the model allocates a few dozen N x 43 float arrays (2.8 MB each on the workshop's
task). glibc's malloc hands blocks that large back to the kernel as soon as they are freed
(mmap'd blocks at once, the top of the heap beyond its trim threshold), so every run, every
slider move and every check touches fresh pages again. On this project's 2-core virtual
machines those page faults were half of the pipeline's time (benchmarks/pipeline.py, cold
run: 54 ms -> 28 ms with the thresholds below).

On glibc, :func:`keep_freed_memory` raises the mmap threshold to 32 MB (blocks below it come
from the heap) and the trim threshold to 256 MB (up to that much freed heap is kept for the
next allocation instead of being returned). The cost: a process keeps up to 256 MB more than
it uses at the moment, which it had used at its peak anyway. Elsewhere (macOS, Windows,
musl) it does nothing. ``WORKSHOP_MALLOC_TUNING=0`` in the environment turns it off.
"""

import os

#: mallopt parameter numbers and the values set (bytes).
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
TRIM_THRESHOLD_BYTES = 256 << 20
MMAP_THRESHOLD_BYTES = 32 << 20
DISABLE_ENV_VAR = "WORKSHOP_MALLOC_TUNING"

_applied = None


def _running_on_glibc():
    try:
        return (os.confstr("CS_GNU_LIBC_VERSION") or "").startswith("glibc")
    except (AttributeError, ValueError, OSError):   # not a glibc system (or no confstr)
        return False


def keep_freed_memory():
    """Set glibc's trim and mmap thresholds once per process; return True when they were set."""
    global _applied
    if _applied is not None:
        return _applied
    _applied = False
    if os.environ.get(DISABLE_ENV_VAR, "1").strip() == "0":
        return _applied
    if not _running_on_glibc():
        return _applied
    try:
        import ctypes

        libc = ctypes.CDLL(None)       # the running process's own symbols, glibc's among them
        _applied = (libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
                    and libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1)
    except (OSError, AttributeError):
        pass
    return _applied
