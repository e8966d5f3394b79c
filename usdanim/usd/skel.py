"""Authoring UsdSkel skeletons (shared by bvh2usd, templates and fitted characters).

One function per authored thing; inputs are validated before anything is
authored, so a failure leaves the stage untouched.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdanim.names import ATTR_BLEND_DRIVERS, ATTR_BLEND_FRACTIONS, ATTR_ORIGINAL_JOINT_NAMES
from usdanim.skeleton import BlendJoint, Skeleton, joint_paths

__all__ = [
    "define_skel_root",
    "define_skeleton",
    "matrices_to_vt",
    "vt_to_matrices",
    "read_blends",
    "recorded_blends",
    "original_joint_names",
]


def matrices_to_vt(matrices: np.ndarray) -> Vt.Matrix4dArray:
    """(N, 4, 4) float64 row-vector matrices → ``Vt.Matrix4dArray`` (same layout as Gf)."""
    arr = np.ascontiguousarray(matrices, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (4, 4):
        raise ValueError("matrices must have shape (N, 4, 4)")
    return Vt.Matrix4dArray.FromNumpy(arr)


def vt_to_matrices(values) -> np.ndarray:
    """``Vt.Matrix4dArray`` (or a list of Gf.Matrix4d) → (N, 4, 4) float64."""
    return np.array(values, dtype=np.float64).reshape(-1, 4, 4)


def define_skel_root(stage: Usd.Stage, path: str, *, kind: str = "component") -> UsdSkel.Root:
    """Define a SkelRoot at ``path`` (model kind ``component``)."""
    root = UsdSkel.Root.Define(stage, Sdf.Path(path))
    Usd.ModelAPI(root.GetPrim()).SetKind(kind)
    return root


def define_skeleton(
    stage: Usd.Stage,
    path: str,
    skeleton: Skeleton,
    *,
    bind_world: np.ndarray | None = None,
) -> UsdSkel.Skeleton:
    """Define a Skeleton prim for ``skeleton``.

    Parameters
    ----------
    path
        Prim path, normally ``/Character/Skeleton``.
    skeleton
        Joint names (sanitised into joint paths), parents and local rest
        transforms, which become ``restTransforms``.
    bind_world
        (J, 4, 4) world-space bind transforms; default: the rest pose in world
        space (``skeleton.rest_world()``).

    The original joint names are kept in ``usdanim:originalJointNames``; blend
    joints (``skeleton.blends``) are named in ``usdanim:blend:drivers`` and
    ``usdanim:blend:fractions``.
    """
    tokens = joint_paths(skeleton)
    bind = skeleton.rest_world() if bind_world is None else np.asarray(bind_world, np.float64)
    if bind.shape != (skeleton.n_joints, 4, 4):
        raise ValueError("bind_world must have shape (J, 4, 4)")
    if not np.all(np.isfinite(bind)) or not np.all(np.isfinite(skeleton.rest_local)):
        raise ValueError("skeleton transforms must be finite")

    skel = UsdSkel.Skeleton.Define(stage, Sdf.Path(path))
    skel.CreateJointsAttr(Vt.TokenArray(tokens))
    skel.CreateJointNamesAttr(Vt.TokenArray([t.rsplit("/", 1)[-1] for t in tokens]))
    skel.CreateRestTransformsAttr(matrices_to_vt(skeleton.rest_local))
    skel.CreateBindTransformsAttr(matrices_to_vt(bind))
    UsdGeom.Imageable(skel).CreatePurposeAttr(UsdGeom.Tokens.default_)
    original = skel.GetPrim().CreateAttribute(
        ATTR_ORIGINAL_JOINT_NAMES, Sdf.ValueTypeNames.StringArray, custom=True
    )
    original.Set(Vt.StringArray(list(skeleton.names)))
    if skeleton.blends:
        drivers = [""] * skeleton.n_joints
        fractions = np.zeros(skeleton.n_joints, dtype=np.float32)
        for b in skeleton.blends:
            drivers[b.joint], fractions[b.joint] = skeleton.names[b.driver], b.fraction
        prim = skel.GetPrim()
        prim.CreateAttribute(ATTR_BLEND_DRIVERS, Sdf.ValueTypeNames.StringArray, custom=True).Set(
            Vt.StringArray(drivers)
        )
        prim.CreateAttribute(ATTR_BLEND_FRACTIONS, Sdf.ValueTypeNames.FloatArray, custom=True).Set(
            Vt.FloatArray.FromNumpy(fractions)
        )
    return skel


def recorded_blends(
    prim: Usd.Prim, names: Sequence[str], parents: np.ndarray
) -> list[tuple[int, int, float]]:
    """``(joint, driver, fraction)`` of each blend joint recorded on a Skeleton prim
    (:func:`define_skeleton`), in the joint order of ``names`` (original names) /
    ``parents``. An entry that does not describe a leaf beside its driver with a share in
    (0, 1) is left out: that joint plays as an ordinary one."""
    d_attr, f_attr = prim.GetAttribute(ATTR_BLEND_DRIVERS), prim.GetAttribute(ATTR_BLEND_FRACTIONS)
    if not (d_attr and d_attr.HasAuthoredValue() and f_attr and f_attr.HasAuthoredValue()):
        return []
    drivers, fractions = list(d_attr.Get()), np.asarray(f_attr.Get(), dtype=np.float64)
    if len(drivers) != len(names) or len(fractions) != len(names):
        return []
    parents = np.asarray(parents)
    index = {n: j for j, n in enumerate(names)}
    out = []
    for j, (d, f) in enumerate(zip(drivers, fractions, strict=True)):
        c = index.get(str(d)) if d else None
        if c is None or c == j or not 0.0 < f < 1.0 or parents[c] != parents[j]:
            continue
        if np.any(parents == j):  # a blend joint is a leaf
            continue
        out.append((j, c, float(f)))
    return out


def read_blends(
    prim: Usd.Prim, names: Sequence[str], parents: np.ndarray, bind_world: np.ndarray
) -> tuple[BlendJoint, ...]:
    """The blend joints :func:`recorded_blends` finds, with ``bind_world`` (J, 4, 4, the
    Skeleton's bindTransforms in the same order: a blend joint turns from its driver's
    bind pose); () when there are none."""
    from usdanim.motion.blend import blends_from_bind

    found = recorded_blends(prim, names, parents)
    return blends_from_bind(parents, bind_world, [j for j, _, _ in found],
                            [c for _, c, _ in found], [f for _, _, f in found])  # fmt: skip


def original_joint_names(skel_prim: Usd.Prim, tokens: Sequence[str]) -> tuple[str, ...]:
    """Original names when we wrote them (``usdanim:originalJointNames``), else the last
    element of each joint token."""
    attr = skel_prim.GetAttribute(ATTR_ORIGINAL_JOINT_NAMES)
    if attr and attr.HasAuthoredValue():
        names = list(attr.Get() or [])
        if len(names) == len(tokens) and all(names):
            return tuple(str(n) for n in names)
    return tuple(t.rsplit("/", 1)[-1] for t in tokens)
