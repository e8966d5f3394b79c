"""Skeletons and motions as plain arrays, and forward kinematics.

Conventions (shared by BVH, templates, retargeting and skinning):

- 4×4 matrices follow USD: row vectors, ``p_parent = p_local @ M``, the
  translation in ``M[3, :3]``. A joint's world matrix is
  ``local @ world[parent]``.
- Quaternions are scalar-last ``(x, y, z, w)``, as scipy's ``Rotation``.
- Joints are in topological order: ``parents[j] < j``; roots have parent -1.
- A skeleton may carry *blend joints* (:class:`BlendJoint`, :mod:`usdanim.motion.blend`):
  leaf joints beside a driver joint that turn a fixed share of the driver's turn from
  its bind pose. No motion drives them; they are filled from their driver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usdanim.names import sanitize_names

__all__ = [
    "BlendJoint",
    "Skeleton",
    "Motion",
    "compose",
    "local_to_world",
    "quat_to_matrix",
    "joint_paths",
    "descends",
]


def _as_array(value, dtype, shape_tail: tuple[int, ...], what: str) -> np.ndarray:
    arr = np.ascontiguousarray(value, dtype=dtype)
    if arr.shape[arr.ndim - len(shape_tail) :] != shape_tail:
        raise ValueError(f"{what} must have shape (..., {', '.join(map(str, shape_tail))})")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class BlendJoint:
    """A blend joint: joint ``joint`` turns ``fraction`` of joint ``driver``'s turn.

    Attributes
    ----------
    joint, driver : int
        Indices in the skeleton; the blend joint is a leaf and a sibling of its driver.
    fraction : float
        In (0, 1): 0 would stay with the parent, 1 would follow the driver.
    reference : (4, 4) float64
        The driver's local transform at bind time (row vectors): turns are measured from it.
    """

    joint: int
    driver: int
    fraction: float
    reference: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint", int(self.joint))
        object.__setattr__(self, "driver", int(self.driver))
        object.__setattr__(self, "fraction", float(self.fraction))
        ref = _as_array(self.reference, np.float64, (4, 4), "reference")
        if ref.shape != (4, 4):
            raise ValueError("a blend joint's reference must be one (4, 4) matrix")
        object.__setattr__(self, "reference", ref)
        if not 0.0 < self.fraction < 1.0:
            raise ValueError(f"a blend joint's fraction must be in (0, 1), got {self.fraction}")


@dataclass(frozen=True)
class Skeleton:
    """A joint hierarchy with its rest pose.

    Attributes
    ----------
    names : tuple of str, length J
        Joint names as the source spells them (not sanitised).
    parents : (J,) int64
        Parent index of each joint, -1 for a root; ``parents[j] < j``.
    rest_local : (J, 4, 4) float64
        Each joint's rest transform relative to its parent (world for roots),
        USD row-vector convention.
    blends : tuple of BlendJoint
        The blend joints among the J (default none).
    """

    names: tuple[str, ...]
    parents: np.ndarray
    rest_local: np.ndarray
    blends: tuple[BlendJoint, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        parents = np.ascontiguousarray(self.parents, dtype=np.int64)
        parents.setflags(write=False)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(
            self, "rest_local", _as_array(self.rest_local, np.float64, (4, 4), "rest_local")
        )
        n = len(self.names)
        if parents.shape != (n,) or self.rest_local.shape != (n, 4, 4):
            raise ValueError("names, parents and rest_local must all have J entries")
        if n and (np.any(parents >= np.arange(n)) or np.any(parents < -1)):
            raise ValueError("joints must be in topological order (parents[j] < j, roots -1)")
        object.__setattr__(self, "blends", tuple(self.blends))
        for b in self.blends:
            if not (0 <= b.joint < n and 0 <= b.driver < n) or b.joint == b.driver:
                raise ValueError(f"blend joint {b.joint} (driver {b.driver}) is not a joint")
            if parents[b.joint] != parents[b.driver] or np.any(parents == b.joint):
                raise ValueError(
                    f"blend joint {self.names[b.joint]!r} must be a leaf beside its driver "
                    f"{self.names[b.driver]!r}"
                )

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def rest_world(self) -> np.ndarray:
        """(J, 4, 4) world-space rest transforms."""
        return local_to_world(self.rest_local, self.parents)

    def children(self, j: int) -> list[int]:
        """Indices of the joints whose parent is ``j``."""
        return [int(c) for c in np.flatnonzero(self.parents == j)]

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (KeyError if there is none)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(name) from None


@dataclass(frozen=True)
class Motion:
    """Per-frame local joint transforms of a skeleton.

    Attributes
    ----------
    skeleton : Skeleton
    rotations : (F, J, 4) float64
        Local rotations, unit quaternions ``(x, y, z, w)``.
    translations : (F, J, 3) float64
        Local translations, in the skeleton's units.
    frame_time : float
        Seconds per frame (> 0).
    """

    skeleton: Skeleton
    rotations: np.ndarray
    translations: np.ndarray
    frame_time: float

    def __post_init__(self) -> None:
        rot = _as_array(self.rotations, np.float64, (4,), "rotations")
        tra = _as_array(self.translations, np.float64, (3,), "translations")
        object.__setattr__(self, "rotations", rot)
        object.__setattr__(self, "translations", tra)
        j = self.skeleton.n_joints
        if rot.ndim != 3 or rot.shape[1] != j or tra.shape != rot.shape[:2] + (3,):
            raise ValueError("rotations must be (F, J, 4) and translations (F, J, 3)")
        if not self.frame_time > 0:
            raise ValueError("frame_time must be positive")

    @property
    def n_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def local_matrices(self) -> np.ndarray:
        """(F, J, 4, 4) local transforms."""
        return compose(self.rotations, self.translations)

    def world_matrices(self) -> np.ndarray:
        """(F, J, 4, 4) world transforms, vectorised over frames."""
        return local_to_world(self.local_matrices(), self.skeleton.parents)


def quat_to_matrix(quats: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions ``(x, y, z, w)`` → (..., 3, 3) matrices for row vectors.

    The result ``R`` satisfies ``v_rotated = v @ R``, i.e. it is the transpose
    of the usual column-vector rotation matrix.
    """
    q = np.asarray(quats, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    # Column-vector matrix, transposed in place.
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 1, 0] = 2 * (x * y - z * w)
    m[..., 2, 0] = 2 * (x * z + y * w)
    m[..., 0, 1] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 2, 1] = 2 * (y * z - x * w)
    m[..., 0, 2] = 2 * (x * z - y * w)
    m[..., 1, 2] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def compose(rotations: np.ndarray, translations: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions and (..., 3) translations → (..., 4, 4) row-vector matrices."""
    rot = quat_to_matrix(rotations)
    out = np.zeros(rot.shape[:-2] + (4, 4))
    out[..., :3, :3] = rot
    out[..., 3, :3] = translations
    out[..., 3, 3] = 1.0
    return out


def local_to_world(local: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Forward kinematics: (..., J, 4, 4) local → world, vectorised over leading axes.

    The products run on a (J, 4, 4, ...) copy so that each matrix entry is one
    contiguous vector over frames: 16 fused row operations per joint beat
    ``np.matmul`` on a stack of small 4×4 matrices by about 2× at 10k frames.
    """
    local = np.asarray(local, dtype=np.float64)
    a = np.ascontiguousarray(np.moveaxis(local, (-3, -2, -1), (0, 1, 2)))
    w = np.empty_like(a)
    for j, p in enumerate(np.asarray(parents)):
        if p < 0:
            w[j] = a[j]
            continue
        lj, pw = a[j], w[p]
        for i in range(4):  # world[j][i, :] = sum_m local[j][i, m] * world[p][m, :]
            w[j, i] = lj[i, 0] * pw[0] + lj[i, 1] * pw[1] + lj[i, 2] * pw[2] + lj[i, 3] * pw[3]
    return np.ascontiguousarray(np.moveaxis(w, (0, 1, 2), (-3, -2, -1)))


def joint_paths(skeleton: Skeleton) -> list[str]:
    """UsdSkel joint tokens: sanitised names joined by ``/`` along the hierarchy.

    Sibling names that sanitise to the same identifier get ``__2`` … suffixes.
    """
    tokens = [""] * skeleton.n_joints
    leaf = [""] * skeleton.n_joints
    groups: dict[int, list[int]] = {}
    for j, p in enumerate(skeleton.parents):
        groups.setdefault(int(p), []).append(j)
    for members in groups.values():
        names = sanitize_names([skeleton.names[m] for m in members])
        for j, name in zip(members, names, strict=True):
            leaf[j] = name
    for j, p in enumerate(skeleton.parents):
        tokens[j] = leaf[j] if p < 0 else f"{tokens[p]}/{leaf[j]}"
    return tokens


def descends(parents: np.ndarray, child: int, ancestor: int) -> bool:
    """True when joint ``ancestor`` is a strict ancestor of joint ``child``."""
    j = int(parents[child])
    while j >= 0:
        if j == ancestor:
            return True
        j = int(parents[j])
    return False
