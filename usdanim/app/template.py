"""The built-in template (:func:`builtin_template`), or a template read from any
supported file, chosen by its suffix (:func:`load_template`):

- ``.usda``/``.usdc``/``.usd``/``.usdz``: a UsdSkel asset (:mod:`usdanim.usd.template_io`);
- ``.gltf``/``.glb``: a rigged glTF 2.0 file (:mod:`usdanim.template.gltf`);
- ``.obj``/``.ply``/``.stl``/``.off``: a bare mesh plus a skeleton JSON, with its
  weights JSON or automatic bone-heat weights (:mod:`usdanim.template.meshfile`).
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np

from usdanim.errors import InputError
from usdanim.template import GLTF_SUFFIXES, MESH_SUFFIXES, USD_SUFFIXES
from usdanim.template.model import Template

__all__ = ["builtin_template", "load_template"]


@functools.lru_cache(maxsize=4)
def builtin_template(vertices: int, *, child: bool = False) -> Template:
    """The built-in template of about ``vertices`` points: the shipped data at 10,000
    (:mod:`usdanim.template.shipped`), else a build (10-50 s of C calls). With
    ``child`` the build runs in a child process that a signal stops at once
    (:func:`usdanim.app.workers.run_in_child`; the commands ask for it); a spawned child
    imports the caller's main module again, so a script calling this at its top level
    without an ``if __name__ == "__main__":`` guard must leave ``child`` off. The same
    arrays either way. Kept for the process (Templates are immutable)."""
    from usdanim.template import shipped

    if vertices == shipped.SHIPPED_VERTICES and shipped.data_is_current():
        return shipped.builtin_template(vertices)
    if not child:
        return shipped.builtin_template(vertices)
    from usdanim.app.workers import run_in_child
    from usdanim.template.builtin import assemble_builtin

    return assemble_builtin(*run_in_child(_built_arrays, vertices))


def _built_arrays(vertices: int) -> tuple[np.ndarray, ...]:
    """A fresh build's points, faces, joint indices and weights (in the child process)."""
    from usdanim.template.shipped import builtin_template as shipped_or_built

    t = shipped_or_built(vertices)
    return t.points, t.faces, t.joint_indices, t.joint_weights


def load_template(
    source: str | os.PathLike[str],
    *,
    skeleton: str | os.PathLike[str] | None = None,
    weights: str | os.PathLike[str] | None = None,
) -> Template:
    """Read a template from ``source`` (see the module notes), repaired where safe.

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
