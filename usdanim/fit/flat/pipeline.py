"""The flat character's fit: the cut-out on a sheet in the picture plane, skinned in 2D.

Steps (docs/DESIGN.md, "The fit as steps"), after the shared ``place``
(:func:`usdanim.fit.joints.place.place`: the picture camera, the template posed to
the given 2D joints):

- ``triangulate`` (:func:`usdanim.fit.flat.mesh.cutout_mesh`): each contour loop
  triangulated in picture pixels with interior points at even spacing; the vertices
  go to the picture plane ``z = plane_z`` through the camera, so through the picture
  camera each lands on the pixel it came from, and the UVs are those pixels (the
  picture is the texture, exactly);
- ``skeleton``: the posed template's joints moved onto the plane (z = ``plane_z``),
  each joint with a given 2D joint exactly onto it and the others with their parent
  (:func:`goal_offsets`): the picture's skeleton with the template's topology, rest
  rotations and names;
- ``weights`` (:func:`usdanim.fit.flat.weights.flat_weights`): bone heat on the sheet;
- ``quality`` (:func:`flat_quality`): the mesh's IoU with the cut-out, the given
  joints' residual and the tearing under the built-in walk as ``usdanim animate``
  plays it on a flat character (flattened, :mod:`usdanim.motion.flat`).

Measured on ``samples/picture.png`` (2,500-vertex sheet): heat 1.0 tears 0 % of the
edges past 2x in the walk, heat 4.0 the same; 1.0 spreads a bend over more edges.

World metres, y up; pictures in working pixels (x right, y down).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from usdanim.camera import PictureCamera
from usdanim.fit.flat.mesh import FlatMesh, cutout_mesh
from usdanim.fit.flat.weights import flat_weights
from usdanim.fit.joints.place import Placement
from usdanim.fit.rig import fitted_rest_transforms
from usdanim.template.model import Template

__all__ = [
    "SHAPES",
    "FlatFit",
    "FlatTexture",
    "fit_flat",
    "goal_offsets",
    "sheet_width",
    "flat_texture",
    "flat_quality",
    "flat_stretch",
]

#: The shapes ``usdanim fit --shape`` makes (the first is the default).
SHAPES = ("inflated", "flat")


@dataclass(frozen=True, eq=False)
class FlatFit:
    """The flat character's fit as its record keeps it (world metres unless said otherwise).

    Attributes
    ----------
    camera
        The picture camera.
    posed : Template
        The template as placed and posed to the 2D joints (its skeleton, rest rotations,
        material; its mesh is not the character's).
    mesh : FlatMesh
        The triangulated cut-out, picture pixels.
    points : (V, 3)
        The sheet, world metres, at ``z = plane_z``.
    uv : (V, 2)
        USD ``st`` of each vertex: its picture pixel (s right, t up, [0, 1]).
    bind_world : (J, 4, 4)
        The joints' world transforms: the posed template's rotations, its joints moved
        onto the plane.
    joint_indices, joint_weights : (V, K)
        The sheet's skin weights.
    plane_z
        World z of the picture plane.
    given_joints
        The given 2D joints ``{name: (x, y) working pixels}`` the fit obeyed.
    """

    camera: PictureCamera
    posed: Template
    mesh: FlatMesh
    points: np.ndarray
    uv: np.ndarray
    bind_world: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    plane_z: float
    given_joints: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def joints(self) -> np.ndarray:
        """(J, 3) joint positions (on the plane)."""
        return self.bind_world[:, 3, :3]

    @property
    def rest_transforms(self) -> np.ndarray:
        """(J, 4, 4) local transforms of the character in the template's rest pose (the
        template's rest rotations, the flat skeleton's bone offsets): what motions are
        retargeted from (:func:`usdanim.fit.rig.fitted_rest_transforms`)."""
        sk = self.posed.skeleton
        return fitted_rest_transforms(self.bind_world, sk.parents, sk.rest_local)


@dataclass(frozen=True, eq=False)
class FlatTexture:
    """The flat character's texture: the picture itself.

    Attributes
    ----------
    image : (H, W, 3) float32
        The working picture, sRGB in [0, 1], its pixels outside the cut-out filled with
        the nearest pixel inside (so filtering at the outline brings in no background).
    uv : (V, 2) float64
        ``st`` per vertex; ``uv_indices`` (F, 3) per face corner (the faces).
    """

    image: np.ndarray
    uv: np.ndarray
    uv_indices: np.ndarray


def _orthonormal(rot: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(rot)
    out = u @ vt
    flip = np.linalg.det(out) < 0
    if np.any(flip):
        u[flip, :, -1] *= -1
        out = u @ vt
    return out


def sheet_width(mesh: FlatMesh, camera: PictureCamera):
    """A function of (N, 3) world points: the sheet's half-width there (N,) in metres, its
    distance to the nearest pixel the sheet does not cover (0 outside it)."""
    import cv2

    from usdanim.fit.raster import triangle_mask

    cover = triangle_mask(mesh.pixels, mesh.faces, (camera.height, camera.width))
    dt = cv2.distanceTransform(cover.astype(np.uint8), cv2.DIST_L2, 5)

    def width_at(points: np.ndarray) -> np.ndarray:
        px = np.floor(camera.world_to_pixel(np.asarray(points))).astype(np.int64)
        x = np.clip(px[:, 0], 0, camera.width - 1)
        y = np.clip(px[:, 1], 0, camera.height - 1)
        return dt[y, x].astype(np.float64) * camera.meters_per_pixel

    return width_at


def goal_offsets(
    joints: np.ndarray, parents: np.ndarray, goals: Mapping[int, np.ndarray]
) -> np.ndarray:
    """(J, 2) world x, y offsets that put each joint with a goal (``{joint index: (2,) world
    x, y}``, the given 2D joints) exactly on it; a joint without one moves with its
    parent (the root stays)."""
    out = np.zeros((len(joints), 2))
    for j, p in enumerate(np.asarray(parents)):
        if j in goals:
            out[j] = np.asarray(goals[j], dtype=np.float64) - joints[j]
        elif p >= 0:
            out[j] = out[p]
    return out


def fit_flat(
    placement: Placement,
    loops: Sequence[np.ndarray],
    *,
    spacing: float | None = None,
) -> FlatFit:
    """The flat fit from the step ``place`` (module notes): ``loops`` the cut-out's contour
    loops (each (N, 2) picture pixels), ``spacing`` the interior points' (pixels; None:
    about 2,500 vertices)."""
    cam, posed, plane = placement.camera, placement.template, float(placement.plane_z)
    mesh = cutout_mesh(loops, spacing)
    points = cam.pixel_to_world(mesh.pixels, z=plane)
    uv = np.column_stack([mesh.pixels[:, 0] / cam.width, 1.0 - mesh.pixels[:, 1] / cam.height])
    bind = np.array(posed.bind_world, dtype=np.float64)
    bind[:, :3, :3] = _orthonormal(bind[:, :3, :3])
    bind[:, 3, :2] += goal_offsets(bind[:, 3, :2], posed.skeleton.parents, placement.goals)
    bind[:, 3, 2] = plane
    idx, wts = flat_weights(points, mesh.faces, bind[:, 3, :3], posed.skeleton.parents,
                            width_at=sheet_width(mesh, cam))  # fmt: skip
    return FlatFit(cam, posed, mesh, points, uv, bind, idx, wts, plane,
                   dict(placement.given))  # fmt: skip


def flat_texture(fit: FlatFit, rgb: np.ndarray, mask: np.ndarray) -> FlatTexture:
    """The picture as the sheet's texture (:class:`FlatTexture`)."""
    from scipy import ndimage

    img = np.asarray(rgb, dtype=np.float32)
    m = np.asarray(mask, dtype=bool)
    if m.any() and not m.all():
        _, (iy, ix) = ndimage.distance_transform_edt(~m, return_indices=True)
        img = img[iy, ix]
    return FlatTexture(np.ascontiguousarray(img), fit.uv, np.asarray(fit.mesh.faces))


def flat_stretch(template: Template, rest_transforms: np.ndarray, plane_z: float,
                 source=None, *, every: int = 2) -> np.ndarray:  # fmt: skip
    """(T,) share of the sheet's edges past 2x or under 1/2 their length per frame of
    ``source`` (a Motion; None: the built-in walk) as ``usdanim animate`` plays it on
    the flat character ``template`` (retargeted, then flattened:
    :func:`usdanim.motion.flat.flatten_motion`), skinned by LBS."""
    from usdanim.fit.quality import edge_stretch, mesh_edges
    from usdanim.motion.flat import flatten_motion, follow_joints, layer_of
    from usdanim.motion.joint_map import map_joints
    from usdanim.motion.rest_pose import rest_skeleton
    from usdanim.motion.retarget import retarget
    from usdanim.motion.walk import walk
    from usdanim.skinning import skin_points, skinning_matrices

    motion = walk(cycles=1) if source is None else source
    rest = rest_skeleton(template, rest_transforms)
    joint_map = map_joints(motion.skeleton, rest)
    moved = retarget(motion, rest, joint_map).motion
    follow = follow_joints(template.skeleton, {t for t, _ in joint_map.pairs})
    moved = flatten_motion(moved, template.bind_world, plane_z, layer_of(template.skeleton),
                           follow)  # fmt: skip
    world = moved.world_matrices()[::every]
    edges = mesh_edges(template.faces)
    out = []
    for k in range(0, len(world), 16):
        mats = skinning_matrices(template.bind_world, world[k : k + 16])
        posed = skin_points(template.points, template.joint_indices, template.joint_weights, mats)
        out.append(np.atleast_1d(edge_stretch(template.points, posed, edges)))
    return np.concatenate(out)


def flat_quality(rig, fit: FlatFit, mask: np.ndarray,
                 joints2d: Mapping[str, Sequence[float]] | None = None):  # fmt: skip
    """The step ``quality`` of a flat fit: a :class:`~usdanim.fit.quality.FitQuality`
    (IoU of the sheet through the camera with ``mask``, the given joints' residual, no
    fit distortion - the sheet is the picture -, the worst frame's tearing under the
    built-in walk flattened) and the gate's verdict (:func:`usdanim.fit.quality.gate`)."""
    from usdanim.fit.quality import FitQuality, count_legs, gate, joint_residual, mesh_iou

    joints = np.asarray(rig.bind_world)[:, 3, :3]
    q = FitQuality(
        iou=mesh_iou(rig.points, rig.faces, fit.camera, mask),
        joint_residual=joint_residual(joints, rig.skeleton.names, fit.camera, joints2d),
        distortion=0.0,
        stretch=float(np.max(flat_stretch(rig.as_template(), rig.rest_transforms, fit.plane_z))),
    )
    return q, gate(q, n_legs=count_legs(mask))
