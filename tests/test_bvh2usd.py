"""bvh2usd checked against OpenUSD's own evaluation and an independent FK.

For every real BVH file and synthetic files (all six rotation orders, 6-channel
non-root joints, several roots, names that are not prim names) the joint world
positions OpenUSD computes from our file (UsdSkel.Cache + SkeletonQuery.
ComputeJointWorldTransforms with an XformCache per time) must equal the
forward kinematics in tests/bvh_reference.py (scipy Rotation, no usdanim
code), within 1e-5 of the figure's height, units and up axis included.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from bvh_reference import ORDERS, RefBvh, parse, synthetic_bvh, world_positions
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt
from scipy.spatial.transform import Rotation, Slerp
from usdskel_eval import frame_strides, joint_names, skeleton_query
from usdskel_eval import world_positions as usd_world_positions

from usdanim.app.convert import ConvertOptions, bvh_to_usd, snap_fps

CMU_UNIT = 0.0254 / 0.45  # metres per CMU ASF unit (inches / 0.45)
Z_TO_Y = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # (x, y, z) -> (x, z, -y)

# file, options, metres per file unit (test constant), file is Z-up
SHARED = [
    ("cmu_12_01_walk.bvh", ConvertOptions(units="cmu"), CMU_UNIT, False),
    ("ad_fair1_dab.bvh", ConvertOptions(scale=0.01, up="z"), 0.01, True),
    ("ad_rokoko_jesse_dance.bvh", ConvertOptions(units="cm"), 0.01, False),
    ("bvhpython_test_mocapbank.bvh", ConvertOptions(units="in"), 0.0254, False),
    ("bandai1_bow_masculinity_001.bvh", ConvertOptions(units="cm"), 0.01, False),
]


def match_joints(ref: RefBvh, names: list[str], parents: list[int]) -> np.ndarray:
    """For each reference joint, the index of the USD joint that plays it."""
    bvh_names = {j.name for j in ref.joints if not j.end_site}
    out = np.full(len(ref.joints), -1)
    used: set[int] = set()
    for i, joint in enumerate(ref.joints):
        if not joint.end_site:
            out[i] = names.index(joint.name)
            continue
        parent = out[joint.parent]
        tips = [k for k, p in enumerate(parents) if p == parent and names[k] not in bvh_names]
        out[i] = next(k for k in tips if k not in used)
        used.add(int(out[i]))
    return out


def matched(stage: Usd.Stage, query: UsdSkel.SkeletonQuery, ref: RefBvh) -> np.ndarray:
    parents = list(query.GetTopology().GetParentIndices())
    return match_joints(ref, joint_names(stage, query), parents)


def expected_positions(ref: RefBvh, frames, metres_per_unit: float, z_up: bool) -> np.ndarray:
    pos = world_positions(ref, frames) * metres_per_unit
    return pos @ Z_TO_Y.T if z_up else pos


def check_against_reference(path, ref, metres_per_unit, z_up, frames=None, times=None):
    stage = Usd.Stage.Open(str(path))
    query = skeleton_query(stage)
    index = matched(stage, query, ref)
    frames = frame_strides(len(ref.frames)) if frames is None else np.asarray(frames)
    times = frames if times is None else times
    ours = usd_world_positions(query, times)[:, index]
    want = expected_positions(ref, frames, metres_per_unit, z_up)
    height = np.ptp(want.reshape(-1, 3), axis=0).max()
    error = np.abs(ours - want).max()
    assert error <= 1e-5 * height, f"max error {error:.3g} m for a {height:.3g} m figure"
    return stage, query


def test_vt_quatf_from_numpy_takes_xyzw_rows():
    """Vt.QuatfArray.FromNumpy reads (x, y, z, w) rows although Gf.Quatf(w, x, y, z)."""
    q = Rotation.from_euler("ZXY", [30, -50, 70], degrees=True)
    arr = Vt.QuatfArray.FromNumpy(q.as_quat()[None].astype(np.float32))
    gf = arr[0]
    assert np.allclose(gf.GetReal(), q.as_quat()[3], atol=1e-7)
    assert np.allclose(gf.GetImaginary(), q.as_quat()[:3], atol=1e-7)
    v = np.array([0.3, -1.2, 2.0])
    rotated = Gf.Rotation(Gf.Quatd(gf)).TransformDir(Gf.Vec3d(*v))
    assert np.allclose(rotated, q.apply(v), atol=1e-6)


@pytest.mark.parametrize(("name", "options", "mpu", "z_up"), SHARED, ids=[s[0] for s in SHARED])
def test_shared_bvh_world_positions_match_reference(
    shared_data, tmp_path, name, options, mpu, z_up
):
    src = shared_data / "bvh" / name
    dst = tmp_path / "out.usdc"
    bvh_to_usd(src, dst, options)
    ref = parse(src)
    stage, _ = check_against_reference(dst, ref, mpu, z_up)
    assert stage.GetTimeCodesPerSecond() == pytest.approx(snap_fps(1 / ref.frame_time))
    assert stage.GetStartTimeCode() == 0 and stage.GetEndTimeCode() == len(ref.frames) - 1


SYNTHETIC = {
    "six_orders": dict(seed=1),
    "six_channel_two_roots": dict(six_channel_joints=True, roots=2, seed=2),
    "three_roots_prefixed_names": dict(roots=3, prefix="mixamorig:", seed=3),
    "no_end_sites": dict(end_sites=False, seed=4),
}


@pytest.mark.parametrize("case", list(SYNTHETIC))
@pytest.mark.parametrize(
    ("options", "mpu", "z_up"),
    [
        (ConvertOptions(units="cm"), 0.01, False),
        (ConvertOptions(scale=0.37, up="z"), 0.37, True),
    ],
    ids=["cm", "scale_zup"],
)
def test_synthetic_world_positions_match_reference(tmp_path, case, options, mpu, z_up):
    text = synthetic_bvh(frames=30, **SYNTHETIC[case])
    src = tmp_path / "synthetic.bvh"
    src.write_text(text)
    dst = tmp_path / "out.usda"
    bvh_to_usd(src, dst, options)
    ref = parse(text)
    check_against_reference(dst, ref, mpu, z_up)
    for order in ORDERS:
        assert order in text  # every rotation order is exercised


def test_stage_layout_metadata_and_binding(shared_data, tmp_path):
    src = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    dst = tmp_path / "walk.usda"
    bvh_to_usd(src, dst, ConvertOptions(units="cmu"))
    stage = Usd.Stage.Open(str(dst))
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/Character")
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == 120 and stage.GetFramesPerSecond() == 120
    root = stage.GetPrimAtPath("/Character")
    assert root.IsA(UsdSkel.Root)
    skel_prim = stage.GetPrimAtPath("/Character/Skeleton")
    anim_prim = stage.GetPrimAtPath("/Character/Skeleton/Motion")
    assert skel_prim.IsA(UsdSkel.Skeleton) and anim_prim.IsA(UsdSkel.Animation)
    assert "SkelBindingAPI" in skel_prim.GetAppliedSchemas()
    binding = UsdSkel.BindingAPI(skel_prim)
    assert binding.GetAnimationSourceRel().GetTargets() == [anim_prim.GetPath()]

    skel = UsdSkel.Skeleton(skel_prim)
    tokens = list(skel.GetJointsAttr().Get())
    assert UsdSkel.Topology(tokens).Validate()[0]
    assert all(Sdf.Path.IsValidPathString(t) and Sdf.Path(t).IsPrimPath() for t in tokens)

    anim = UsdSkel.Animation(anim_prim)
    samples = [
        list(a.GetTimeSamples())
        for a in (anim.GetTranslationsAttr(), anim.GetRotationsAttr(), anim.GetScalesAttr())
    ]
    assert samples[0] == samples[1] == list(range(524))
    # unit scales once, as the default value (no per-frame samples)
    assert samples[2] == [] and np.all(np.array(anim.GetScalesAttr().Get()) == 1)
    assert len(anim.GetScalesAttr().Get()) == len(anim.GetJointsAttr().Get())
    assert anim.GetRotationsAttr().GetTypeName() == Sdf.ValueTypeNames.QuatfArray

    # bindTransforms are the rest pose in world space, as OpenUSD composes restTransforms.
    query = skeleton_query(stage)
    rest_world = np.array(query.ComputeJointWorldTransforms(UsdGeom.XformCache(), atRest=True))
    bind = np.array(skel.GetBindTransformsAttr().Get())
    assert np.allclose(rest_world, bind, atol=1e-9)
    # ... and the rest pose is the BVH's all-channels-zero pose: offsets summed down the tree.
    ref = parse(src)
    index = matched(stage, query, ref)
    offsets = np.zeros((len(ref.joints), 3))
    for i, joint in enumerate(ref.joints):
        offsets[i] = joint.offset + (offsets[joint.parent] if joint.parent >= 0 else 0)
    assert np.allclose(rest_world.reshape(-1, 4, 4)[index, 3, :3], offsets * CMU_UNIT, atol=1e-9)

    # The SkelRoot's extent covers every joint at every frame.
    positions = usd_world_positions(query, range(0, 524, 7))
    lo, hi = np.array(root.GetAttribute("extent").Get())
    assert np.all(positions >= lo - 1e-6) and np.all(positions <= hi + 1e-6)
    assert np.allclose(positions.reshape(-1, 3).min(0), lo, atol=0.05)


def test_frame_range_keeps_source_time_codes(tmp_path):
    text = synthetic_bvh(frames=40, seed=5)
    src = tmp_path / "a.bvh"
    src.write_text(text)
    dst = tmp_path / "a.usdc"
    bvh_to_usd(src, dst, ConvertOptions(units="cm", start=7, end=29))
    stage, _ = check_against_reference(dst, parse(text), 0.01, False, frames=range(7, 30))
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (7, 29)
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Character/Skeleton/Motion"))
    assert list(anim.GetRotationsAttr().GetTimeSamples()) == list(range(7, 30))


def test_resample_half_rate_hits_every_other_frame(tmp_path):
    text = synthetic_bvh(frames=41, frame_time=1 / 30, seed=6)
    src = tmp_path / "a.bvh"
    src.write_text(text)
    dst = tmp_path / "a.usdc"
    bvh_to_usd(src, dst, ConvertOptions(units="cm", fps=15))
    stage, _ = check_against_reference(
        dst, parse(text), 0.01, False, frames=range(0, 41, 2), times=range(21)
    )
    assert stage.GetTimeCodesPerSecond() == 15 and stage.GetEndTimeCode() == 20


def test_resample_double_rate_slerps_between_frames(tmp_path):
    """At 60 fps from 30, odd codes lie halfway: compare with an in-test slerp + FK."""
    text = synthetic_bvh(frames=21, frame_time=1 / 30, seed=7, six_channel_joints=True)
    src = tmp_path / "a.bvh"
    src.write_text(text)
    dst = tmp_path / "a.usdc"
    bvh_to_usd(src, dst, ConvertOptions(units="m", fps=60))
    ref = parse(text)
    stage = Usd.Stage.Open(str(dst))
    assert stage.GetTimeCodesPerSecond() == 60 and stage.GetEndTimeCode() == 40
    query = skeleton_query(stage)
    index = matched(stage, query, ref)
    ours = usd_world_positions(query, range(41))[:, index]

    src_t, dst_t = np.arange(21) / 30, np.arange(41) / 60
    want = np.zeros((41, len(ref.joints), 3))
    world_rot = []
    for j, joint in enumerate(ref.joints):
        trans = np.tile(joint.offset, (21, 1))
        axes, cols = "", []
        for k, ch in enumerate(joint.channels):
            col = ref.frames[:, joint.first_channel + k]
            if ch.endswith("position"):
                trans[:, "XYZ".index(ch[0])] = col
            else:
                axes, cols = axes + ch[0], cols + [col]
        rots = Rotation.from_euler(axes, np.stack(cols, 1), degrees=True) if axes else None
        local = Slerp(src_t, rots)(dst_t) if rots else Rotation.identity(41)
        t = np.stack([np.interp(dst_t, src_t, trans[:, a]) for a in range(3)], 1)
        if joint.parent < 0:
            want[:, j], world = t, local
        else:
            want[:, j] = want[:, joint.parent] + world_rot[joint.parent].apply(t)
            world = world_rot[joint.parent] * local
        world_rot.append(world)
    height = np.ptp(want.reshape(-1, 3), axis=0).max()
    assert np.abs(ours - want).max() <= 1e-5 * height


def test_no_root_motion_keeps_height_and_removes_travel(tmp_path):
    text = synthetic_bvh(frames=30, roots=2, seed=8)
    src = tmp_path / "a.bvh"
    src.write_text(text)
    dst = tmp_path / "a.usdc"
    bvh_to_usd(src, dst, ConvertOptions(units="cm", root_motion=False))
    ref = parse(text)
    stage = Usd.Stage.Open(str(dst))
    query = skeleton_query(stage)
    index = matched(stage, query, ref)
    ours = usd_world_positions(query, range(30))[:, index]
    want = world_positions(ref) * 0.01
    root = ref.index("Root0")
    travel = want[:, root] - want[0, root]
    travel[:, 1] = 0.0
    height = np.ptp(want, axis=(0, 1)).max()
    assert np.abs(ours - (want - travel[:, None, :])).max() <= 1e-5 * height
    assert np.ptp(ours[:, root, 0]) < 1e-6 and np.ptp(ours[:, root, 2]) < 1e-6
    assert np.ptp(ours[:, root, 1]) > 0.01  # the height still moves


def test_no_end_sites_drops_tips(shared_data, tmp_path):
    src = shared_data / "bvh" / "bvhpython_test_mocapbank.bvh"
    ref = parse(src)
    dst = tmp_path / "a.usdc"
    bvh_to_usd(src, dst, ConvertOptions(units="in", end_sites=False))
    stage = Usd.Stage.Open(str(dst))
    names = joint_names(stage, skeleton_query(stage))
    assert names == [j.name for j in ref.joints if not j.end_site]


def test_auto_units_guess(shared_data, tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="usdanim")
    heights = {}
    for name in ("cmu_12_01_walk.bvh", "ad_rokoko_jesse_dance.bvh"):
        dst = tmp_path / (name + ".usdc")
        bvh_to_usd(shared_data / "bvh" / name, dst)
        stage = Usd.Stage.Open(str(dst))
        query = skeleton_query(stage)
        pos = usd_world_positions(query, [0])
        heights[name] = float(np.ptp(pos[0, :, 1]))
    assert "guessing units 'cmu'" in caplog.text and "guessing units 'cm'" in caplog.text
    assert all(1.2 < h < 2.0 for h in heights.values()), heights


def test_same_input_gives_same_bytes(tmp_path):
    src = tmp_path / "a.bvh"
    src.write_text(synthetic_bvh(frames=25, roots=2, seed=9))
    for suffix in (".usda", ".usdc", ".usdz"):
        out = tmp_path / f"out{suffix}"
        bvh_to_usd(src, out)
        first = out.read_bytes()
        bvh_to_usd(src, out)
        assert out.read_bytes() == first, suffix


def test_constant_scales_read_as_per_frame_samples_do(tmp_path):
    """Scales authored once (default value) give OpenUSD the same joint transforms, skinning
    and usd2bvh output as the same unit scales sampled at every frame (the old layout)."""
    from usdanim.app.convert import usd_to_bvh

    src = tmp_path / "a.bvh"
    src.write_text(synthetic_bvh(frames=30, roots=1, seed=4))
    once = tmp_path / "once.usda"
    bvh_to_usd(src, once)
    stage = Usd.Stage.Open(str(once))
    anim_prim = next(p for p in stage.Traverse() if p.IsA(UsdSkel.Animation))
    times = UsdSkel.Animation(anim_prim).GetTranslationsAttr().GetTimeSamples()
    assert len(times) == 30
    per_frame = tmp_path / "per_frame.usda"
    stage.GetRootLayer().Export(str(per_frame))
    other = Usd.Stage.Open(str(per_frame))
    scales = UsdSkel.Animation(other.GetPrimAtPath(anim_prim.GetPath())).GetScalesAttr()
    value = scales.Get()
    for t in times:
        scales.Set(value, t)
    other.Save()
    assert len(scales.GetTimeSamples()) == 30

    a, b = skeleton_query(Usd.Stage.Open(str(once))), skeleton_query(Usd.Stage.Open(str(per_frame)))
    for t in times:
        code = Usd.TimeCode(t)
        la = np.array(a.GetAnimQuery().ComputeJointLocalTransforms(code))
        lb = np.array(b.GetAnimQuery().ComputeJointLocalTransforms(code))
        assert la.shape == lb.shape and np.array_equal(la, lb), t
        wa = np.array(a.ComputeJointWorldTransforms(UsdGeom.XformCache(code)))
        wb = np.array(b.ComputeJointWorldTransforms(UsdGeom.XformCache(code)))
        assert np.array_equal(wa, wb), t
    usd_to_bvh(once, tmp_path / "once.bvh")
    usd_to_bvh(per_frame, tmp_path / "per_frame.bvh")
    assert (tmp_path / "once.bvh").read_bytes() == (tmp_path / "per_frame.bvh").read_bytes()
