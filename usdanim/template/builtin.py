"""The built-in template: a generated adult humanoid with the CMU MotionBuilder skeleton.

No downloaded asset: the skin is the zero level set of a smooth union of
capsules, cones, ellipsoids and rounded boxes placed around the bones,
triangulated by marching tetrahedra, cleaned up and resampled with pymeshlab
to the requested vertex count, then skinned with bone-heat weights
(:mod:`usdanim.template.weights`).

Rest pose (documented, and equal to the bind pose): a **T pose**. Metres,
y up, facing +z, the character's left on +x; the soles touch y = 0, the top
of the head is at about 1.75 m; the arms are horizontal along ±x with the
palms down, the thumbs pointing forward (+z). Every joint's rest rotation is
the identity (joint frames aligned with the world axes, as in CMU BVH files),
so each local rest transform is a pure translation from the parent joint.

The joint names and hierarchy are those of the CMU MotionBuilder BVH
conversion (31 joints, e.g. ``cmu_12_01_walk.bvh``), so CMU motions map by
name; the helper joints ``LHipJoint``, ``RHipJoint`` and ``LowerBack`` sit on
``Hips`` as in CMU, while ``Neck``, the clavicles (``LeftShoulder``) and the
finger base are moved off their parents to anatomical places so that every
other joint has a bone.
"""

from __future__ import annotations

import logging

import numpy as np

from usdanim.errors import ProcessingError
from usdanim.skeleton import Skeleton
from usdanim.template.isosurface import marching_tetrahedra
from usdanim.template.model import Material, Template, bones

__all__ = [
    "DEFAULT_VERTICES",
    "JOINTS",
    "builtin_skeleton",
    "builtin_mesh",
    "builtin_template",
    "assemble_builtin",
]

logger = logging.getLogger(__name__)

DEFAULT_VERTICES = 10_000
_EDGE_FACTOR = 0.965  # measured: isotropic remeshing then lands within ~2 % of the count

# (name, parent, world position in metres) for the left side and the centre line;
# the right side is mirrored (x -> -x). Order = CMU BVH order (depth first).
_L = "Left"
JOINTS: tuple[tuple[str, str | None, tuple[float, float, float]], ...] = (
    ("Hips", None, (0.0, 0.98, 0.0)),
    ("LHipJoint", "Hips", (0.0, 0.98, 0.0)),
    ("LeftUpLeg", "LHipJoint", (0.09, 0.91, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.095, 0.49, 0.005)),
    ("LeftFoot", "LeftLeg", (0.10, 0.085, -0.02)),
    ("LeftToeBase", "LeftFoot", (0.105, 0.025, 0.125)),
    ("RHipJoint", "Hips", (0.0, 0.98, 0.0)),
    ("RightUpLeg", "RHipJoint", (-0.09, 0.91, 0.0)),
    ("RightLeg", "RightUpLeg", (-0.095, 0.49, 0.005)),
    ("RightFoot", "RightLeg", (-0.10, 0.085, -0.02)),
    ("RightToeBase", "RightFoot", (-0.105, 0.025, 0.125)),
    ("LowerBack", "Hips", (0.0, 0.98, 0.0)),
    ("Spine", "LowerBack", (0.0, 1.10, -0.01)),
    ("Spine1", "Spine", (0.0, 1.27, -0.01)),
    ("Neck", "Spine1", (0.0, 1.42, -0.015)),
    ("Neck1", "Neck", (0.0, 1.49, -0.01)),
    ("Head", "Neck1", (0.0, 1.56, 0.0)),
    ("LeftShoulder", "Spine1", (0.03, 1.40, 0.0)),
    ("LeftArm", "LeftShoulder", (0.18, 1.42, -0.01)),
    ("LeftForeArm", "LeftArm", (0.46, 1.42, -0.02)),
    ("LeftHand", "LeftForeArm", (0.71, 1.42, -0.01)),
    ("LeftFingerBase", "LeftHand", (0.80, 1.42, 0.0)),
    ("LeftHandIndex1", "LeftFingerBase", (0.84, 1.42, 0.0)),
    ("LThumb", "LeftHand", (0.74, 1.41, 0.035)),
    ("RightShoulder", "Spine1", (-0.03, 1.40, 0.0)),
    ("RightArm", "RightShoulder", (-0.18, 1.42, -0.01)),
    ("RightForeArm", "RightArm", (-0.46, 1.42, -0.02)),
    ("RightHand", "RightForeArm", (-0.71, 1.42, -0.01)),
    ("RightFingerBase", "RightHand", (-0.80, 1.42, 0.0)),
    ("RightHandIndex1", "RightFingerBase", (-0.84, 1.42, 0.0)),
    ("RThumb", "RightHand", (-0.74, 1.41, 0.035)),
)

# Far ends of the leaf bones (End Sites), left side; mirrored for the right.
_TIPS = {
    "LeftToeBase": (0.11, 0.02, 0.19),
    "Head": (0.0, 1.71, 0.01),
    "LeftHandIndex1": (0.89, 1.42, 0.0),
    "LThumb": (0.79, 1.405, 0.075),
}


def _mirror_name(name: str) -> str:
    for a, b in (("Left", "Right"), ("LHip", "RHip"), ("LThumb", "RThumb")):
        if name.startswith(a):
            return b + name[len(a) :]
    return name


def builtin_skeleton() -> tuple[Skeleton, np.ndarray]:
    """The built-in skeleton and its leaf tips.

    Returns
    -------
    skeleton : Skeleton
        31 CMU joints, identity rest rotations, translations in metres.
    bone_tails : (31, 3) float64
        World position of each leaf bone's far end (NaN for non-leaves).
    """
    names = [n for n, _, _ in JOINTS]
    pos = np.array([p for _, _, p in JOINTS], dtype=np.float64)
    parents = np.array([-1 if p is None else names.index(p) for _, p, _ in JOINTS])
    local = np.tile(np.eye(4), (len(names), 1, 1))
    local[:, 3, :3] = pos - np.where(parents[:, None] >= 0, pos[parents], 0.0)
    tips = np.full((len(names), 3), np.nan)
    for name, tip in _TIPS.items():
        tips[names.index(name)] = tip
        mirrored = _mirror_name(name)
        if mirrored != name:
            tips[names.index(mirrored)] = (-tip[0], tip[1], tip[2])
    return Skeleton(tuple(names), parents, local), tips


# --- the implicit body -------------------------------------------------------------
# Each primitive: (kind, parameters, blend radius k in metres, mirrored?).
_PRIMS: tuple[tuple[str, tuple, float, bool], ...] = (
    ("ellipsoid", ((0.0, 0.955, -0.01), (0.165, 0.115, 0.11)), 0.05, False),  # pelvis
    ("ellipsoid", ((0.0, 1.10, 0.0), (0.14, 0.12, 0.095)), 0.07, False),  # abdomen
    ("ellipsoid", ((0.0, 1.28, -0.005), (0.165, 0.15, 0.105)), 0.07, False),  # chest
    ("cone", ((0.12, 1.385, -0.015), (-0.12, 1.385, -0.015), 0.06, 0.06), 0.03, False),
    ("cone", ((0.0, 1.38, -0.015), (0.0, 1.57, 0.0), 0.052, 0.05), 0.02, False),  # neck
    ("ellipsoid", ((0.0, 1.645, 0.01), (0.078, 0.107, 0.095)), 0.02, False),  # skull
    ("ellipsoid", ((0.0, 1.585, 0.035), (0.058, 0.05, 0.065)), 0.025, False),  # jaw
    ("ellipsoid", ((0.0, 1.625, 0.103), (0.013, 0.024, 0.02)), 0.01, False),  # nose
    ("ellipsoid", ((0.077, 1.64, 0.0), (0.012, 0.03, 0.02)), 0.008, True),  # ear
    ("cone", ((0.088, 0.93, 0.0), (0.095, 0.49, 0.005), 0.085, 0.056), 0.03, True),  # thigh
    ("ellipsoid", ((0.07, 0.87, -0.06), (0.085, 0.08, 0.07)), 0.03, True),  # buttock
    ("cone", ((0.095, 0.49, 0.005), (0.10, 0.085, -0.02), 0.054, 0.036), 0.02, True),  # shin
    ("ellipsoid", ((0.097, 0.35, -0.025), (0.048, 0.10, 0.05)), 0.02, True),  # calf
    ("box", ((0.105, 0.04, 0.07), (0.032, 0.012, 0.105), 0.024), 0.025, True),  # foot
    ("ellipsoid", ((0.10, 0.055, -0.035), (0.038, 0.05, 0.045)), 0.02, True),  # heel
    ("ellipsoid", ((0.19, 1.405, -0.012), (0.07, 0.062, 0.062)), 0.03, True),  # deltoid
    ("cone", ((0.17, 1.42, -0.01), (0.46, 1.42, -0.02), 0.052, 0.04), 0.02, True),  # upper arm
    ("cone", ((0.46, 1.42, -0.02), (0.71, 1.42, -0.01), 0.04, 0.027), 0.02, True),  # forearm
    ("box", ((0.76, 1.418, -0.002), (0.035, 0.007, 0.03), 0.013), 0.015, True),  # palm
    ("box", ((0.85, 1.418, -0.004), (0.04, 0.001, 0.028), 0.01), 0.012, True),  # fingers
    ("cone", ((0.73, 1.412, 0.028), (0.79, 1.405, 0.072), 0.013, 0.01), 0.01, True),  # thumb
)


def _mirror_prim(kind: str, params: tuple) -> tuple:
    def mx(p):
        return (-p[0], p[1], p[2])

    if kind == "cone":
        a, b, ra, rb = params
        return (mx(a), mx(b), ra, rb)
    return (mx(params[0]),) + tuple(params[1:])


def _primitives() -> list[tuple[str, tuple, float]]:
    out = []
    for kind, params, k, mirrored in _PRIMS:
        out.append((kind, params, k))
        if mirrored:
            out.append((kind, _mirror_prim(kind, params), k))
    return out


def _prim_bounds(kind: str, params: tuple) -> tuple[np.ndarray, np.ndarray]:
    if kind == "ellipsoid":
        c, r = np.array(params[0]), np.array(params[1])
        return c - r, c + r
    if kind == "cone":
        a, b, ra, rb = params
        lo = np.minimum(np.array(a) - ra, np.array(b) - rb)
        hi = np.maximum(np.array(a) + ra, np.array(b) + rb)
        return lo, hi
    c, half, rr = np.array(params[0]), np.array(params[1]), params[2]
    return c - half - rr, c + half + rr


def _prim_sdf(kind: str, params: tuple, p: np.ndarray) -> np.ndarray:
    """Signed distance (approximate for ellipsoids and cones) of (..., 3) points."""
    if kind == "ellipsoid":
        c, r = np.array(params[0]), np.array(params[1])
        q = p - c
        k0 = np.linalg.norm(q / r, axis=-1)
        k1 = np.maximum(np.linalg.norm(q / (r * r), axis=-1), 1e-12)
        return k0 * (k0 - 1.0) / k1
    if kind == "cone":
        a, b, ra, rb = params
        a, b = np.array(a), np.array(b)
        ba = b - a
        t = np.clip(((p - a) @ ba) / (ba @ ba), 0.0, 1.0)
        return np.linalg.norm(p - a - t[..., None] * ba, axis=-1) - (ra + t * (rb - ra))
    c, half, rr = np.array(params[0]), np.array(params[1]), params[2]
    q = np.abs(p - c) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    return outside + np.minimum(q.max(axis=-1), 0.0) - rr


def body_field(spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample the body's implicit function on a regular grid.

    Returns
    -------
    field : (nx, ny, nz) float64
        Smooth union (polynomial smooth minimum) of the primitives; negative inside.
    origin : (3,) float64
        World position of sample (0, 0, 0).
    """
    prims = _primitives()
    lo = np.min([_prim_bounds(k, p)[0] for k, p, _ in prims], axis=0) - 4 * spacing
    hi = np.max([_prim_bounds(k, p)[1] for k, p, _ in prims], axis=0) + 4 * spacing
    shape = np.ceil((hi - lo) / spacing).astype(int) + 1
    field = np.full(tuple(shape), 1.0)
    for kind, params, k in prims:
        # Outside its box grown by the blend radius a primitive cannot change the union.
        plo, phi = _prim_bounds(kind, params)
        i0 = np.maximum(np.floor((plo - k - spacing - lo) / spacing).astype(int), 0)
        i1 = np.minimum(np.ceil((phi + k + spacing - lo) / spacing).astype(int) + 1, shape)
        axes = [lo[d] + spacing * np.arange(i0[d], i1[d]) for d in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
        d = _prim_sdf(kind, params, grid)
        block = (slice(i0[0], i1[0]), slice(i0[1], i1[1]), slice(i0[2], i1[2]))
        a = field[block]
        h = np.maximum(k - np.abs(a - d), 0.0) / k
        field[block] = np.minimum(a, d) - h * h * k * 0.25
    return field, lo


def builtin_mesh(vertices: int = DEFAULT_VERTICES) -> tuple[np.ndarray, np.ndarray]:
    """The body surface with about ``vertices`` vertices (within a few per cent).

    Returns
    -------
    points : (V, 3) float64, metres
    faces : (2V - 4, 3) int64, outward (counter-clockwise seen from outside; genus 0)
    """
    import pymeshlab

    if vertices < 500:
        raise ValueError("the built-in template needs at least 500 vertices")
    area = 1.85  # m^2, roughly; only sets the sampling density
    edge = float(np.sqrt(4.0 * area / (np.sqrt(3.0) * 2.0 * vertices)))
    spacing = float(np.clip(0.9 * edge, 0.006, 0.013))
    field, origin = body_field(spacing)
    points, faces = marching_tetrahedra(field, origin, spacing)
    logger.debug("marching tetrahedra: %d vertices at %.4f m", len(points), spacing)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=points, face_matrix=faces.astype(np.int32)))
    # Isotropic remeshing to the edge length that gives about ``vertices`` vertices.
    ms.meshing_isotropic_explicit_remeshing(
        targetlen=pymeshlab.PureValue(_EDGE_FACTOR * edge), iterations=6, featuredeg=180.0
    )
    topo = ms.get_topological_measures()
    if not topo["is_mesh_two_manifold"] or topo["genus"] != 0 or topo["boundary_edges"]:
        raise ProcessingError(
            f"the built-in body could not be meshed cleanly at {vertices} vertices "
            f"(genus {topo['genus']}, {topo['non_two_manifold_edges']} non-manifold edges); "
            "try another --vertices value"
        )
    mesh = ms.current_mesh()
    pts = np.array(mesh.vertex_matrix(), dtype=np.float64)
    tri = np.array(mesh.face_matrix(), dtype=np.int64)
    corners = pts[tri]
    volume = np.einsum("ij,ij->", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])) / 6.0
    if volume < 0:
        tri = tri[:, ::-1].copy()
    return pts, tri


def builtin_template(vertices: int = DEFAULT_VERTICES) -> Template:
    """The built-in humanoid, skinned with bone-heat weights (see the module docstring).

    This builds it (10-50 s); :func:`usdanim.template.shipped.builtin_template`
    returns the same arrays from the shipped data at the default vertex count.
    """
    from usdanim.template.weights import heat_weights

    skeleton, tips = builtin_skeleton()
    points, faces = builtin_mesh(vertices)
    bare = Template(
        points=points,
        faces=faces,
        skeleton=skeleton,
        bind_world=skeleton.rest_world(),
        joint_indices=np.zeros((len(points), 1), dtype=np.int64),
        joint_weights=np.ones((len(points), 1)),
        bone_tails=tips,
    )
    idx, wts = heat_weights(points, faces, bones(bare), n_joints=skeleton.n_joints)
    return assemble_builtin(points, faces, idx, wts)


def assemble_builtin(
    points: np.ndarray, faces: np.ndarray, joint_indices: np.ndarray, joint_weights: np.ndarray
) -> Template:
    """The built-in Template around its mesh (V, 3) / (F, 3) and weights (V, K) / (V, K)."""
    skeleton, tips = builtin_skeleton()
    return Template(
        points=points,
        faces=faces,
        skeleton=skeleton,
        bind_world=skeleton.rest_world(),
        joint_indices=joint_indices,
        joint_weights=joint_weights,
        materials=(Material(name="Skin", diffuse_color=(0.8, 0.62, 0.5)),),
        bone_tails=tips,
        source="builtin",
    )
