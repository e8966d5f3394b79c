"""The exception hierarchy.

User errors (bad files, bad arguments) are :class:`InputError`; the CLI prints
them as one line and exits with status 1. Everything else is a bug and keeps
its traceback.
"""

from __future__ import annotations

from os import PathLike

__all__ = ["UsdanimError", "InputError", "ProcessingError"]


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


class ProcessingError(UsdanimError):
    """A valid input that a stage could not process (e.g. a fit that cannot converge)."""
