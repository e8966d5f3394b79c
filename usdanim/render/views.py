"""The names of the free camera views (no numpy: ``usdanim render --help`` lists them)."""

from __future__ import annotations

__all__ = ["VIEWS"]

VIEWS = ("front", "side", "back", "three-quarter", "orbit")
