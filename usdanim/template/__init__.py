"""Template characters: the in-memory model, the built-in humanoid, importers, weights.

The suffixes of the template files :func:`usdanim.app.template.load_template` reads:
USD (:data:`USD_SUFFIXES`, read by :mod:`usdanim.usd.template_io`), glTF
(:data:`GLTF_SUFFIXES`, :mod:`usdanim.template.gltf`) and bare meshes
(:data:`MESH_SUFFIXES`, :mod:`usdanim.template.meshfile`).
"""

from __future__ import annotations

from usdanim.names import USD_SUFFIXES
from usdanim.template.model import Bones, Conversion, Material, Template, bones

__all__ = [
    "Bones",
    "Conversion",
    "Material",
    "Template",
    "bones",
    "MESH_SUFFIXES",
    "GLTF_SUFFIXES",
    "USD_SUFFIXES",
]

GLTF_SUFFIXES = (".gltf", ".glb")
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off")
