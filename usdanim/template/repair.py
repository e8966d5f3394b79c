"""Checking and repairing imported templates before they become a :class:`Template`.

Importers fill a mutable :class:`RawTemplate` and call :func:`finish`. What is
safe to repair is repaired and logged (one warning per kind of fix); what is
not raises one :class:`InputError` naming the file and the element.

Repaired (logged):
  - degenerate faces (a repeated corner, or zero area) and duplicate faces: removed;
  - non-manifold edges: the fewest faces removed to make every edge 2-manifold
    (pymeshlab ``meshing_repair_non_manifold_edges``);
  - unreferenced vertices: removed;
  - influences with weight 0 naming a joint out of range: pointed at joint 0;
  - weights not summing to 1: normalised; influences sorted strongest first;
  - vertices with no influence: given the weights of the nearest weighted vertex
    (or, when no vertex has weights, bone-heat weights for the whole mesh).
Rejected (InputError):
  - non-finite points or weights, negative weights;
  - a non-zero weight on a joint that does not exist;
  - no faces, no joints, faces indexing missing vertices.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from usdanim.errors import InputError
from usdanim.skeleton import Skeleton
from usdanim.template.model import Conversion, Material, Template

__all__ = ["RawTemplate", "finish", "mesh_defects"]

logger = logging.getLogger(__name__)


@dataclass
class RawTemplate:
    """An imported template before checks (fields as in :class:`Template`).

    ``parts`` names the source element of each vertex range, for messages:
    a list of ``(name, first_vertex, vertex_count)``. ``joint_indices`` and
    ``joint_weights`` may be None (no weights: bone heat computes them).
    """

    points: np.ndarray
    faces: np.ndarray
    skeleton: Skeleton
    bind_world: np.ndarray
    joint_indices: np.ndarray | None = None
    joint_weights: np.ndarray | None = None
    uv: np.ndarray | None = None
    uv_indices: np.ndarray | None = None
    materials: tuple[Material, ...] = (Material(),)
    face_material: np.ndarray | None = None
    bone_tails: np.ndarray | None = None
    conversion: Conversion = field(default_factory=Conversion)
    source: str = ""
    parts: list[tuple[str, int, int]] = field(default_factory=list)

    def element(self, vertex: int) -> str:
        """``"<part> vertex <i>"`` for a vertex index (local to its part)."""
        for name, first, count in self.parts:
            if first <= vertex < first + count:
                return f"{name} vertex {vertex - first}"
        return f"vertex {vertex}"


def _warn(source: str, what: str) -> None:
    logger.warning("%s: repaired: %s", source or "template", what)


def mesh_defects(points: np.ndarray, faces: np.ndarray) -> dict[str, np.ndarray]:
    """Boolean face masks of the defects :func:`finish` removes.

    Returns ``{"degenerate": (F,), "duplicate": (F,)}``: faces with a repeated
    corner or zero area, and faces whose corner set already appeared earlier.
    """
    f = np.asarray(faces, dtype=np.int64)
    tri = np.asarray(points, dtype=np.float64)[f]
    cross = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    degenerate = repeated | (cross <= 0.0)
    key = np.sort(f, axis=1)
    _, first = np.unique(key, axis=0, return_index=True)
    duplicate = np.ones(len(f), dtype=bool)
    duplicate[first] = False
    return {"degenerate": degenerate, "duplicate": duplicate & ~degenerate}


def _non_manifold_faces(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: faces pymeshlab removes to make every edge 2-manifold."""
    f = np.sort(faces, axis=1)
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [0, 2]]])
    _, counts = np.unique(edges, axis=0, return_counts=True)
    if counts.max(initial=0) <= 2:
        return np.zeros(len(faces), dtype=bool)
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ids = np.arange(len(faces), dtype=np.float64)
    ms.add_mesh(
        pymeshlab.Mesh(vertex_matrix=points, face_matrix=faces.astype(np.int32), f_scalar_array=ids)
    )
    ms.meshing_repair_non_manifold_edges(method=0)  # remove the fewest faces
    kept = np.rint(ms.current_mesh().face_scalar_array()).astype(np.int64)
    removed = np.ones(len(faces), dtype=bool)
    removed[kept] = False
    return removed


def _check_arrays(raw: RawTemplate) -> None:
    src = raw.source
    pts = np.asarray(raw.points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or not len(pts):
        raise InputError("the mesh has no points", path=src)
    bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
    if len(bad):
        raise InputError(
            "point is not finite (NaN or infinity)", path=src, element=raw.element(bad[0])
        )
    f = np.asarray(raw.faces)
    if f.ndim != 2 or f.shape[1] != 3 or not len(f):
        raise InputError("the mesh has no faces", path=src)
    if f.min() < 0 or f.max() >= len(pts):
        face = int(np.flatnonzero((f < 0).any(axis=1) | (f >= len(pts)).any(axis=1))[0])
        raise InputError(
            f"face {face} refers to a vertex that does not exist ({len(pts)} vertices)", path=src
        )
    if raw.skeleton.n_joints == 0:
        raise InputError("the skeleton has no joints", path=src)


def _repair_faces(raw: RawTemplate) -> None:
    src = raw.source
    faces = np.asarray(raw.faces, dtype=np.int64)
    defects = mesh_defects(raw.points, faces)
    drop = defects["degenerate"] | defects["duplicate"]
    for kind, mask in defects.items():
        if mask.any():
            _warn(src, f"removed {int(mask.sum())} {kind} face(s)")
    keep = ~drop
    nm = _non_manifold_faces(np.asarray(raw.points, np.float64), faces[keep])
    if nm.any():
        _warn(src, f"removed {int(nm.sum())} face(s) on non-manifold edges")
        keep[np.flatnonzero(keep)[nm]] = False
    if not keep.any():
        raise InputError("no valid faces left after removing degenerate ones", path=src)
    raw.faces = faces[keep]
    if raw.uv_indices is not None:
        raw.uv_indices = np.asarray(raw.uv_indices, dtype=np.int64)[keep]
    if raw.face_material is not None:
        raw.face_material = np.asarray(raw.face_material, dtype=np.int64)[keep]
    used = np.zeros(len(raw.points), dtype=bool)
    used[raw.faces.ravel()] = True
    if not used.all():
        _warn(src, f"removed {int((~used).sum())} unreferenced vertex/vertices")
        remap = np.cumsum(used) - 1
        raw.points = np.asarray(raw.points)[used]
        raw.faces = remap[raw.faces]
        if raw.joint_indices is not None:
            raw.joint_indices = np.asarray(raw.joint_indices)[used]
            raw.joint_weights = np.asarray(raw.joint_weights)[used]
        if raw.uv is not None and raw.uv_indices is None:
            raw.uv = np.asarray(raw.uv)[used]
        parts = []
        for name, first, count in raw.parts:
            new_first = int(used[:first].sum())
            parts.append((name, new_first, int(used[first : first + count].sum())))
        raw.parts = parts


def _repair_weights(raw: RawTemplate) -> tuple[np.ndarray, np.ndarray]:
    src = raw.source
    n_joint = raw.skeleton.n_joints
    idx = np.asarray(raw.joint_indices)
    wts = np.asarray(raw.joint_weights, dtype=np.float64)
    if idx.shape != wts.shape or idx.ndim != 2 or idx.shape[0] != len(raw.points):
        raise InputError(
            f"joint indices {idx.shape} and weights {wts.shape} do not match the "
            f"{len(raw.points)} points",
            path=src,
        )
    idx = idx.astype(np.int64)
    bad = ~np.isfinite(wts)
    if bad.any():
        v = int(np.flatnonzero(bad.any(axis=1))[0])
        raise InputError("joint weight is not finite", path=src, element=raw.element(v))
    if (wts < 0).any():
        v = int(np.flatnonzero((wts < 0).any(axis=1))[0])
        raise InputError(
            f"negative joint weight {wts[v].min():g}", path=src, element=raw.element(v)
        )
    out_of_range = (idx < 0) | (idx >= n_joint)
    if (out_of_range & (wts > 0)).any():
        v, k = map(int, np.argwhere(out_of_range & (wts > 0))[0])
        raise InputError(
            f"weight {wts[v, k]:g} on joint index {idx[v, k]}, but the skeleton has "
            f"{n_joint} joints (0-{n_joint - 1})",
            path=src,
            element=raw.element(v),
        )
    if out_of_range.any():
        _warn(src, f"{int(out_of_range.sum())} zero-weight influence(s) on missing joints")
        idx = np.where(out_of_range, 0, idx)
    total = wts.sum(axis=1)
    empty = total <= 0
    uneven = ~empty & (np.abs(total - 1.0) > 1e-5)
    if uneven.any():
        _warn(src, f"normalised the weights of {int(uneven.sum())} vertex/vertices (sum != 1)")
    if empty.all():
        raise InputError("no vertex has a joint weight", path=src)
    if empty.any():
        from scipy.spatial import cKDTree

        donors = np.flatnonzero(~empty)
        _, near = cKDTree(raw.points[donors]).query(raw.points[empty])
        idx[empty] = idx[donors[near]]
        wts[empty] = wts[donors[near]]
        _warn(
            src,
            f"{int(empty.sum())} vertex/vertices had no influence "
            f"(first: {raw.element(int(np.flatnonzero(empty)[0]))}); "
            "gave them the weights of the nearest weighted vertex",
        )
        total = wts.sum(axis=1)
    wts = wts / total[:, None]
    order = np.argsort(-wts, axis=1, kind="stable")
    return np.take_along_axis(idx, order, axis=1), np.take_along_axis(wts, order, axis=1)


def finish(raw: RawTemplate, *, max_influences: int = 4, repair_faces: bool = True) -> Template:
    """Check and repair ``raw`` (see the module docstring) and build the Template.

    Without weights (``raw.joint_indices is None``) bone-heat weights with at
    most ``max_influences`` joints per vertex are computed on the repaired mesh.
    Without ``repair_faces`` the faces and vertices are kept as given (degenerate,
    duplicate, non-manifold and all; for a stage usdanim wrote itself, whose mesh must
    stay vertex for vertex the one its record describes).
    """
    _check_arrays(raw)
    if repair_faces:
        _repair_faces(raw)
    if raw.joint_indices is None:
        from usdanim.template.model import bones
        from usdanim.template.weights import heat_weights

        probe = Template(
            points=raw.points,
            faces=raw.faces,
            skeleton=raw.skeleton,
            bind_world=raw.bind_world,
            joint_indices=np.zeros((len(raw.points), 1), dtype=np.int64),
            joint_weights=np.ones((len(raw.points), 1)),
            bone_tails=raw.bone_tails,
        )
        try:
            idx, wts = heat_weights(
                raw.points,
                raw.faces,
                bones(probe),
                n_joints=raw.skeleton.n_joints,
                max_influences=max_influences,
            )
        except ValueError as exc:
            raise InputError(f"cannot compute automatic weights: {exc}", path=raw.source) from None
        logger.info("%s: automatic bone-heat weights", raw.source or "template")
    else:
        idx, wts = _repair_weights(raw)
    try:
        return Template(
            points=raw.points,
            faces=raw.faces,
            skeleton=raw.skeleton,
            bind_world=raw.bind_world,
            joint_indices=idx,
            joint_weights=wts,
            uv=raw.uv,
            uv_indices=raw.uv_indices,
            materials=tuple(raw.materials),
            face_material=raw.face_material,
            bone_tails=raw.bone_tails,
            conversion=raw.conversion,
            source=raw.source,
        )
    except ValueError as exc:
        raise InputError(f"invalid template: {exc}", path=raw.source) from None
