"""Registration of usdanim's codeless schema plugin with OpenUSD.

The generated ``plugInfo.json`` and ``generatedSchema.usda`` ship as package
data in ``usdanim/usd/plugin``. They must be registered before the first stage
is opened or any schema is queried, so :func:`register` is called by every
stage-opening function in :mod:`usdanim.usd.stage`.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["PLUGIN_DIR", "register"]

PLUGIN_DIR = Path(__file__).resolve().parent / "plugin"
_registered = False


def register() -> None:
    """Register the schema plugin once per process (no-op after the first call)."""
    global _registered
    if _registered:
        return
    if (PLUGIN_DIR / "plugInfo.json").is_file():
        from pxr import Plug

        Plug.Registry().RegisterPlugins(str(PLUGIN_DIR))
    _registered = True
