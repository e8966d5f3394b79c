"""How good a fit is, in figures a supervisor can read, and the gate ``usdanim fit`` applies.

Figures (:class:`FitQuality`), all measured on the fitted character itself:

- ``iou``: the fitted mesh's coverage through the picture camera (pixel centres
  inside a projected triangle, :func:`usdanim.fit.raster.template_mask`)
  against the cut-out mask.
- ``joint_residual``: the largest distance (working pixels) between a given 2D
  joint and the fitted joint seen through the camera (0 without given joints).
- ``distortion``: share of the projected triangles (area at least a tenth of
  the mean) whose in-plane map from the template as posed to the fitted mesh
  stretches one way more than twice the other (singular values sigma1/sigma2 > 2:
  the skin fit's energy is conformal, so this is what it could not avoid;
  depth is the thickness step's and not counted).
- ``stretch``: share of edges past 2x or under 0.5x their bind length in the
  worst frame of the standard test motion (the built-in walk,
  :func:`usdanim.motion.walk.walk`, retargeted onto the fitted character,
  skinned by linear blend skinning as UsdSkel does).

The distortion is recorded, not gated: a chubby child's drawing on the slim
template is legitimately stretched 2:1 across (ad_char1: 90 % of the triangles).
The gate (:func:`gate`) refuses a fit that the template cannot represent; the
thresholds are chosen on the generated evaluation family
(``tools/eval_fit.py``; BENCHMARKS.md lists the distribution): every humanoid
of the family stays far inside them, the generated four-legged figures fall
outside.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from usdanim.camera import PictureCamera
    from usdanim.fit.rig import CharacterRig
    from usdanim.skeleton import Motion
    from usdanim.template.model import Template

__all__ = [
    "FitQuality",
    "mesh_edges",
    "edge_stretch",
    "fit_distortion",
    "mesh_iou",
    "joint_residual",
    "motion_stretch",
    "walk_stretch",
    "count_legs",
    "measure_quality",
    "assess",
    "gate",
    "MIN_IOU",
    "MAX_WALK_STRETCH",
]

#: Refused below this contour IoU (family humanoids: see BENCHMARKS.md).
MIN_IOU = 0.85
#: Refused above this worst-frame share of torn edges under the built-in walk.
MAX_WALK_STRETCH = 0.15


@dataclass(frozen=True)
class FitQuality:
    """A fit's own quality (see the module docstring); shares are fractions in [0, 1]."""

    iou: float
    joint_residual: float
    distortion: float
    stretch: float


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """(E, 2) int64 unique undirected edges of triangles (F, 3)."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def edge_stretch(bind: np.ndarray, posed: np.ndarray, edges: np.ndarray,
                 *, limit: float = 2.0) -> np.ndarray:  # fmt: skip
    """Share of edges longer than ``limit`` x or shorter than 1/``limit`` x their bind length.

    ``bind`` (V, 3), ``posed`` (V, 3) or (T, V, 3); returns a float or (T,) shares.
    Edges of zero bind length are left out.
    """
    b = np.asarray(bind, dtype=np.float64)
    p = np.asarray(posed, dtype=np.float64)
    e = np.asarray(edges, dtype=np.int64)
    l0 = np.linalg.norm(b[e[:, 0]] - b[e[:, 1]], axis=-1)
    keep = l0 > 1e-12 * (float(l0.max()) if len(l0) else 1.0)
    e, l0 = e[keep], l0[keep]
    l1 = np.linalg.norm(p[..., e[:, 0], :] - p[..., e[:, 1], :], axis=-1)
    r = l1 / l0
    return np.mean((r > limit) | (r < 1.0 / limit), axis=-1)


def fit_distortion(before: np.ndarray, after: np.ndarray, faces: np.ndarray,
                   *, limit: float = 2.0, min_area: float = 0.1) -> float:  # fmt: skip
    """Share of projected triangles mapped with anisotropy sigma1/sigma2 > ``limit``.

    ``before``/``after`` (V, 2|3) (x, y used); triangles with projected area
    under ``min_area`` times the mean before are left out (edge-on slivers).
    """
    f = np.asarray(faces, dtype=np.int64)
    a = np.asarray(before, dtype=np.float64)[:, :2][f]
    b = np.asarray(after, dtype=np.float64)[:, :2][f]
    ea = np.stack([a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]], axis=1)  # (F, 2 edges, 2)
    eb = np.stack([b[:, 1] - b[:, 0], b[:, 2] - b[:, 0]], axis=1)
    area = np.abs(np.linalg.det(ea)) / 2
    keep = area > min_area * float(area.mean())
    jac = np.linalg.solve(ea[keep], eb[keep])  # row vectors: ea @ J = eb
    sv = np.linalg.svd(jac, compute_uv=False)
    ratio = sv[:, 0] / np.maximum(sv[:, 1], 1e-300)
    return float(np.mean(ratio > limit)) if len(ratio) else 0.0


def mesh_iou(
    points: np.ndarray, faces: np.ndarray, camera: PictureCamera, mask: np.ndarray
) -> float:
    """IoU of the mesh's projection through ``camera`` with ``mask`` (H, W) bool."""
    from usdanim.fit.raster import template_mask

    seen = template_mask(points, faces, camera)
    m = np.asarray(mask, dtype=bool)
    union = np.count_nonzero(seen | m)
    return float(np.count_nonzero(seen & m) / union) if union else 0.0


def joint_residual(joints: np.ndarray, names: Sequence[str], camera: PictureCamera,
                   given: Mapping[str, Sequence[float]] | None) -> float:  # fmt: skip
    """Largest pixel distance between given 2D joints and the joints (J, 3) seen by ``camera``."""
    if not given:
        return 0.0
    px = camera.world_to_pixel(np.asarray(joints, dtype=np.float64))
    idx = [list(names).index(n) for n in given]
    want = np.array([given[n] for n in given], dtype=np.float64)
    return float(np.max(np.linalg.norm(px[idx] - want, axis=1)))


def motion_stretch(fitted: Template, rest_transforms: np.ndarray, source: Motion,
                   edges: np.ndarray | None = None, *, every: int = 1,
                   method: str = "lbs") -> np.ndarray:  # fmt: skip
    """(T,) share of torn edges per frame of ``source`` (a Motion) retargeted onto ``fitted``.

    ``fitted`` is the fitted rig as a template
    (:meth:`usdanim.fit.rig.CharacterRig.as_template`), ``rest_transforms`` the fitted
    character's template-rest local transforms (what ``usdanim animate`` retargets
    from). Frames are skinned with :mod:`usdanim.skinning` as UsdSkel does, by
    ``method`` (``"lbs"`` or ``"dq"``, :data:`usdanim.skinning.SKINNING_METHODS`).
    """
    from usdanim.motion.joint_map import map_joints
    from usdanim.motion.rest_pose import rest_skeleton
    from usdanim.motion.retarget import retarget
    from usdanim.skinning import skin, skinning_matrices

    rest = rest_skeleton(fitted, rest_transforms)
    joint_map = map_joints(source.skeleton, rest)
    moved = retarget(source, rest, joint_map).motion
    world = moved.world_matrices()[::every]
    e = mesh_edges(fitted.faces) if edges is None else edges
    out = []
    for k in range(0, len(world), 16):  # a few frames at a time: (T, V, 3) stays small
        mats = skinning_matrices(fitted.bind_world, world[k : k + 16])
        posed = skin(fitted.points, fitted.joint_indices, fitted.joint_weights, mats, method)
        out.append(edge_stretch(fitted.points, posed, e))
    return np.concatenate(out)


def walk_stretch(
    fitted: Template, rest_transforms: np.ndarray, edges: np.ndarray | None = None
) -> float:
    """Worst-frame share of torn edges under the built-in walk (every other frame)."""
    from usdanim.motion.walk import walk

    return float(np.max(motion_stretch(fitted, rest_transforms, walk(cycles=1), edges, every=2)))


def measure_quality(
    rig: CharacterRig,
    before: np.ndarray,
    camera: PictureCamera,
    mask: np.ndarray,
    joints2d: Mapping[str, Sequence[float]] | None = None,
) -> FitQuality:
    """The :class:`FitQuality` of a fitted rig (:class:`~usdanim.fit.rig.CharacterRig`):
    ``before`` (V, 3) its mesh before the fit (the template as posed), ``camera`` the
    picture camera, ``mask`` the (H, W) bool cut-out, ``joints2d`` the given 2D joints
    (working pixels) or None."""
    faces = np.asarray(rig.faces)
    edges = mesh_edges(faces)
    joints = np.asarray(rig.bind_world)[:, 3, :3]
    return FitQuality(
        iou=mesh_iou(rig.points, faces, camera, mask),
        joint_residual=joint_residual(joints, rig.skeleton.names, camera, joints2d),
        distortion=fit_distortion(before, rig.points, faces),
        stretch=walk_stretch(rig.as_template(), rig.rest_transforms, edges),
    )


def count_legs(mask: np.ndarray, *, band: tuple[float, float] = (0.06, 0.22)) -> int:
    """How many separate parts the figure stands on: the most common number of runs
    (at least 2 % of the figure's height wide) across the rows of the lowest
    ``band`` of the mask's height (fractions from the bottom). Two for a humanoid
    (one in a long coat or a cone), four or more for a drawn four-legged animal."""
    m = np.asarray(mask, dtype=bool)
    rows = np.flatnonzero(m.any(axis=1))
    if not len(rows):
        return 0
    top, bottom = int(rows[0]), int(rows[-1])
    h = bottom - top + 1
    lo, hi = bottom - int(band[1] * h), bottom - int(band[0] * h)
    min_run = max(2, int(0.02 * h))
    counts = []
    for y in range(lo, hi + 1):
        row = np.r_[False, m[y], False].astype(np.int8)
        d = np.diff(row)
        starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        counts.append(int(np.count_nonzero(ends - starts >= min_run)))
    return int(np.bincount(counts).argmax()) if counts else 0


def gate(quality: FitQuality, *, n_legs: int | None = None) -> str | None:
    """Why the template cannot represent the picture (one sentence with the fix), or None."""
    if n_legs is not None and n_legs > 2:
        return (
            f"the character stands on {n_legs} legs and the template on 2; give a template "
            "with as many legs (--template), or --force to write it anyway"
        )
    if quality.iou < MIN_IOU:
        return (
            f"the fitted template covers the character poorly (contour IoU {quality.iou:.2f}, "
            f"usual >= {MIN_IOU:.2f}); give 2D joints (--joints), a template shaped like "
            "the character (--template), or --force to write it anyway"
        )
    if quality.stretch > MAX_WALK_STRETCH:
        return (
            f"the fitted character tears when it moves ({quality.stretch:.1%} of its edges "
            "past 2x in the test walk); give 2D joints (--joints), a template shaped like "
            "the character (--template), or --force to write it anyway"
        )
    return None


def assess(
    rig: CharacterRig,
    before: np.ndarray,
    camera: PictureCamera,
    mask: np.ndarray,
    joints2d: Mapping[str, Sequence[float]] | None = None,
) -> tuple[FitQuality, str | None]:
    """The step ``quality``: the rig's figures (:func:`measure_quality`) and the gate's
    verdict on them (:func:`gate`, with the legs counted in ``mask``; None: it passes)."""
    q = measure_quality(rig, before, camera, mask, joints2d)
    return q, gate(q, n_legs=count_legs(mask))
