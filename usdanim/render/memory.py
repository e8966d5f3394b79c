"""Keep freed memory in the process for the frame loop (glibc only; elsewhere nothing).

Every frame allocates and frees the same few-megabyte numpy temporaries. glibc
serves blocks above its mmap threshold with fresh ``mmap`` calls and gives
trimmed heap back to the system, so each one is page-faulted in again - on this
project's virtual machines that is about a tenth of a frame's CPU time. Raising
the threshold to 32 MiB (glibc's maximum) and not trimming keeps the pages.
"""

from __future__ import annotations

import ctypes

__all__ = ["keep_freed_memory"]

_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
_done: list[bool] = []


def keep_freed_memory() -> bool:
    """Ask glibc's malloc to reuse freed blocks up to 32 MiB; True when it agreed.

    Process-wide and idempotent; for the command-line process, which frees its
    memory on exit anyway.
    """
    if _done:
        return _done[0]
    ok = False
    mallopt = _mallopt()
    if mallopt is not None:
        mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
        ok = bool(mallopt(_M_MMAP_THRESHOLD, 32 << 20))
        ok = bool(mallopt(_M_TRIM_THRESHOLD, 1 << 30)) and ok
        ok = bool(mallopt(_M_TOP_PAD, 16 << 20)) and ok
    _done.append(ok)
    return ok


def _mallopt():
    """glibc's ``mallopt``, or None. By its soname first: ``ctypes.util.find_library``
    runs ``ldconfig`` in a child process (20-40 ms of a 2 s bvh2usd)."""
    try:
        return ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        pass
    from ctypes.util import find_library

    try:
        return ctypes.CDLL(find_library("c")).mallopt
    except (OSError, AttributeError, TypeError):
        return None
