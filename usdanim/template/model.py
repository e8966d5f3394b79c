"""The in-memory template character: a skinned triangle mesh bound to a skeleton.

Conventions (see docs/DESIGN.md, "Frames and units"):

- World frame: metres, y up, right-handed, the character facing +z (its left
  hand towards +x). Importers convert to it and record what they did in
  :class:`Conversion`.
- ``points`` are the mesh in its *bind pose*, in world space; ``bind_world``
  are the world transforms of the joints at that pose, so linear blend
  skinning with ``inverse(bind_world) @ posed_world`` reproduces ``points``
  for the bind pose (any geomBindTransform is already applied).
- 4x4 matrices are USD row-vector style (``p' = p @ M``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usdanim.skeleton import Skeleton

__all__ = [
    "Conversion",
    "Material",
    "Template",
    "Bones",
    "bones",
    "joint_bones",
    "WEIGHT_TOLERANCE",
]

#: How far a vertex's weights may sum away from 1 (and still count as normalised).
WEIGHT_TOLERANCE = 1e-5


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr = np.ascontiguousarray(arr)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Conversion:
    """The unit and axis change an importer applied to reach our world frame.

    Attributes
    ----------
    matrix : (4, 4) float64
        Row-vector change of basis ``C``: points became ``p @ C`` and every
        joint transform ``M`` became ``C^-1 @ M @ C`` (identity if none).
    source_meters_per_unit : float
        The source's scene unit in metres (1.0 for glTF).
    source_up_axis : str
        ``"Y"`` or ``"Z"``.
    note : str
        Human-readable summary, e.g. ``"cm -> m, Z up -> Y up"``.
    """

    matrix: np.ndarray = field(default_factory=lambda: np.eye(4))
    source_meters_per_unit: float = 1.0
    source_up_axis: str = "Y"
    note: str = "none"

    def __post_init__(self) -> None:
        m = np.asarray(self.matrix, dtype=np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ValueError("Conversion.matrix must be a finite (4, 4) matrix")
        object.__setattr__(self, "matrix", _frozen(m))

    @property
    def is_identity(self) -> bool:
        return bool(np.allclose(self.matrix, np.eye(4)))


@dataclass(frozen=True)
class Material:
    """A diffuse material: a constant colour, or an image texture read through the UVs.

    Attributes
    ----------
    name : str
        Source material name (sanitised when written).
    diffuse_color : (3,) float64
        Linear RGB in [0, 1], used when there is no texture.
    texture : str or None
        Path of a diffuse image file (absolute, or as the source spelt it); for an
        image embedded in the source, just a file name (its bytes in ``texture_data``).
    texture_data : bytes or None
        The encoded image (PNG, JPEG ...) when it was embedded in the source.
    """

    name: str = "Skin"
    diffuse_color: tuple[float, float, float] = (0.8, 0.65, 0.55)
    texture: str | None = None
    texture_data: bytes | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        color = tuple(float(c) for c in self.diffuse_color)
        if len(color) != 3 or not all(np.isfinite(color)):
            raise ValueError("Material.diffuse_color must be three finite numbers")
        object.__setattr__(self, "diffuse_color", color)


@dataclass(frozen=True)
class Template:
    """A rigged template character (see the module docstring for frames).

    Attributes
    ----------
    points : (V, 3) float64
        Bind-pose mesh vertices, world metres.
    faces : (F, 3) int64
        Triangles, counter-clockwise seen from outside.
    skeleton : Skeleton
        Joint names, parents and the rest pose (local transforms).
    bind_world : (J, 4, 4) float64
        World transforms of the joints in the pose the mesh was bound in.
    joint_indices : (V, K) int64
        Influencing joints per vertex, strongest first.
    joint_weights : (V, K) float64
        Their weights: non-negative, sorted descending, each row summing to 1.
    uv : (V, 2) or (U, 2) float64, optional
        Texture coordinates: per vertex when ``uv_indices`` is None, else a
        table indexed by ``uv_indices``.
    uv_indices : (F, 3) int64, optional
        Face-varying UV indices (one per triangle corner).
    materials : tuple of Material
        At least one.
    face_material : (F,) int64, optional
        Index into ``materials`` per face; None means every face uses ``materials[0]``.
    bone_tails : (J, 3) float64, optional
        World position of the far end of each joint's bone where the source
        defines it (a Blender/MakeHuman bone tail, a BVH End Site); NaN where
        unknown. Used by :func:`bones`.
    conversion : Conversion
        The unit/axis change applied on import.
    source : str
        Where the template came from (a path, or ``"builtin"``).
    """

    points: np.ndarray
    faces: np.ndarray
    skeleton: Skeleton
    bind_world: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    uv: np.ndarray | None = None
    uv_indices: np.ndarray | None = None
    materials: tuple[Material, ...] = (Material(),)
    face_material: np.ndarray | None = None
    bone_tails: np.ndarray | None = None
    conversion: Conversion = field(default_factory=Conversion)
    source: str = ""

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
            raise ValueError("points must be a non-empty (V, 3) array")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points must be finite")
        n_vert = len(pts)
        faces = np.asarray(self.faces)
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise ValueError("faces must be a non-empty (F, 3) array of triangles")
        faces = faces.astype(np.int64)
        if faces.min() < 0 or faces.max() >= n_vert:
            raise ValueError("faces index vertices that do not exist")
        n_joint = self.skeleton.n_joints
        if n_joint == 0:
            raise ValueError("the skeleton has no joints")
        bind = np.asarray(self.bind_world, dtype=np.float64)
        if bind.shape != (n_joint, 4, 4) or not np.all(np.isfinite(bind)):
            raise ValueError("bind_world must be a finite (J, 4, 4) array")
        idx = np.asarray(self.joint_indices)
        wts = np.asarray(self.joint_weights, dtype=np.float64)
        if idx.ndim != 2 or idx.shape[0] != n_vert or wts.shape != idx.shape or idx.shape[1] < 1:
            raise ValueError("joint_indices and joint_weights must both be (V, K) with K >= 1")
        idx = idx.astype(np.int64)
        if idx.min() < 0 or idx.max() >= n_joint:
            raise ValueError("joint_indices refer to joints that do not exist")
        if not np.all(np.isfinite(wts)) or wts.min() < 0:
            raise ValueError("joint_weights must be finite and non-negative")
        if np.any(np.abs(wts.sum(axis=1) - 1.0) > WEIGHT_TOLERANCE):
            raise ValueError("each vertex's joint_weights must sum to 1")
        if np.any(np.diff(wts, axis=1) > WEIGHT_TOLERANCE):
            raise ValueError("joint_weights must be sorted in descending order")
        for name, value in (("points", pts), ("faces", faces), ("bind_world", bind)):
            object.__setattr__(self, name, _frozen(value))
        object.__setattr__(self, "joint_indices", _frozen(idx))
        object.__setattr__(self, "joint_weights", _frozen(wts))
        self._check_uv(len(faces), n_vert)
        materials = tuple(self.materials)
        if not materials:
            raise ValueError("a template needs at least one material")
        object.__setattr__(self, "materials", materials)
        if self.face_material is not None:
            fm = np.asarray(self.face_material).astype(np.int64)
            if fm.shape != (len(faces),) or fm.min() < 0 or fm.max() >= len(materials):
                raise ValueError("face_material must be (F,) indices into materials")
            object.__setattr__(self, "face_material", _frozen(fm))
        if self.bone_tails is not None:
            tips = np.asarray(self.bone_tails, dtype=np.float64)
            if tips.shape != (n_joint, 3):
                raise ValueError("bone_tails must be (J, 3)")
            object.__setattr__(self, "bone_tails", _frozen(tips))

    def _check_uv(self, n_face: int, n_vert: int) -> None:
        if self.uv is None:
            if self.uv_indices is not None:
                raise ValueError("uv_indices given without uv")
            return
        uv = np.asarray(self.uv, dtype=np.float64)
        if uv.ndim != 2 or uv.shape[1] != 2 or not np.all(np.isfinite(uv)):
            raise ValueError("uv must be a finite (N, 2) array")
        object.__setattr__(self, "uv", _frozen(uv))
        if self.uv_indices is None:
            if len(uv) != n_vert:
                raise ValueError("per-vertex uv must have one row per point")
            return
        ui = np.asarray(self.uv_indices).astype(np.int64)
        if ui.shape != (n_face, 3) or ui.min() < 0 or ui.max() >= len(uv):
            raise ValueError("uv_indices must be (F, 3) indices into uv")
        object.__setattr__(self, "uv_indices", _frozen(ui))

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_joints(self) -> int:
        return self.skeleton.n_joints

    @property
    def height(self) -> float:
        """Extent of the bind-pose mesh along y, in metres."""
        return float(np.ptp(self.points[:, 1]))

    @property
    def texture(self) -> str | None:
        """The first material's texture path, if any."""
        return next((m.texture for m in self.materials if m.texture), None)

    def joint_positions(self) -> np.ndarray:
        """(J, 3) world joint positions in the bind pose."""
        return np.array(self.bind_world[:, 3, :3])


@dataclass(frozen=True)
class Bones:
    """Bone segments in the bind pose, each owned by the joint that rotates it.

    Attributes
    ----------
    start, end : (B, 3) float64
        Segment end points, world metres.
    joint : (B,) int64
        The joint each segment belongs to (the segment's parent end).
    """

    start: np.ndarray
    end: np.ndarray
    joint: np.ndarray

    def __len__(self) -> int:
        return int(self.joint.shape[0])


def bones(template: Template, *, min_length: float = 1e-6) -> Bones:
    """The bone segments of a template, each owned by the joint that rotates it
    (:func:`joint_bones` of its joints, parents and ``bone_tails``)."""
    return joint_bones(template.joint_positions(), template.skeleton.parents,
                       template.bone_tails, min_length=min_length)  # fmt: skip


def joint_bones(joints: np.ndarray, parents: np.ndarray, tails: np.ndarray | None = None,
                *, min_length: float = 1e-6) -> Bones:  # fmt: skip
    """The bone segments of joints (J, 3) with ``parents`` (J,), each owned by the joint
    that rotates it.

    A joint with a known tail (a finite row of ``tails`` (J, 3), or None) has one bone,
    joint -> tail. Otherwise it has one bone to each child; a leaf without a tail
    continues its parent's bone direction for half that bone's length.
    Segments shorter than ``min_length`` (metres) are dropped: a joint whose
    children all sit on it (the CMU ``LHipJoint``-style helpers) has no bone.
    """
    pos = np.asarray(joints, dtype=np.float64)
    parents = np.asarray(parents)
    n = len(parents)
    tails = np.full((n, 3), np.nan) if tails is None else np.asarray(tails, dtype=np.float64)
    has_tail = np.all(np.isfinite(tails), axis=1)
    starts, ends, owner = [], [], []
    for j in range(n):
        if has_tail[j]:
            starts.append(pos[j])
            ends.append(tails[j])
            owner.append(j)
            continue
        children = np.flatnonzero(parents == j)
        for c in children:
            starts.append(pos[j])
            ends.append(pos[c])
            owner.append(j)
        if not len(children) and parents[j] >= 0:
            starts.append(pos[j])
            ends.append(pos[j] + 0.5 * (pos[j] - pos[parents[j]]))
            owner.append(j)
    start = np.array(starts, dtype=np.float64).reshape(-1, 3)
    end = np.array(ends, dtype=np.float64).reshape(-1, 3)
    joint = np.array(owner, dtype=np.int64)
    keep = np.linalg.norm(end - start, axis=1) >= min_length
    return Bones(_frozen(start[keep]), _frozen(end[keep]), _frozen(joint[keep]))
