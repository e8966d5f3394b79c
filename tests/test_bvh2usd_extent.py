"""The SkelRoot's per-frame extent computed in bulk, checked against OpenUSD bit for bit.

``usdanim.usd.geometry.skel_space_transforms`` repeats UsdSkel's float/double arithmetic
over every time at once; here its result is compared, byte for byte (so the sign of a
zero counts), with ``UsdSkel.SkeletonQuery.ComputeJointSkelTransforms`` at every time of
stages authored with ``Vt`` arrays straight from the test's own values: random, non-unit
quaternions, non-unit half scales, exact and negative zeros, a branching hierarchy. The
extents ``author_skel_root_extent`` writes from it are compared with
``UsdGeom.Boundable.ComputeExtentFromPlugins`` at every time, through a static transform
between SkelRoot and Skeleton, and with the per-time query path.
"""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

from usdanim.app.convert import ConvertOptions, motion_to_stage
from usdanim.bvh import read_bvh
from usdanim.usd import geometry
from usdanim.usd.geometry import JointValues, author_skel_root_extent, skel_space_transforms

# a branching hierarchy, parents before children: two roots, a fork, chains of three
PARENTS = np.array([-1, 0, 1, 1, 2, 3, 4, 5, 6, -1, 9, 0])
N_TIMES = 40


def _values(seed: int) -> JointValues:
    """Random values with the awkward cases: zero and negative-zero components, identity
    rotations, non-unit quaternions (UsdSkel does not normalise), half scales != 1."""
    rng = np.random.default_rng(seed)
    n = len(PARENTS)
    q = rng.normal(size=(N_TIMES, n, 4)).astype(np.float32) * np.float32(0.7)
    q[:, 3] = (0.0, 0.0, 0.0, 1.0)  # an identity joint
    q[::3, 5, :3] = -0.0
    q[1::4, 7, 1] = 0.0
    t = rng.normal(size=(N_TIMES, n, 3)).astype(np.float32)
    t[:, 2] = (0.0, -0.0, 0.0)
    t[::2, 8, 0] = -0.0
    s = rng.uniform(0.5, 2.0, size=(n, 3)).astype(np.float16)
    s[4] = 1.0
    return JointValues(translations=t, rotations=q, scales=s)


def _axis_values(seed: int) -> JointValues:
    """Components drawn from {-1, -0, 0, 1} (quarter and half turns, unnormalised): matrices
    full of exact zeros of both signs, where the order and the zero terms of each sum
    decide the sign of a zero."""
    rng = np.random.default_rng(seed)
    n = len(PARENTS)
    choices = np.array([-1.0, -0.0, 0.0, 1.0], dtype=np.float32)
    q = rng.choice(choices, size=(N_TIMES, n, 4))
    q[np.all(q == 0, axis=-1), 3] = 1.0  # no zero quaternion
    t = rng.choice(np.array([-2.0, -0.0, 0.0, 1.0], dtype=np.float32), size=(N_TIMES, n, 3))
    s = rng.choice(np.array([0.5, 1.0, 2.0], dtype=np.float16), size=(n, 3))
    return JointValues(translations=t, rotations=q, scales=s)


def _stage(values: JointValues, xform: Gf.Matrix4d | None = None) -> Usd.Stage:
    """SkelRoot [> Xform] > Skeleton bound to a SkelAnimation holding ``values`` at 0..T-1."""
    stage = Usd.Stage.CreateInMemory()
    root = UsdSkel.Root.Define(stage, "/Root")
    parent = "/Root"
    if xform is not None:
        UsdGeom.Xform.Define(stage, "/Root/Move").AddTransformOp().Set(xform)
        parent = "/Root/Move"
    names, paths = [], []
    for j, p in enumerate(PARENTS):
        names.append(f"j{j}")
        paths.append(names[-1] if p < 0 else f"{paths[p]}/{names[-1]}")
    skel = UsdSkel.Skeleton.Define(stage, f"{parent}/Skel")
    skel.CreateJointsAttr(Vt.TokenArray(paths))
    rest = Vt.Matrix4dArray([Gf.Matrix4d(1.0)] * len(PARENTS))
    skel.CreateRestTransformsAttr(rest)
    skel.CreateBindTransformsAttr(rest)
    anim = UsdSkel.Animation.Define(stage, f"{parent}/Skel/Anim")
    anim.CreateJointsAttr(Vt.TokenArray(paths))
    anim.CreateScalesAttr(Vt.Vec3hArray.FromNumpy(values.scales))
    for f in range(N_TIMES):
        anim.CreateRotationsAttr().Set(Vt.QuatfArray.FromNumpy(values.rotations[f]), f)
        anim.CreateTranslationsAttr().Set(Vt.Vec3fArray.FromNumpy(values.translations[f]), f)
    binding = UsdSkel.BindingAPI.Apply(skel.GetPrim())
    binding.CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    assert root
    return stage


def _query(stage: Usd.Stage) -> UsdSkel.SkeletonQuery:
    skel = next(p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    return UsdSkel.Cache().GetSkelQuery(UsdSkel.Skeleton(skel))


@pytest.mark.parametrize(
    ("make", "seed"),
    [(_values, 0), (_values, 1), (_values, 2), (_axis_values, 5), (_axis_values, 6)],
)
def test_skel_space_transforms_are_usdskels_bit_for_bit(make, seed):
    values = make(seed)
    stage = _stage(values)  # kept: a query does not keep its stage alive
    query = _query(stage)
    assert list(query.GetTopology().GetParentIndices()) == list(PARENTS)
    rotate_scale, translate = skel_space_transforms(PARENTS, values)
    for f in range(N_TIMES):
        theirs = np.asarray(query.ComputeJointSkelTransforms(Usd.TimeCode(f)), np.float64)
        mine = np.zeros_like(theirs)
        mine[:, :3, :3], mine[:, 3, :3], mine[:, 3, 3] = rotate_scale[f], translate[f], 1.0
        assert mine.tobytes() == theirs.tobytes(), f"time {f}: {np.abs(mine - theirs).max()}"


def _plugin_extents(root: UsdGeom.Boundable) -> np.ndarray:
    return np.array(
        [
            np.asarray(UsdGeom.Boundable.ComputeExtentFromPlugins(root, Usd.TimeCode(f)))
            for f in range(N_TIMES)
        ],
        dtype=np.float32,
    )


@pytest.mark.parametrize("per_pass", [1024, 7], ids=["one-pass", "passes-of-7"])
@pytest.mark.parametrize("moved", [False, True], ids=["identity", "static-xform"])
def test_bulk_extents_are_the_plugins_at_every_time(moved, per_pass, monkeypatch):
    monkeypatch.setattr(geometry, "_TIMES_PER_PASS", per_pass)
    values = _values(3)
    xform = None
    if moved:  # rotation, non-uniform scale and a translation between SkelRoot and Skeleton
        xform = Gf.Matrix4d().SetScale(Gf.Vec3d(1.5, 0.5, 2.0)) * Gf.Matrix4d(
            Gf.Rotation(Gf.Vec3d(1, 2, 3), 37.0), Gf.Vec3d(0.25, -3.0, 1.0)
        )
    stage = _stage(values, xform)
    root = UsdSkel.Root(stage.GetPrimAtPath("/Root"))
    times = [float(f) for f in range(N_TIMES)]
    bulk = geometry._skel_root_extents(root, times, values)
    per_time = geometry._skel_root_extents(root, times, None)
    assert bulk is not None and per_time is not None
    assert bulk.tobytes() == per_time.tobytes()
    boxes = author_skel_root_extent(root, times, joint_values=values)
    want = _plugin_extents(UsdGeom.Boundable(root))
    assert boxes.astype(np.float32).tobytes() == want.tobytes()
    attr = root.GetExtentAttr()
    for f in range(N_TIMES):
        assert np.asarray(attr.Get(f), np.float32).tobytes() == want[f].tobytes()


def test_values_that_are_not_the_animations_fall_back_to_usdskel():
    values = _values(4)
    stage = _stage(values)
    root = UsdSkel.Root(stage.GetPrimAtPath("/Root"))
    times = [float(f) for f in range(N_TIMES)]
    wrong = values.translations.copy()
    wrong[N_TIMES // 2, 6, 1] += np.float32(1e-3)  # a checked time: the bulk result is refused
    query = _query(stage)
    args = (query, times, [0, N_TIMES // 2, N_TIMES - 1])
    pad, to_root = 0.0, Gf.Matrix4d(1.0)
    assert geometry._bulk_joint_boxes(*args, values, pad, to_root) is not None
    bad = JointValues(wrong, values.rotations, values.scales)
    assert geometry._bulk_joint_boxes(*args, bad, pad, to_root) is None
    other_order = JointValues(values.translations[:, ::-1], values.rotations, values.scales)
    assert geometry._bulk_joint_boxes(*args, other_order, pad, to_root) is None
    boxes = author_skel_root_extent(root, times, joint_values=bad)
    assert boxes.astype(np.float32).tobytes() == _plugin_extents(UsdGeom.Boundable(root)).tobytes()


def test_bvh2usd_stage_uses_the_bulk_path_and_matches_per_time_query(shared_data, monkeypatch):
    """On a real capture: build_motion_stage's extents come from the bulk path, from the
    values the SkelAnimation holds, and are the per-time query's, byte for byte."""
    calls = []
    real = geometry._bulk_joint_boxes

    def spy(query, times, checked, values, padding, to_root):
        calls.append((values, real(query, times, checked, values, padding, to_root)))
        return calls[-1][1]

    monkeypatch.setattr(geometry, "_bulk_joint_boxes", spy)
    motion = read_bvh(shared_data / "bvh" / "ad_rokoko_jesse_dance.bvh").to_motion()
    stage = motion_to_stage(motion, ConvertOptions(units="cm"))
    assert len(calls) == 1 and calls[0][1] is not None
    values = calls[0][0]
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Character/Skeleton/Motion"))
    times = [float(t) for t in anim.GetTranslationsAttr().GetTimeSamples()]
    held_t = np.array([np.asarray(anim.GetTranslationsAttr().Get(t)) for t in times])
    held_r = np.array([np.asarray(anim.GetRotationsAttr().Get(t)) for t in times])
    assert held_t.astype(np.float32).tobytes() == values.translations.tobytes()
    assert held_r.astype(np.float32).tobytes() == values.rotations.tobytes()
    assert np.asarray(anim.GetScalesAttr().Get()).tobytes() == values.scales.tobytes()
    root = UsdSkel.Root(stage.GetPrimAtPath("/Character"))
    attr = root.GetExtentAttr()
    assert [float(t) for t in attr.GetTimeSamples()] == times
    per_time = geometry._skel_root_extents(root, times, None)
    assert per_time is not None
    authored = np.array([np.asarray(attr.Get(t)) for t in times], dtype=np.float32)
    assert authored.tobytes() == per_time.tobytes()
