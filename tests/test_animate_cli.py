"""``usdanim animate``: every BVH on every character, checked through OpenUSD's evaluation.

The written stages are read back with pxr only: joint world transforms from
``UsdSkel.SkeletonQuery`` and skinned points from ``UsdSkel.BakeSkinning``.
Source joint positions come from tests/bvh_reference.py (an independent BVH
reader and FK). usdanim's own code is what is being checked.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from bvh_reference import parse, world_positions
from conftest import SHARED_BVHS
from pxr import Gf, Usd, UsdGeom, UsdSkel
from scipy.spatial.transform import Rotation

from usdanim import names
from usdanim.app.animate import AnimateOptions, animate
from usdanim.bvh import BvhFile, write_bvh
from usdanim.skeleton import Motion
from usdanim.skinning import skin_frames, skin_points, skinning_matrices
from usdanim.template.model import Template
from usdanim.usd import schema
from usdanim.usd.template_io import write_template_stage
from usdanim.usd.validate import errors_only, validate_file

schema.register()

BVHS = SHARED_BVHS
LIMB_NEXT = {"upper_arm": "forearm", "forearm": "hand", "thigh": "shin", "shin": "foot"}


# -- OpenUSD's view of a written stage -----------------------------------------


def usd_joint_world(stage: Usd.Stage, times) -> tuple[list[str], np.ndarray]:
    """Joint names (original) and (T, J, 3) world positions from UsdSkel."""
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    query = UsdSkel.Cache().GetSkelQuery(skel)
    assert query and query.GetAnimQuery()
    out = []
    for t in times:
        m = query.ComputeJointWorldTransforms(UsdGeom.XformCache(Usd.TimeCode(float(t))))
        out.append(np.array(m, dtype=np.float64).reshape(-1, 4, 4)[:, 3, :3])
    names = list(skel.GetPrim().GetAttribute("usdanim:originalJointNames").Get())
    return names, np.array(out)


def baked(stage: Usd.Stage, times) -> np.ndarray:
    """(T, V, 3) Body points after UsdSkel.BakeSkinning over the stage's range."""
    root = UsdSkel.Root(stage.GetPrimAtPath("/Character"))
    assert UsdSkel.BakeSkinning(root, Gf.Interval(float(times[0]), float(times[-1])))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Character/Body"))
    return np.array([np.array(mesh.GetPointsAttr().Get(float(t))) for t in times])


def stage_times(stage: Usd.Stage) -> np.ndarray:
    return np.arange(stage.GetStartTimeCode(), stage.GetEndTimeCode() + 0.5)


def angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1)))


# -- characters --------------------------------------------------------------------


def posed_template(template: Template, seed: int = 5) -> tuple[Template, Motion]:
    """The template bound in another pose (arms down, bent spine): rest != bind.

    Returns the new template and a one-frame motion, on the T-pose skeleton,
    whose pose is that bind pose.
    """
    skel = template.skeleton
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (1, skel.n_joints, 1))
    turns = {
        "LeftArm": ("z", -70),
        "RightArm": ("z", 70),
        "LeftForeArm": ("y", 30),
        "Spine": ("x", 15),
        "Neck": ("y", 20),
        "RightForeArm": ("x", -25),
    }
    for name, (axis, deg) in turns.items():
        rot[0, skel.index(name)] = Rotation.from_euler(axis, deg, degrees=True).as_quat()
    motion = Motion(skel, rot, skel.rest_local[None, :, 3, :3], 1 / 30)
    world = motion.world_matrices()[0]
    skin = skinning_matrices(template.bind_world, world)
    points = skin_points(template.points, template.joint_indices, template.joint_weights, skin)
    from dataclasses import replace

    return replace(template, points=points, bind_world=world), motion


# -- invariants ----------------------------------------------------------------------


@pytest.mark.parametrize("posed", [False, True], ids=["rest pose", "bind pose != rest"])
def test_a_motion_in_the_bind_pose_reproduces_the_bind_mesh(builtin_small, tmp_path, posed):
    template, motion = posed_template(builtin_small) if posed else (builtin_small, None)
    if motion is None:
        skel = template.skeleton
        motion = Motion(
            skel,
            np.tile([0.0, 0, 0, 1], (1, skel.n_joints, 1)),
            skel.rest_local[None, :, 3, :3],
            1 / 30,
        )
    character = tmp_path / "character.usda"
    write_template_stage(template, character)
    bvh = tmp_path / "pose.bvh"
    write_bvh(BvhFile.from_motion(motion, rotation_order="ZXY"), bvh, precision=12)
    out = tmp_path / "out.usda"
    animate(character, [bvh], out)
    stage = Usd.Stage.Open(str(out))
    points = baked(stage, [0.0])[0]
    height = np.ptp(template.points[:, 1])
    assert np.abs(points - template.points).max() < 1e-5 * height


def test_our_skinning_equals_bakeskinning_on_every_frame(builtin_stage, shared_data, tmp_path):
    out = tmp_path / "walk.usdc"
    result = animate(
        builtin_stage, [shared_data / "bvh" / "cmu_12_01_walk.bvh"], out, AnimateOptions(end=200)
    )
    (clip,) = result.clips
    from usdanim.usd.template_io import read_template

    template = read_template(builtin_stage)
    world = clip.motion.world_matrices()
    ours = skin_frames(template.points, template.joint_indices, template.joint_weights,
                       skinning_matrices(template.bind_world, world))  # fmt: skip
    theirs = baked(Usd.Stage.Open(str(out)), clip.times)
    height = np.ptp(template.points[:, 1])
    assert np.abs(ours - theirs).max() < 1e-5 * height


# -- every capture on the built-in and MakeHuman characters -------------------------


def _check_capture(character, bvh_path, out, end=None):
    result = animate(character, [bvh_path], out, AnimateOptions(end=end))
    (clip,) = result.clips
    assert errors_only(validate_file(out)) == []
    stage = Usd.Stage.Open(str(out))
    times = stage_times(stage)
    np.testing.assert_array_equal(times, clip.times)
    names, joints = usd_joint_world(stage, times)
    assert np.all(np.isfinite(joints))
    skel = clip.motion.skeleton
    # Bone lengths constant (and the character's own).
    for j in range(1, skel.n_joints):
        p = skel.parents[j]
        length = np.linalg.norm(joints[:, j] - joints[:, p], axis=-1)
        rest = np.linalg.norm(skel.rest_local[j, 3, :3])
        assert np.abs(length - rest).max() < 1e-5, names[j]
    # Mapped limb, spine and neck bones follow the source's directions.
    ref = parse(bvh_path)
    ref_index = {j.name: i for i, j in enumerate(ref.joints)}
    source = world_positions(ref)[: len(times)] @ clip.retargeted.source_rotation.T
    roles = {r: n for n, r in clip.joint_map.target_roles.items()}
    s_roles = {r: n for n, r in clip.joint_map.source_roles.items()}
    pairs = []
    for part, nxt in LIMB_NEXT.items():
        for side in ("L", "R"):
            keys = (f"{part}.{side}", f"{nxt}.{side}")
            if all(k in roles and k in s_roles for k in keys):
                pairs.append(
                    (part, roles[keys[0]], roles[keys[1]], s_roles[keys[0]], s_roles[keys[1]])
                )
    mapped = dict(clip.joint_map.pairs)
    for start, (end_joint, s_start, s_end) in clip.retargeted.bones.items():
        role = clip.joint_map.target_roles.get(start, "")
        a = skel.parents[skel.index(end_joint)]
        while a >= 0 and skel.names[a] != start and skel.names[a] not in mapped:
            a = skel.parents[a]
        if role.startswith(("hips", "spine", "neck")) and a >= 0 and skel.names[a] == start:
            pairs.append((role.split(".")[0], start, end_joint, s_start, s_end))
    kinds = {p[0] for p in pairs}
    assert {"upper_arm", "forearm", "thigh", "shin", "neck"} <= kinds, kinds
    assert kinds & {"spine", "hips"}, kinds
    for kind, ta, tb, sa, sb in pairs:
        a = joints[:, names.index(tb)] - joints[:, names.index(ta)]
        b = source[:, ref_index[sb]] - source[:, ref_index[sa]]
        assert np.median(angles(a, b)) < 3.0, (kind, ta, tb)
    # The lowest foot is on the ground (the lowest rest point), and never below it.
    points = baked(stage, times)
    assert np.all(np.isfinite(points))
    from usdanim.usd.template_io import read_template

    template = read_template(character)
    feet = [template.skeleton.index(n) for n in clip.retargeted.feet]
    foot_vertices = np.isin(template.joint_indices[:, 0], feet)
    height = np.ptp(template.points[:, 1])
    ground = template.points[:, 1].min()
    lowest = points[:, foot_vertices, 1].min(axis=1)
    assert abs(lowest.min() - ground) < 0.01 * height
    assert np.all(lowest > ground - 0.01 * height)
    return clip, lowest - ground, height


@pytest.mark.parametrize("name", BVHS)
def test_every_capture_animates_the_builtin_template(builtin_stage, shared_data, tmp_path, name):
    clip, above, height = _check_capture(
        builtin_stage, shared_data / "bvh" / name, tmp_path / "out.usdc"
    )
    if name == "cmu_12_01_walk.bvh":  # it walks (metres along z), its feet near the ground
        hips = clip.motion.world_matrices()[:, 0, 3, :3]
        assert np.ptp(hips[:, 2]) > 1.0
        # Per frame on the ground (tests/test_animate_ground.py measures it against the
        # capture's contacts); the constant mode would keep its floor drift of about 5 cm.
        assert np.median(above) < 0.01 * height


def test_a_motion_in_the_fitted_pose_reproduces_the_fitted_mesh(fitted_stage, tmp_path):
    """The BVH stands in the template's T pose at rest and in the picture pose at frame 0."""
    from usdanim.app.animate import rest_skeleton
    from usdanim.usd.animated_stage import load_character

    loaded = load_character(fitted_stage)
    template = loaded.template
    assert loaded.template_rest is not None and not loaded.rebuilt
    rest = rest_skeleton(template, loaded.template_rest)
    assert not np.allclose(rest.rest_local, template.skeleton.rest_local)  # T pose != picture
    picture_pose = template.skeleton.rest_local  # rest = bind = the picture pose
    rot = Rotation.from_matrix(np.transpose(picture_pose[:, :3, :3], (0, 2, 1))).as_quat()
    bvh = tmp_path / "picture_pose.bvh"
    pose = Motion(rest, rot[None], picture_pose[None, :, 3, :3], 1 / 30)
    write_bvh(BvhFile.from_motion(pose), bvh, precision=12)  # metres: 6 decimals is 1 micron
    out = tmp_path / "out.usda"
    animate(fitted_stage, [bvh], out)
    points = baked(Usd.Stage.Open(str(out)), [0.0])[0]
    height = np.ptp(template.points[:, 1])
    assert np.abs(points - template.points).max() < 1e-5 * height


@pytest.mark.parametrize("name", BVHS)
def test_every_capture_animates_a_fitted_character(fitted_stage, shared_data, tmp_path, name):
    _check_capture(fitted_stage, shared_data / "bvh" / name, tmp_path / "out.usdc", end=240)


@pytest.mark.parametrize("name", BVHS)
def test_every_capture_animates_the_makehuman_template(
    makehuman_stage, shared_data, tmp_path, name
):
    _check_capture(makehuman_stage, shared_data / "bvh" / name, tmp_path / "out.usdc", end=240)


# -- options -----------------------------------------------------------------------


def test_frame_range_fps_and_in_place(builtin_stage, shared_data, tmp_path, run_cli):
    bvh = shared_data / "bvh" / "cmu_12_01_walk.bvh"  # 120 fps
    out = tmp_path / "part.usda"
    r = run_cli(
        "animate",
        builtin_stage,
        "--bvh",
        bvh,
        "-o",
        out,
        "--start",
        "100",
        "--end",
        "219",
        "--fps",
        "30",
        "--in-place",
    )
    assert r.code == 0, r.err
    assert "LeftUpLeg" in r.out and f"wrote {out}" in r.out
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 30 and stage.GetFramesPerSecond() == 30
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (25.0, 54.0)  # 100/4 .. 219/4
    names, joints = usd_joint_world(stage, stage_times(stage))
    hips = joints[:, names.index("Hips")]
    np.testing.assert_allclose(hips[:, [0, 2]] - hips[:1, [0, 2]], 0, atol=1e-6)
    assert np.ptp(hips[:, 1]) > 0.005


def test_several_motions_as_files_and_as_variants(builtin_stage, shared_data, tmp_path, run_cli):
    walk = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    bow = shared_data / "bvh" / "bandai1_bow_masculinity_001.bvh"
    folder = tmp_path / "motions"
    r = run_cli(
        "animate",
        builtin_stage,
        "--bvh",
        walk,
        "--bvh",
        bow,
        "-o",
        folder,
        "--end",
        "60",
        "--format",
        "usda",
    )
    assert r.code == 0, r.err
    singles = {p.stem: Usd.Stage.Open(str(p)) for p in sorted(folder.glob("*.usda"))}
    assert set(singles) == {"cmu_12_01_walk", "bandai1_bow_masculinity_001"}
    both = tmp_path / "both.usda"
    r = run_cli(
        "animate",
        builtin_stage,
        "--bvh",
        walk,
        "--bvh",
        bow,
        "-o",
        both,
        "--end",
        "60",
        "--variants",
    )
    assert r.code == 0, r.err
    assert errors_only(validate_file(both)) == []
    stage = Usd.Stage.Open(str(both))
    vset = stage.GetPrimAtPath("/Character").GetVariantSets().GetVariantSet("motion")
    assert vset.GetVariantNames() == ["bandai1_bow_masculinity_001", "cmu_12_01_walk"]
    assert vset.GetVariantSelection() == "cmu_12_01_walk"  # the first --bvh
    assert stage.GetTimeCodesPerSecond() == 120  # the walk's rate; the bow is resampled
    for variant in ("cmu_12_01_walk", "bandai1_bow_masculinity_001"):
        vset.SetVariantSelection(variant)
        single = singles[variant]
        times = (
            stage_times(single)[::7]
            * stage.GetTimeCodesPerSecond()
            / single.GetTimeCodesPerSecond()
        )
        _, a = usd_joint_world(stage, times)
        _, b = usd_joint_world(single, stage_times(single)[::7])
        # The bow was resampled 30 -> 120 fps before retargeting: equal to a millimetre.
        np.testing.assert_allclose(a, b, atol=1e-5 if variant == "cmu_12_01_walk" else 1e-3)


def test_bake_points_is_bakeskinning_from_our_skinning(
    builtin_stage, shared_data, tmp_path, run_cli
):
    bvh = shared_data / "bvh" / "ad_fair1_dab.bvh"
    skinned, cached = tmp_path / "skinned.usdc", tmp_path / "cached.usda"
    assert run_cli("animate", builtin_stage, "--bvh", bvh, "-o", skinned, "--end", "80").code == 0
    r = run_cli(
        "animate",
        builtin_stage,
        "--bvh",
        bvh,
        "-o",
        cached,
        "--end",
        "80",
        "--bake-points",
        "--usdz",
    )
    assert r.code == 0, r.err
    for path in (cached, cached.with_suffix(".usdz")):
        assert errors_only(validate_file(path)) == []
        stage = Usd.Stage.Open(str(path))
        body = stage.GetPrimAtPath("/Character/Body")
        assert not body.HasAPI(UsdSkel.BindingAPI)
        assert not body.HasProperty("primvars:skel:jointIndices")
        mesh = UsdGeom.Mesh(body)
        times = stage_times(stage)
        assert mesh.GetPointsAttr().GetNumTimeSamples() == len(times)
        ours = np.array([np.array(mesh.GetPointsAttr().Get(t)) for t in times])
        theirs = baked(Usd.Stage.Open(str(skinned)), times)
        height = np.ptp(ours[0, :, 1])
        assert np.abs(ours - theirs).max() < 1e-5 * height
        extent = np.array(mesh.GetExtentAttr().Get(times[10]))
        np.testing.assert_allclose(extent, [ours[10].min(0), ours[10].max(0)], atol=1e-6)


def test_joint_map_override_and_print(builtin_stage, shared_data, tmp_path, run_cli):
    bvh = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    out = tmp_path / "a.usda"
    r = run_cli("animate", builtin_stage, "--bvh", bvh, "-o", out, "--end", "10", "--print-map")
    assert r.code == 0
    printed = json.loads(r.out[r.out.index("{") : r.out.index("}") + 1])
    assert printed["LeftArm"] == "LeftArm" and len(printed) == 31
    mapping = tmp_path / "map.json"
    mapping.write_text(json.dumps({"LeftForeArm": None, "Head": "Neck1"}))
    out2 = tmp_path / "b.usda"
    r = run_cli("animate", builtin_stage, "--bvh", bvh, "-o", out2, "--end", "10", "--map", mapping)
    assert r.code == 0, r.err
    assert "(from map)" in r.out and "LeftForeArm" in r.out.split("unmapped target joints")[1]
    result = animate(
        builtin_stage,
        [bvh],
        tmp_path / "c.usda",
        AnimateOptions(end=10, joint_map={"LeftForeArm": None}),
    )
    q = result.clips[0].motion.rotations[:, result.clips[0].motion.skeleton.index("LeftForeArm")]
    np.testing.assert_allclose(np.abs(q[:, 3]), 1.0, atol=1e-12)  # keeps its rest rotation


def test_a_foreign_rig_is_re_authored(shared_data, tmp_path, run_cli):
    """A glTF robot imported by 'usdanim template' and animated: our layout, valid, finite."""
    robot = tmp_path / "robot.usda"
    assert (
        run_cli(
            "template", shared_data / "templates" / "RobotExpressive.glb", "-o", robot, "-q"
        ).code
        == 0
    )
    out = tmp_path / "robot_walk.usdz"
    r = run_cli(
        "animate",
        robot,
        "--bvh",
        shared_data / "bvh" / "cmu_12_01_walk.bvh",
        "-o",
        out,
        "--end",
        "30",
    )
    assert r.code == 0, r.err
    assert errors_only(validate_file(out)) == []
    points = baked(Usd.Stage.Open(str(out)), np.arange(0.0, 31.0))
    assert np.all(np.isfinite(points))


def test_same_inputs_same_bytes(builtin_stage, shared_data, tmp_path):
    bvh = shared_data / "bvh" / "ad_rokoko_jesse_dance.bvh"
    a, b = tmp_path / "a.usda", tmp_path / "b.usda"
    animate(builtin_stage, [bvh], a, AnimateOptions(end=40))
    animate(builtin_stage, [bvh], b, AnimateOptions(end=40))
    assert a.read_bytes() == b.read_bytes()


def test_the_picture_is_kept_and_walking_behind_the_plate_warns(
    builtin_stage, shared_data, tmp_path, run_cli
):
    """A character stage with a /Picture plate (as a fitted one has) keeps it."""
    stage = Usd.Stage.Open(str(builtin_stage))
    flat = Usd.Stage.Open(stage.Flatten())
    plate = UsdGeom.Mesh.Define(flat, f"{names.PICTURE_PATH}/Plate")
    plate.CreatePointsAttr([(-2, 0, -0.5), (2, 0, -0.5), (2, 3, -0.5), (-2, 3, -0.5)])
    plate.CreateFaceVertexCountsAttr([4])
    plate.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    plate.CreateExtentAttr([(-2, 0, -0.5), (2, 3, -0.5)])
    character = tmp_path / "pictured.usda"
    flat.GetRootLayer().Export(str(character))
    bvh = shared_data / "bvh" / "cmu_12_01_walk.bvh"  # walks towards +z
    out = tmp_path / "towards.usda"
    r = run_cli("animate", character, "--bvh", bvh, "-o", out, "-q")
    assert r.code == 0 and "plate" not in r.err
    assert Usd.Stage.Open(str(out)).GetPrimAtPath(f"{names.PICTURE_PATH}/Plate").IsA(UsdGeom.Mesh)
    away = tmp_path / "away.usda"
    r = run_cli("animate", character, "--bvh", bvh, "-o", away, "--facing=-z")
    assert r.code == 0 and "behind the picture's plate" in r.err
