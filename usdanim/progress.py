"""Progress bars for long work (batch, bake, render), shown on a terminal only.

The library never prints; commands wrap their loops in :func:`progress`. The
CLI's ``-q`` turns bars off everywhere through :func:`set_enabled`.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

__all__ = ["progress", "set_enabled"]

T = TypeVar("T")
_enabled = True


def set_enabled(enabled: bool) -> None:
    """Allow (True) or forbid (False) progress bars in this process."""
    global _enabled
    _enabled = enabled


def progress(iterable: Iterable[T], *, total: int | None = None, desc: str = "") -> Iterator[T]:
    """Iterate ``iterable`` with a tqdm bar on stderr when stderr is a terminal."""
    if not _enabled or not sys.stderr.isatty():
        yield from iterable
        return
    from tqdm import tqdm

    yield from tqdm(iterable, total=total, desc=desc, unit="", leave=False, file=sys.stderr)
