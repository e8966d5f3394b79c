"""Blend joints (usdanim.motion.blend, usdanim.fit.bind.blend_weights): each turns its
share of its driver's turn about the driver's pivot, as OpenUSD evaluates the written
skeleton; the weights spread a bend over them; a stage keeps them through a round trip."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdSkel, Vt
from scipy.spatial.transform import Rotation

from usdanim.fit.bind import blend_weights
from usdanim.motion.blend import (
    add_blend_joints,
    blend_name,
    core_skeleton,
    fill_blends,
    with_blend_rows,
)
from usdanim.skeleton import Motion, Skeleton, compose
from usdanim.skinning import skin_points, skinning_matrices

FRACTIONS = (0.25, 0.5, 0.75)


def _arm():
    """root at the origin; arm at (0.2, 1.5, 0) bound turned 30 deg about x; hand 0.3 along x."""
    rest = np.tile(np.eye(4), (3, 1, 1))
    rest[1, 3, :3] = (0.2, 1.5, 0.0)
    rest[2, 3, :3] = (0.3, 0.0, 0.0)
    skel = Skeleton(("root", "arm", "hand"), np.array([-1, 0, 1]), rest)
    bind_local = rest.copy()
    bind_local[1, :3, :3] = Rotation.from_euler("x", 30, degrees=True).as_matrix().T
    bind = Skeleton(skel.names, skel.parents, bind_local).rest_world()
    return skel, bind


def _turned(skel, bind, degrees):
    """(F, J, 4), (F, J, 3): the arm turned ``degrees`` (F,) about world z from its bind pose."""
    b = np.array(bind[1] @ np.linalg.inv(bind[0]))
    q_b = Rotation.from_matrix(b[:3, :3].T)
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (len(degrees), skel.n_joints, 1))
    turns = Rotation.from_euler("z", np.asarray(degrees, float)[:, None], degrees=True)
    rot[:, 1] = (turns * q_b).as_quat()
    tra = np.tile(skel.rest_local[:, 3, :3], (len(degrees), 1, 1))
    return rot, tra


def test_blend_joints_are_leaves_beside_their_driver():
    skel, bind = _arm()
    out, bind_out = add_blend_joints(skel, bind, ["arm"], FRACTIONS)
    assert (
        out.names[3:]
        == tuple(blend_name("arm", f) for f in FRACTIONS)
        == (
            "arm_blend25",
            "arm_blend50",
            "arm_blend75",
        )
    )
    assert list(out.parents[3:]) == [0, 0, 0]
    np.testing.assert_array_equal(bind_out[3:], np.repeat(bind[1][None], 3, axis=0))
    assert [b.joint for b in out.blends] == [3, 4, 5]
    core = core_skeleton(out)
    assert core.names == skel.names and core.blends == ()
    np.testing.assert_array_equal(core.rest_local, skel.rest_local)
    with pytest.raises(ValueError, match="root"):
        add_blend_joints(skel, bind, ["root"], FRACTIONS)


def test_openusd_turns_each_blend_joint_by_its_share_about_the_pivot():
    """The filled SkelAnimation, evaluated by UsdSkel: each blend joint's skinning
    transform is the bind pose turned by f * 150 deg about z through the arm's pivot."""
    skel, bind = _arm()
    out, bind_out = add_blend_joints(skel, bind, ["arm"], FRACTIONS)
    rot, tra = _turned(out, bind_out, np.array([150.0]))
    rot, tra = fill_blends(out, rot, tra)

    stage = Usd.Stage.CreateInMemory()
    tokens = ["root", "root/arm", "root/arm/hand"] + [f"root/{n}" for n in out.names[3:]]
    usd_skel = UsdSkel.Skeleton.Define(stage, "/Skel")
    usd_skel.CreateJointsAttr(Vt.TokenArray(tokens))
    usd_skel.CreateBindTransformsAttr(Vt.Matrix4dArray.FromNumpy(bind_out))
    usd_skel.CreateRestTransformsAttr(Vt.Matrix4dArray.FromNumpy(out.rest_local))
    anim = UsdSkel.Animation.Define(stage, "/Skel/Anim")
    anim.CreateJointsAttr(Vt.TokenArray(tokens))
    anim.CreateTranslationsAttr().Set(Vt.Vec3fArray.FromNumpy(tra[0].astype(np.float32)))
    quats = [Gf.Quatf(float(w), float(x), float(y), float(z)) for x, y, z, w in rot[0]]
    anim.CreateRotationsAttr().Set(Vt.QuatfArray(quats))
    anim.CreateScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(tokens)))
    UsdSkel.BindingAPI.Apply(usd_skel.GetPrim()).CreateAnimationSourceRel().SetTargets(
        [Sdf.Path("/Skel/Anim")]
    )
    query = UsdSkel.Cache().GetSkelQuery(usd_skel)
    skinning = np.array(query.ComputeSkinningTransforms(Usd.TimeCode.Default())).reshape(-1, 4, 4)

    pivot = Gf.Vec3d(*bind[1][3, :3])
    for k, f in enumerate((0.0,) + FRACTIONS + (1.0,)):
        j = {0.0: 0, 1.0: 1}.get(f, 2 + k)
        turn = Gf.Matrix4d().SetTranslate(-pivot)
        turn *= Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(0, 0, 1), 150.0 * f))
        turn *= Gf.Matrix4d().SetTranslate(pivot)
        np.testing.assert_allclose(skinning[j], np.array(turn), atol=2e-6, err_msg=f"share {f}")


def test_a_turn_past_half_a_turn_does_not_flip_the_blend_joints():
    skel, bind = _arm()
    out, bind_out = add_blend_joints(skel, bind, ["arm"], (0.5,))
    degrees = np.linspace(0.0, 340.0, 69)
    rot, tra = fill_blends(out, *_turned(out, bind_out, degrees))
    q_b = Rotation.from_matrix((bind[1] @ np.linalg.inv(bind[0]))[:3, :3].T)
    rel = Rotation.from_quat(rot[:, 3]) * q_b.inv()
    angle = np.degrees(rel.magnitude())
    # half of the driver's turn all the way round: 0 .. 170 deg, no jump at 180
    np.testing.assert_allclose(angle, degrees / 2, atol=1e-6)


def _tube(n_rings=41, n_around=16, radius=0.1):
    """A closed-ended tube along x from -1 to 1 (points, faces) and its rings' x."""
    xs = np.linspace(-1.0, 1.0, n_rings)
    a = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    pts = np.array([[x, radius * np.cos(t), radius * np.sin(t)] for x in xs for t in a])
    faces = []
    for i in range(n_rings - 1):
        for k in range(n_around):
            p, q = i * n_around + k, i * n_around + (k + 1) % n_around
            faces += [(p, q, q + n_around), (p, q + n_around, p + n_around)]
    return pts, np.array(faces), xs


def _tube_skeleton():
    rest = np.tile(np.eye(4), (2, 1, 1))
    rest[0, 3, :3] = (-1.0, 0.0, 0.0)
    rest[1, 3, :3] = (1.0, 0.0, 0.0)  # the elbow at the origin
    return Skeleton(("upper", "lower"), np.array([-1, 0]), rest)


def test_blend_weights_place_each_vertex_between_two_neighbours_of_the_chain():
    pts, faces, _ = _tube()
    skel = _tube_skeleton()
    out, _ = add_blend_joints(skel, skel.rest_world(), ["lower"], FRACTIONS)
    s = np.clip((pts[:, 0] + 0.2) / 0.4, 0, 1)  # the lower bone's share, 0 -> 1 over 0.4 m
    idx = np.stack([np.zeros(len(pts), int), np.ones(len(pts), int)], 1)
    w = np.stack([1 - s, s], 1)
    bi, bw = blend_weights(pts, faces, (idx, w), out, length=0.0)
    dense = np.zeros((len(pts), out.n_joints))
    np.add.at(dense, (np.repeat(np.arange(len(pts)), bi.shape[1]), bi.ravel()), bw.ravel())
    np.testing.assert_allclose(dense.sum(1), 1.0, atol=1e-12)
    chain = [0, 2, 3, 4, 1]  # upper, blend25, blend50, blend75, lower
    knots = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    expected = np.stack([np.interp(s, knots, np.eye(5)[m]) for m in range(5)], 1)
    np.testing.assert_allclose(dense[:, chain], expected, atol=1e-12)


def test_a_bent_tube_keeps_its_girth_with_blend_joints():
    """A 150 deg bend: linear blending shrinks the ring weighted half and half to
    cos(75 deg) = 0.26 of its radius in the bend's plane; with blend joints a quarter of
    the turn apart every ring keeps at least cos(150 / 8 deg) = 0.95."""
    pts, faces, xs = _tube()
    skel = _tube_skeleton()
    s = np.clip((pts[:, 0] + 0.2) / 0.4, 0, 1)
    idx = np.stack([np.zeros(len(pts), int), np.ones(len(pts), int)], 1)
    w = np.stack([1 - s, s], 1)
    out, bind = add_blend_joints(skel, skel.rest_world(), ["lower"], FRACTIONS)
    bi, bw = blend_weights(pts, faces, (idx, w), out, length=0.0)

    rot = np.tile([0.0, 0.0, 0.0, 1.0], (1, out.n_joints, 1))
    rot[0, 1] = Rotation.from_euler("z", 150, degrees=True).as_quat()
    tra = np.tile(out.rest_local[:, 3, :3], (1, 1, 1))
    rot, tra = fill_blends(out, rot, tra)
    world = Motion(out, rot, tra, 1.0).world_matrices()
    mats = skinning_matrices(bind, world)[0]

    def ring_radius(posed, x):
        """Half the distance between the ring's two points in the bend's plane, / radius."""
        ring = np.flatnonzero(np.isclose(pts[:, 0], x))
        a, b = ring[0], ring[len(ring) // 2]  # (x, r, 0) and (x, -r, 0)
        return np.linalg.norm(posed[a] - posed[b]) / 0.2

    plain = skin_points(pts, idx, w, mats[:2])
    blended = skin_points(pts, bi, bw, mats)
    assert ring_radius(plain, 0.0) == pytest.approx(np.cos(np.radians(75)), abs=1e-3)
    assert min(ring_radius(blended, x) for x in xs) >= np.cos(np.radians(150 / 8)) - 1e-9
    assert ring_radius(blended, 0.0) == pytest.approx(1.0, abs=1e-9)  # rigid on blend50


def test_with_blend_rows_fills_a_rest_pose():
    skel, bind = _arm()
    out, _ = add_blend_joints(skel, bind, ["arm"], (0.5,))
    rest = skel.rest_local.copy()
    rest[1, :3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix().T
    full = with_blend_rows(out, rest)
    np.testing.assert_array_equal(full[:3], rest)
    q_b = Rotation.from_matrix((bind[1] @ np.linalg.inv(bind[0]))[:3, :3].T)
    q_r = Rotation.from_matrix(rest[1, :3, :3].T)
    q_h = Rotation.from_matrix(full[3, :3, :3].T)
    half = (q_r * q_b.inv()) ** 0.5  # scipy's own power, independent of ours
    np.testing.assert_allclose((half * q_b).as_matrix(), q_h.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(full[3, 3, :3], rest[1, 3, :3])
    assert compose(np.zeros((0, 4)), np.zeros((0, 3))).shape == (0, 4, 4)


# -- a fitted character: the stage, its record, OpenUSD playing it ---------------------


def _blend_record(stage):
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    prim = skel.GetPrim()
    drivers = [str(d) for d in prim.GetAttribute("usdanim:blend:drivers").Get()]
    fractions = np.array(prim.GetAttribute("usdanim:blend:fractions").Get(), dtype=np.float64)
    names = [str(n) for n in prim.GetAttribute("usdanim:originalJointNames").Get()]
    return skel, drivers, fractions, names


def test_a_fitted_stage_records_its_blend_joints(fitted_stage):
    from usdanim.app.fit_run import builtin
    from usdanim.fit.bind import BindingOptions
    from usdanim.usd.fit_stage import read_fit_record
    from usdanim.usd.template_io import read_template

    BLEND_DRIVERS, BLEND_FRACTIONS = BindingOptions.blend_drivers, BindingOptions.blend_fractions
    stage = Usd.Stage.Open(str(fitted_stage))
    skel, drivers, fractions, names = _blend_record(stage)
    n_core = builtin().skeleton.n_joints
    assert len(names) == n_core + len(BLEND_DRIVERS) * len(BLEND_FRACTIONS)
    assert drivers[:n_core] == [""] * n_core and not fractions[:n_core].any()
    tokens = [str(t) for t in skel.GetJointsAttr().Get()]
    bind = np.array(skel.GetBindTransformsAttr().Get()).reshape(-1, 4, 4)
    for j in range(n_core, len(names)):
        c = names.index(drivers[j])
        assert names[j] == blend_name(drivers[j], fractions[j])
        assert tokens[j].rsplit("/", 1)[0] == tokens[c].rsplit("/", 1)[0]  # a sibling
        np.testing.assert_array_equal(bind[j], bind[c])
    assert sorted(set(drivers) - {""}) == sorted(BLEND_DRIVERS)
    np.testing.assert_allclose(
        sorted(set(fractions[n_core:])), sorted(BLEND_FRACTIONS), rtol=1e-6
    )  # float in USD

    template = read_template(fitted_stage)
    assert len(template.skeleton.blends) == len(names) - n_core
    # the record is the template's fit: `fit --from` starts from the template's own joints
    assert read_fit_record(fitted_stage).template.skeleton.n_joints == n_core


def test_openusd_plays_each_blend_joint_as_a_share_of_its_driver(
    fitted_stage, shared_data, tmp_path
):
    """`usdanim animate` on a fitted character: UsdSkel's own joint transforms turn every
    blend joint by its share of its driver's turn from the bind pose (scipy's rotation
    power as the reference), and UsdSkel skins the mesh as usdanim does."""
    from blend_checks import check_blend_playback

    from usdanim.app.animate import AnimateOptions, animate

    out = tmp_path / "dab.usdc"
    (clip,) = animate(
        fitted_stage, [shared_data / "bvh" / "ad_fair1_dab.bvh"], out, AnimateOptions(end=90)
    ).clips
    stage = Usd.Stage.Open(str(out))
    _, drivers, fractions, names = _blend_record(stage)
    assert check_blend_playback(stage, fitted_stage, clip, drivers, fractions, names) > 100


def test_usd2bvh_leaves_the_blend_joints_out(fitted_stage, shared_data, tmp_path):
    """They follow their drivers: a BVH of an animated character holds its own joints."""
    from usdanim.app.animate import AnimateOptions, animate
    from usdanim.app.convert import usd_to_bvh
    from usdanim.app.fit_run import builtin
    from usdanim.bvh import read_bvh

    out = tmp_path / "walk.usda"
    animate(fitted_stage, [shared_data / "bvh" / "cmu_12_01_walk.bvh"], out,
            AnimateOptions(end=10))  # fmt: skip
    usd_to_bvh(out, tmp_path / "walk.bvh")
    names = read_bvh(tmp_path / "walk.bvh").to_motion().skeleton.names
    assert list(names) == list(builtin().skeleton.names)


def test_a_blend_record_that_does_not_fit_leaves_ordinary_joints(tmp_path):
    """A hand-edited record (a driver that is not a sibling, a joint with children,
    a share out of (0, 1)) is not trusted: those joints read back as ordinary ones."""
    from usdanim.usd.skel import define_skeleton, read_blends

    skel, bind = _arm()
    out, bind_out = add_blend_joints(skel, bind, ["arm"], (0.5,))
    stage = Usd.Stage.CreateInMemory()
    prim = define_skeleton(stage, "/Skel", out, bind_world=bind_out).GetPrim()
    names = list(out.names)
    (b,) = read_blends(prim, names, out.parents, bind_out)
    assert (b.joint, b.driver, b.fraction) == (3, 1, 0.5)
    np.testing.assert_allclose(b.reference, bind[1] @ np.linalg.inv(bind[0]))
    for drivers, fractions in (
        (["", "", "", "hand"], [0, 0, 0, 0.5]),  # not a sibling
        (["", "", "", "arm"], [0, 0, 0, 1.0]),  # share 1
        (["arm", "", "", ""], [0.5, 0, 0, 0]),
    ):  # the root
        prim.GetAttribute("usdanim:blend:drivers").Set(Vt.StringArray(drivers))
        prim.GetAttribute("usdanim:blend:fractions").Set(Vt.FloatArray(fractions))
        assert read_blends(prim, names, out.parents, bind_out) == ()
    # arm as a blend joint of its sibling arm_blend50: but arm has a child (hand)
    prim.GetAttribute("usdanim:blend:drivers").Set(Vt.StringArray(["", "arm_blend50", "", ""]))
    prim.GetAttribute("usdanim:blend:fractions").Set(Vt.FloatArray([0, 0.5, 0, 0]))
    assert read_blends(prim, names, out.parents, bind_out) == ()
