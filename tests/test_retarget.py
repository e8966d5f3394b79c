"""Retargeting (usdanim.motion.retarget) against first principles.

Oracles: scipy's Rotation (quaternion algebra, docs/DESIGN.md's formula evaluated
independently), usdanim.skeleton's row-vector FK (tested against UsdSkel in
test_skeleton), tests/bvh_reference.py (an independent BVH reader + FK), and
analytic constructions: the same motion re-expressed with other rest frames,
axes, facings and units must give the same character motion.
"""

from __future__ import annotations

import numpy as np
import pytest
from bvh_reference import parse, world_positions
from scipy.spatial.transform import Rotation

from usdanim.bvh import read_bvh
from usdanim.errors import InputError
from usdanim.motion.joint_map import JointMap, map_joints
from usdanim.motion.quat import forward_kinematics, qbetween, qmul, qrot
from usdanim.motion.retarget import RetargetOptions, retarget
from usdanim.motion.walk import walk, walk_skeleton
from usdanim.skeleton import Motion, Skeleton

RNG_SEED = 7

# A small CMU-named humanoid: (name, parent, offset in metres), T pose, facing +z.
HUMANOID = (
    ("Hips", None, (0.0, 1.0, 0.0)),
    ("LeftUpLeg", "Hips", (0.1, -0.05, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.0, -0.45, 0.0)),
    ("LeftFoot", "LeftLeg", (0.0, -0.42, 0.0)),
    ("LeftToeBase", "LeftFoot", (0.0, -0.06, 0.12)),
    ("RightUpLeg", "Hips", (-0.1, -0.05, 0.0)),
    ("RightLeg", "RightUpLeg", (0.0, -0.45, 0.0)),
    ("RightFoot", "RightLeg", (0.0, -0.42, 0.0)),
    ("RightToeBase", "RightFoot", (0.0, -0.06, 0.12)),
    ("Spine", "Hips", (0.0, 0.1, 0.0)),
    ("Spine1", "Spine", (0.0, 0.2, 0.0)),
    ("Neck", "Spine1", (0.0, 0.2, 0.0)),
    ("Head", "Neck", (0.0, 0.1, 0.02)),
    ("LeftShoulder", "Spine1", (0.05, 0.17, 0.0)),
    ("LeftArm", "LeftShoulder", (0.12, 0.0, 0.0)),
    ("LeftForeArm", "LeftArm", (0.28, 0.0, 0.0)),
    ("LeftHand", "LeftForeArm", (0.25, 0.0, 0.0)),
    ("LThumb", "LeftHand", (0.03, 0.0, 0.04)),
    ("RightShoulder", "Spine1", (-0.05, 0.17, 0.0)),
    ("RightArm", "RightShoulder", (-0.12, 0.0, 0.0)),
    ("RightForeArm", "RightArm", (-0.28, 0.0, 0.0)),
    ("RightHand", "RightForeArm", (-0.25, 0.0, 0.0)),
    ("RThumb", "RightHand", (-0.03, 0.0, 0.04)),
)


def humanoid(scale: float = 1.0, *, arms_down_deg: float = 0.0) -> Skeleton:
    """The humanoid above; ``arms_down_deg`` lowers the arms at rest (an A pose)."""
    names = [n for n, _, _ in HUMANOID]
    parents = [-1 if p is None else names.index(p) for _, p, _ in HUMANOID]
    rest = np.tile(np.eye(4), (len(names), 1, 1))
    for j, (name, _, offset) in enumerate(HUMANOID):
        rest[j, 3, :3] = np.array(offset) * scale
        if name in ("LeftArm", "RightArm") and arms_down_deg:
            sign = -1.0 if name == "LeftArm" else 1.0
            col = Rotation.from_euler("z", sign * arms_down_deg, degrees=True).as_matrix()
            rest[j, :3, :3] = col.T  # row-vector convention
    return Skeleton(tuple(names), np.array(parents), rest)


def random_motion(skeleton: Skeleton, frames: int = 40, amplitude_deg: float = 35.0) -> Motion:
    """Smooth seeded rotations on every joint and a travelling, bobbing root."""
    rng = np.random.default_rng(RNG_SEED)
    t = np.linspace(0, 2 * np.pi, frames)[:, None]
    rotvec = np.zeros((frames, skeleton.n_joints, 3))
    for j in range(skeleton.n_joints):
        a, b = rng.normal(size=(2, 3)) * np.radians(amplitude_deg) / 2
        rotvec[:, j] = np.sin(t) * a + np.sin(2 * t + 1) * b
    rest_rot = Rotation.from_matrix(np.transpose(skeleton.rest_local[:, :3, :3], (0, 2, 1)))
    rot = np.empty((frames, skeleton.n_joints, 4))
    for j in range(skeleton.n_joints):
        rot[:, j] = (rest_rot[j] * Rotation.from_rotvec(rotvec[:, j])).as_quat()
    tra = np.tile(skeleton.rest_local[:, 3, :3], (frames, 1, 1))
    tra[:, 0] += np.hstack(
        [np.sin(t) * 0.1, 0.05 * np.sin(2 * t), np.linspace(0, 1.5, frames)[:, None]]
    )
    return Motion(skeleton, rot, tra, 1 / 30)


def positions(motion: Motion) -> np.ndarray:
    """(F, J, 3) world positions through usdanim.skeleton's row-vector FK."""
    return motion.world_matrices()[..., 3, :3]


def bone_angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles in degrees between (..., 3) directions (atan2: exact near zero)."""
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1)))


def reexpress(motion: Motion, frames: dict[int, np.ndarray]) -> Motion:
    """The same motion on a rig whose joint frames are turned: world' = world · B_j.

    ``frames`` maps joint → B_j (x, y, z, w). Offsets become B_j⁻¹-rotated, so
    every joint's world position is unchanged (computed with scipy here).
    """
    skel = motion.skeleton
    n = skel.n_joints
    B = [Rotation.from_quat(frames.get(j, [0, 0, 0, 1])) for j in range(n)]
    rest = np.tile(np.eye(4), (n, 1, 1))
    rot = np.empty_like(motion.rotations)
    tra = motion.translations.copy()
    for j, p in enumerate(skel.parents):
        local = Rotation.from_quat(np.array(motion.rotations[:, j]))
        if p < 0:
            rot[:, j] = (local * B[j]).as_quat()
            rest[j, 3, :3] = skel.rest_local[j, 3, :3]
        else:
            rot[:, j] = (B[p].inv() * local * B[j]).as_quat()
            rest[j, 3, :3] = B[p].inv().apply(np.array(skel.rest_local[j, 3, :3]))
            tra[:, j] = B[p].inv().apply(np.array(motion.translations[:, j]))
    return Motion(Skeleton(skel.names, skel.parents, rest), rot, tra, motion.frame_time)


def bone_local(motion: Motion, seed: int = 3) -> Motion:
    """The motion on a rig whose rest has every bone along its local +x, random rolls."""
    rng = np.random.default_rng(seed)
    skel = motion.skeleton
    frames = {}
    for j in range(skel.n_joints):
        kids = skel.children(j)
        if not kids:
            continue
        d = np.array(skel.rest_local[kids[0], 3, :3])
        roll = Rotation.from_rotvec([rng.uniform(-np.pi, np.pi), 0, 0])
        frames[j] = (Rotation.align_vectors([d], [[1.0, 0, 0]])[0] * roll).as_quat()
    # Joint frames are rest-relative in the source (identity rest rotations).
    assert np.allclose(skel.rest_local[:, :3, :3], np.eye(3))
    return reexpress(motion, frames)


# -- quaternion helpers ------------------------------------------------------------


def test_quaternion_helpers_match_scipy():
    rng = np.random.default_rng(RNG_SEED)
    a, b = Rotation.random(50, random_state=1), Rotation.random(50, random_state=2)
    np.testing.assert_allclose(
        np.abs(np.sum(qmul(a.as_quat(), b.as_quat()) * (a * b).as_quat(), -1)), 1, atol=1e-12
    )
    v = rng.normal(size=(50, 3))
    np.testing.assert_allclose(qrot(a.as_quat(), v), a.apply(v), atol=1e-12)
    u, w = rng.normal(size=(2, 50, 3))
    q = Rotation.from_quat(qbetween(u, w))
    np.testing.assert_allclose(
        q.apply(u / np.linalg.norm(u, axis=1, keepdims=True)),
        w / np.linalg.norm(w, axis=1, keepdims=True),
        atol=1e-12,
    )
    cos = np.sum(u * w, 1) / np.linalg.norm(u, axis=1) / np.linalg.norm(w, axis=1)
    np.testing.assert_allclose(q.magnitude(), np.arccos(cos), atol=1e-9)  # the smallest one
    flip = Rotation.from_quat(qbetween([[0.0, 1, 0]], [[0.0, -1, 0]]))
    np.testing.assert_allclose(flip.apply([0.0, 1, 0]), [[0, -1, 0]], atol=1e-12)


def test_forward_kinematics_matches_row_vector_fk():
    skel = humanoid(arms_down_deg=30)
    motion = random_motion(skel, frames=5)
    _, pos = forward_kinematics(motion.rotations, motion.translations, skel.parents)
    np.testing.assert_allclose(pos, positions(motion), atol=1e-12)


# -- the formula -------------------------------------------------------------------


def test_self_retarget_reproduces_the_motion():
    skel = humanoid()
    motion = random_motion(skel)
    jm = map_joints(skel, skel)
    out = retarget(motion, skel, jm)
    assert out.leg_ratio == pytest.approx(1.0)
    np.testing.assert_allclose(out.source_rotation, np.eye(3), atol=0)
    dots = np.abs(np.sum(out.motion.rotations * motion.rotations, -1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-10)
    np.testing.assert_allclose(
        positions(out.motion) - [0, out.ground_offset, 0], positions(motion), atol=1e-10
    )


def test_t_pose_capture_on_an_a_pose_character_follows_design_formula():
    """T_t(j) = S_t(s) S_0(s)^-1 Q(j) T_0(j), evaluated here with scipy alone."""
    source_skel, target = humanoid(), humanoid(0.8, arms_down_deg=40)
    motion = random_motion(source_skel)
    out = retarget(motion, target, map_joints(source_skel, target))

    def world_rot(skel, rot):
        g = [None] * skel.n_joints
        for j, p in enumerate(skel.parents):
            r = Rotation.from_quat(rot[:, j])
            g[j] = r if p < 0 else g[p] * r
        return g

    rest = lambda skel: np.transpose(skel.rest_local[:, :3, :3], (0, 2, 1))  # noqa: E731
    s_t = world_rot(source_skel, motion.rotations)
    s_0 = world_rot(source_skel, Rotation.from_matrix(rest(source_skel)).as_quat()[None])
    t_0 = world_rot(target, Rotation.from_matrix(rest(target)).as_quat()[None])
    got = world_rot(target, out.motion.rotations)
    src_rest, tgt_rest = source_skel.rest_world()[:, 3, :3], target.rest_world()[:, 3, :3]
    for name in ("LeftArm", "LeftForeArm", "RightArm", "LeftUpLeg", "Spine1"):
        j = target.index(name)
        child = target.children(j)[0]
        d_t = tgt_rest[child] - tgt_rest[j]
        d_s = src_rest[child] - src_rest[j]
        axis = np.cross(d_t, d_s)
        angle = np.arccos(np.dot(d_t, d_s) / np.linalg.norm(d_t) / np.linalg.norm(d_s))
        q = Rotation.from_rotvec(axis / max(np.linalg.norm(axis), 1e-12) * angle)
        expected = s_t[j] * s_0[j].inv() * q * t_0[j]
        assert np.max((expected.inv() * got[j]).magnitude()) < 1e-9, name


def test_bone_directions_follow_and_lengths_stay():
    source_skel, target = humanoid(), humanoid(1.3, arms_down_deg=45)
    motion = random_motion(source_skel, amplitude_deg=60)
    out = retarget(motion, target, map_joints(source_skel, target))
    ps, pt = positions(motion), positions(out.motion)
    for j in range(1, target.n_joints):
        p = target.parents[j]
        assert np.max(bone_angles(pt[:, j] - pt[:, p], ps[:, j] - ps[:, p])) < 1e-6
        length = np.linalg.norm(pt[:, j] - pt[:, p], axis=-1)
        np.testing.assert_allclose(length, np.linalg.norm(target.rest_local[j, 3, :3]), atol=1e-12)


def test_twist_is_kept():
    """A forearm turning about itself turns the character's forearm about itself."""
    source_skel, target = humanoid(), humanoid(0.9, arms_down_deg=45)
    frames = 25
    angle = np.radians(np.linspace(0, 150, frames))
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (frames, source_skel.n_joints, 1))
    fore = source_skel.index("LeftForeArm")
    rot[:, fore] = Rotation.from_rotvec(np.outer(angle, [1.0, 0, 0])).as_quat()  # its bone axis
    tra = np.tile(source_skel.rest_local[:, 3, :3], (frames, 1, 1))
    out = retarget(Motion(source_skel, rot, tra, 1 / 30), target, map_joints(source_skel, target))
    world = out.motion.world_matrices()
    col = lambda m: Rotation.from_matrix(np.swapaxes(m[..., :3, :3], -1, -2))  # noqa: E731
    j = target.index("LeftForeArm")
    relative = col(world[:, j]) * col(world[0, j]).inv()  # world-space change since frame 0
    axis = world[0, target.index("LeftHand"), 3, :3] - world[0, j, 3, :3]
    expected = Rotation.from_rotvec(np.outer(angle, axis / np.linalg.norm(axis)))
    assert np.max((expected.inv() * relative).magnitude()) < 1e-9


def test_unmapped_joints_keep_their_rest_rotation():
    source_skel, target = humanoid(), humanoid()
    motion = random_motion(source_skel)
    jm = map_joints(source_skel, target, overrides={"LThumb": None, "LeftHand": None})
    out = retarget(motion, target, jm)
    for name in ("LThumb", "LeftHand"):
        q = out.motion.rotations[:, target.index(name)]
        np.testing.assert_allclose(np.abs(q[:, 3]), 1.0, atol=1e-12)  # identity = rest


# -- invariances: the same motion in other clothes --------------------------------


def test_bone_local_rest_frames_give_the_same_motion():
    """Rokoko/Bandai-style rigs (bones along local +x, any roll) move the character alike."""
    source_skel, target = humanoid(), humanoid(1.1, arms_down_deg=30)
    motion = random_motion(source_skel, amplitude_deg=50)
    local_rig = bone_local(motion)
    np.testing.assert_allclose(positions(local_rig), positions(motion), atol=1e-12)
    a = retarget(motion, target, map_joints(source_skel, target))
    b = retarget(local_rig, target, map_joints(local_rig.skeleton, target))
    assert a.rest_is_pose and not b.rest_is_pose
    # Every tracked bone points the same way (the roll about it, unknowable from a
    # bone-local rest, is estimated instead: joints off the bone axes may differ).
    pa, pb = positions(a.motion), positions(b.motion)
    assert a.bones == b.bones and len(a.bones) >= 15
    for start, (end, _, _) in a.bones.items():
        j, c = target.index(start), target.index(end)
        assert np.max(bone_angles(pb[:, c] - pb[:, j], pa[:, c] - pa[:, j])) < 1e-6, start
    np.testing.assert_allclose(pb[:, 0], pa[:, 0], atol=1e-9)  # the root travels alike
    # Its rolls were estimated so that every tracked bone's twist averages zero.
    for name in ("LeftArm", "LeftForeArm", "RightUpLeg", "RightLeg", "Spine1"):
        j = target.index(name)
        rest = Rotation.from_matrix(target.rest_local[j, :3, :3].T)
        q = (rest.inv() * Rotation.from_quat(np.array(b.motion.rotations[:, j]))).as_quat()
        axis = target.rest_local[target.children(j)[0], 3, :3]
        twist = 2 * np.arctan2(q[:, :3] @ (axis / np.linalg.norm(axis)), q[:, 3])
        twist = (twist + np.pi) % (2 * np.pi) - np.pi
        assert abs(np.arctan2(np.sin(twist).mean(), np.cos(twist).mean())) < 1e-6, name


@pytest.mark.parametrize(
    ("up", "turn"),
    [("y", 90.0), ("y", 180.0), ("z", 0.0), ("z", -90.0), ("x", 0.0)],
)
def test_up_axis_and_facing_of_the_capture(up, turn):
    source_skel, target = humanoid(), humanoid(0.9)
    motion = random_motion(source_skel)
    # Turn the whole capture: about +y by ``turn``, then so that +y becomes ``up``.
    to_up = {
        "y": Rotation.identity(),
        "z": Rotation.from_euler("x", 90, degrees=True),
        "x": Rotation.from_euler("z", -90, degrees=True),
    }[up]
    whole = to_up * Rotation.from_euler("y", turn, degrees=True)
    rot = motion.rotations.copy()
    tra = motion.translations.copy()
    rot[:, 0] = (whole * Rotation.from_quat(rot[:, 0])).as_quat()
    tra[:, 0] = whole.apply(tra[:, 0])
    turned = Motion(source_skel, rot, tra, motion.frame_time)
    ref = retarget(motion, target, map_joints(source_skel, target))
    out = retarget(turned, target, map_joints(source_skel, target))
    assert out.up == "+" + up
    np.testing.assert_allclose(positions(out.motion), positions(ref.motion), atol=1e-9)
    explicit = RetargetOptions(up=out.up, facing=out.facing)
    again = retarget(turned, target, map_joints(source_skel, target), explicit)
    np.testing.assert_allclose(positions(again.motion), positions(ref.motion), atol=1e-12)


def test_units_do_not_matter_and_travel_scales_with_leg_length():
    source_skel = humanoid()
    motion = random_motion(source_skel)
    in_cm = Motion(humanoid(100.0), motion.rotations, motion.translations * 100, motion.frame_time)
    target = humanoid(0.5)
    a = retarget(motion, target, map_joints(source_skel, target))
    b = retarget(in_cm, target, map_joints(in_cm.skeleton, target))
    np.testing.assert_allclose(positions(b.motion), positions(a.motion), atol=1e-10)
    assert a.leg_ratio == pytest.approx(0.5)
    hips = target.index("Hips")
    travel = positions(a.motion)[:, hips] - positions(a.motion)[0, hips]
    src_travel = positions(motion)[:, 0] - positions(motion)[0, 0]
    np.testing.assert_allclose(travel, 0.5 * src_travel, atol=1e-10)


def test_ground_and_in_place():
    source_skel, target = humanoid(), humanoid(0.7)
    motion = random_motion(source_skel)
    feet = [target.index(n) for n in ("LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase")]
    rest_low = target.rest_world()[feet, 3, 1].min()
    out = retarget(motion, target, map_joints(source_skel, target))
    assert set(out.feet) == {target.names[f] for f in feet}
    assert positions(out.motion)[:, feet, 1].min() == pytest.approx(rest_low, abs=1e-12)
    # A given ground: the feet keep their rest clearance above the mesh's lowest point.
    opts = RetargetOptions(ground=-2.0, in_place=True)
    low = retarget(
        motion, target, map_joints(source_skel, target), opts, rest_lowest=rest_low - 0.03
    )
    assert positions(low.motion)[:, feet, 1].min() == pytest.approx(-2.0 + 0.03, abs=1e-12)
    hips = positions(low.motion)[:, target.index("Hips")]
    np.testing.assert_allclose(hips[:, [0, 2]] - hips[:1, [0, 2]], 0, atol=1e-12)
    assert np.ptp(hips[:, 1]) > 0.01  # the bobbing is kept


def test_chains_of_other_lengths():
    """A three-joint spine drives a two-joint one: each mapped segment points the same way."""
    source_skel = humanoid()
    names = list(source_skel.names)
    # A target without Spine1: Neck and the clavicles hang from Spine.
    keep = [j for j, n in enumerate(names) if n != "Spine1"]
    parents = []
    rest = source_skel.rest_local[keep].copy()
    for new, j in enumerate(keep):
        p = source_skel.parents[j]
        if p >= 0 and names[p] == "Spine1":
            rest[new, 3, :3] += source_skel.rest_local[p, 3, :3]
            p = source_skel.parents[p]
        parents.append(-1 if p < 0 else keep.index(p))
    target = Skeleton(tuple(names[j] for j in keep), np.array(parents), rest)
    motion = random_motion(source_skel)
    out = retarget(motion, target, map_joints(source_skel, target))
    ps, pt = positions(motion), positions(out.motion)
    spine_t, neck_t = target.index("Spine"), target.index("Neck")
    end, s_start, s_end = out.bones["Spine"]
    assert (end, s_end) == ("Neck", "Neck")
    spine_s, neck_s = source_skel.index(s_start), source_skel.index(s_end)
    angles = bone_angles(pt[:, neck_t] - pt[:, spine_t], ps[:, neck_s] - ps[:, spine_s])
    assert angles.max() < 1e-6


def test_bad_input():
    skel = humanoid()
    motion = random_motion(skel, frames=3)
    bad = JointMap((("Hips", "NoSuchJoint"),), {}, {}, skel.names, skel.names)
    with pytest.raises(InputError, match="NoSuchJoint"):
        retarget(motion, skel, bad)
    empty = JointMap((), {}, {}, skel.names, skel.names)
    with pytest.raises(InputError, match="no joint"):
        retarget(motion, skel, empty)
    with pytest.raises(InputError, match="up"):
        RetargetOptions(up="w")
    with pytest.raises(InputError, match="different axes"):
        RetargetOptions(up="y", facing="-y")


# -- real captures ---------------------------------------------------------------

LIMBS = ("upper_arm", "forearm", "thigh", "shin")
TRUSTED_REST = {
    "cmu_12_01_walk.bvh": True,
    "ad_fair1_dab.bvh": True,
    "bvhpython_test_mocapbank.bvh": True,
    "ad_rokoko_jesse_dance.bvh": False,
    "bandai1_bow_masculinity_001.bvh": False,
}


def _limb_bones(roles: dict[str, str]) -> dict[str, tuple[str, str]]:
    """Limb bones by role: role → (start joint, end joint)."""
    by_role = {r: n for n, r in roles.items()}
    nexts = {"upper_arm": "forearm", "forearm": "hand", "thigh": "shin", "shin": "foot"}
    out = {}
    for part in LIMBS:
        for side in ("L", "R"):
            a, b = by_role.get(f"{part}.{side}"), by_role.get(f"{nexts[part]}.{side}")
            if a and b:
                out[f"{part}.{side}"] = (a, b)
    return out


def _trunk_bones(out, target: Skeleton, roles: dict[str, str]) -> list[tuple[str, str, str, str]]:
    """Spine and neck bones: (target start, target end, source start, source end).

    Each is a segment of the character between a spine/neck joint and the next
    mapped joint up the chain, rigid with its start (no mapped joint between),
    with the source's segment between the joints driving them. Chains of other
    lengths are matched joint by joint, so these are the spine and neck bones
    that exist on both sides.
    """
    mapped = set(dict(out_pairs(out)).keys())
    bones = []
    for start, (end, s_start, s_end) in out.bones.items():
        if not roles.get(start, "").startswith(("hips", "spine.", "neck.")):
            continue
        a = target.parents[target.index(end)]
        while a >= 0 and target.names[a] != start and target.names[a] not in mapped:
            a = target.parents[a]
        if a >= 0 and target.names[a] == start:
            bones.append((start, end, s_start, s_end))
    return bones


def out_pairs(out):
    return [(t, s) for t, (_, s, _) in out.bones.items()]


@pytest.fixture(scope="module")
def targets(shared_data):
    return {
        "walk skeleton": walk_skeleton(units="m"),
        "rokoko skeleton": read_bvh(shared_data / "bvh" / "ad_rokoko_jesse_dance.bvh")
        .to_motion()
        .skeleton,
    }


@pytest.mark.parametrize("name", sorted(TRUSTED_REST))
def test_every_capture_onto_other_skeletons(shared_data, targets, name):
    path = shared_data / "bvh" / name
    source = read_bvh(path).to_motion()
    ref = parse(path)  # independent reader and FK for the source's joints
    ref_index = {j.name: i for i, j in enumerate(ref.joints)}
    ref_pos = world_positions(ref)
    for label, target in targets.items():
        jm = map_joints(source.skeleton, target)
        out = retarget(source, target, jm)
        if label == "walk skeleton":  # a standing T pose (the Rokoko rest is not one)
            assert out.rest_is_pose == TRUSTED_REST[name]
        pt = positions(out.motion)
        assert np.all(np.isfinite(pt))
        lengths = np.linalg.norm(pt[:, 1:] - pt[:, target.parents[1:]], axis=-1)
        assert np.ptp(lengths, axis=0).max() < 1e-9 * max(1.0, lengths.max())
        ps = ref_pos @ out.source_rotation.T
        t_bones, s_bones = _limb_bones(jm.target_roles), _limb_bones(jm.source_roles)
        checked = []
        for role in sorted(set(t_bones) & set(s_bones)):
            (ta, tb), (sa, sb) = t_bones[role], s_bones[role]
            checked.append((role, ta, tb, sa, sb))
        trunk = _trunk_bones(out, target, jm.target_roles)
        checked += [(jm.target_roles[ta], ta, tb, sa, sb) for ta, tb, sa, sb in trunk]
        roles = {c[0].split(".")[0] for c in checked}
        assert {"upper_arm", "forearm", "thigh", "shin", "spine", "neck"} <= roles, (label, roles)
        for role, ta, tb, sa, sb in checked:
            a = pt[:, target.index(tb)] - pt[:, target.index(ta)]
            b = ps[:, ref_index[sb]] - ps[:, ref_index[sa]]
            assert np.median(bone_angles(a, b)) < 3.0, (label, role, ta, tb)
        feet = [target.index(f) for f in out.feet]
        height = np.ptp(target.rest_world()[:, 3, 1])
        rest_low = target.rest_world()[feet, 3, 1].min()
        assert abs(pt[:, feet, 1].min() - rest_low) < 1e-9 * height


def test_the_procedural_walk_onto_its_skeleton_in_metres(targets):
    """Our walk (cm) onto the same skeleton in metres: the same motion, a hundredth the size."""
    motion = walk(cycles=1)
    target = targets["walk skeleton"]
    out = retarget(motion, target, map_joints(motion.skeleton, target))
    assert out.leg_ratio == pytest.approx(0.01)
    diff = positions(out.motion) * 100 - positions(motion)
    np.testing.assert_allclose(diff - diff[:1, :1], 0, atol=1e-8)
