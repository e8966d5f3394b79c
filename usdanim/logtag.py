"""Naming the item a log message is about (a batch's character), without touching records.

:func:`tagged_log` wraps the formatter of each of usdanim's handlers for as long as it is
active: the text a handler writes becomes ``TAG: message``, while the
:class:`logging.LogRecord` itself (shared by every handler, filter and caller that sees
it, e.g. pytest's ``caplog``) is left exactly as it was logged.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["tagged_log"]


class _TagFormatter(logging.Formatter):
    """Formats a copy of each usdanim record with ``tag: `` before its message."""

    def __init__(self, tag: str, base: logging.Formatter) -> None:
        super().__init__()
        self.tag = tag
        self.base = base

    def format(self, record: logging.LogRecord) -> str:
        if not record.name.startswith("usdanim"):
            return self.base.format(record)
        copy = logging.makeLogRecord(record.__dict__)
        copy.msg, copy.args = f"{self.tag}: {record.getMessage()}", None
        return self.base.format(copy)


@contextmanager
def tagged_log(tag: str, logger: str = "usdanim") -> Iterator[None]:
    """Prefix what the handlers of ``logger`` write with ``tag: `` inside the block."""
    handlers = list(logging.getLogger(logger).handlers)
    saved = [h.formatter for h in handlers]
    for handler, formatter in zip(handlers, saved, strict=True):
        handler.setFormatter(_TagFormatter(tag, formatter or logging.Formatter()))
    try:
        yield
    finally:
        for handler, formatter in zip(handlers, saved, strict=True):
            handler.setFormatter(formatter)
