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
    size = stage.GetPrimAtPath("/Fit").GetAttribute("usdanim:picture:workingSize").Get()
    session = RenderSession(stage, [0.0], size=(int(size[0]), int(size[1])), plate=False,
                            samples=1, lit=False)  # fmt: skip
    return session.render(0.0)[..., 3] > 0.5


def project_with_stage_camera(stage: Usd.Stage, world: np.ndarray) -> np.ndarray:
    """(N, 2) picture pixels of world points through /Picture/Camera (GfCamera frustum)."""
    size = stage.GetPrimAtPath("/Fit").GetAttribute("usdanim:picture:workingSize").Get()
    cam = UsdGeom.Camera(stage.GetPrimAtPath("/Picture/Camera")).GetCamera(Usd.TimeCode.Default())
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
