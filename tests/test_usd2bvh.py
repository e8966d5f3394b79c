"""usd2bvh and the SkelAnimation reader, checked against OpenUSD and the in-test FK.

- bvh → usd → bvh keeps every joint's world position (within 1e-5 of height),
  for every real file and the synthetic ones, read back by tests/bvh_reference.py.
- Anyone's SkelAnimation (RiggedFigure.usdz; a hand-made stage whose animation
  lists joints in another order and leaves some out, under a transformed,
  scaled Xform on a Z-up centimetre stage) exports to a BVH whose FK equals the
  joint world positions OpenUSD computes, in metres and Y up.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from bvh_reference import parse, synthetic_bvh, world_positions
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt
from scipy.spatial.transform import Rotation
from test_bvh2usd import CMU_UNIT, SHARED, Z_TO_Y
from usdskel_eval import skeleton_query
from usdskel_eval import world_positions as usd_world_positions

from usdanim.app.convert import ConvertOptions, bvh_to_usd, usd_to_bvh
from usdanim.usd.anim import read_skel_animation, read_skel_animation_source


def _by_name(ref, names):
    return np.array([ref.index(n) for n in names])


def _assert_close(ours, want):
    height = np.ptp(want.reshape(-1, 3), axis=0).max()
    error = np.abs(ours - want).max()
    assert error <= 1e-5 * height, f"max error {error:.3g} for a figure of {height:.3g}"


def _round_trip(src, tmp_path, options, mpu, z_up, *, suffix=".usdc"):
    usd = tmp_path / f"mid{suffix}"
    back = tmp_path / "back.bvh"
    bvh_to_usd(src, usd, options)
    usd_to_bvh(usd, back)  # centimetres
    before, after = parse(src), parse(back)
    assert len(after.frames) == len(before.frames)
    assert after.frame_time == pytest.approx(before.frame_time, rel=1e-4)
    names = [j.name for j in before.joints]
    assert sorted(j.name for j in after.joints) == sorted(names)
    want = world_positions(before) * mpu
    if z_up:
        want = want @ Z_TO_Y.T
    ours = world_positions(after)[:, _by_name(after, names)] * 0.01
    _assert_close(ours, want)

    # each joint's Euler order comes back as the source had it (recorded by bvh2usd)
    def rotations(bvh):
        return {j.name: "".join(c[0] for c in j.channels if c.endswith("rotation"))
                for j in bvh.joints if j.channels}  # fmt: skip

    assert rotations(after) == rotations(before)


@pytest.mark.parametrize(("name", "options", "mpu", "z_up"), SHARED, ids=[s[0] for s in SHARED])
def test_round_trip_shared(shared_data, tmp_path, name, options, mpu, z_up):
    _round_trip(shared_data / "bvh" / name, tmp_path, options, mpu, z_up)


@pytest.mark.parametrize(
    "kwargs",
    [dict(seed=1), dict(six_channel_joints=True, roots=2, seed=2, prefix="mixamorig:")],
    ids=["orders", "six_channels_two_roots"],
)
@pytest.mark.parametrize("suffix", [".usda", ".usdz"])
def test_round_trip_synthetic(tmp_path, kwargs, suffix):
    src = tmp_path / "s.bvh"
    src.write_text(synthetic_bvh(frames=30, **kwargs))
    _round_trip(
        src, tmp_path, ConvertOptions(scale=CMU_UNIT, up="z"), CMU_UNIT, True, suffix=suffix
    )


def _usd_positions_metres_y_up(stage, times, skeleton=None):
    query = skeleton_query(stage, skeleton)
    pos = usd_world_positions(query, times) * UsdGeom.GetStageMetersPerUnit(stage)
    if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z:
        pos = pos @ Z_TO_Y.T
    leaves = [str(t).rsplit("/", 1)[-1] for t in query.GetJointOrder()]
    return pos, leaves


def test_rigged_figure_exports_what_openusd_computes(shared_data, tmp_path):
    src = shared_data / "templates" / "RiggedFigure.usdz"
    out = tmp_path / "figure.bvh"
    usd_to_bvh(src, out)
    stage = Usd.Stage.Open(str(src))
    want, leaves = _usd_positions_metres_y_up(stage, range(31))  # samples at 0 and 30
    bvh = parse(out)
    assert len(bvh.frames) == 31 and bvh.frame_time == pytest.approx(1 / 24)
    ours = world_positions(bvh)[:, _by_name(bvh, leaves)] * 0.01
    _assert_close(ours, want)


def _foreign_stage(path):
    """Z-up, cm stage; SkelAnimation joints in another order, one joint left out.

    The Skeleton sits under a moving, rotated, uniformly scaled Xform and has
    non-identity rest rotations.
    """
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetTimeCodesPerSecond(24)
    rig = UsdGeom.Xform.Define(stage, "/Rig")
    move = rig.AddTranslateOp()  # the rig itself moves: baked per frame
    move.Set(Gf.Vec3d(10, -5, 3), 0)
    move.Set(Gf.Vec3d(30, 0, -7), 10)
    rig.AddRotateXYZOp().Set(Gf.Vec3f(20, 35, -10))
    rig.AddScaleOp().Set(Gf.Vec3f(1.5, 1.5, 1.5))
    UsdSkel.Root.Define(stage, "/Rig/Root")
    skel = UsdSkel.Skeleton.Define(stage, "/Rig/Root/Skel")
    joints = ["A", "A/B", "A/B/C", "A/D", "A/D/E"]
    skel.CreateJointsAttr(joints)
    rest_rot = Rotation.from_euler(
        "XYZ", [[0, 0, 0], [30, 0, 0], [0, -45, 10], [0, 0, 90], [5, 5, 5]], degrees=True
    )
    rest_t = np.array([[0, 0, 0], [0, 10, 0], [0, 8, 1], [3, 0, 0], [0, 4, 0]], float)
    rest = []
    for q, t in zip(rest_rot, rest_t, strict=True):
        m = np.eye(4)
        m[:3, :3] = q.as_matrix().T
        m[3, :3] = t
        rest.append(Gf.Matrix4d(m.tolist()))
    skel.CreateRestTransformsAttr(rest)
    skel.CreateBindTransformsAttr(rest)  # not a world pose, but unused by the reader here
    anim = UsdSkel.Animation.Define(stage, "/Rig/Root/Skel/Anim")
    anim_joints = ["A/D/E", "A", "A/B/C", "A/D"]  # A/B left out: it keeps its rest transform
    anim.CreateJointsAttr(anim_joints)
    rng = np.random.default_rng(5)
    tr, ro, sc = anim.CreateTranslationsAttr(), anim.CreateRotationsAttr(), anim.CreateScalesAttr()
    for t in range(0, 11):
        quats = Rotation.random(4, random_state=100 + t).as_quat().astype(np.float32)
        trans = (rest_t[[4, 0, 2, 3]] + rng.normal(size=(4, 3))).astype(np.float32)
        ro.Set(Vt.QuatfArray.FromNumpy(quats), t)
        tr.Set(Vt.Vec3fArray.FromNumpy(trans), t)
        sc.Set(Vt.Vec3hArray.FromNumpy(np.ones((4, 3), np.float16)), t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    stage.SetDefaultPrim(rig.GetPrim())
    stage.Save()
    return stage


def test_foreign_animation_with_other_joint_order(tmp_path):
    stage = _foreign_stage(tmp_path / "foreign.usda")
    out = tmp_path / "foreign.bvh"
    usd_to_bvh(tmp_path / "foreign.usda", out, units="m")
    want, leaves = _usd_positions_metres_y_up(stage, range(11))
    bvh = parse(out)
    assert len(bvh.frames) == 11 and bvh.frame_time == pytest.approx(1 / 24)
    _assert_close(world_positions(bvh)[:, _by_name(bvh, leaves)], want)


def test_reader_accepts_stage_root_skeleton_or_animation(tmp_path):
    stage = _foreign_stage(tmp_path / "foreign.usda")
    sources = [
        stage,
        stage.GetPrimAtPath("/Rig"),
        stage.GetPrimAtPath("/Rig/Root/Skel"),
        stage.GetPrimAtPath("/Rig/Root/Skel/Anim"),
    ]
    motions = [read_skel_animation(s) for s in sources]
    for m in motions[1:]:
        assert np.array_equal(m.rotations, motions[0].rotations)
        assert np.array_equal(m.translations, motions[0].translations)
    info = read_skel_animation_source(stage)
    assert info.skeleton_path == "/Rig/Root/Skel" and info.animation_path == "/Rig/Root/Skel/Anim"
    assert list(info.times) == list(range(11)) and info.time_codes_per_second == 24
    local = read_skel_animation(stage, world=False)
    # Un-baked: the driven joints' components are exactly the authored ones (remapped).
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Rig/Root/Skel/Anim"))
    authored = np.array(anim.GetRotationsAttr().Get(4), dtype=np.float64)
    assert np.allclose(
        local.rotations[4, [4, 0, 2, 3]],
        authored / np.linalg.norm(authored, axis=1)[:, None],
        atol=1e-7,
    )


def test_reader_warns_about_dropped_scales(tmp_path, caplog):
    stage = _foreign_stage(tmp_path / "foreign.usda")
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Rig/Root/Skel/Anim"))
    anim.GetScalesAttr().Set(Vt.Vec3hArray.FromNumpy(np.full((4, 3), 2, np.float16)), 3)
    with caplog.at_level(logging.WARNING, logger="usdanim"):
        read_skel_animation(stage)
    assert "non-unit joint scales" in caplog.text
