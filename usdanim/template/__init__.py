"""Template characters: the in-memory model, the built-in humanoid, importers, weights.

:func:`load_template` reads any supported source by its suffix:

- ``.usda``/``.usdc``/``.usd``/``.usdz``: a UsdSkel asset (:mod:`usdanim.usd.template_io`);
- ``.gltf``/``.glb``: a rigged glTF 2.0 file (:mod:`usdanim.template.gltf`);
- ``.obj``/``.ply``/``.stl``/``.off``: a bare mesh plus a skeleton JSON, with its
  weights JSON or automatic bone-heat weights (:mod:`usdanim.template.meshfile`).
"""

from __future__ import annotations

import os
from pathlib import Path

from usdanim.errors import InputError
from usdanim.names import USD_SUFFIXES
from usdanim.template.model import Bones, Conversion, Material, Template, bones

__all__ = [
    "Bones",
    "Conversion",
    "Material",
    "Template",
    "bones",
    "load_template",
    "MESH_SUFFIXES",
    "GLTF_SUFFIXES",
    "USD_SUFFIXES",
]

GLTF_SUFFIXES = (".gltf", ".glb")
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off")


def load_template(
    source: str | os.PathLike[str],
    *,
    skeleton: str | os.PathLike[str] | None = None,
    weights: str | os.PathLike[str] | None = None,
) -> Template:
    """Read a template from ``source`` (see the module docstring), repaired where safe.

    Every importer ends in :func:`usdanim.template.repair.finish`: safe fixes are
    logged, anything else is one InputError naming the file and the element.

    Parameters
    ----------
    source
        The asset file.
    skeleton, weights
        For bare meshes only: the skeleton JSON (required) and a weights JSON
        (optional; without it weights are computed by bone heat).
    """
    from usdanim.fileio import check_readable

    path = check_readable(source, "template")
    suffix = Path(path).suffix.lower()
    if suffix in MESH_SUFFIXES:
        from usdanim.template.meshfile import read_mesh_template

        if skeleton is None:
            raise InputError("a bare mesh needs a skeleton: pass --skeleton rig.json", path=path)
        template = read_mesh_template(path, skeleton, weights=weights)
    elif skeleton is not None or weights is not None:
        raise InputError(
            "--skeleton/--weights only apply to bare meshes (.obj .ply .stl .off)", path=path
        )
    elif suffix in USD_SUFFIXES:
        from usdanim.usd.template_io import read_template

        template = read_template(path)
    elif suffix in GLTF_SUFFIXES:
        from usdanim.template.gltf import read_gltf_template

        template = read_gltf_template(path)
    else:
        known = " ".join(USD_SUFFIXES + GLTF_SUFFIXES + MESH_SUFFIXES)
        raise InputError(
            f"unsupported template format {suffix or '(none)'!r}; use {known}", path=path
        )
    return template
