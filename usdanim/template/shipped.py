"""The built-in template as shipped package data: built once by a tool, never per fit.

Building the built-in humanoid (:func:`usdanim.template.builtin.builtin_template`:
marching tetrahedra, pymeshlab remeshing, bone heat) takes 10-50 s on a 2-core
machine. Its default 10,000-vertex form is therefore shipped as
``builtin_10000.npz`` beside this module, written by
``tools/make_sample_template.py``: the builder's exact float64/int64 arrays
(points, faces, joint indices and weights), so the loaded template is equal
element for element to a fresh build on the machine that wrote it; on another
CPU a fresh build's weights (a sparse solve) may differ in the last place
(``tests/test_template_builtin.py`` checks both within the solve's rounding,
and the shipped file is the one every machine uses). The skeleton, its tips
and the material are cheap and come from the builder's own functions.

The file records a SHA-256 fingerprint of the builder's source files
(:data:`BUILDER_MODULES`). When the builder has changed since the data was
written, :func:`builtin_template` logs a warning and builds instead, so a stale
file can slow a run down but never change its result; regenerate it with the tool.
"""

from __future__ import annotations

import functools
import hashlib
import logging
from pathlib import Path
from typing import Any

import numpy as np

from usdanim.template.model import Template

__all__ = [
    "BUILDER_MODULES",
    "DATA_FILE",
    "builtin_template",
    "data_is_current",
    "fingerprint",
    "write_data",
]

log = logging.getLogger(__name__)

_PACKAGE = Path(__file__).resolve().parent.parent
#: The modules whose code decides the built-in template's arrays (paths under ``usdanim/``);
#: the Template and Skeleton classes are left out (edits there rarely change the arrays, and
#: the test that compares the data with a fresh build catches any that does).
BUILDER_MODULES = (
    "template/builtin.py",
    "template/isosurface.py",
    "template/weights.py",
)
SHIPPED_VERTICES = 10_000
DATA_FILE = Path(__file__).resolve().parent / f"builtin_{SHIPPED_VERTICES}.npz"
_ARRAYS = ("points", "faces", "joint_indices", "joint_weights")


def fingerprint() -> str:
    """SHA-256 (hex) of the builder's source files, in :data:`BUILDER_MODULES` order."""
    digest = hashlib.sha256()
    for name in BUILDER_MODULES:
        digest.update(name.encode() + b"\0" + (_PACKAGE / name).read_bytes() + b"\0")
    return digest.hexdigest()


def _load(path: Path) -> Template | None:
    """The shipped template, or None (logged) if the file is missing or stale."""
    if not path.is_file():
        log.warning("%s is missing: building the built-in template (slow)", path)
        return None
    with np.load(path, allow_pickle=False) as data:
        if str(data["fingerprint"]) != fingerprint():
            log.warning(
                "%s was written by another version of the builder: building the built-in "
                "template instead (slow); regenerate it with tools/make_sample_template.py",
                path.name,
            )
            return None
        arrays = [data[k] for k in _ARRAYS]
    from usdanim.template.builtin import assemble_builtin

    return assemble_builtin(*arrays)


def data_is_current(path: Path = DATA_FILE) -> bool:
    """Whether :func:`builtin_template` loads ``path`` (it is there, written by this
    builder) rather than building the 10,000-vertex template."""
    if not path.is_file():
        return False
    with np.load(path, allow_pickle=False) as data:
        return str(data["fingerprint"]) == fingerprint()


def builtin_template(vertices: int = SHIPPED_VERTICES) -> Template:
    """The built-in template: the shipped data at 10,000 vertices, else a build.

    Equal, array for array, to :func:`usdanim.template.builtin.builtin_template`
    of the same ``vertices`` (the weights to the last place on another CPU: module
    notes); other counts are built once per process.
    """
    if vertices == SHIPPED_VERTICES:
        shipped = _load(DATA_FILE)
        if shipped is not None:
            return shipped
    return _built(vertices)


@functools.lru_cache(maxsize=4)
def _built(vertices: int) -> Template:
    """A build at another vertex count, kept for the process (Templates are immutable)."""
    from usdanim.template import builtin

    return builtin.builtin_template(vertices)


def write_data(template: Template, path: str | Path = DATA_FILE) -> Path:
    """Write ``template``'s arrays and the builder's fingerprint to ``path`` (same bytes
    for the same template: numpy's zip entries carry a fixed date)."""
    path = Path(path)
    arrays: dict[str, Any] = {k: np.ascontiguousarray(getattr(template, k)) for k in _ARRAYS}
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as handle:
        np.savez_compressed(handle, fingerprint=np.array(fingerprint()), **arrays)
    tmp.replace(path)
    return path
