"""Keep freed memory in the process for the frame loop (glibc only; elsewhere nothing).

Every frame allocates and frees the same few-megabyte numpy temporaries. glibc
serves blocks above its mmap threshold with fresh ``mmap`` calls and gives
trimmed heap back to the system, so each one is page-faulted in again - on this
project's virtual machines that is about a tenth of a frame's CPU time. Raising
the threshold to 32 MiB (glibc's maximum) and not trimming keeps the pages.
"""

from __future__ import annotations

import ctypes
import ctypes.util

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
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        pass
    else:
        mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
        ok = bool(mallopt(_M_MMAP_THRESHOLD, 32 << 20))
        ok = bool(mallopt(_M_TRIM_THRESHOLD, 1 << 30)) and ok
        ok = bool(mallopt(_M_TOP_PAD, 16 << 20)) and ok
    _done.append(ok)
    return ok
