"""Linear blend and dual-quaternion skinning, checked analytically and against
UsdSkel.BakeSkinning."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from template_helpers import author_pose, baked_points, flattened, random_pose

from usdanim.skeleton import local_to_world
from usdanim.skinning import skin, skin_frames, skin_points, skin_points_dq, skinning_matrices


def _rigid(seed):
    m = np.eye(4)
    m[:3, :3] = Rotation.random(random_state=seed).as_matrix().T
    m[3, :3] = np.random.default_rng(seed).normal(size=3)
    return m


def test_bind_pose_is_identity():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(50, 3))
    bind = np.stack([_rigid(s) for s in range(5)])
    idx = rng.integers(0, 5, size=(50, 3))
    w = rng.random((50, 3))
    w /= w.sum(axis=1, keepdims=True)
    out = skin_points(pts, idx, w, skinning_matrices(bind, bind))
    assert np.allclose(out, pts, atol=1e-12)


def test_single_influence_is_rigid_motion():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(30, 3))
    bind, posed = _rigid(2)[None], _rigid(3)[None]
    out = skin_points(pts, np.zeros((30, 1), int), np.ones((30, 1)), skinning_matrices(bind, posed))
    homog = np.c_[pts, np.ones(30)]
    expected = (homog @ np.linalg.inv(bind[0]) @ posed[0])[:, :3]
    assert np.allclose(out, expected)
    # Distances are kept by a rigid motion.
    assert np.allclose(
        np.linalg.norm(out[1:] - out[0], axis=1), np.linalg.norm(pts[1:] - pts[0], axis=1)
    )


def test_blend_is_weighted_sum_of_rigid_results():
    rng = np.random.default_rng(4)
    pts = rng.normal(size=(20, 3))
    skin = np.stack([_rigid(5), _rigid(6)])
    w = np.c_[np.full(20, 0.25), np.full(20, 0.75)]
    out = skin_points(pts, np.tile([0, 1], (20, 1)), w, skin)
    homog = np.c_[pts, np.ones(20)]
    assert np.allclose(out, 0.25 * (homog @ skin[0])[:, :3] + 0.75 * (homog @ skin[1])[:, :3])


def test_frames_match_single_frames_and_float32():
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(40, 3))
    idx = rng.integers(0, 4, size=(40, 2))
    w = np.c_[np.full(40, 0.6), np.full(40, 0.4)]
    skins = np.stack([np.stack([_rigid(10 * t + j) for j in range(4)]) for t in range(3)])
    frames = skin_points(pts, idx, w, skins)
    assert frames.shape == (3, 40, 3)
    for t in range(3):
        assert np.allclose(frames[t], skin_points(pts, idx, w, skins[t]))
    f32 = skin_frames(pts, idx, w, skins, dtype=np.float32)
    assert f32.dtype == np.float32 and np.allclose(f32, frames, atol=1e-4)


def test_shape_errors():
    with pytest.raises(ValueError):
        skin_points(np.zeros((3, 3)), np.zeros((2, 1), int), np.ones((2, 1)), np.eye(4)[None])


@pytest.mark.parametrize("seed", [11, 12])
def test_posed_builtin_matches_usdskel_bake(builtin_small, tmp_path, seed):
    """Random joint rotations: our LBS equals UsdSkel.BakeSkinning on the stage we wrote."""
    from usdanim.usd.template_io import write_template_stage

    template = builtin_small
    path = write_template_stage(template, tmp_path / "t.usda")
    stage = flattened(path)
    local = random_pose(template.skeleton, seed)
    author_pose(stage, local)
    usd = baked_points(stage)
    posed = local_to_world(local, template.skeleton.parents)
    ours = skin_points(
        template.points,
        template.joint_indices,
        template.joint_weights,
        skinning_matrices(template.bind_world, posed),
    )
    err = np.abs(ours - usd).max()
    # The mesh really moved, and UsdSkel (float32 points and weights) agrees.
    assert np.abs(ours - template.points).max() > 0.1 * template.height
    assert err < 1e-5 * template.height, err


def test_repeated_joint_in_a_row_sums_like_the_lbs_formula():
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(5, 3))
    idx = np.array([[1, 1, 0]] * 5)
    w = np.array([[0.25, 0.25, 0.5]] * 5)
    from scipy.spatial.transform import Rotation

    skin = np.tile(np.eye(4), (2, 1, 1))
    skin[:, :3, :3] = Rotation.random(2, random_state=3).as_matrix().transpose(0, 2, 1)
    skin[:, 3, :3] = rng.normal(size=(2, 3))
    hom = np.c_[pts, np.ones(5)]
    expected = 0.5 * (hom @ skin[1])[:, :3] + 0.5 * (hom @ skin[0])[:, :3]
    assert np.allclose(skin_points(pts, idx, w, skin), expected, atol=1e-12)


# -- dual-quaternion skinning ------------------------------------------------------------------


def test_dq_single_influence_is_the_rigid_motion_and_bind_is_identity():
    rng = np.random.default_rng(21)
    pts = rng.normal(size=(30, 3))
    bind, posed = _rigid(8)[None], _rigid(9)[None]
    one = np.ones((30, 1))
    out = skin_points_dq(pts, np.zeros((30, 1), int), one, skinning_matrices(bind, posed))
    expected = (np.c_[pts, one] @ np.linalg.inv(bind[0]) @ posed[0])[:, :3]
    assert np.allclose(out, expected, atol=1e-12)
    same = skin_points_dq(pts, np.zeros((30, 1), int), one, skinning_matrices(bind, bind))
    assert np.allclose(same, pts, atol=1e-12)


@pytest.mark.parametrize("seed", [31, 32])
def test_dq_single_influence_with_scale_shear_or_mirror_is_the_affine_map(seed):
    """A joint whose skinning matrix scales, shears or mirrors: its rotation goes through
    the dual quaternion and the rest (the polar factor) is applied first, so a point it
    moves alone ends where the matrix puts it."""
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(25, 3))
    m = np.eye(4)
    m[:3, :3] = rng.normal(size=(3, 3))
    mirror = seed == 31  # one of each: a mirror and a proper map
    if (np.linalg.det(m[:3, :3]) < 0) != mirror:
        m[:3, 0] *= -1
    assert (np.linalg.det(m[:3, :3]) < 0) == mirror
    m[3, :3] = rng.normal(size=3)
    out = skin_points_dq(pts, np.zeros((25, 1), int), np.ones((25, 1)), m[None])
    assert np.allclose(out, (np.c_[pts, np.ones(25)] @ m)[:, :3], atol=1e-10)


def test_dq_halfway_blend_turns_half_way_and_keeps_the_distance():
    """A point at distance 1 from a joint, weighed half to a bone turned 120 degrees about
    the joint and half to one that stays: DQS turns it 60 degrees at distance 1; LBS puts it
    at the chord's midpoint, cos(60 degrees) = 0.5 from the joint (the collapse DQS removes)."""
    joint = np.array([0.3, -0.2, 0.5])
    turn = np.eye(4)
    turn[:3, :3] = Rotation.from_euler("z", 120, degrees=True).as_matrix().T  # row vectors
    to, back = np.eye(4), np.eye(4)
    to[3, :3], back[3, :3] = -joint, joint
    skin_m = np.stack([to @ turn @ back, np.eye(4)])
    p = (joint + [1.0, 0.0, 0.0])[None]
    idx, w = np.array([[0, 1]]), np.array([[0.5, 0.5]])
    dq = skin_points_dq(p, idx, w, skin_m)[0]
    lbs = skin_points(p, idx, w, skin_m)[0]
    half = Rotation.from_euler("z", 60, degrees=True).apply([1.0, 0.0, 0.0])
    assert np.allclose(dq, joint + half, atol=1e-12)
    assert np.isclose(np.linalg.norm(lbs - joint), 0.5)
    assert np.allclose(skin(p, idx, w, skin_m, "dq"), dq[None])
    with pytest.raises(ValueError):
        skin(p, idx, w, skin_m, "cubic")


@pytest.mark.parametrize(("seed", "scale"), [(11, 1.0), (12, 1.0), (13, 1.25)])
def test_dq_posed_builtin_matches_usdskel_bake(builtin_small, tmp_path, seed, scale):
    """Random joint rotations (one joint also scaled): our DQS equals UsdSkel.BakeSkinning
    on the stage we wrote with ``primvars:skel:skinningMethod = "dualQuaternion"``, and
    differs from our LBS (so the attribute was honoured)."""
    from pxr import UsdGeom, UsdSkel

    from usdanim.usd.template_io import write_template_stage

    template = builtin_small
    stage = flattened(write_template_stage(template, tmp_path / "t.usda"))
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh) and prim.HasAPI(UsdSkel.BindingAPI):
            UsdSkel.BindingAPI(prim).CreateSkinningMethodAttr(UsdSkel.Tokens.dualQuaternion)
    local = random_pose(template.skeleton, seed, max_angle=1.2)
    local[5, :3, :3] *= scale  # a half-float scale in the animation: 1.25 is exact
    author_pose(stage, local)
    usd = baked_points(stage)
    posed = local_to_world(local, template.skeleton.parents)
    skin_m = skinning_matrices(template.bind_world, posed)
    ours = skin_points_dq(template.points, template.joint_indices, template.joint_weights, skin_m)
    lbs = skin_points(template.points, template.joint_indices, template.joint_weights, skin_m)
    assert np.abs(lbs - usd).max() > 1e-3 * template.height
    assert np.abs(ours - usd).max() < 1e-5 * template.height
