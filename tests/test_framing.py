"""Framing the whole take (issue 13, item 2): the shot camera keeps the character in view.

The character is the sample picture cropped to its mask's bounding box, so
the crop touches it on all four sides, fitted, and animated with three
shared captures. What is checked, and by whom:

- every frame: the Body skinned by ``UsdSkel.BakeSkinning`` and projected
  through ``/Picture/ShotCamera``'s own ``GfCamera`` frustum lies inside the
  view, at least one pixel from its border;
- rendered frames (default render, transparent, no plate): no character
  pixel on the image's border rows and columns;
- ``frame="picture"`` renders through ``/Picture/Camera`` at the picture's
  size with the plate composited pixel for pixel, as before.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from conftest import REPO
from fit_cases import TEMPLATE
from fit_family import CAPTURES  # the three captures of the stretch bar
from pxr import Gf, Usd, UsdGeom, UsdSkel

from usdanim import names


@pytest.fixture(scope="module")
def tight_character(tmp_path_factory):
    """The sample picture cropped to its mask's bounding box, fitted by ``usdanim fit``."""
    from usdanim.cli import main

    folder = tmp_path_factory.mktemp("tight")
    samples = REPO / "samples"
    picture = cv2.imread(str(samples / "picture.png"), cv2.IMREAD_UNCHANGED)
    mask = cv2.imread(str(samples / "picture_mask.png"), cv2.IMREAD_UNCHANGED)
    m = (mask[..., 0] if mask.ndim == 3 else mask) > 127
    ys, xs = np.nonzero(m)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    cv2.imwrite(str(folder / "tight.png"), picture[y0:y1, x0:x1])
    cv2.imwrite(str(folder / "tight_mask.png"), mask[y0:y1, x0:x1])
    joints = json.loads((samples / "picture_joints.json").read_text())
    joints["joints"] = {k: [v[0] - x0, v[1] - y0] for k, v in joints["joints"].items()}
    (folder / "tight_joints.json").write_text(json.dumps(joints))
    out = folder / "character.usda"
    argv = ["fit", "--image", folder / "tight.png", "--mask", folder / "tight_mask.png",
            "--joints", folder / "tight_joints.json", "--template", TEMPLATE,
            "-o", out, "-q"]  # fmt: skip
    assert main([str(a) for a in argv]) == 0
    return out, (x1 - x0, y1 - y0)


@pytest.fixture(scope="module")
def animated(tight_character, shared_data, tmp_path_factory):
    from usdanim.app.animate import AnimateOptions, animate

    character, _ = tight_character
    folder = tmp_path_factory.mktemp("takes")
    bvhs = [shared_data / "bvh" / name for name in CAPTURES]
    result = animate(character, bvhs, folder, AnimateOptions(fps=30), suffix=".usda")
    return result.outputs


def _inside_margin(stage_path) -> float:
    """Smallest gap of the skinned Body to the shot's border, as a share of the window side."""
    stage = Usd.Stage.Open(str(stage_path))
    times = np.arange(stage.GetStartTimeCode(), stage.GetEndTimeCode() + 0.5)
    root = UsdSkel.Root(stage.GetPrimAtPath("/Character"))
    assert UsdSkel.BakeSkinning(root, Gf.Interval(float(times[0]), float(times[-1])))
    camera = UsdGeom.Camera(stage.GetPrimAtPath(f"{names.PICTURE_PATH}/{names.SHOT_CAMERA_NAME}"))
    frustum = camera.GetCamera(Usd.TimeCode.Default()).frustum
    assert frustum.GetProjectionType() == Gf.Frustum.Orthographic
    view = np.array(frustum.ComputeViewMatrix())
    window = frustum.GetWindow()
    lo, hi = np.array(window.GetMin()), np.array(window.GetMax())
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Character/Body"))
    smallest = np.inf
    for t in times:
        p = np.array(mesh.GetPointsAttr().Get(float(t)), dtype=np.float64)
        eye = np.c_[p, np.ones(len(p))] @ view  # row vectors: camera space
        frac = (eye[:, :2] - lo) / (hi - lo)  # orthographic: the window is camera x, y
        smallest = min(smallest, float(np.minimum(frac, 1 - frac).min()))
    return smallest


@pytest.mark.parametrize("which", range(len(CAPTURES)), ids=CAPTURES)
def test_the_whole_character_stays_in_the_shot(animated, which):
    path = animated[which]
    stage = Usd.Stage.Open(str(path))
    assert stage.GetPrimAtPath(f"{names.PICTURE_PATH}/{names.SHOT_CAMERA_NAME}").IsA(UsdGeom.Camera)
    margin = _inside_margin(path)
    print(f"{CAPTURES[which]}: smallest gap to the shot's border {margin:.3%} of its width")
    assert margin > 0.0


@pytest.mark.parametrize("which", range(len(CAPTURES)), ids=CAPTURES)
def test_default_render_never_touches_the_border(animated, tight_character, which):
    from usdanim.usd.render_stage import RenderSession

    path = animated[which]
    stage = Usd.Stage.Open(str(path))
    start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    times = [float(t) for t in np.unique(np.round(np.linspace(start, end, 8)))]
    session = RenderSession(stage, times, plate=False, samples=1)
    assert session.camera_label == f"{names.PICTURE_PATH}/{names.SHOT_CAMERA_NAME}"
    w, h = session.size
    pw, ph = tight_character[1]
    assert w >= pw and h >= ph and (w, h) != (pw, ph)  # the shot is wider than the tight crop
    for t in times:
        alpha = session.render(t)[..., 3]
        border = np.concatenate([alpha[0], alpha[-1], alpha[:, 0], alpha[:, -1]])
        assert border.max() == 0.0, (CAPTURES[which], t)


def test_frame_picture_keeps_the_pictures_framing(animated, tight_character):
    from usdanim.usd.render_stage import RenderSession

    stage = Usd.Stage.Open(str(animated[0]))
    t = stage.GetStartTimeCode()
    session = RenderSession(stage, [t], frame="picture", samples=1, transparent=False)
    assert session.camera_label == f"{names.PICTURE_PATH}/{names.PICTURE_CAMERA_NAME}"
    assert session.size == tight_character[1]
    plate = session.background
    assert plate is not None and plate.shape[:2] == tight_character[1][::-1]
    rgba = session.render(t)
    alpha = RenderSession(stage, [t], frame="picture", samples=1, plate=False).render(t)[..., 3]
    bare = alpha == 0
    assert bare.any() and (alpha > 0).any()
    # Where the character is not drawn, the picture's own plate shows, pixel for pixel.
    assert np.allclose(rgba[bare, :3], plate[bare, :3], atol=1e-6)
