"""The simple raster: how usdanim (and its tests) see USD stages without Hydra.

:mod:`~usdanim.render.raster` projects and z-buffers triangles,
:mod:`~usdanim.render.shade` textures, lights, antialiases and composites them,
:mod:`~usdanim.render.camera_views` frames free cameras and
:mod:`~usdanim.render.output` writes frames, videos, GIFs and contact sheets.
Everything here is numpy (and OpenCV/OpenImageIO); reading a stage is
:mod:`usdanim.usd.evaluate`.
"""

import importlib

# What each name is imported from, on first use (PEP 562): ``usdanim.render.views``
# and the command-line help must not pay for numpy, OpenCV and the raster.
_LAZY = {
    "Fragments": "raster",
    "project": "raster",
    "rasterize": "raster",
    "vertex_normals": "raster",
    "zbuffer": "raster",
    "DEFAULT_LIGHT": "shade",
    "GroundShadow": "shade",
    "Light": "shade",
    "RasterMesh": "shade",
    "RenderResult": "shade",
    "render": "shade",
}

__all__ = [
    "DEFAULT_LIGHT",
    "Fragments",
    "GroundShadow",
    "Light",
    "RasterMesh",
    "RenderResult",
    "project",
    "rasterize",
    "render",
    "vertex_normals",
    "zbuffer",
]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(f"usdanim.render.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'usdanim.render' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
