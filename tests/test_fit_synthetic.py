"""``usdanim fit`` against synthetic ground truth: pictures of a known 3D character.

The truth is the built-in template re-proportioned (limb lengths +-20 %,
girth +-30 %, by :func:`fit_cases.truth_character`) and re-posed, rendered
with our raster into a picture, its exact mask (pixel centres covered) and
its 2D joints. The fit runs through the command line; every score is taken
on the WRITTEN stage: its character rendered through its ``/Picture/Camera``
(alpha > 0.5) against the true mask, its Skeleton (UsdSkel) seen through
that camera (GfCamera) against the true joints, its Body points against
the true 3D points from the side.
"""

from __future__ import annotations

import numpy as np
import pytest
from fit_cases import (
    GIRTH,
    LENGTHS,
    TEMPLATE,
    TURNS,
    iou,
    joint_error,
    picture_camera_for,
    project_with_stage_camera,
    render_truth,
    seen_through_camera,
    truth_character,
)

pytestmark = pytest.mark.slow  # whole commands end to end (pyproject markers)

W, H = 800, 800
THIN = {k: 2.0 - v for k, v in GIRTH.items()}  # the opposite girths (torso -30 %, arms +30 %)
SHORT = {k: 2.0 - v for k, v in LENGTHS.items()}  # arms -20 %, legs +15 %
#: Far wider than the template everywhere (bulky clothes): the fit's girth step acts.
BULKY = dict.fromkeys(["Hips", "LowerBack", "Spine", "Spine1", "LeftArm", "LeftForeArm",
                       "RightArm", "RightForeArm", "LeftUpLeg", "RightUpLeg", "LeftLeg",
                       "RightLeg"], 1.9)  # fmt: skip


@pytest.fixture(scope="module")
def template():
    from usdanim.app.template import load_template

    return load_template(TEMPLATE)


def _fit(run_cli, folder, files, *extra):
    out = folder / "fit.usda"
    args = ["fit", "--image", files["picture"], "--mask", files["mask"], "--template", TEMPLATE]
    if "joints" in files:
        args += ["--joints", files["joints"]]
    r = run_cli(*args, *extra, "-o", out)
    assert r.code == 0, r.err
    return out


def _side_view(template, truth, camera, stage_path):
    """Side-view (depth, height) silhouettes of the truth, the fit and the fit without its
    thickness step, all in the truth's world; returns IoUs and row-width errors."""
    from usdanim.camera import PictureCamera
    from usdanim.fit.raster import template_mask
    from usdanim.usd.fit_stage import read_fit_record

    stored = read_fit_record(stage_path)
    cam_f = stored.picture.camera
    k = camera.meters_per_pixel / cam_f.meters_per_pixel

    def to_truth(p):  # the fit's world -> the truth's, through the picture's pixels
        xy = camera.pixel_to_world(cam_f.world_to_pixel(p))
        return np.c_[xy, (p[:, 2] - cam_f.plane_z) * k + camera.plane_z]

    fitted = to_truth(stored.fitted_points)
    flat = to_truth(np.c_[stored.fitted_points[:, :2], stored.template.points[:, 2]])
    side = [np.c_[p[:, 2], p[:, 1], p[:, 0]] for p in (truth, fitted, flat)]
    lo, hi = np.vstack(side[:2]).min(0), np.vstack(side[:2]).max(0)
    s = (hi[1] - lo[1]) / 700
    cam = PictureCamera(int((hi[0] - lo[0]) / s) + 40, 740, s,
                        ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2))  # fmt: skip
    masks = [template_mask(p, template.faces, cam) for p in side]
    widths = [m.sum(axis=1) for m in masks]
    rows = widths[0] > 0
    err = [np.abs(w - widths[0])[rows].mean() / widths[0][rows].mean() for w in widths[1:]]
    ratios = dict(zip(stored.bone_names, stored.bone_ratio, strict=True))
    return iou(masks[0], masks[1]), iou(masks[0], masks[2]), err[0], err[1], ratios


@pytest.mark.parametrize(
    "label, lengths, girth",
    [
        ("long arms, thick torso", LENGTHS, GIRTH),
        ("short arms, thin torso", SHORT, THIN),
    ],  # fmt: skip
)
def test_reproportioned_reposed_character(template, run_cli, tmp_path, label, lengths, girth):
    truth, joints = truth_character(template, lengths=lengths, girth=girth)
    camera = picture_camera_for(truth, W, H)
    files = render_truth(template, truth, camera, tmp_path, joints=joints)
    out = _fit(run_cli, tmp_path, files)
    mask = files["mask_array"]
    score = iou(seen_through_camera(out), mask)
    px = camera.world_to_pixel(joints)
    every = {n: px[j] for j, n in enumerate(template.skeleton.names)}
    err = joint_error(out, every, mask)
    side_fit, side_flat, depth_fit, depth_flat, ratios = _side_view(template, truth, camera, out)
    shown = ", ".join(f"{n} {girth[n]:.2f}->{ratios[n]:.2f}" for n in ("Spine", "LeftArm",
                      "LeftUpLeg") if n in ratios)  # fmt: skip
    print(f"\n{label}: IoU {score:.4f} through the stage's camera; mean joint error "
          f"{err:.2%} of the height (all {len(every)} joints); side view (thickness): IoU "
          f"{side_fit:.3f} (without step 7: {side_flat:.3f}), mean depth-width error "
          f"{depth_fit:.1%} (without: {depth_flat:.1%}); true girth -> fitted D'/D: "
          f"{shown}")  # fmt: skip
    assert score >= 0.97
    assert err <= 0.02
    assert side_fit > side_flat and depth_fit < depth_flat  # step 7 moves depth the right way


@pytest.mark.parametrize("label, girth", [("girth +-30 %", GIRTH), ("bulky x1.9", BULKY)])
def test_fitted_character_moves_like_the_truth(template, run_cli, tmp_path, label, girth):
    """The fitted character, re-posed by OpenUSD (UsdSkel.BakeSkinning of the written
    stage with a new SkelAnimation), against the true character re-posed the same way:
    both arms turned a further 45 degrees down about the view axis, which brings the
    shoulders and armpits into play (front silhouettes through the picture camera, IoU).
    The truth moves with the template's own weights, so the fit is compared bound with
    them too (the record's binding options edited, ``fit --from``): measured 0.994 and
    0.994 (this test's bar was 0.95 when it said 0.972 and 0.975, and 0.950 for the first
    with the left elbow bent 60 degrees more as well). Bound as ``usdanim fit`` binds it (the
    output binding and blend joints, which spread the shoulders' bend over 12 cm where
    the truth's weights bend it sharply): 0.909 and 0.969. The bulky truth is far wider
    than the template, so the fit's girth step (usdanim.fit.body.girth) must act:
    checked in its log."""
    from pxr import Usd, UsdSkel
    from template_helpers import author_pose, baked_points, flattened

    from usdanim import names as n
    from usdanim.fit.raster import template_mask
    from usdanim.motion.blend import fill_blends
    from usdanim.motion.quat import matrix_quats
    from usdanim.render.raster import EMPTY, zbuffer
    from usdanim.skeleton import compose
    from usdanim.usd.template_io import read_template

    truth, joints = truth_character(template, girth=girth)
    camera = picture_camera_for(truth, W, H)
    files = render_truth(template, truth, camera, tmp_path, joints=joints)
    out = tmp_path / "fit.usda"
    r = run_cli("fit", "--image", files["picture"], "--mask", files["mask"], "--joints",
                files["joints"], "--template", TEMPLATE, "-o", out, "-v")  # fmt: skip
    assert r.code == 0, r.err
    assert girth is not BULKY or "girth adapted" in r.err
    own_weights = tmp_path / "own_weights.usda"  # beside the fit's files
    edit = Usd.Stage.Open(str(out))
    record = edit.GetPrimAtPath(n.FIT_PATH)
    record.GetAttribute(n.ATTR_BINDING_OUTPUT).Set(False)
    record.GetAttribute(n.ATTR_BINDING_BLEND_DRIVERS).Set([])
    edit.GetRootLayer().Export(str(own_weights))
    again = tmp_path / "again.usda"
    assert run_cli("fit", "--from", own_weights, "-o", again, "-q").code == 0
    extra = {"LeftArm": -45.0, "RightArm": 45.0}
    turns = {k: TURNS.get(k, 0.0) + extra.get(k, 0.0) for k in {*TURNS, *extra}}
    moved, _ = truth_character(template, girth=girth, turns=turns)
    want = template_mask(moved, template.faces, camera)

    def reposed(path) -> float:
        stage = flattened(path)
        skel = UsdSkel.Skeleton(next(p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)))
        local = np.array(skel.GetRestTransformsAttr().Get(), dtype=np.float64)
        names = [str(j).rsplit("/", 1)[-1] for j in skel.GetJointsAttr().Get()]
        for name, deg in extra.items():  # a turn about z before the joint's own rotation
            c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
            turn = np.array([[c, s, 0, 0], [-s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
            j = names.index(name)
            rotation = local[j].copy()
            rotation[3, :3] = 0
            local[j, :3, :3] = (turn @ rotation)[:3, :3]
        fitted = read_template(path).skeleton
        if fitted.blends:  # they turn by their share of their drivers' turns, as animated
            rot, tra = fill_blends(fitted, matrix_quats(local[:, :3, :3])[None],
                                   local[None, :, 3, :3])  # fmt: skip
            rows = [b.joint for b in fitted.blends]
            local[rows] = compose(rot[0, rows], tra[0, rows])
        author_pose(stage, local, 1.0)
        px = project_with_stage_camera(stage, baked_points(stage, 1.0))
        got = (zbuffer(px, np.zeros(len(px)), template.faces, W, H) != EMPTY).reshape(H, W)
        return iou(got, want)

    score, bound = reposed(again), reposed(out)
    still = iou(want, template_mask(truth, template.faces, camera))  # how much it moved
    print(f"\n{label}, re-posed (arms down 45 deg): IoU {score:.4f} against the truth "
          f"re-posed with the template's weights ({bound:.4f} with the output binding and "
          f"blend joints; the truth against itself in the picture pose: {still:.3f})")  # fmt: skip
    assert score >= 0.97
    assert bound >= 0.89


@pytest.fixture(scope="module")
def own(template, tmp_path_factory):
    """The template fitted to its own picture (1024 px, no joints), twice. Its own
    projection rendered properly: the mask is the projection's antialiased coverage matte
    (4x4 samples per pixel, 8-bit PNG), as a picture's alpha would be."""
    from pxr import UsdGeom

    from usdanim.cli import main
    from usdanim.usd.stage import open_stage

    tmp = tmp_path_factory.mktemp("own")
    camera = picture_camera_for(template.points, 1024, 1024)
    files = render_truth(template, template.points, camera, tmp, matte=True)
    runs = []
    for name in ("a", "b"):
        (tmp / name).mkdir()
        out = tmp / name / "fit.usda"
        argv = ["fit", "--image", files["picture"], "--mask", files["mask"], "--template",
                TEMPLATE, "-o", out, "-q"]  # fmt: skip
        assert main([str(a) for a in argv]) == 0
        runs.append(out)
    stage = open_stage(runs[0])
    body = UsdGeom.Mesh(stage.GetPrimAtPath("/Character/Body"))
    fitted = np.array(body.GetPointsAttr().Get(), dtype=np.float64)
    px_fit = project_with_stage_camera(stage, fitted)
    px_true = camera.world_to_pixel(template.points)
    return runs, px_true, px_fit, camera


def test_fit_to_its_own_projection(template, own):
    """The template's own picture: little should move; no front-facing triangle flips
    (issue 5's invariant; before the orientation repair 11-14 edge-on slivers did); the
    same run twice writes the same bytes."""
    runs, px_true, px_fit, camera = own
    moves = np.linalg.norm(px_fit - px_true, axis=1)

    def areas(px):  # signed areas as the camera sees them (y up)
        a, b, c = (px[template.faces[:, i]] * [1, -1] for i in range(3))
        u, v = b - a, c - a
        return 0.5 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])

    before, after = areas(px_true), areas(px_fit)
    # The stage stores float32 points: a triangle's facing is defined only above the
    # rounding of its area, |delta| <= perimeter x ulp (about 1e-3 px^2 here). Below it
    # (60 edge-on slivers, down to 3e-7 px^2) even the rest shape, shifted by a
    # millimetre and rounded, flips some; above it, none - checked here.
    ulp = float(np.spacing(np.float32(np.abs(template.points).max()))) / camera.meters_per_pixel
    corners = px_true[template.faces]  # (F, 3, 2)
    perimeter = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).sum(axis=1)
    resolution = perimeter * ulp
    shift = np.array([1e-3, -1e-3, 1e-3])
    rounded = (template.points + shift).astype(np.float32).astype(np.float64) - shift
    assert not np.any((before > resolution) & (areas(camera.world_to_pixel(rounded)) <= 0))
    front = before > resolution
    flipped = front & (after <= 0)
    flip_area = before[flipped].sum() / before[front].sum()
    print(f"\nown projection: max move {moves.max():.3f} px, p99 "
          f"{np.percentile(moves, 99):.3f}, median {np.median(moves):.4f}; front-facing flips "
          f"{flipped.sum()} of {front.sum()} ({flip_area:.1e} of the front area; largest "
          f"flipped {before[flipped].max() if flipped.any() else 0:.2e} px^2; "
          f"{np.sum((before > 0) & ~front)} below the float32 resolution not counted)")  # fmt: skip
    assert moves.max() < 0.9 and np.median(moves) < 0.3
    assert flipped.sum() == 0, f"{flipped.sum()} front-facing triangles flip ({flip_area:.1e})"
    # deterministic: every file written twice is byte-identical
    for path in sorted(runs[0].parent.iterdir()):
        assert path.read_bytes() == (runs[1].parent / path.name).read_bytes(), path.name


def test_fit_to_its_own_projection_within_half_a_pixel(own):
    """Issue 5's invariant: no vertex moves more than 0.5 px (measured 0.39 px). The
    contour is traced on the coverage matte's 0.5 iso-line and the silhouette vertices
    are measured along the template's projection traced the same way; before both
    (binary mask, arc lengths along the silhouette polyline) it was 0.84 px."""
    _, px_true, px_fit, _ = own
    assert np.linalg.norm(px_fit - px_true, axis=1).max() <= 0.5
