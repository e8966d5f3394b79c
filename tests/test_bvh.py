"""BVH reading, forward kinematics and writing, against independent references.

References: the figures in ../shared/data/SOURCES.md (counted independently of
our reader), an FK written here from first principles with scipy's Rotation,
and scipy's intrinsic ``from_euler``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from usdanim.bvh import (
    BvhFile,
    euler_to_quat,
    format_bvh,
    parse_bvh,
    quat_to_euler,
    read_bvh,
    write_bvh,
)

# SOURCES.md: file -> (root, joints incl. root, End Sites, rotation orders, fps, frames)
REAL_FILES = {
    "cmu_12_01_walk.bvh": ("Hips", 31, 7, {"ZYX"}, 120, 524),
    "ad_fair1_dab.bvh": ("Hips", 27, 7, {"XYZ", "YXZ"}, 30, 339),
    "ad_rokoko_jesse_dance.bvh": ("Hips", 60, 13, {"YXZ"}, 100, 1007),
    "bvhpython_test_mocapbank.bvh": ("Hips", 19, 5, {"ZXY"}, 30, 455),
    "bandai1_bow_masculinity_001.bvh": ("joint_Root", 22, 5, {"ZXY"}, 30, 70),
}


@pytest.mark.parametrize("name", sorted(REAL_FILES))
def test_real_files_parse_with_the_documented_layout(shared_data, name):
    root, n_joints, n_ends, orders, fps, frames = REAL_FILES[name]
    bvh = read_bvh(shared_data / "bvh" / name)
    assert bvh.joints[0].name == root and bvh.joints[0].parent == -1
    assert len(bvh.joints) == n_joints
    assert sum(len(j.end_sites) for j in bvh.joints) == n_ends
    assert set(bvh.rotation_orders().values()) == orders
    assert bvh.fps == pytest.approx(fps, rel=1e-4)
    assert bvh.frames.shape == (frames, sum(len(j.channels) for j in bvh.joints))
    motion = bvh.to_motion()
    assert motion.skeleton.n_joints == n_joints + n_ends
    assert bvh.to_motion(end_sites=False).skeleton.n_joints == n_joints


# -- an independent reference: text generator, tokeniser and FK from first principles --

ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
POS = ("Xposition", "Yposition", "Zposition")


def reference_fk(joints, frames):
    """World positions (F, J + tips, 3) of joints and End Sites, from raw channel values.

    ``joints``: list of dicts name/parent/offset/channels/ends (file order);
    ``frames``: (F, C). Rotations: scipy intrinsic (upper-case) in listed order;
    position channels replace the OFFSET's components.
    """
    f = frames.shape[0]
    col = 0
    world_r, world_p, out = [], [], []
    for j in joints:
        t = np.tile(np.asarray(j["offset"], float), (f, 1))
        axes, angles = "", []
        for c in j["channels"]:
            if c in POS:
                t[:, POS.index(c)] = frames[:, col]
            else:
                axes += c[0]
                angles.append(frames[:, col])
            col += 1
        local = (
            Rotation.from_euler(axes, np.stack(angles, 1), degrees=True)
            if axes
            else Rotation.identity(f)
        )
        p = j["parent"]
        if p < 0:
            r, pos = local, t
        else:
            r, pos = world_r[p] * local, world_r[p].apply(t) + world_p[p]
        world_r.append(r)
        world_p.append(pos)
        out.append(pos)
        out.extend(r.apply(np.tile(e, (f, 1))) + pos for e in j["ends"])
    return np.stack(out, axis=1)


def tokenise_bvh(text: str):
    """A plain whitespace tokeniser for the real files (no joint name has a space)."""
    tok = text.split()
    i, joints, stack = 1, [], []  # tok[0] is HIERARCHY
    while tok[i] != "MOTION":
        t = tok[i]
        if t in ("ROOT", "JOINT"):
            joints.append({"name": tok[i + 1], "parent": stack[-1] if stack else -1, "ends": []})
            stack.append(len(joints) - 1)
            i += 3
        elif t == "End":
            joints[stack[-1]]["ends"].append([float(v) for v in tok[i + 4 : i + 7]])
            i += 8
        elif t == "OFFSET":
            joints[stack[-1]]["offset"] = [float(v) for v in tok[i + 1 : i + 4]]
            i += 4
        elif t == "CHANNELS":
            n = int(tok[i + 1])
            joints[stack[-1]]["channels"] = tok[i + 2 : i + 2 + n]
            i += 2 + n
        elif t == "}":
            stack.pop()
            i += 1
        else:
            raise AssertionError(t)
    n_frames = int(tok[i + 2])
    values = np.array(tok[i + 6 :], dtype=float)
    return joints, values.reshape(n_frames, -1), float(tok[i + 5])


def generated_bvh(seed: int, *, eol="\n", frames=7):
    """A random hierarchy (seeded) and its text in a deliberately untidy layout.

    Several roots; every rotation order; non-root joints with 6 channels, with
    channel subsets and with none; End Sites; tabs, blank lines, trailing spaces,
    '.5', '1e-3'-style numbers.
    """
    rng = np.random.default_rng(seed)
    joints = []
    n_roots = 1 + seed % 3
    for r in range(n_roots):
        stack = [-1]
        for k in range(rng.integers(4, 9)):
            parent = -1 if k == 0 else int(rng.choice([i for i in stack if i >= 0]))
            order = ORDERS[(seed + len(joints)) % 6]
            kind = (seed + len(joints)) % 5
            rot = [f"{a}rotation" for a in order]
            if k == 0 or kind == 0:  # 6 channels, positions first or mixed in
                ch = list(POS) + rot if kind != 3 else rot[:1] + list(POS) + rot[1:]
                rng.shuffle(ch[:3])
            elif kind == 1:  # a subset
                ch = [rot[0], "Yposition", rot[2]]
            elif kind == 2:  # no channels at all
                ch = []
            else:
                ch = rot
            joints.append(
                {
                    "name": f"r{r}_j{len(joints)}",
                    "parent": parent,
                    "offset": rng.uniform(-20, 20, 3).round(4).tolist(),
                    "channels": ch,
                    "ends": [],
                }
            )
            stack.append(len(joints) - 1)
    has_child = {j["parent"] for j in joints}
    for i, j in enumerate(joints):
        if i not in has_child or rng.random() < 0.2:
            j["ends"].append(rng.uniform(-5, 5, 3).round(4).tolist())
    # Reorder depth first so the text nests in list order.
    order, kids = (
        [],
        {i: [k for k, j in enumerate(joints) if j["parent"] == i] for i in range(-1, len(joints))},
    )

    def visit(i):
        order.append(i)
        for k in kids[i]:
            visit(k)

    for root in kids[-1]:
        visit(root)
    remap = {old: new for new, old in enumerate(order)}
    joints = [dict(joints[i], parent=remap.get(joints[i]["parent"], -1)) for i in order]
    n_ch = sum(len(j["channels"]) for j in joints)
    values = rng.uniform(-180, 180, (frames, n_ch))
    lines = ["HIERARCHY  "]

    def emit(i, depth):
        j = joints[i]
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if j['parent'] < 0 else 'JOINT'} {j['name']}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET\t{' '.join(map(repr, j['offset']))}   ")
        if j["channels"] or i % 2:
            lines.append(f"{pad}  CHANNELS {len(j['channels'])} {' '.join(j['channels'])}")
        for k, c in enumerate(joints):
            if c["parent"] == i:
                emit(k, depth + 1)
        for e in j["ends"]:
            lines.extend(
                [
                    f"{pad}\tEnd Site",
                    f"{pad}\t{{",
                    f"{pad}\t\tOFFSET {e[0]} {e[1]} {e[2]}",
                    f"{pad}\t}}",
                    "",
                ]
            )
        lines.append(pad + "}")

    for i, j in enumerate(joints):
        if j["parent"] < 0:
            emit(i, 0)
    lines += ["MOTION", "Frames:\t" + str(frames), "Frame Time:   .04", ""]
    for row in values:
        cells = [f"{v:.6e}" if k % 3 == 0 else f"{v:.9f}" for k, v in enumerate(row)]
        cells = [c.replace("0.", ".", 1) if c.startswith("0.") else c for c in cells]
        lines.append("  ".join(cells) + " \t")
    text = eol.join(lines) + eol
    parsed_values = np.array([[float(c) for c in ln.split()] for ln in lines[-frames:]])
    return text, joints, parsed_values


def height(points: np.ndarray) -> float:
    return float(np.ptp(points.reshape(-1, 3), axis=0).max())


# -- Euler conventions ---------------------------------------------------------


@pytest.mark.parametrize("order", ORDERS + ("X", "Z", "YX", "ZY"))
def test_euler_to_quat_is_scipy_intrinsic(order):
    angles = np.random.default_rng(5).uniform(-400, 400, (50, len(order)))
    ours = Rotation.from_quat(euler_to_quat(angles, order))
    ref = Rotation.from_euler(order.upper(), angles, degrees=True)
    assert np.allclose((ours * ref.inv()).magnitude(), 0.0, atol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_quat_to_euler_inverts_scipy(order):
    rng = np.random.default_rng(6)
    angles = rng.uniform(-180, 180, (200, 3))
    angles[:40, 1] = rng.choice([-90.0, 90.0], 40)  # gimbal lock
    angles[40:60, 1] = 90.0 - 1e-7
    q = Rotation.from_euler(order, angles, degrees=True)
    back = quat_to_euler(q.as_quat(), order)
    assert np.all(np.abs(back[:, 1]) <= 90.0 + 1e-9)
    again = Rotation.from_euler(order, back, degrees=True)
    assert np.allclose((again * q.inv()).magnitude(), 0.0, atol=1e-7)


def test_rotation_channels_apply_in_listed_order():
    # Child 1 unit along y. Intrinsic Z then X: R = Rz(90) Rx(90), y -> z -> z;
    # listed X then Z: R = Rx(90) Rz(90), y -> -x -> -x.
    def tip(channels, row):
        text = (
            f"HIERARCHY\nROOT a\n{{\nOFFSET 0 0 0\nCHANNELS 2 {channels}\n"
            f"JOINT b\n{{\nOFFSET 0 1 0\n}}\n}}\nMOTION\nFrames: 1\nFrame Time: 1\n{row}\n"
        )
        return parse_bvh(text).to_motion().world_matrices()[0, 1, 3, :3]

    assert np.allclose(tip("Zrotation Xrotation", "90 90"), [0, 0, 1], atol=1e-12)
    assert np.allclose(tip("Xrotation Zrotation", "90 90"), [-1, 0, 0], atol=1e-12)
    assert np.allclose(tip("Zrotation Xrotation", "90 0"), [-1, 0, 0], atol=1e-12)
    assert np.allclose(tip("Zrotation Xrotation", "0 -90"), [0, 0, -1], atol=1e-12)


def test_position_channels_replace_the_offset_per_component():
    text = (
        "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nJOINT b\n{\nOFFSET 5 6 7\n"
        "CHANNELS 1 Yposition\n}\n}\nMOTION\nFrames: 1\nFrame Time: 1\n-2\n"
    )
    motion = parse_bvh(text).to_motion()
    assert np.allclose(motion.translations[0, 1], [5, -2, 7])
    assert np.allclose(motion.skeleton.rest_local[1, 3, :3], [5, 6, 7])


# -- generated files: our FK against the reference FK --------------------------


@pytest.mark.parametrize("seed", range(9))
@pytest.mark.parametrize("eol", ["\n", "\r\n"])
def test_generated_files_match_reference_fk(seed, eol):
    text, joints, values = generated_bvh(seed, eol=eol)
    bvh = parse_bvh(text)
    assert [j.name for j in bvh.joints] == [j["name"] for j in joints]
    assert [list(j.channels) for j in bvh.joints] == [j["channels"] for j in joints]
    assert np.array_equal(bvh.frames, values)
    assert bvh.frame_time == 0.04
    ref = reference_fk(joints, values)
    ours = bvh.to_motion().world_matrices()[..., 3, :3]
    assert np.abs(ours - ref).max() <= 1e-5 * height(ref)
    assert np.abs(ours - ref).max() < 1e-9
    assert sum(j["parent"] < 0 for j in joints) == 1 + seed % 3


def test_generated_files_cover_the_required_layouts():
    layouts = [generated_bvh(s)[1] for s in range(9)]
    joints = [j for js in layouts for j in js]
    orders = {"".join(c[0] for c in j["channels"] if "rotation" in c) for j in joints}
    assert set(ORDERS) <= orders
    assert any(j["parent"] >= 0 and len(j["channels"]) == 6 for j in joints)
    # A mixed subset, e.g. Zrotation Yposition Xrotation.
    assert any(len(j["channels"]) == 3 and "Yposition" in j["channels"] for j in joints)
    assert any(not j["channels"] for j in joints)
    assert max(sum(j["parent"] < 0 for j in js) for js in layouts) == 3


def test_tolerant_layouts():
    text = (
        "\ufeffhierarchy\r\n\r\nROOT  Hips {\r\n  offset 0 0 0 \n  channels 3 xposition "
        "YPOSITION Zposition\r  JOINT Left Arm\n{\n OFFSET .5 -1. 1e-1\n }\n}\nmotion\n"
        "frames: 2\nFrame Time:\t.5\n\n1 2 3\n\n  4\t5   6  \n\n"
    )
    bvh = parse_bvh(text)
    assert bvh.names == ("Hips", "Left Arm")
    assert bvh.joints[1].offset == (0.5, -1.0, 0.1)
    assert np.array_equal(bvh.frames, [[1, 2, 3], [4, 5, 6]])
    assert bvh.frame_time == 0.5


def test_end_site_tips_are_named_and_optional():
    text = (
        "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Zrotation\nJOINT a_end\n{\nOFFSET 1 0 0\n"
        "}\nEnd Site\n{\nOFFSET 0 1 0\n}\nEnd Site\n{\nOFFSET 0 2 0\n}\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 1\n90\n"
    )
    motion = parse_bvh(text).to_motion()
    assert motion.skeleton.names == ("a", "a_end_2", "a_end2", "a_end")
    assert list(motion.skeleton.parents) == [-1, 0, 0, 0]
    world = motion.world_matrices()[0, :, 3, :3]
    assert np.allclose(world[1], [-1, 0, 0]) and np.allclose(world[2], [-2, 0, 0])
    assert np.allclose(motion.rotations[:, 1:3], [0, 0, 0, 1])
    assert parse_bvh(text).to_motion(end_sites=False).skeleton.names == ("a", "a_end")


# -- real files: our FK against the reference FK, and write -> read ------------


@pytest.mark.parametrize("name", sorted(REAL_FILES))
def test_real_files_match_reference_fk(shared_data, name):
    path = shared_data / "bvh" / name
    joints, values, frame_time = tokenise_bvh(path.read_text(encoding="latin-1"))
    bvh = read_bvh(path)
    assert np.array_equal(bvh.frames, values) and bvh.frame_time == frame_time
    ref = reference_fk(joints, values)
    ours = bvh.to_motion().world_matrices()[..., 3, :3]
    assert np.abs(ours - ref).max() <= 1e-5 * height(ref)


@pytest.mark.parametrize("name", sorted(REAL_FILES))
def test_real_files_write_read_round_trip(shared_data, tmp_path, name):
    bvh = read_bvh(shared_data / "bvh" / name)
    motion = bvh.to_motion()
    out = write_bvh(
        BvhFile.from_motion(motion, rotation_order=bvh.rotation_orders()), tmp_path / "out.bvh"
    )
    back = read_bvh(out)
    assert back.names == bvh.names
    assert [j.rotation_order for j in back.joints] == [j.rotation_order for j in bvh.joints]
    assert [len(j.end_sites) for j in back.joints] == [len(j.end_sites) for j in bvh.joints]
    ours = back.to_motion().world_matrices()[..., 3, :3]
    ref = reference_fk(*tokenise_bvh((shared_data / "bvh" / name).read_text("latin-1"))[:2])
    assert np.abs(ours - ref).max() <= 1e-5 * height(ref)


@pytest.mark.parametrize("seed", range(6))
def test_bvh_file_round_trip_to_printed_precision(tmp_path, seed):
    text, _, _ = generated_bvh(seed)
    bvh = parse_bvh(text)
    for precision in (3, 6):
        back = read_bvh(write_bvh(bvh, tmp_path / f"p{precision}.bvh", precision=precision))
        assert [(j.name, j.parent, j.channels) for j in back.joints] == [
            (j.name, j.parent, j.channels) for j in bvh.joints
        ]
        assert np.abs(back.frames - bvh.frames).max() <= 0.5 * 10.0**-precision + 1e-12
        offsets = np.array([j.offset for j in back.joints]) - [j.offset for j in bvh.joints]
        assert np.abs(offsets).max() <= 0.5 * 10.0**-precision + 1e-12
        assert back.frame_time == bvh.frame_time


@pytest.mark.parametrize("seed", range(6))
def test_motion_round_trip(seed):
    text, joints, values = generated_bvh(seed)
    motion = parse_bvh(text).to_motion()
    for order in ("ZYX", "XZY"):
        bvh = BvhFile.from_motion(motion, rotation_order=order)
        back = parse_bvh(format_bvh(bvh, precision=6)).to_motion()
        assert sorted(back.skeleton.names) == sorted(motion.skeleton.names)
        idx = [back.skeleton.names.index(n) for n in motion.skeleton.names]
        d = (
            Rotation.from_quat(back.rotations[:, idx].reshape(-1, 4))
            * Rotation.from_quat(motion.rotations.reshape(-1, 4)).inv()
        )
        assert d.magnitude().max() < 1e-7  # 3 angles × 0.5e-6 degrees
        assert np.abs(back.translations[:, idx] - motion.translations).max() <= 0.5e-6 + 1e-12
        # Position channels exactly where a translation varies (plus the roots).
        moving = {
            j["name"] for j in joints if j["parent"] < 0 or any(c in POS for c in j["channels"])
        }
        assert {j.name for j in bvh.joints if j.has_position} == moving
        assert {j.rotation_order for j in bvh.joints} == {order}
        ref = reference_fk(joints, values)
        ours = back.world_matrices()[..., 3, :3][:, idx]
        assert np.abs(ours - ref).max() <= 1e-5 * height(ref)


def test_from_motion_positions_option_and_orders_mapping():
    text, joints, _ = generated_bvh(4)
    motion = parse_bvh(text).to_motion()
    every = BvhFile.from_motion(motion, positions="all")
    assert all(j.has_position for j in every.joints)
    roots = BvhFile.from_motion(motion, positions="root")
    assert {j.name for j in roots.joints if j.has_position} == {
        j["name"] for j in joints if j["parent"] < 0
    }
    first = joints[1]["name"]
    mapped = BvhFile.from_motion(motion, rotation_order={first: "yxz"})
    assert mapped.joints[mapped.names.index(first)].rotation_order == "YXZ"
    assert mapped.joints[0].rotation_order == "ZXY"
    with pytest.raises(ValueError, match="permutation"):
        BvhFile.from_motion(motion, rotation_order="XXY")


def test_write_is_atomic(tmp_path, monkeypatch):
    bvh = parse_bvh(generated_bvh(1)[0])
    target = tmp_path / "out.bvh"
    target.write_text("old")

    def boom(self, data):
        raise OSError("disk full")

    monkeypatch.setattr(type(target), "write_bytes", boom)
    with pytest.raises(OSError):
        write_bvh(bvh, target)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bvh"]


@pytest.mark.parametrize("eol", ["\n", "\r\n", "\r"])
def test_checked_path_reads_the_same_values_as_the_fast_path(monkeypatch, eol):
    from usdanim.bvh import reader

    text, _, values = generated_bvh(2, eol=eol, frames=40)
    fast = parse_bvh(text).frames
    monkeypatch.setattr(reader, "_fast_rows", lambda *a: None)
    checked = parse_bvh(text).frames
    assert np.array_equal(fast, values) and np.array_equal(checked, values)


def test_writer_refuses_names_other_readers_cannot_split():
    bvh = parse_bvh(
        "HIERARCHY\nROOT Left Arm\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 1\nFrame Time: 1\n\n"
    )
    assert bvh.names == ("Left Arm",) and bvh.frames.shape == (1, 0)
    with pytest.raises(ValueError, match="without spaces"):
        format_bvh(bvh)
