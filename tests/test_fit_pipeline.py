"""End to end steps 1 and 3-7 (usdanim.fit.body.pipeline) on the built-in template.

The pictures are the template's own projection (or a re-proportioned copy of
it) rendered with the project's raster (pixel centres inside a triangle) and
traced by :func:`usdanim.image.contour.contour_loop`, so the fit meets them as
it meets a real cut-out.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO

from usdanim.camera import PictureCamera
from usdanim.errors import InputError
from usdanim.fit.body.options import FitOptions
from usdanim.fit.body.pipeline import fit_template
from usdanim.fit.body.silhouette import outer_silhouette_loop, projected_signed_areas
from usdanim.fit.raster import template_mask
from usdanim.image.contour import contour_loop

W, H = 1024, 768


@pytest.fixture(scope="module")
def template():
    from usdanim.app.template import load_template

    return load_template(REPO / "samples" / "template.usda")


def _camera(points: np.ndarray, height_px: float = 700.0) -> PictureCamera:
    lo, hi = points.min(axis=0), points.max(axis=0)
    s = float(np.ptp(points[:, 1])) / height_px
    return PictureCamera(W, H, s, ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2), 0.0)


def _traced(points, faces, camera) -> np.ndarray:
    mask = template_mask(points, faces, camera)
    rough = contour_loop(mask).points
    perimeter = float(np.sum(np.linalg.norm(rough - np.roll(rough, 1, axis=0), axis=1)))
    return contour_loop(mask, count=int(perimeter)).points  # about 1 px apart


def _moves_px(result, template) -> np.ndarray:
    d = result.points[:, :2] - template.points[:, :2]
    return np.linalg.norm(d, axis=1) / result.camera.meters_per_pixel


def test_fit_to_its_exact_outline_moves_nothing(template):
    camera = _camera(template.points)
    loop = outer_silhouette_loop(template.points, template.faces)
    exact = camera.world_to_pixel(template.points[loop])  # the projection's own outline
    # measured along that same polyline (the default measures along the traced projection,
    # which differs from the polyline under the chin and at the crotch)
    result = fit_template(template, exact, (W, H), options=FitOptions(reference="silhouette"))
    moves = _moves_px(result, template)
    print(f"exact outline: max move {moves.max():.4f} px")
    assert moves.max() < 0.05
    assert result.camera.meters_per_pixel == pytest.approx(camera.meters_per_pixel, rel=1e-9)
    np.testing.assert_allclose(result.thickness.ratio, 1.0, atol=1e-3)
    jm = np.linalg.norm(result.joints - template.joint_positions(), axis=1)
    assert jm.max() / camera.meters_per_pixel < 0.05


def test_fit_to_its_own_traced_projection(template):
    camera = _camera(template.points)
    contour = _traced(template.points, template.faces, camera)
    result = fit_template(template, contour, (W, H))
    moves = _moves_px(result, template)
    dz = np.abs(result.points[:, 2] - template.points[:, 2]) / camera.meters_per_pixel
    joints = np.linalg.norm(result.joints - template.joint_positions(), axis=1)
    before = projected_signed_areas(template.points, template.faces)
    after = projected_signed_areas(result.points, template.faces)
    flipped = (before > 0) & (after <= 0)
    print(
        f"traced projection: max move {moves.max():.3f} px, p99 {np.percentile(moves, 99):.3f}, "
        f"median {np.median(moves):.3f}; depth {dz.max():.3f} px; joints "
        f"{joints.max() / camera.meters_per_pixel:.3f} px; front-facing flips {flipped.sum()} "
        f"({before[flipped].sum() / before[before > 0].sum():.1e} of the front area)"
    )
    # Through a BINARY mask the contour tracer's own error against the exact
    # outline is up to ~0.65 px (crotch, fingertips: pixel quantisation); the
    # silhouette goes onto the contour, so those vertices move by that much.
    # With the exact outline (test above) the fit moves nothing; through a soft
    # coverage matte, 0.39 px (tests/test_fit_synthetic.py).
    assert moves.max() < 0.75 and np.percentile(moves, 99) < 0.6
    assert dz.max() < 0.5
    assert joints.max() / camera.meters_per_pixel < 0.75
    assert flipped.sum() == 0  # the orientation repair (usdanim.fit.body.skin.keep_orientation)
    # deterministic: the same inputs give the same bytes
    again = fit_template(template, contour, (W, H))
    assert again.points.tobytes() == result.points.tobytes()
    assert again.joints.tobytes() == result.joints.tobytes()


def test_soft_coverage_beats_the_binary_mask(template):
    """The template's own coverage matte (4x4 samples) traced on its 0.5 iso-line and fitted:
    every vertex within 0.5 px (through the binary mask: up to ~0.65 px, test above)."""
    from usdanim.fit.body.steps import template_coverage

    camera = _camera(template.points)
    cover, (x0, y0) = template_coverage(template.points, template.faces, camera, samples=4)
    matte = np.zeros((H, W), np.float32)
    matte[y0 : y0 + cover.shape[0], x0 : x0 + cover.shape[1]] = cover  # inside the picture
    rough = contour_loop(matte).points
    contour = contour_loop(matte, count=int(np.sum(np.linalg.norm(
        rough - np.roll(rough, 1, axis=0), axis=1)))).points  # fmt: skip
    result = fit_template(template, contour, (W, H))
    moves = _moves_px(result, template)
    print(f"soft coverage: max move {moves.max():.3f} px, p99 {np.percentile(moves, 99):.3f}")
    assert moves.max() <= 0.5


def _reproportioned(template, girth: float, legs: float):
    """The template made wider (x about its centre line) and longer in the legs."""
    hips = template.joint_positions()[0, 1]

    def warp(p):
        q = np.array(p, dtype=np.float64)
        q[:, 0] *= girth
        below = q[:, 1] < hips
        q[below, 1] = hips - (hips - q[below, 1]) * legs
        return q

    return warp(template.points), warp(template.joint_positions())


@pytest.mark.parametrize("girth, legs", [(1.2, 1.0), (0.85, 1.15)])
def test_fit_to_a_reproportioned_copy(template, girth, legs):
    points, joints = _reproportioned(template, girth, legs)
    camera = _camera(points)
    truth = template_mask(points, template.faces, camera)
    contour = _traced(points, template.faces, camera)
    result = fit_template(template, contour, (W, H))
    fitted = template_mask(result.points, template.faces, result.camera)  # seen as fitted
    iou = np.sum(truth & fitted) / np.sum(truth | fitted)
    # joints of the truth seen through the same camera
    err = np.linalg.norm(
        result.camera.world_to_pixel(result.joints) - camera.world_to_pixel(joints), axis=1
    )
    body = float(np.ptp(np.argwhere(truth)[:, 0]))
    print(f"girth {girth} legs {legs}: IoU {iou:.4f}, joint error mean "
          f"{err.mean() / body:.2%} max {err.max() / body:.2%} of the height")  # fmt: skip
    assert iou > 0.97
    assert err.mean() / body < 0.02


def test_bad_inputs_are_one_clear_error(template):
    camera = _camera(template.points)
    contour = _traced(template.points, template.faces, camera)
    with pytest.raises(InputError, match="too small to fit") as err:
        fit_template(template, contour * 0.01, (W, H), contour_source="tiny_mask.png")
    assert str(err.value).startswith("tiny_mask.png: contour: ") and "--rect" in str(err.value)
    loop = outer_silhouette_loop(template.points, template.faces)
    off = int(np.setdiff1d(np.arange(template.n_points), loop)[0])
    top = contour[np.argmin(contour[:, 1])]
    with pytest.raises(InputError, match="not on the silhouette loop") as err:
        fit_template(template, contour, (W, H), correspondences=[(off, top)],
                     correspondence_names=["head"], correspondence_path="c.json")  # fmt: skip
    assert err.value.element == "head" and err.value.path == "c.json"
    # three loop vertices given in reverse order along the contour
    k = len(loop)
    picks = [int(loop[0]), int(loop[k // 3]), int(loop[2 * k // 3])]
    px = camera.world_to_pixel(template.points[picks])
    with pytest.raises(InputError, match="out of cyclic order"):
        fit_template(
            template, contour, (W, H), correspondences=list(zip(picks, px[::-1], strict=True))
        )
    with pytest.raises(InputError, match="does not exist"):
        fit_template(template, contour, (W, H), correspondences=[(10**7, top)])
    with pytest.raises(InputError, match="not in the template"):
        fit_template(template, contour, (W, H), joints2d={"Tail": (1, 2), "Hips": (3, 4)})
    with pytest.raises(ValueError, match="spacing"):
        FitOptions(spacing="even")


def test_given_correspondences_are_used(template):
    camera = _camera(template.points)
    contour = _traced(template.points, template.faces, camera)
    loop = outer_silhouette_loop(template.points, template.faces)
    picks = [int(loop[i]) for i in (0, len(loop) // 3, 2 * len(loop) // 3)]
    px = camera.world_to_pixel(template.points[picks])
    result = fit_template(
        template, contour, (W, H), correspondences=list(zip(picks, px, strict=True))
    )
    assert [int(result.silhouette[i]) for i in result.anchors] == picks
    np.testing.assert_allclose(result.anchor_pixels, px, atol=0.75)
    assert _moves_px(result, template).max() < 3.0


TURNS = {"LeftArm": -40.0, "LeftForeArm": 20.0, "RightArm": 45.0, "LeftUpLeg": 8.0,
         "RightUpLeg": -6.0, "RightLeg": -12.0}  # fmt: skip
COCO_LIKE = ["Head", "Neck", "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm",
             "RightHand", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg",
             "RightFoot"]  # fmt: skip


def test_fit_to_a_reposed_reproportioned_copy_with_2d_joints(template):
    from usdanim.skeleton import compose, local_to_world
    from usdanim.skinning import skin_points, skinning_matrices

    sk = template.skeleton
    local = np.array(sk.rest_local)
    for name, deg in TURNS.items():  # the truth's pose: local turns about z
        j = sk.names.index(name)
        half = np.radians(deg) / 2
        local[j] = compose(np.array([0, 0, np.sin(half), np.cos(half)]), local[j, 3, :3])
    world = local_to_world(local, sk.parents)
    skin = skinning_matrices(template.bind_world, world)
    points = skin_points(template.points, template.joint_indices, template.joint_weights, skin)
    points[:, 0] *= 1.15  # and 15 % wider
    joints = world[:, 3, :3] * [1.15, 1.0, 1.0]
    camera = _camera(points)
    truth = template_mask(points, template.faces, camera)
    contour = _traced(points, template.faces, camera)
    px = camera.world_to_pixel(joints)
    given = {n: px[sk.names.index(n)] for n in COCO_LIKE}
    result = fit_template(template, contour, (W, H), joints2d=given)
    fitted = template_mask(result.points, template.faces, result.camera)
    iou = np.sum(truth & fitted) / np.sum(truth | fitted)
    err = np.linalg.norm(result.camera.world_to_pixel(result.joints) - px, axis=1)
    body = float(np.ptp(np.argwhere(truth)[:, 0]))
    print(f"reposed + 15 % wider, 2D joints: IoU {iou:.4f}, joint error mean "
          f"{err.mean() / body:.2%} max {err.max() / body:.2%} of the height")  # fmt: skip
    assert iou > 0.97
    assert err.mean() / body < 0.02
    # without the joints the rest pose cannot reach the lowered arms
    plain = fit_template(template, contour, (W, H))
    plain_err = np.linalg.norm(plain.camera.world_to_pixel(plain.joints) - px, axis=1)
    assert plain_err.mean() > err.mean()


def test_joints_outside_the_picture_are_refused(template):
    camera = _camera(template.points)
    contour = _traced(template.points, template.faces, camera)
    with pytest.raises(InputError, match="outside the 1024x768 picture") as err:
        fit_template(template, contour, (W, H), joints2d={"Head": (500, 40), "Hips": (-3, 400)})
    assert err.value.element == "Hips"
