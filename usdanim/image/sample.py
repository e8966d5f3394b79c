"""The built-in sample picture: a clothed human figure drawn by our own code.

The figure is a union of shapes with exact signed distance functions
(capsules whose radius changes along the bone, rounded polygons), so its
mask and outline are known exactly: the mask is the set of pixel centres
with a negative distance, and :func:`figure_sdf` gives the true outline to
any precision. Its 2D joints (CMU names) are where the shapes were built
from. The pose differs from a T-pose template: arms lowered (about 45
degrees below horizontal), elbows a little bent, the right knee bent and the
legs apart; it stands on a non-uniform background (a vertical gradient, soft
blobs and grain).

Frames: figure space is measured in figure heights (sole to top of head = 1),
x to the viewer's right, y up, origin between the soles; pixels are the
picture's (x right, y down, pixel centres at +0.5). The figure faces the
viewer, so its *left* side is on the picture's right.

The JSON of the joints is ``{"joints": {"<joint name>": [x, y], ...}}`` in
picture pixels. ``Head`` is the base of the head (top of the neck);
``Neck`` is the base of the neck, between the shoulders.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from usdanim.fileio import atomic_output

__all__ = ["SampleParams", "SamplePicture", "JOINT_NAMES", "render_sample", "figure_sdf"]

JOINT_NAMES = (
    "Hips", "Spine1", "Neck", "Head",
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
    "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase",
    "LeftArm", "LeftForeArm", "LeftHand",
    "RightArm", "RightForeArm", "RightHand",
)  # fmt: skip

Colour = tuple[float, float, float]


@dataclass(frozen=True)
class SampleParams:
    """Everything that makes a variant of the sample picture (angles in degrees).

    Lengths are multipliers of average adult proportions; ``girth`` scales
    every limb and torso width; ``figure_height`` is the figure's height as a
    fraction of the picture height; ``noise`` is the standard deviation of the
    per-pixel grain (sRGB units).
    """

    width: int = 512
    height: int = 768
    seed: int = 0
    noise: float = 0.0
    figure_height: float = 0.84
    offset_x: float = 0.0
    arm_angle: tuple[float, float] = (45.0, 48.0)  # (left, right), below horizontal
    elbow_bend: tuple[float, float] = (18.0, 12.0)
    leg_spread: tuple[float, float] = (7.0, 6.0)  # from vertical, outwards
    knee_bend: tuple[float, float] = (0.0, 14.0)
    head_size: float = 1.0
    arm_length: float = 1.0
    leg_length: float = 1.0
    girth: float = 1.0
    skin: Colour = (0.93, 0.74, 0.60)
    hair: Colour = (0.30, 0.17, 0.08)
    shirt: Colour = (0.80, 0.18, 0.16)
    stripe: Colour = (0.96, 0.86, 0.30)
    pants: Colour = (0.16, 0.20, 0.45)
    shoes: Colour = (0.22, 0.13, 0.09)
    sky: Colour = (0.62, 0.76, 0.90)
    ground: Colour = (0.50, 0.66, 0.44)

    def __post_init__(self) -> None:
        if self.width < 32 or self.height < 32:
            raise ValueError("the sample picture must be at least 32x32 pixels")
        if not 0.2 <= self.figure_height <= 0.95:
            raise ValueError("figure_height must be in [0.2, 0.95]")
        if self.noise < 0:
            raise ValueError("noise must be >= 0")


@dataclass(frozen=True)
class SamplePicture:
    """A rendered sample: picture, exact mask and joints (picture pixels)."""

    image: np.ndarray  # (H, W, 3) float32 sRGB in [0, 1]
    mask: np.ndarray  # (H, W) bool, pixel centres inside the figure
    joints: dict[str, tuple[float, float]]
    params: SampleParams = field(default_factory=SampleParams)

    def joints_json(self) -> str:
        """The joints in our JSON format (deterministic text)."""
        rows = [
            f"    {json.dumps(name)}: [{round(x, 4)}, {round(y, 4)}]"
            for name, (x, y) in self.joints.items()
        ]
        return '{\n  "joints": {\n' + ",\n".join(rows) + "\n  }\n}\n"

    def save(self, picture: str | os.PathLike[str], mask: str | os.PathLike[str] | None = None,
             joints: str | os.PathLike[str] | None = None) -> None:  # fmt: skip
        """Write the picture (PNG), and optionally the mask (8-bit PNG) and joints JSON."""
        from usdanim.image.io import write_image

        write_image(picture, self.image)
        if mask is not None:
            write_image(mask, self.mask)
        if joints is not None:
            with atomic_output(joints) as tmp:
                Path(tmp).write_text(self.joints_json())


# -- exact signed distances (all in the same units as the points) --------------


def _sd_capsule(p: np.ndarray, a, b, ra: float, rb: float) -> np.ndarray:
    """Exact distance to the convex hull of two discs (centre a radius ra, b radius rb).

    In the capsule's frame (u along a->b, v across), the hull's flank is the
    common tangent line, at angle asin((ra - rb) / h) to the axis; points are
    classified by their projection on the flank's normal direction.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = b - a
    h = float(np.hypot(*axis))
    ax = axis / h
    d = p - a
    u = d @ ax
    v = np.abs(d[..., 0] * ax[1] - d[..., 1] * ax[0])
    sb = (ra - rb) / h  # sin of the flank angle
    ca = math.sqrt(max(1.0 - sb * sb, 0.0))
    k = u * ca - v * sb  # projection onto the tangent direction of the flank
    out = v * ca + u * sb - ra
    start = k < 0
    out = np.where(start, np.hypot(u, v) - ra, out)
    end = k > ca * h
    return np.where(end, np.hypot(u - h, v) - rb, out)


def _sd_polygon(p: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Exact signed distance to a simple polygon (negative inside, even-odd rule)."""
    best = np.full(p.shape[:-1], np.inf)
    inside = np.zeros(p.shape[:-1], bool)
    n = len(verts)
    for i in range(n):
        a, b = verts[i], verts[(i + 1) % n]
        e = b - a
        w = p - a
        t = np.clip((w @ e) / (e @ e), 0.0, 1.0)
        dist = np.hypot(w[..., 0] - t * e[0], w[..., 1] - t * e[1])
        best = np.minimum(best, dist)
        crosses = (a[1] > p[..., 1]) != (b[1] > p[..., 1])
        x_at = a[0] + (p[..., 1] - a[1]) * e[0] / np.where(e[1] == 0, 1e-300, e[1])
        inside ^= crosses & (p[..., 0] < x_at)
    return np.where(inside, -best, best)


def _rot(v, degrees: float) -> np.ndarray:
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


@dataclass(frozen=True)
class _Shape:
    name: str
    kind: str  # "capsule" or "polygon"
    data: tuple
    colour: str  # key of SampleParams


def _figure(params: SampleParams) -> tuple[list[_Shape], dict[str, np.ndarray]]:
    """The figure's shapes and joints in figure space (heights, y up)."""
    g, hs = params.girth, params.head_size
    joints: dict[str, np.ndarray] = {
        "Hips": np.array([0.0, 0.53]),
        "Spine1": np.array([0.0, 0.70]),
        "Neck": np.array([0.0, 0.815]),
        "Head": np.array([0.0, 0.865]),
    }
    shapes: list[_Shape] = []
    for side, sx, idx in (("Left", 1.0, 0), ("Right", -1.0, 1)):
        # legs: thigh from the hip joint, shin rotated inwards by the knee bend
        hip = np.array([sx * 0.052, 0.505])
        spread = params.leg_spread[idx]
        thigh_dir = _rot(np.array([0.0, -1.0]), sx * spread)
        knee = hip + thigh_dir * 0.235 * params.leg_length
        shin_dir = _rot(thigh_dir, -sx * params.knee_bend[idx])
        ankle = knee + shin_dir * 0.225 * params.leg_length
        toe = ankle + np.array([sx * 0.018, -0.032])
        joints[f"{side}UpLeg"], joints[f"{side}Leg"] = hip, knee
        joints[f"{side}Foot"], joints[f"{side}ToeBase"] = ankle, toe
        shapes += [
            _Shape(f"{side}Thigh", "capsule", (hip, knee, 0.056 * g, 0.040 * g), "pants"),
            _Shape(f"{side}Shin", "capsule", (knee, ankle, 0.040 * g, 0.030 * g), "pants"),
            _Shape(f"{side}Shoe", "capsule",
                   (ankle + [0, -0.012], toe + [sx * 0.03, 0.004], 0.028, 0.024), "shoes"),
        ]  # fmt: skip
    for side, sx, idx in (("Left", 1.0, 0), ("Right", -1.0, 1)):
        shoulder = np.array([sx * 0.102 * g, 0.80])
        up_dir = _rot(np.array([sx, 0.0]), -sx * params.arm_angle[idx])
        elbow = shoulder + up_dir * 0.165 * params.arm_length
        fore_dir = _rot(up_dir, -sx * params.elbow_bend[idx])
        wrist = elbow + fore_dir * 0.145 * params.arm_length
        hand_end = wrist + _rot(fore_dir, -sx * 5.0) * 0.075 * params.arm_length
        joints[f"{side}Arm"], joints[f"{side}ForeArm"], joints[f"{side}Hand"] = (
            shoulder, elbow, wrist,
        )  # fmt: skip
        shapes += [
            _Shape(f"{side}UpperArm", "capsule", (shoulder, elbow, 0.038 * g, 0.028 * g), "shirt"),
            _Shape(f"{side}ForeArm", "capsule", (elbow, wrist, 0.025 * g, 0.019 * g), "skin"),
            _Shape(f"{side}HandShape", "capsule", (wrist, hand_end, 0.021, 0.024), "skin"),
        ]
    torso = np.array(
        [[-0.100, 0.842], [0.100, 0.842], [0.108, 0.70], [0.092, 0.60], [0.105, 0.52],
         [-0.105, 0.52], [-0.092, 0.60], [-0.108, 0.70]]
    ) * [g, 1.0]  # fmt: skip
    pelvis = np.array(
        [[-0.110, 0.57], [0.110, 0.57], [0.112, 0.49], [0.0, 0.455], [-0.112, 0.49]]
    ) * [g, 1.0]  # fmt: skip
    head_bottom = joints["Head"] + [0.0, 0.042 * hs]  # the chin is at the Head joint
    head_top = joints["Head"] + [0.0, 0.085 * hs]  # the crown at 0.135 * head_size above it
    shapes = (
        [s for s in shapes if "Thigh" in s.name or "Shin" in s.name or "Shoe" in s.name]
        + [
            _Shape("Pelvis", "polygon", (pelvis, 0.012), "pants"),
            _Shape("Torso", "polygon", (torso, 0.018), "shirt"),
            _Shape("NeckShape", "capsule", (joints["Neck"] + [0, -0.02], joints["Head"] + [0, 0.02],
                                            0.026 * g, 0.024 * g), "skin"),
            _Shape("Hair", "capsule", (head_top + [0, -0.02 * hs], head_top + [0, 0.008 * hs],
                                       0.050 * hs, 0.056 * hs), "hair"),
            _Shape("HeadShape", "capsule", (head_bottom, head_top, 0.042 * hs, 0.050 * hs), "skin"),
        ]
        + [s for s in shapes if "Arm" in s.name or "Hand" in s.name]
    )  # fmt: skip
    return shapes, joints


def _shape_sdf(shape: _Shape, p: np.ndarray) -> np.ndarray:
    if shape.kind == "capsule":
        a, b, ra, rb = shape.data
        return _sd_capsule(p, a, b, ra, rb)
    verts, radius = shape.data
    return _sd_polygon(p, verts) - radius


def _pixel_box(params: SampleParams, shape: _Shape) -> tuple[int, int, int, int] | None:
    """Rows and columns (y0, y1, x0, x1) of the pixels a shape can touch, or None."""
    if shape.kind == "capsule":
        a, b, ra, rb = shape.data
        pts, r = np.array([a, b], dtype=float), max(ra, rb)
    else:
        pts, r = np.asarray(shape.data[0], dtype=float), shape.data[1]
    corners = np.array([pts.min(axis=0) - r, pts.max(axis=0) + r])
    px = np.array([_to_pixels(params, c) for c in corners])
    x0, x1 = int(np.floor(px[:, 0].min())) - 2, int(np.ceil(px[:, 0].max())) + 2
    y0, y1 = int(np.floor(px[:, 1].min())) - 2, int(np.ceil(px[:, 1].max())) + 2
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, params.width), min(y1, params.height)
    return None if x0 >= x1 or y0 >= y1 else (y0, y1, x0, x1)


def _to_figure(params: SampleParams, pixels: np.ndarray) -> tuple[np.ndarray, float]:
    """Picture pixels -> figure space, and pixels per figure height."""
    scale = params.figure_height * params.height
    sole = (params.height + scale) / 2
    cx = params.width / 2 + params.offset_x * params.width
    fx = (pixels[..., 0] - cx) / scale
    fy = (sole - pixels[..., 1]) / scale
    return np.stack([fx, fy], axis=-1), scale


def _to_pixels(params: SampleParams, point: np.ndarray) -> tuple[float, float]:
    scale = params.figure_height * params.height
    sole = (params.height + scale) / 2
    cx = params.width / 2 + params.offset_x * params.width
    return float(cx + point[0] * scale), float(sole - point[1] * scale)


def figure_sdf(params: SampleParams, pixels: np.ndarray) -> np.ndarray:
    """Signed distance (pixels, negative inside) from (..., 2) picture pixels to the figure.

    Exact outside the figure; inside it is the depth below the deepest
    shape's own outline (a lower bound of the depth below the union's outline,
    equal to it wherever that shape's outline is the figure's).
    """
    p, scale = _to_figure(params, np.asarray(pixels, dtype=np.float64))
    shapes, _ = _figure(params)
    return np.min([_shape_sdf(s, p) for s in shapes], axis=0) * scale


def render_sample(params: SampleParams | None = None) -> SamplePicture:
    """Draw the sample picture. Deterministic for given ``params`` (seeded grain)."""
    params = params or SampleParams()
    h, w = params.height, params.width
    rng = np.random.default_rng(params.seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64) + 0.5
    pix = np.stack([xx, yy], axis=-1)
    p, scale = _to_figure(params, pix)

    # background: sky-to-ground gradient, soft blobs, grain
    t = np.clip((yy / h - 0.35) / 0.5, 0.0, 1.0)[..., None]
    img = (1 - t) * np.array(params.sky) + t * np.array(params.ground)
    for _ in range(7):
        c = rng.uniform([0, 0], [w, h])
        r = rng.uniform(0.08, 0.22) * max(w, h)
        tint = rng.uniform(-0.06, 0.06)  # brightness only: no colours unique to one spot
        img += tint * np.exp(-((xx - c[0]) ** 2 + (yy - c[1]) ** 2) / (2 * r * r))[..., None]
    img += 0.03 * np.sin(xx / w * 23.0 + 2.0 * np.sin(yy / h * 9.0))[..., None]

    shapes, joints = _figure(params)
    union = np.full((h, w), np.inf)
    for shape in shapes:
        box = _pixel_box(params, shape)
        if box is None:
            continue
        y0, y1, x0, x1 = box
        sub = p[y0:y1, x0:x1]
        d = _shape_sdf(shape, sub) * scale  # pixels
        union[y0:y1, x0:x1] = np.minimum(union[y0:y1, x0:x1], d)
        cover = np.clip(0.5 - d, 0.0, 1.0)[..., None]
        colour = np.broadcast_to(np.array(getattr(params, shape.colour)), d.shape + (3,)).copy()
        if shape.colour == "shirt":
            stripes = (np.sin(sub[..., 1] * 2 * math.pi / 0.035) > 0.45)[..., None]
            colour = np.where(stripes, np.array(params.stripe), colour)
        if shape.colour in ("pants", "hair"):
            colour *= 1.0 + 0.10 * np.sin(sub[..., 0] * 900.0 + sub[..., 1] * 300.0)[..., None]
        shade = 1.0 - 0.18 * np.clip(1.0 + d / (0.03 * scale), 0.0, 1.0)[..., None]
        colour *= shade  # darker towards the shape's own outline: a drawn, rounded look
        outline = np.clip(1.5 + d, 0.0, 1.0)[..., None]  # a ~1.5 px dark line inside the edge
        colour = colour * (1 - 0.6 * outline)
        img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1 - cover) + colour * cover
    # a face: eyes and mouth, inside the head (dark dots and a line)
    head = joints["Head"]
    for ex in (-0.018, 0.018):
        eye = head + [ex, 0.072 * params.head_size]
        d = (np.hypot(p[..., 0] - eye[0], p[..., 1] - eye[1]) - 0.006) * scale
        img = (
            img * (1 - np.clip(0.5 - d, 0, 1)[..., None]) + 0.1 * np.clip(0.5 - d, 0, 1)[..., None]
        )
    mouth = head + [0.0, 0.035 * params.head_size]
    d = (np.hypot((p[..., 0] - mouth[0]) * 0.5, p[..., 1] - mouth[1]) - 0.005) * scale
    img = img * (1 - np.clip(0.5 - d, 0, 1)[..., None]) + 0.45 * np.clip(0.5 - d, 0, 1)[
        ..., None
    ] * np.array([0.8, 0.2, 0.2])
    img += rng.normal(0.0, params.noise, size=img.shape) if params.noise > 0 else 0.0
    image = np.clip(img, 0.0, 1.0).astype(np.float32)
    mask = union < 0
    pixel_joints = {name: _to_pixels(params, joints[name]) for name in JOINT_NAMES}
    return SamplePicture(image=image, mask=mask, joints=pixel_joints, params=params)
