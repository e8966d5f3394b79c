"""OpenUSD's own diagnostics (TF_WARN, TF_STATUS) into usdanim's log."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator

__all__ = ["openusd_diagnostics_to"]


@contextlib.contextmanager
def openusd_diagnostics_to(log: logging.Logger) -> Iterator[None]:
    """Collect OpenUSD's diagnostics while the block runs; at its end log each distinct
    one once at INFO on ``log`` as ``OpenUSD: <text>`` (whitespace collapsed)."""
    delegate = None
    try:
        from pxr import UsdUtils

        delegate = UsdUtils.CoalescingDiagnosticDelegate()
    except ImportError:  # pragma: no cover (usd-core is a dependency)
        pass
    try:
        yield
    finally:
        if delegate is not None:
            seen = set()
            for d in delegate.TakeUncoalescedDiagnostics():
                text = " ".join(d.commentary.split())
                if text not in seen:
                    seen.add(text)
                    log.info("OpenUSD: %s", text)
            del delegate
