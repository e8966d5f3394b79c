"""Shared helpers for the template tests: OpenUSD as the reference evaluator.

Everything here calls pxr directly (not usdanim's readers), so that the tests
compare usdanim against OpenUSD's own evaluation; :func:`dense_weights` is plain numpy.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, UsdValidation, Vt


def validation_errors(stage: Usd.Stage) -> list[str]:
    """Errors from every validator in UsdValidation's registry (H2's module if present)."""
    try:
        from usdanim.usd.validate import validate_stage
    except ImportError:  # pragma: no cover - before usdanim.usd.validate exists
        validate_stage = None
    if validate_stage is not None:
        return [f.format() for f in validate_stage(stage) if f.severity == "error"]
    registry = UsdValidation.ValidationRegistry()
    context = UsdValidation.ValidationContext(registry.GetOrLoadAllValidators())
    return [
        f"{e.GetIdentifier()}: {e.GetMessage()}"
        for e in context.Validate(stage)
        if not e.HasNoError() and e.GetType() == UsdValidation.ValidationErrorType.Error
    ]


def flattened(path) -> Usd.Stage:
    """An editable in-memory copy of the composed stage at ``path``."""
    src = Usd.Stage.Open(str(path))
    return Usd.Stage.Open(src.Flatten())


def the_skeleton(stage: Usd.Stage) -> UsdSkel.Skeleton:
    skels = [p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    assert len(skels) == 1
    return UsdSkel.Skeleton(skels[0])


def author_pose(stage: Usd.Stage, local: dict[str, np.ndarray] | np.ndarray, time: float = 1.0):
    """Bind a new SkelAnimation holding one pose to the stage's Skeleton, sampled at ``time``.

    ``local`` is (J, 4, 4) row-vector local joint transforms in the Skeleton's joint
    order, or a dict from joint *name* (last path element) to a (4, 4) matrix.
    """
    skel = the_skeleton(stage)
    joints = list(skel.GetJointsAttr().Get())
    if isinstance(local, dict):
        local = np.stack([local[j.rsplit("/", 1)[-1]] for j in joints])
    path = skel.GetPath().GetParentPath().AppendChild("TestPose")
    anim = UsdSkel.Animation.Define(stage, path)
    anim.CreateJointsAttr(Vt.TokenArray(joints))
    trans, rots, scales = [], [], []
    for m in local:
        xf = Gf.Transform(Gf.Matrix4d(m.tolist()))
        trans.append(Gf.Vec3f(xf.GetTranslation()))
        rots.append(Gf.Quatf(xf.GetRotation().GetQuat()))
        scales.append(Gf.Vec3h(xf.GetScale()))
    anim.CreateTranslationsAttr().Set(Vt.Vec3fArray(trans), time)
    anim.CreateRotationsAttr().Set(Vt.QuatfArray(rots), time)
    anim.CreateScalesAttr().Set(Vt.Vec3hArray(scales), time)
    binding = UsdSkel.BindingAPI.Apply(skel.GetPrim())
    binding.CreateAnimationSourceRel().SetTargets([path])
    return anim


def baked_points(stage: Usd.Stage, time: float = 1.0) -> np.ndarray:
    """Run UsdSkel.BakeSkinning on the stage and return every skinned mesh's world points
    at ``time``, concatenated in traversal order."""
    stage.SetStartTimeCode(time)
    stage.SetEndTimeCode(time)
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh) and p.HasAPI(UsdSkel.BindingAPI)]
    assert UsdSkel.BakeSkinning(stage.Traverse(), Gf.Interval(time, time))
    cache = UsdGeom.XformCache(time)
    out = []
    for prim in meshes:
        pts = np.array(UsdGeom.Mesh(prim).GetPointsAttr().Get(time), dtype=np.float64)
        world = np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
        out.append(pts @ world[:3, :3] + world[3, :3])
    return np.concatenate(out)


def random_pose(skeleton, seed: int, max_angle: float = 0.6) -> np.ndarray:
    """(J, 4, 4) rest-local transforms with a seeded random rotation applied to each joint."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    rot = Rotation.from_rotvec(rng.uniform(-max_angle, max_angle, (skeleton.n_joints, 3)))
    local = np.array(skeleton.rest_local)
    local[:, :3, :3] = rot.as_matrix().transpose(0, 2, 1) @ local[:, :3, :3]
    return local


__all__ = [
    "validation_errors",
    "flattened",
    "the_skeleton",
    "author_pose",
    "baked_points",
    "random_pose",
    "Sdf",
]


def dense_weights(indices: np.ndarray, weights: np.ndarray, n_joints: int) -> np.ndarray:
    """(V, J) weights from (V, K) joint indices and weights: the same skinning whatever
    the slot order (nearly tied influences may swap slots between two solves)."""
    out = np.zeros((len(indices), n_joints))
    np.add.at(out, (np.repeat(np.arange(len(indices)), indices.shape[1]), indices.ravel()),
              weights.ravel())  # fmt: skip
    return out
