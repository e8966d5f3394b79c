"""A generated family of drawn characters with exact ground truth, for the fit's evaluation.

:func:`family_case` draws case ``k`` (deterministic in ``k``): a front-facing
character of height 1 (figure units, y up, origin between the soles) built
from shapes with exact signed distances (capsules, rounded polygons,
ellipses), so its mask is exact (pixel centres with a negative distance) and
its 2D joints are where the shapes were built from. Over the family:

- head height 0.10-0.35 of the figure's height (a circle or an ellipse);
- limb girth 0.5-2x; bodies as cones (arms out of the body half-way up, no
  neck), boxes, blobs (ellipses) and long coats (down past the knees);
- arms from 70 degrees above to 80 below horizontal, elbows -30..70 degrees,
  legs apart 0-25 degrees, knees bent 0-40 degrees;
- flat colours, stripes, or ink outlines (a dark line inside the edge) on a
  paper background with grain;
- appended (so the numbers above stay): four stick figures (cases 50-53:
  lines 1.2-3 % of the height wide, a round head) and two figures with a leg
  kicked out sideways 45-80 degrees (54-55).

Given joints (our JSON names, the built-in template's): Hips, Neck, Head and
the arm and leg joints; the spine, clavicles and toes are not given. The
figure's left is on the picture's right.

:func:`quadruped_case` draws a four-legged animal (body, four legs, neck,
head, tail) that the two-legged template cannot represent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from usdanim.image.sample import _sd_capsule, _sd_polygon

__all__ = [
    "FAMILY_SIZE",
    "FamilyCase",
    "family_case",
    "quadruped_case",
    "fit_case",
    "BODIES",
    "STYLES",
]

BODIES = ("cone", "box", "blob", "coat")
STYLES = ("flat", "stripes", "ink")


@dataclass(frozen=True, eq=False)
class FamilyCase:
    """One drawn character: picture, exact mask and 2D joints (picture pixels)."""

    name: str
    image: np.ndarray  # (H, W, 3) float32 sRGB in [0, 1]
    mask: np.ndarray  # (H, W) bool
    joints: dict[str, tuple[float, float]]
    params: dict

    def joints_json(self) -> str:
        import json

        rows = {n: [round(x, 4), round(y, 4)] for n, (x, y) in self.joints.items()}
        return json.dumps({"joints": rows}, indent=1) + "\n"

    def save(self, folder) -> dict:
        """Write ``<name>.png``, ``<name>_mask.png``, ``<name>_joints.json``; returns the paths."""
        from pathlib import Path

        from usdanim.image.io import write_image

        folder = Path(folder)
        out = {"picture": folder / f"{self.name}.png", "mask": folder / f"{self.name}_mask.png",
               "joints": folder / f"{self.name}_joints.json"}  # fmt: skip
        write_image(out["picture"], self.image)
        write_image(out["mask"], self.mask)
        out["joints"].write_text(self.joints_json())
        return out


def _rot(v, degrees: float) -> np.ndarray:
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _sd_ellipse(p: np.ndarray, centre, axes) -> np.ndarray:
    """Approximate signed distance to an ellipse (scaled circle; exact on circles)."""
    q = (p - np.asarray(centre)) / np.asarray(axes)
    return (np.linalg.norm(q, axis=-1) - 1.0) * min(axes)


def _figure(rng: np.random.Generator, *, kick: bool = False):
    hf = float(rng.uniform(0.10, 0.35))
    g = float(rng.uniform(0.5, 2.0))
    body = BODIES[int(rng.integers(len(BODIES)))]
    below = 1.0 - hf  # chin height
    leg = 0.47 * below
    hips_y = leg + 0.03 * below
    neck_len = 0.0 if body == "cone" else 0.05 * below
    neck_y = below - neck_len
    joints = {"Hips": np.array([0.0, hips_y]), "Neck": np.array([0.0, neck_y]),
              "Head": np.array([0.0, below])}  # fmt: skip
    shapes = []  # (sdf callable, colour key)
    limb = 0.035 * g * (1.0 - 0.5 * hf)
    half = 0.10 * g * (1.0 - 0.5 * hf) + 0.02
    # legs
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        hip = np.array([sx * 0.45 * half, hips_y - 0.02 * below])
        spread = float(rng.uniform(0, 25))
        knee_bend = float(rng.uniform(0, 40))
        if kick and side == "Left":  # a leg kicked out sideways
            spread = 45.0 + 1.4 * spread
        thigh = _rot(np.array([0.0, -1.0]), sx * spread)
        knee = hip + thigh * 0.5 * leg
        shin = _rot(thigh, -sx * knee_bend * (1 if rng.uniform() < 0.5 else -1))
        ankle = knee + shin * 0.45 * leg
        toe = ankle + np.array([sx * 0.06 * (0.6 + 0.4 * g), -0.01])
        joints[f"{side}UpLeg"], joints[f"{side}Leg"], joints[f"{side}Foot"] = hip, knee, ankle
        r = 1.2 * limb
        shapes += [(lambda p, a=hip, b=knee, r=r: _sd_capsule(p, a, b, r, 0.85 * r), "legs"),
                   (lambda p, a=knee, b=ankle, r=r: _sd_capsule(p, a, b, 0.85 * r, 0.7 * r),
                    "legs"),
                   (lambda p, a=ankle, b=toe, r=r: _sd_capsule(p, a, b, 0.6 * r, 0.5 * r),
                    "shoes")]  # fmt: skip
    # torso
    top, bot = neck_y, hips_y - 0.06 * below
    if body == "cone":
        poly = np.array([[-0.25 * half, top], [0.25 * half, top], [1.5 * half, bot],
                         [-1.5 * half, bot]])  # fmt: skip
        shoulder_y = top - 0.5 * (top - bot)
        shoulder_x = 0.25 * half + 1.25 * half * 0.5 - 0.3 * limb
        shapes.append((lambda p, v=poly: _sd_polygon(p, v) - 0.01, "body"))
    elif body == "box":
        poly = np.array([[-half, top], [half, top], [half, bot], [-half, bot]])
        shoulder_y, shoulder_x = top - 0.04 * below, half - 0.5 * limb
        shapes.append((lambda p, v=poly: _sd_polygon(p, v) - 0.015, "body"))
    elif body == "blob":
        c = np.array([0.0, 0.5 * (top + bot)])
        ax = (1.15 * half, 0.5 * (top - bot) + 0.02)
        shoulder_y, shoulder_x = top - 0.2 * (top - bot), 0.8 * half
        shapes.append((lambda p, c=c, ax=ax: _sd_ellipse(p, c, ax), "body"))
    else:  # coat: down past the knees
        low = 0.45 * leg
        poly = np.array([[-half, top], [half, top], [1.5 * half, low], [-1.5 * half, low]])
        shoulder_y, shoulder_x = top - 0.04 * below, half - 0.5 * limb
        shapes.append((lambda p, v=poly: _sd_polygon(p, v) - 0.015, "body"))
    if neck_len > 0:
        shapes.append((lambda p, a=joints["Neck"] + [0, -0.02], b=joints["Head"] + [0, 0.01],
                       r=0.6 * limb + 0.01: _sd_capsule(p, a, b, r, r), "skin"))  # fmt: skip
    # arms
    arm = 0.40 * below
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        shoulder = np.array([sx * shoulder_x, shoulder_y])
        angle = float(rng.uniform(-70, 80))
        up = _rot(np.array([sx, 0.0]), -sx * angle)
        elbow = shoulder + up * 0.5 * arm
        fore = _rot(up, -sx * float(rng.uniform(-30, 70)))
        wrist = elbow + fore * 0.42 * arm
        hand = wrist + fore * 0.08 * arm
        joints[f"{side}Arm"], joints[f"{side}ForeArm"], joints[f"{side}Hand"] = (
            shoulder, elbow, wrist)  # fmt: skip
        shapes += [(lambda p, a=shoulder, b=elbow, r=limb: _sd_capsule(p, a, b, r, 0.85 * r),
                    "arms"),
                   (lambda p, a=elbow, b=wrist, r=limb: _sd_capsule(p, a, b, 0.85 * r, 0.7 * r),
                    "arms"),
                   (lambda p, a=wrist, b=hand, r=limb: _sd_capsule(p, a, b, 0.8 * r, 0.9 * r),
                    "skin")]  # fmt: skip
    # head
    ecc = float(rng.uniform(0.75, 1.1))
    hc = np.array([0.0, 1.0 - hf / 2])
    shapes.append((lambda p, c=hc, ax=(ecc * hf / 2, hf / 2): _sd_ellipse(p, c, ax), "skin"))
    params = {"head": round(hf, 3), "girth": round(g, 3), "body": body}
    if kick:
        params["pose"] = "kick"
    return shapes, joints, params


def _stick(rng: np.random.Generator):
    """A stick figure: lines of one width (1.2-3 % of the height) and a round head."""
    hf = float(rng.uniform(0.15, 0.30))
    r = float(rng.uniform(0.006, 0.015))
    below = 1.0 - hf
    leg = 0.47 * below
    hips = np.array([0.0, leg + 0.03 * below])
    neck = np.array([0.0, below - 0.04 * below])
    chin = np.array([0.0, below])
    shoulder_y = neck[1] - 0.06 * below
    joints = {"Hips": hips, "Neck": neck, "Head": chin}
    line = lambda a, b: lambda p, a=a, b=b: _sd_capsule(p, a, b, r, r)  # noqa: E731
    shapes = [(line(hips, chin), "body")]
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        spread = float(rng.uniform(5, 35))
        thigh = _rot(np.array([0.0, -1.0]), sx * spread)
        knee = hips + thigh * 0.5 * leg
        ankle = knee + _rot(thigh, -sx * float(rng.uniform(-20, 20))) * 0.48 * leg
        toe = ankle + np.array([sx * 0.05, 0.0])
        joints[f"{side}UpLeg"], joints[f"{side}Leg"], joints[f"{side}Foot"] = hips, knee, ankle
        shapes += [(line(hips, knee), "legs"), (line(knee, ankle), "legs"),
                   (line(ankle, toe), "legs")]  # fmt: skip
        shoulder = np.array([0.0, shoulder_y])
        up = _rot(np.array([sx, 0.0]), -sx * float(rng.uniform(-60, 70)))
        elbow = shoulder + up * 0.2 * below
        wrist = elbow + _rot(up, -sx * float(rng.uniform(-30, 60))) * 0.18 * below
        joints[f"{side}Arm"], joints[f"{side}ForeArm"], joints[f"{side}Hand"] = (
            shoulder + np.array([sx * 1e-3, 0.0]), elbow, wrist)  # fmt: skip
        shapes += [(line(shoulder, elbow), "arms"), (line(elbow, wrist), "arms")]
    hc = np.array([0.0, 1.0 - hf / 2])
    shapes.append((lambda p, c=hc, ax=(hf / 2, hf / 2): _sd_ellipse(p, c, ax), "skin"))
    return shapes, joints, {"head": round(hf, 3), "girth": round(r, 4), "body": "stick"}


def _quadruped(rng: np.random.Generator):
    length = float(rng.uniform(0.9, 1.2))
    body_h = float(rng.uniform(0.22, 0.32))
    leg = float(rng.uniform(0.3, 0.45))
    r = float(rng.uniform(0.04, 0.07))
    cy = leg + body_h / 2
    centre, axes = np.array([0.0, cy]), (length / 2, body_h / 2)
    shapes = [(lambda p: _sd_ellipse(p, centre, axes), "body")]
    for x in (-0.38 * length, -0.22 * length, 0.22 * length, 0.38 * length):
        a, b = np.array([x, cy]), np.array([x + rng.uniform(-0.05, 0.05), 0.0 + r])
        shapes.append((lambda p, a=a, b=b: _sd_capsule(p, a, b, r, 0.8 * r), "legs"))
    neck = np.array([0.45 * length, cy + 0.1])
    shoulder = np.array([0.35 * length, cy])
    head = neck + np.array([0.1, 0.07])
    tail0 = np.array([-0.5 * length, cy + 0.05])
    tail1 = np.array([-0.5 * length - 0.2, cy + 0.2])
    shapes += [
        (lambda p: _sd_capsule(p, shoulder, neck, 0.07, 0.06), "body"),
        (lambda p: _sd_ellipse(p, head, (0.13, 0.09)), "skin"),
        (lambda p: _sd_capsule(p, tail0, tail1, 0.04, 0.025), "legs"),
    ]
    return shapes, {}, {"body": "quadruped"}


_PALETTES = (
    {"body": (0.85, 0.25, 0.2), "legs": (0.2, 0.3, 0.6), "arms": (0.85, 0.25, 0.2),
     "skin": (0.95, 0.8, 0.65), "shoes": (0.2, 0.15, 0.1)},
    {"body": (0.3, 0.65, 0.35), "legs": (0.35, 0.3, 0.25), "arms": (0.95, 0.8, 0.65),
     "skin": (0.95, 0.8, 0.65), "shoes": (0.1, 0.1, 0.1)},
    {"body": (0.95, 0.75, 0.2), "legs": (0.55, 0.2, 0.55), "arms": (0.95, 0.75, 0.2),
     "skin": (0.75, 0.55, 0.4), "shoes": (0.6, 0.1, 0.1)},
)  # fmt: skip


def _draw(name, shapes, joints, params, rng, *, width=360, height=540, fill=0.84, style="flat"):
    scale = fill * height
    # fit the figure's width too (a T pose or a long animal)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float64) + 0.5
    sole = (height + scale) / 2
    p = np.stack([(xx - width / 2) / scale, (sole - yy) / scale], axis=-1)
    dists = [f(p) * scale for f, _ in shapes]
    union = np.min(dists, axis=0)
    mask = union < 0
    pal = _PALETTES[int(rng.integers(len(_PALETTES)))]
    img = np.ones((height, width, 3)) * np.array([0.96, 0.94, 0.88])
    img += rng.normal(0, 0.015, (height, width, 1))
    for (_, key), d in zip(shapes, dists, strict=True):
        colour = np.broadcast_to(np.array(pal[key]), d.shape + (3,)).copy()
        if style == "stripes" and key in ("body", "legs"):
            stripes = (np.sin(p[..., 1] * 2 * math.pi / 0.04) > 0.3)[..., None]
            colour = np.where(stripes, colour * 0.55 + 0.45, colour)
        cover = np.clip(0.5 - d, 0.0, 1.0)[..., None]
        img = img * (1 - cover) + colour * cover
    if style == "ink":  # a ~2.5 px dark line inside the outline, and along each part's edge
        line = np.clip(2.5 + union, 0, 1) * mask
        for d in dists:
            line = np.maximum(line, np.clip(1.5 - np.abs(d + 1.0), 0, 1) * mask)
        img = img * (1 - line[..., None]) + 0.08 * line[..., None]
    px = {
        n: (float(width / 2 + v[0] * scale), float(sole - v[1] * scale)) for n, v in joints.items()
    }
    return FamilyCase(name, np.clip(img, 0, 1).astype(np.float32), mask, px,
                      {**params, "style": style})  # fmt: skip


#: Cases 0-49: the drawn bodies above; 50-53: stick figures; 54-55: a leg kicked out.
FAMILY_SIZE = 56


def family_case(k: int) -> FamilyCase:
    """Case ``k`` of the family (deterministic; ``0 <= k < FAMILY_SIZE``)."""
    rng = np.random.default_rng(1000 + k)
    if 50 <= k < 54:
        shapes, joints, params = _stick(rng)
    else:
        shapes, joints, params = _figure(rng, kick=54 <= k < 56)
    style = STYLES[k % len(STYLES)]
    # wide poses (arms out) need a narrower figure to fit the picture
    xs = np.array([v[0] for v in joints.values()])
    fill = float(min(0.84, 0.40 / max(0.3, np.abs(xs).max() + 0.2)))
    return _draw(f"family{k:03d}", shapes, joints, params, rng, fill=fill, style=style)


def quadruped_case(k: int = 0) -> FamilyCase:
    """A drawn four-legged animal (no 2D joints)."""
    rng = np.random.default_rng(5000 + k)
    shapes, joints, params = _quadruped(rng)
    return _draw(f"quadruped{k:02d}", shapes, joints, params, rng, width=540, height=360,
                 fill=0.6, style=STYLES[k % 3])  # fmt: skip


#: The three captures of the stretch bar (``../shared/data/bvh``; the built-in template
#: itself, unfitted, tears 0.48 %, 0.54 % and 0.24 % of its edges in their worst frames).
CAPTURES = ("cmu_12_01_walk.bvh", "ad_fair1_dab.bvh", "bandai1_bow_masculinity_001.bvh")


def capture_motions(bvh_folder, every: int = 10, names=CAPTURES) -> list:
    """The captures ``names`` of ``bvh_folder``, every ``every``-th frame, as Motions."""
    from pathlib import Path

    from usdanim.bvh import read_bvh
    from usdanim.skeleton import Motion

    out = []
    for name in names:
        m = read_bvh(Path(bvh_folder) / name).to_motion()
        out.append(Motion(m.skeleton, m.rotations[::every], m.translations[::every],
                          m.frame_time * every))  # fmt: skip
    return out


def fit_case(template, mask: np.ndarray, joints2d: dict | None, weights: str, options=None,
             binding=None, heat=None):  # fmt: skip
    """A :class:`~usdanim.fit.character.FittedCharacter` for an exact mask and 2D joints (working
    pixels): the fit without texture, then the steps bind and quality. ``binding``:
    :class:`~usdanim.fit.bind.BindingOptions` (None: chosen from the template, with
    ``weights``), ``heat`` the template's :func:`~usdanim.fit.bind.pelvis_heat` for them."""
    from usdanim.app.binding import binding_options
    from usdanim.app.fit_run import finish_fit, fit_contour
    from usdanim.fit.bind import FitBinding
    from usdanim.fit.body.pipeline import fit_template
    from usdanim.fit.character import FitPicture

    loop = fit_contour(mask)
    size = (mask.shape[1], mask.shape[0])
    result = fit_template(
        template, loop.points, size, joints2d=joints2d, options=options, mask=mask
    )
    blank = np.zeros(mask.shape + (3,), np.float32)
    picture = FitPicture(rgb=blank, mask=mask, plate=blank, loops=(loop,), source="",
                         original_size=size)  # fmt: skip
    if binding is None:
        binding = binding_options(template, weights)
    return finish_fit(result, template, picture, texture=False, binding=FitBinding(binding),
                      heat=heat)  # fmt: skip
