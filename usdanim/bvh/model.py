"""The two BVH models: the file as written (:class:`BvhFile`) and its motion.

A :class:`BvhFile` mirrors the text: joints in file (depth-first) order, each
with its OFFSET, its CHANNELS in the order listed and its End Site offsets,
plus the ``(frames, channels)`` value table and the frame time.
:meth:`BvhFile.to_motion` turns it into a :class:`usdanim.skeleton.Motion`
and :meth:`BvhFile.from_motion` goes back.

How the channels are read (the conventions Blender and most tools use):

- Rotation channels are Euler angles in **degrees**, **intrinsic**, applied in
  the order they are listed: ``Zrotation Xrotation Yrotation`` means
  ``R = Rz · Rx · Ry`` (column vectors), scipy's ``from_euler("ZXY", ...)``.
- Position channels give the joint's translation relative to its parent and
  **replace** its OFFSET, component by component: a joint with only
  ``Yposition`` keeps its OFFSET's x and z. A joint without position channels
  translates by its OFFSET.
- The rest pose is every channel at zero: identity rotations, OFFSET
  translations. Units are the file's own (often centimetres); ``scale``
  converts them.
- End Sites become tip joints named ``<Parent>_end`` (``_end2``, ``_end3`` for
  further End Sites of one joint; a number is appended if the name is taken),
  with identity rotation and the End Site's offset. :meth:`BvhFile.from_motion`
  turns such leaf joints back into End Sites.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from usdanim.names import unique_name
from usdanim.skeleton import Motion, Skeleton, compose

__all__ = [
    "CHANNEL_NAMES",
    "DEFAULT_ROTATION_ORDER",
    "END_SITE_SUFFIX",
    "BvhJoint",
    "BvhFile",
    "euler_to_quat",
    "quat_to_euler",
]

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
# Written when the source order is unknown: the order of most commercial mocap
# exports (MotionBuilder, Vicon, Bandai-Namco, MocapBank).
DEFAULT_ROTATION_ORDER = "ZXY"
END_SITE_SUFFIX = "_end"
_AXIS = {"X": 0, "Y": 1, "Z": 2}


@dataclass(frozen=True)
class BvhJoint:
    """One ROOT or JOINT block.

    Attributes
    ----------
    name : str
    parent : int
        Index of the parent joint in :attr:`BvhFile.joints`, -1 for a ROOT.
    offset : (3,) tuple of float
        The OFFSET, in the file's units.
    channels : tuple of str
        Channel names in the order listed (a subset of :data:`CHANNEL_NAMES`).
    end_sites : tuple of (3,) tuples
        Offsets of the End Site blocks directly inside this joint.
    """

    name: str
    parent: int
    offset: tuple[float, float, float]
    channels: tuple[str, ...] = ()
    end_sites: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", tuple(float(v) for v in self.offset))
        object.__setattr__(self, "channels", tuple(self.channels))
        object.__setattr__(
            self, "end_sites", tuple(tuple(float(v) for v in e) for e in self.end_sites)
        )
        if len(self.offset) != 3 or any(len(e) != 3 for e in self.end_sites):
            raise ValueError(f"joint {self.name!r}: offsets must have 3 values")
        bad = [c for c in self.channels if c not in CHANNEL_NAMES]
        if bad or len(set(self.channels)) != len(self.channels):
            raise ValueError(f"joint {self.name!r}: bad or repeated channels {self.channels}")

    @property
    def rotation_order(self) -> str:
        """The rotation axes in channel order, e.g. ``"ZXY"`` (``""`` if none)."""
        return "".join(c[0] for c in self.channels if c.endswith("rotation"))

    @property
    def has_position(self) -> bool:
        return any(c.endswith("position") for c in self.channels)


@dataclass(frozen=True, eq=False)
class BvhFile:
    """A BVH file's content.

    Attributes
    ----------
    joints : tuple of BvhJoint
        In file order (depth first, parents before children).
    frames : (F, C) float64
        One row per frame; columns are the joints' channels in joint order.
    frame_time : float
        Seconds per frame (> 0).
    path : str or None
        Where it was read from (for messages); not part of the content.
    """

    joints: tuple[BvhJoint, ...]
    frames: np.ndarray
    frame_time: float
    path: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "joints", tuple(self.joints))
        frames = np.ascontiguousarray(self.frames, dtype=np.float64)
        frames.setflags(write=False)
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "frame_time", float(self.frame_time))
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise ValueError("joint names must be unique")
        for i, j in enumerate(self.joints):
            if not -1 <= j.parent < i:
                raise ValueError(f"joint {j.name!r}: parent must come before it (or be -1)")
        if not self.joints:
            raise ValueError("a BVH file needs at least one joint")
        n_channels = sum(len(j.channels) for j in self.joints)
        if frames.ndim != 2 or frames.shape[1] != n_channels:
            raise ValueError(f"frames must have shape (F, {n_channels})")
        if not np.isfinite(frames).all():
            raise ValueError("frame values must be finite")
        if not (np.isfinite(self.frame_time) and self.frame_time > 0):
            raise ValueError("frame_time must be a positive number of seconds")

    # -- layout -------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])

    @property
    def n_channels(self) -> int:
        return int(self.frames.shape[1])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def channel_starts(self) -> np.ndarray:
        """(J,) int: the column of each joint's first channel in :attr:`frames`."""
        counts = [len(j.channels) for j in self.joints]
        return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)

    def column(self, joint: str, channel: str) -> int:
        """Column of ``channel`` (e.g. ``"Zrotation"``) of ``joint`` in :attr:`frames`."""
        i = self.names.index(joint)
        return int(self.channel_starts()[i]) + self.joints[i].channels.index(channel)

    def rotation_orders(self) -> dict[str, str]:
        """Each joint's rotation order (``"ZXY"`` …), for writing a motion back the same way."""
        return {j.name: j.rotation_order for j in self.joints if j.rotation_order}

    # -- semantic model -----------------------------------------------------
    def to_motion(self, *, end_sites: bool = True, scale: float = 1.0) -> Motion:
        """The skeleton and per-frame local transforms (see the module notes).

        Parameters
        ----------
        end_sites
            Keep End Sites as tip joints (``<Parent>_end``); False drops them.
        scale
            Multiplies offsets and position channels (e.g. 0.01 for cm → m).

        Returns
        -------
        Motion
            Joints in file order, each tip right after its parent joint.
            Rotations (F, J, 4) xyzw; translations (F, J, 3) in file units × scale.
        """
        f = self.n_frames
        # Output layout: each file joint, then its End Site tips.
        tips = iter(_tip_names(self.joints))
        out_names: list[str] = []
        parents: list[int] = []
        rest_t: list[tuple[float, float, float]] = []
        where = np.empty(len(self.joints), dtype=np.int64)  # file joint -> output index
        for i, j in enumerate(self.joints):
            where[i] = len(out_names)
            out_names.append(j.name)
            parents.append(-1 if j.parent < 0 else int(where[j.parent]))
            rest_t.append(j.offset)
            for e in j.end_sites:
                name = next(tips)
                if end_sites:
                    out_names.append(name)
                    parents.append(int(where[i]))
                    rest_t.append(e)
        n_out = len(out_names)
        rest = np.array(rest_t, dtype=np.float64).reshape(n_out, 3) * scale
        rot = np.zeros((f, n_out, 4))
        rot[..., 3] = 1.0
        tra = np.empty((f, n_out, 3))
        tra[:] = rest
        starts = self.channel_starts()
        by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
        for i, j in enumerate(self.joints):
            rot_cols = []
            for k, c in enumerate(j.channels):
                col = int(starts[i]) + k
                if c.endswith("rotation"):
                    rot_cols.append((c[0], col))
                else:
                    tra[:, where[i], _AXIS[c[0]]] = self.frames[:, col] * scale
            if rot_cols:
                idx, cols = by_order.setdefault("".join(a for a, _ in rot_cols), ([], []))
                idx.append(int(where[i]))
                cols.append([col for _, col in rot_cols])
        for order, (idx, cols) in by_order.items():
            rot[:, idx] = euler_to_quat(self.frames[:, np.array(cols)], order)
        rest_q = np.zeros((n_out, 4))
        rest_q[:, 3] = 1.0
        skeleton = Skeleton(tuple(out_names), np.array(parents), compose(rest_q, rest))
        return Motion(skeleton, rot, tra, self.frame_time)

    @classmethod
    def from_motion(
        cls,
        motion: Motion,
        *,
        rotation_order: str | Mapping[str, str] = DEFAULT_ROTATION_ORDER,
        end_sites: bool = True,
        positions: str = "auto",
        tolerance: float = 1e-9,
    ) -> BvhFile:
        """A BvhFile that plays ``motion``.

        Parameters
        ----------
        motion
            Local rotations and translations; the skeleton's rest translations
            become OFFSETs (BVH has no rest rotations; the motion's local
            rotations are written as they are).
        rotation_order
            One order for every joint (``"ZXY"``, ``"ZYX"`` … any permutation of
            XYZ) or a mapping joint name → order (e.g. a source file's
            :meth:`rotation_orders`); joints missing from it use
            :data:`DEFAULT_ROTATION_ORDER`.
        end_sites
            Write leaf joints named ``<Parent>_end…`` that never rotate and never
            move as End Sites (the tips :meth:`to_motion` makes).
        positions
            ``"auto"``: position channels on roots and on every joint whose
            translation differs from its rest offset at some frame;
            ``"root"``: on roots only (other joints' translations are dropped);
            ``"all"``: on every joint.
        tolerance
            Below this a translation counts as equal to the rest offset and a
            rotation (quaternion vector part) as identity.
        """
        if positions not in ("auto", "root", "all"):
            raise ValueError("positions must be 'auto', 'root' or 'all'")
        skel = motion.skeleton
        n = skel.n_joints
        children: list[list[int]] = [[] for _ in range(n)]
        for j, p in enumerate(skel.parents):
            if p >= 0:
                children[p].append(j)
        rest_t = skel.rest_local[:, 3, :3]
        rot, tra = motion.rotations, motion.translations

        def is_tip(j: int) -> bool:
            p = int(skel.parents[j])
            if not end_sites or p < 0 or children[j]:
                return False
            pattern = re.escape(skel.names[p] + END_SITE_SUFFIX) + r"\d*"
            if not re.fullmatch(pattern, skel.names[j]):
                return False
            still = np.ptp(tra[:, j], axis=0).max() <= tolerance if len(tra) else True
            ident = np.abs(rot[:, j, :3]).max(initial=0.0) <= tolerance
            return bool(still and ident)

        tips = {j for j in range(n) if is_tip(j)}
        dfs: list[int] = []
        stack = [j for j in range(n) if skel.parents[j] < 0][::-1]
        while stack:
            j = stack.pop()
            dfs.append(j)
            stack.extend(c for c in reversed(children[j]) if c not in tips)
        new_index = {j: i for i, j in enumerate(dfs)}

        joints, columns = [], []
        for j in dfs:
            p = int(skel.parents[j])
            name = skel.names[j]
            if isinstance(rotation_order, str):
                order = rotation_order
            else:
                order = rotation_order.get(name) or DEFAULT_ROTATION_ORDER
            order = _check_order(order)
            moves = np.abs(tra[:, j] - rest_t[j]).max(initial=0.0) > tolerance
            with_pos = p < 0 or positions == "all" or (positions == "auto" and moves)
            channels = [f"{a}position" for a in "XYZ"] if with_pos else []
            channels += [f"{a}rotation" for a in order]
            if with_pos:
                columns.append(tra[:, j])
            angles = quat_to_euler(rot[:, j], order)
            columns.append(np.unwrap(angles, period=360.0, axis=0) if len(angles) else angles)
            ends = tuple(
                tuple(tra[0, c]) if len(tra) else tuple(rest_t[c]) for c in children[j] if c in tips
            )
            joints.append(
                BvhJoint(
                    name, -1 if p < 0 else new_index[p], tuple(rest_t[j]), tuple(channels), ends
                )
            )
        frames = np.concatenate(columns, axis=1) if columns else np.zeros((motion.n_frames, 0))
        return cls(tuple(joints), frames, motion.frame_time)


def _tip_names(joints: Sequence[BvhJoint]) -> list[str]:
    """Unique names for every End Site, in file order (see the module notes)."""
    taken = {j.name for j in joints}
    out = []
    for j in joints:
        for k in range(len(j.end_sites)):
            base = f"{j.name}{END_SITE_SUFFIX}{'' if k == 0 else k + 1}"
            out.append(unique_name(base, taken))
    return out


def _check_order(order: str) -> str:
    up = order.upper()
    if sorted(up) != ["X", "Y", "Z"]:
        raise ValueError(f"rotation order {order!r} must be a permutation of XYZ")
    return up


def euler_to_quat(angles: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles in degrees → (..., 4) xyzw quaternions.

    ``angles`` is (..., len(order)); ``order`` lists 1-3 distinct axes, e.g.
    ``"ZXY"`` → ``R = Rz(a0) · Rx(a1) · Ry(a2)`` (scipy's upper-case
    ``from_euler``). Hand-written so BVH reading needs no scipy import and
    runs one vectorised product per axis.
    """
    angles = np.asarray(angles, dtype=np.float64)
    half = np.radians(angles) * 0.5
    s, c = np.sin(half), np.cos(half)
    # the four components as separate contiguous arrays (the same operations as on a
    # (..., 4) array, element by element, at a fraction of the strided cost)
    comp = [np.zeros(angles.shape[:-1]) for _ in range(4)]
    comp[3][...] = 1.0
    for k, axis in enumerate(order.upper()):
        sk, ck = np.ascontiguousarray(s[..., k]), np.ascontiguousarray(c[..., k])
        if k == 0:
            comp[_AXIS[axis]], comp[3] = sk, ck
            continue
        # q ⊗ (s·e_axis + c): only two non-zero terms in the right-hand factor.
        x, y, z, w = comp
        if axis == "X":
            turned = (w, z, -y, -x)
        elif axis == "Y":
            turned = (-z, w, x, -y)
        else:
            turned = (y, -x, w, -z)
        comp = [ck * a + sk * b for a, b in zip(comp, turned, strict=True)]
    return np.stack(comp, -1)


def quat_to_euler(quats: np.ndarray, order: str) -> np.ndarray:
    """(..., 4) xyzw quaternions → (..., 3) intrinsic Euler angles in degrees.

    Inverse of :func:`euler_to_quat` for a 3-axis ``order``; the middle angle is
    in [-90, 90]. At gimbal lock the last angle is set to 0. Hand-written to
    avoid scipy's gimbal-lock warning and its import time.
    """
    i, j, k = (_AXIS[a] for a in _check_order(order))
    sign = 1.0 if (j - i) % 3 == 1 else -1.0  # even permutation of XYZ
    q = np.asarray(quats, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    # Column-vector rotation matrix entries.
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    sb = np.clip(sign * m[..., i, k], -1.0, 1.0)
    b = np.arcsin(sb)
    a = np.arctan2(-sign * m[..., j, k], m[..., k, k])
    c = np.arctan2(-sign * m[..., i, j], m[..., i, i])
    lock = np.abs(sb) > 1.0 - 1e-12
    if np.any(lock):
        a = np.where(lock, np.arctan2(sign * m[..., k, j], m[..., j, j]), a)
        c = np.where(lock, 0.0, c)
    return np.degrees(np.stack([a, b, c], axis=-1))
