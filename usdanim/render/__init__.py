"""The simple raster: how usdanim (and its tests) see USD stages without Hydra.

:mod:`~usdanim.render.raster` projects and z-buffers triangles,
:mod:`~usdanim.render.shade` textures, lights, antialiases and composites them,
:mod:`~usdanim.render.camera_views` frames free cameras and
:mod:`~usdanim.render.output` writes frames, videos, GIFs and contact sheets.
Everything here is numpy (and OpenCV/OpenImageIO); reading a stage is
:mod:`usdanim.usd.evaluate`.
"""

from usdanim.render.raster import Fragments, project, rasterize, vertex_normals, zbuffer
from usdanim.render.shade import (
    DEFAULT_LIGHT,
    GroundShadow,
    Light,
    RasterMesh,
    RenderResult,
    render,
)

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
