"""An independent BVH reader and forward kinematics for tests, from first principles.

Deliberately shares no code with ``usdanim``: it tokenises the whole file, walks
the hierarchy, and computes world joint positions with scipy's ``Rotation``
(column-vector convention: ``p_world = R_parent_world · t_local + p_parent``).
Euler angles are intrinsic in the order the channels are listed (scipy's
upper-case sequences); position channels replace the OFFSET components they
name.

Also writes synthetic BVH texts (seeded) covering every rotation order,
6-channel non-root joints and several roots.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["RefJoint", "RefBvh", "parse", "world_positions", "synthetic_bvh", "ORDERS"]

ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


@dataclass
class RefJoint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str] = field(default_factory=list)
    end_site: bool = False
    first_channel: int = 0


@dataclass
class RefBvh:
    joints: list[RefJoint]
    frames: np.ndarray  # (F, C)
    frame_time: float

    def index(self, name: str) -> int:
        return [j.name for j in self.joints].index(name)


def parse(source: str | Path) -> RefBvh:
    """Parse a BVH file (or text when it contains a newline)."""
    text = source if isinstance(source, str) and "\n" in source else Path(source).read_text()
    tokens = text.split()
    pos = 0
    joints: list[RefJoint] = []
    stack: list[int] = []
    n_channels = 0
    assert tokens[pos] == "HIERARCHY"
    pos += 1
    while tokens[pos] != "MOTION":
        tok = tokens[pos]
        if tok in ("ROOT", "JOINT"):
            name = tokens[pos + 1]
            joints.append(RefJoint(name, stack[-1] if stack else -1, np.zeros(3)))
            pos += 2
        elif tok == "End":
            assert tokens[pos + 1] == "Site"
            parent = stack[-1]
            joints.append(
                RefJoint(joints[parent].name + "/End", parent, np.zeros(3), end_site=True)
            )
            pos += 2
        elif tok == "{":
            stack.append(len(joints) - 1)
            pos += 1
        elif tok == "}":
            stack.pop()
            pos += 1
        elif tok == "OFFSET":
            joints[stack[-1]].offset = np.array([float(t) for t in tokens[pos + 1 : pos + 4]])
            pos += 4
        elif tok == "CHANNELS":
            count = int(tokens[pos + 1])
            joint = joints[stack[-1]]
            joint.channels = tokens[pos + 2 : pos + 2 + count]
            joint.first_channel = n_channels
            n_channels += count
            pos += 2 + count
        else:
            raise ValueError(f"unexpected token {tok!r}")
    assert tokens[pos + 1] == "Frames:"
    n_frames = int(tokens[pos + 2])
    assert tokens[pos + 3] == "Frame" and tokens[pos + 4] == "Time:"
    frame_time = float(tokens[pos + 5])
    values = np.array([float(t) for t in tokens[pos + 6 :]])
    return RefBvh(joints, values.reshape(n_frames, n_channels), frame_time)


def world_positions(bvh: RefBvh, frames: np.ndarray | None = None) -> np.ndarray:
    """(F, J, 3) world joint positions (end sites included), BVH units, file's axes."""
    data = bvh.frames if frames is None else bvh.frames[frames]
    n = data.shape[0]
    out = np.zeros((n, len(bvh.joints), 3))
    world_rot: list[Rotation] = []
    for j, joint in enumerate(bvh.joints):
        offset = np.tile(joint.offset, (n, 1))
        rot = Rotation.identity(n)
        axes, angles = "", []
        for k, ch in enumerate(joint.channels):
            col = data[:, joint.first_channel + k]
            if ch.endswith("position"):
                offset[:, "XYZ".index(ch[0])] = col
            else:
                axes += ch[0]
                angles.append(col)
        if axes:
            rot = Rotation.from_euler(axes, np.stack(angles, axis=1), degrees=True)
        if joint.parent < 0:
            out[:, j] = offset
            world_rot.append(rot)
        else:
            parent_rot = world_rot[joint.parent]
            out[:, j] = out[:, joint.parent] + parent_rot.apply(offset)
            world_rot.append(parent_rot * rot)
    return out


def synthetic_bvh(
    *,
    orders: tuple[str, ...] = ORDERS,
    six_channel_joints: bool = False,
    roots: int = 1,
    frames: int = 40,
    frame_time: float = 1 / 30,
    seed: int = 0,
    scale: float = 1.0,
    end_sites: bool = True,
    prefix: str = "",
) -> str:
    """A seeded BVH text: per root, a chain with one joint per rotation order.

    Each joint's channels list its rotation axes in one of ``orders`` (cycled);
    with ``six_channel_joints`` every joint also has position channels whose
    values wander around its OFFSET. Values are smooth sines, up to ±80°.
    ``prefix`` starts every non-root joint name (e.g. ``"mixamorig:"``).
    """
    rng = np.random.default_rng(seed)
    lines = ["HIERARCHY"]
    channel_specs: list[list[str]] = []
    offsets: list[np.ndarray] = []
    k = 0
    name_prefix = prefix

    def chain(depth: int, prefix: str, indent: str) -> None:
        nonlocal k
        order = orders[k % len(orders)]
        name = f"{name_prefix}{prefix}J{depth}_{order}"
        k += 1
        offset = rng.normal(size=3) * 5 * scale + np.array([0, 8 * scale, 0])
        lines.append(f"{indent}JOINT {name}")
        lines.append(f"{indent}{{")
        lines.append(f"{indent}\tOFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}")
        chans = [f"{a}rotation" for a in order]
        if six_channel_joints:
            chans = ["Xposition", "Yposition", "Zposition"] + chans
        lines.append(f"{indent}\tCHANNELS {len(chans)} {' '.join(chans)}")
        channel_specs.append(chans)
        offsets.append(offset)
        if depth + 1 < len(orders):
            chain(depth + 1, prefix, indent + "\t")
        elif end_sites:
            lines.extend(
                [f"{indent}\tEnd Site", f"{indent}\t{{", f"{indent}\t\tOFFSET 0 {3 * scale} 1"]
            )
            lines.append(f"{indent}\t}}")
        lines.append(f"{indent}}}")

    for r in range(roots):
        name = f"Root{r}"
        lines += [f"ROOT {name}", "{", f"\tOFFSET {r * 40 * scale} {90 * scale} 0"]
        chans = ["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"]
        lines.append(f"\tCHANNELS 6 {' '.join(chans)}")
        channel_specs.append(chans)
        offsets.append(np.array([r * 40 * scale, 90 * scale, 0]))
        chain(0, f"R{r}", "\t")
        lines.append("}")
    t = np.arange(frames)[:, None] * frame_time
    cols = []
    for chans, offset in zip(channel_specs, offsets, strict=True):
        for ch in chans:
            freq, phase = rng.uniform(0.3, 2.0), rng.uniform(0, 2 * np.pi)
            wave = np.sin(2 * np.pi * freq * t + phase)[:, 0]
            if ch.endswith("position"):
                base = offset["XYZ".index(ch[0])]
                cols.append(base + wave * 10 * scale + t[:, 0] * 20 * scale)
            else:
                cols.append(wave * rng.uniform(10, 80))
    motion = np.stack(cols, axis=1)
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {frame_time:.8f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in motion]
    return "\n".join(lines) + "\n"
