"""Helpers for the fitted-stage tests: pictures on disk, and what OpenUSD sees in a stage.

Everything measured on a written stage goes through OpenUSD's own readers
(``UsdGeom.Camera.GetCamera()``'s frustum, ``UsdSkel`` queries) or through the
project's raster rendering the stage through its ``/Picture/Camera``, never
through the fit's in-memory results.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from conftest import REPO
from pxr import Usd, UsdGeom
from usdskel_eval import skeleton_query, world_positions

from usdanim import names

TEMPLATE = REPO / "samples" / "template.usda"  # the built-in template at 10k vertices


def write_sample(folder: Path, **params) -> dict[str, Path]:
    """The built-in sample picture (usdanim.image.sample) with its exact mask and joints."""
    from usdanim.image.sample import SampleParams, render_sample

    sample = render_sample(SampleParams(**params))
    files = {k: folder / f"sample_{k}" for k in ("picture.png", "mask.png", "joints.json")}
    sample.save(files["picture.png"], files["mask.png"], files["joints.json"])
    return {"picture": files["picture.png"], "mask": files["mask.png"],
            "joints": files["joints.json"], "sample": sample}  # fmt: skip


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sum(a & b) / np.sum(a | b))


def seen_through_camera(stage_path) -> np.ndarray:
    """(H, W) bool: the stage rendered through /Picture/Camera (no plate), alpha > 0.5."""
    from usdanim.usd.render_stage import RenderSession
    from usdanim.usd.stage import open_stage

    stage = open_stage(stage_path)
    size = stage.GetPrimAtPath(names.FIT_PATH).GetAttribute("usdanim:picture:workingSize").Get()
    session = RenderSession(stage, [0.0], size=(int(size[0]), int(size[1])), plate=False,
                            samples=1, lit=False)  # fmt: skip
    return session.render(0.0)[..., 3] > 0.5


def project_with_stage_camera(stage: Usd.Stage, world: np.ndarray) -> np.ndarray:
    """(N, 2) picture pixels of world points through /Picture/Camera (GfCamera frustum)."""
    size = stage.GetPrimAtPath(names.FIT_PATH).GetAttribute("usdanim:picture:workingSize").Get()
    cam = UsdGeom.Camera(stage.GetPrimAtPath(f"{names.PICTURE_PATH}/Camera")).GetCamera(
        Usd.TimeCode.Default()
    )
    frustum = cam.frustum
    m = np.array(frustum.ComputeViewMatrix()) @ np.array(frustum.ComputeProjectionMatrix())
    p = np.c_[np.asarray(world, dtype=np.float64), np.ones(len(world))] @ m
    ndc = p[:, :2] / p[:, 3:4]
    return np.c_[(ndc[:, 0] + 1) / 2 * size[0], (1 - ndc[:, 1]) / 2 * size[1]]


def stage_joint_pixels(stage_path) -> dict[str, np.ndarray]:
    """Joint name -> pixel of the stage's Skeleton (UsdSkel) seen through its camera."""
    from usdanim.usd.stage import open_stage

    stage = open_stage(stage_path)
    query = skeleton_query(stage)
    world = world_positions(query, [Usd.TimeCode.Default().GetValue()])[0]
    names = list(query.GetPrim().GetAttribute("usdanim:originalJointNames").Get())
    px = project_with_stage_camera(stage, world)
    return dict(zip(names, px, strict=True))


def joint_error(stage_path, joints: dict, mask: np.ndarray) -> float:
    """Mean distance of the stage's joints to ``joints`` (pixels), over the mask's height."""
    seen = stage_joint_pixels(stage_path)
    err = [np.linalg.norm(seen[n] - np.asarray(xy, dtype=np.float64)) for n, xy in joints.items()]
    return float(np.mean(err)) / float(np.ptp(np.argwhere(mask)[:, 0]))


# -- synthetic ground truth: the built-in template re-proportioned and re-posed ----------

#: Limb lengths (+-20 %): the local offset of these joints (the bone ending at them) scaled.
LENGTHS = {
    "LeftForeArm": 1.2, "LeftHand": 1.2, "RightForeArm": 1.2, "RightHand": 1.2,  # arms +20 %
    "LeftLeg": 0.85, "LeftFoot": 0.85, "RightLeg": 0.85, "RightFoot": 0.85,  # legs -15 %
    "Neck": 0.8,
}  # fmt: skip
#: Girth (+-30 %): distances of the skin from these joints' bones scaled.
GIRTH = {
    "Hips": 1.3, "LowerBack": 1.3, "Spine": 1.3, "Spine1": 1.25,  # torso +30 %
    "LeftArm": 0.7, "LeftForeArm": 0.75, "RightArm": 0.7, "RightForeArm": 0.75,  # arms -30 %
    "LeftUpLeg": 1.2, "RightUpLeg": 1.2, "LeftLeg": 1.1, "RightLeg": 1.1,
}  # fmt: skip
#: The pose: local turns about the view axis z (degrees), arms lowered, legs apart.
TURNS = {
    "LeftArm": -40.0, "LeftForeArm": 20.0, "RightArm": 45.0, "RightForeArm": -10.0,
    "LeftUpLeg": 8.0, "RightUpLeg": -6.0, "RightLeg": -12.0,
}  # fmt: skip
#: The joints given to the fit, as a COCO-style annotation would (no hands' fingers).
GIVEN = (
    "Head",
    "Neck",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "RightArm",
    "RightForeArm",
    "RightHand",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
)


def _nearest_on_bones(points, joints, parents, bone):
    """(V, 3) nearest point of each point on bone ``bone``'s segments (to each child)."""
    kids = np.flatnonzero(parents == bone)
    a = joints[bone]
    if not len(kids):
        return np.broadcast_to(a, points.shape)
    best, foot = np.full(len(points), np.inf), np.zeros_like(points)
    for c in kids:
        ab = joints[c] - a
        den = float(ab @ ab)
        u = np.clip((points - a) @ ab / den, 0, 1) if den > 0 else np.zeros(len(points))
        q = a + u[:, None] * ab
        d = np.linalg.norm(points - q, axis=1)
        better = d < best
        best[better], foot[better] = d[better], q[better]
    return foot


def truth_character(template, *, lengths=None, girth=None, turns=None):
    """The template re-proportioned and re-posed: ``(points (V, 3), joints (J, 3))``, metres.

    Girth: each vertex moves away from (or towards) its bones, ``v + Σ_b w_b (g_b - 1)
    (v - foot_b(v))`` with ``foot_b`` its nearest point on bone b (in 3D, so depth
    scales like width). Lengths: the joints' local offsets scaled, the mesh
    following by linear blend skinning. Pose: local turns about z, skinned again.
    Written here from the template's arrays only (not from the fitting code).
    """
    from usdanim.skeleton import compose, local_to_world
    from usdanim.skinning import skin_points, skinning_matrices

    lengths = LENGTHS if lengths is None else lengths
    girth = GIRTH if girth is None else girth
    turns = TURNS if turns is None else turns
    sk = template.skeleton
    names = list(sk.names)
    par = np.asarray(sk.parents)
    pts = np.array(template.points, dtype=np.float64)
    joints = template.joint_positions()
    idx, wts = template.joint_indices, template.joint_weights
    shift = np.zeros_like(pts)
    for name, g in girth.items():
        b = names.index(name)
        w = np.sum(np.where(idx == b, wts, 0.0), axis=1)
        sel = w > 0
        foot = _nearest_on_bones(pts[sel], joints, par, b)
        shift[sel] += w[sel, None] * (g - 1.0) * (pts[sel] - foot)
    pts = pts + shift
    local = np.array(sk.rest_local)
    for name, f in lengths.items():
        local[names.index(name), 3, :3] *= f
    rest = local_to_world(local, par)
    pts = skin_points(pts, idx, wts, skinning_matrices(template.bind_world, rest))
    posed_local = local.copy()
    for name, deg in turns.items():
        j = names.index(name)
        half = np.radians(deg) / 2
        posed_local[j] = compose(np.array([0, 0, np.sin(half), np.cos(half)]), local[j, 3, :3])
    posed = local_to_world(posed_local, par)
    pts = skin_points(pts, idx, wts, skinning_matrices(rest, posed))
    return pts, posed[:, 3, :3]


def picture_camera_for(points, width: int, height: int, fill: float = 0.86):
    """A PictureCamera seeing ``points`` centred, filling ``fill`` of the picture."""
    from usdanim.camera import PictureCamera

    lo, hi = points.min(axis=0), points.max(axis=0)
    s = max(float(hi[1] - lo[1]) / (fill * height), float(hi[0] - lo[0]) / (fill * width))
    return PictureCamera(width, height, s, ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2))


def render_truth(template, points, camera, folder: Path, joints=None, given=GIVEN,
                 matte: bool = False) -> dict:  # fmt: skip
    """Render ``points`` (with the template's topology) through ``camera`` with our raster:
    the picture (lit, 3x3 supersampled, over a background), the exact mask (pixel centres
    covered, the raster's rule) and a joints JSON of ``given``. Returns the file paths.
    With ``matte`` the mask file is instead the soft coverage matte (the alpha of an
    unlit 4x4-supersampled render, 8-bit); ``mask_array`` stays the exact mask."""
    import json
    from dataclasses import replace

    from usdanim.color import linear_to_srgb, srgb_to_linear
    from usdanim.image.io import write_image
    from usdanim.usd.picture import define_picture_camera
    from usdanim.usd.render_stage import RenderSession
    from usdanim.usd.stage import new_stage
    from usdanim.usd.template_io import author_template

    stage = new_stage()
    author_template(stage, replace(template, points=points))
    define_picture_camera(stage, camera)
    size = (camera.width, camera.height)
    rgba = RenderSession(stage, [0.0], size=size, plate=False, samples=3).render(0.0)
    alpha = RenderSession(stage, [0.0], size=size, plate=False, samples=1, lit=False).render(0.0)
    mask = alpha[..., 3] > 0.5
    v = (np.arange(camera.height) + 0.5)[:, None, None] / camera.height
    background = srgb_to_linear(
        (1 - v) * np.array([0.55, 0.7, 0.9]) + v * np.array([0.45, 0.6, 0.4])
    )
    linear = rgba[..., :3] + (1 - rgba[..., 3:4]) * background
    files = {"picture": folder / "truth.png", "mask": folder / "truth_mask.png", "mask_array": mask}
    write_image(files["picture"], linear_to_srgb(np.clip(linear, 0, 1)))
    if matte:
        cover = RenderSession(stage, [0.0], size=size, plate=False, samples=4, lit=False)
        write_image(files["mask"], np.clip(cover.render(0.0)[..., 3], 0, 1))
    else:
        write_image(files["mask"], mask)
    if joints is not None:
        names = list(template.skeleton.names)
        px = camera.world_to_pixel(joints)
        data = {"joints": {n: [float(px[names.index(n), 0]), float(px[names.index(n), 1])]
                           for n in given}}  # fmt: skip
        files["joints"] = folder / "truth_joints.json"
        files["joints"].write_text(json.dumps(data, indent=1))
    return files


def coco_skier(shared_data: Path) -> tuple[Path, int, int, np.ndarray]:
    """The COCO skier (image 785): its folder, picture width and height, and its
    person's polygon segmentation rasterised as an (H, W) bool mask."""
    import json

    import cv2

    folder = shared_data / "pictures" / "coco_000000000785"
    data = json.loads((folder / "test_coco.json").read_text())
    image = next(im for im in data["images"] if im["file_name"] == "000000000785.jpg")
    w, h = image["width"], image["height"]
    person = next(a for a in data["annotations"] if a["image_id"] == image["id"])
    mask = np.zeros((h, w), np.uint8)
    for poly in person["segmentation"]:
        pts = np.round(np.asarray(poly).reshape(-1, 2) * 16).astype(np.int32)
        cv2.fillPoly(mask, [pts], 1, shift=4)
    return folder, w, h, mask > 0
