"""The exception hierarchy.

User errors (bad files, bad arguments) are :class:`InputError`; the CLI prints
them as one line and exits with status 1. Everything else is a bug and keeps
its traceback.
"""

from __future__ import annotations

import errno
import re
from collections.abc import Iterator
from contextlib import contextmanager
from os import PathLike

__all__ = [
    "UsdanimError",
    "InputError",
    "OutputError",
    "ProcessingError",
    "Interrupted",
    "os_reason",
    "naming",
]


class UsdanimError(Exception):
    """Base class of every error usdanim raises on purpose."""


class InputError(UsdanimError, ValueError):
    """Bad input: names the file (and line or element), what is wrong and the fix.

    Parameters
    ----------
    message
        What is wrong, and where possible what would fix it.
    path
        The file the problem is in, if any.
    line
        1-based line number inside ``path``, if known.
    element
        A prim path, joint name, vertex index … that the problem is about.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | PathLike[str] | None = None,
        line: int | None = None,
        element: str | None = None,
    ) -> None:
        self.message = message
        self.path = None if path is None else str(path)
        self.line = line
        self.element = element
        super().__init__(self.format())

    def format(self) -> str:
        """``file:line: element: message`` with the parts that are known."""
        where = ""
        if self.path is not None:
            where = self.path
            if self.line is not None:
                where += f":{self.line}"
            where += ": "
        if self.element is not None:
            where += f"{self.element}: "
        return where + self.message


@contextmanager
def naming(path: str | PathLike[str] | None) -> Iterator[None]:
    """Give ``path`` to every :class:`InputError` raised inside that names no file.

    For processing that only sees arrays (a cut-out, a joint map's contents): the
    error's one line then names the file the problem is in.
    """
    try:
        yield
    except InputError as exc:
        if exc.path is None and path is not None:
            exc.path = str(path)
            exc.args = (exc.format(),)
        raise


class ProcessingError(UsdanimError):
    """A valid input that a stage could not process (e.g. a fit that cannot converge)."""


# What a write error means to the person who ran the command (errno -> words).
_REASONS = {
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied (check the folder's permissions)",
    errno.EPERM: "operation not permitted (check the folder's permissions)",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EISDIR: "a folder of that name is in the way",
    errno.ENAMETOOLONG: "file name too long",
    errno.ENOENT: "its folder does not exist",
    errno.EFBIG: "file too large for the file system",
    errno.EIO: "input/output error on the device",
    errno.EMFILE: "too many open files",
    errno.EXDEV: "the staging folder is on another device",
}
# The C library's texts of those errors, as OpenUSD and OpenImageIO quote them.
_STRERRORS = {__import__("os").strerror(code).lower(): reason for code, reason in _REASONS.items()}
_STRERROR_RE = re.compile("|".join(re.escape(s) for s in _STRERRORS), re.I)


def os_reason(exc: BaseException | int | str) -> str | None:
    """Plain words for a write failure: an OSError, an errno, or a message quoting one.

    Returns None for a message that names no known OS error.
    """
    if isinstance(exc, int):
        return _REASONS.get(exc)
    if isinstance(exc, OSError) and exc.errno in _REASONS:
        return _REASONS[exc.errno]
    text = exc if isinstance(exc, str) else str(exc)
    m = _STRERROR_RE.search(text)
    if m:
        return _STRERRORS[m.group(0).lower()]
    if isinstance(exc, OSError):
        return (exc.strerror or str(exc) or type(exc).__name__).lower()
    return None


class OutputError(UsdanimError, OSError):
    """An output could not be written: ``PATH: cannot write: REASON`` (also an OSError,
    for callers that catch those)."""

    def __init__(self, path: str | PathLike[str], reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: cannot write: {reason}")

    def __str__(self) -> str:
        return f"{self.path}: cannot write: {self.reason}"

    @classmethod
    def from_os(cls, path: str | PathLike[str], exc: BaseException) -> OutputError:
        """The OutputError of ``exc`` (an OSError or an error quoting one) about ``path``."""
        if isinstance(exc, OutputError):
            return exc
        return cls(path, os_reason(exc) or str(exc).strip().splitlines()[0])


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP arrived: unwind (removing staged outputs) and exit."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum
