"""Closing the gaps between parts the outer silhouette cannot reach (usdanim.fit.body.holes).

Analytic: two flat closed "pillows" (a front and a back grid sharing their
border) side by side with a gap, under one mask that covers both and the gap;
the body (the root joint) must grow into the gap and the arm (its child) stay.
Then the fit itself on the generated family's arm-over-the-body cases, with
and without the step.
"""

from __future__ import annotations

import numpy as np
import pytest

from usdanim.camera import PictureCamera
from usdanim.fit.body.holes import gap_handles, joint_depths, spill_handles
from usdanim.fit.raster import template_mask


def _pillow(x0: float, x1: float, y0: float, y1: float, n: int = 8):
    """(points (V, 2), faces (F, 3)): a front grid and a back grid sharing the border."""
    xs, ys = np.linspace(x0, x1, n), np.linspace(y0, y1, n)
    gx, gy = np.meshgrid(xs, ys)
    front = np.c_[gx.ravel(), gy.ravel()]
    idx = np.arange(n * n).reshape(n, n)
    border = np.zeros((n, n), dtype=bool)
    border[[0, -1], :] = border[:, [0, -1]] = True
    # back sheet: the interior vertices again, the border shared
    back_of = idx.copy()
    inner = np.flatnonzero(~border.ravel())
    back_of.ravel()[inner] = n * n + np.arange(len(inner))
    pts = np.r_[front, front[inner]]
    faces = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = idx[i, j], idx[i, j + 1], idx[i + 1, j + 1], idx[i + 1, j]
            faces += [(a, b, c), (a, c, d)]  # counter-clockwise: front-facing
            a, b, c, d = back_of[i, j], back_of[i, j + 1], back_of[i + 1, j + 1], back_of[i + 1, j]
            faces += [(a, c, b), (a, d, c)]  # clockwise: back-facing
    return pts, np.array(faces)


def _scene():
    body, fb = _pillow(-0.4, 0.1, -0.5, 0.5)
    arm, fa = _pillow(0.2, 0.35, -0.4, 0.4)
    pts = np.r_[body, arm]
    faces = np.r_[fb, fa + len(body)]
    part = np.r_[np.zeros(len(body), int), np.ones(len(arm), int)]
    cam = PictureCamera(120, 120, 0.01, (0.0, 0.0), 0.0)  # 1 px = 1 cm
    inside = template_mask(pts, faces, cam)
    # the drawn character: both parts and the gap between them (the arm over the body)
    px = cam.world_to_pixel(np.array([[0.1, -0.4], [0.2, 0.4]]))
    x0, x1 = int(np.floor(px[:, 0].min())), int(np.ceil(px[:, 0].max()))
    y0, y1 = int(np.floor(px[:, 1].min())), int(np.ceil(px[:, 1].max()))
    inside[y0:y1, x0:x1] = True
    return pts, faces, part, cam, inside


def test_joint_depths_count_ancestors():
    assert joint_depths(np.array([-1, 0, 1, 0, 3])).tolist() == [0, 1, 2, 1, 2]


def test_the_body_grows_under_the_arm_and_the_arm_stays():
    pts, faces, part, cam, inside = _scene()
    covered = template_mask(pts, faces, cam)
    gap = inside & ~covered
    assert np.count_nonzero(gap) > 500  # a 10 x 80 px gap
    v, t = gap_handles(pts, faces, np.zeros(0, int), cam, inside, part, np.array([0, 1]))
    moved = np.linalg.norm(t - pts[v], axis=1) > 1e-9
    assert np.all(part[v[moved]] == 0)  # only the body moves
    assert np.all(part[v[~moved]] == 1) and np.count_nonzero(part[v] == 1) == np.count_nonzero(
        part == 1
    )  # every vertex of the arm is held
    # the body's right edge goes the whole way to the arm and 1.5 px under it
    assert np.allclose(t[moved, 0], 0.2 + 0.015, atol=0.006)
    after = pts.copy()
    after[v] = t
    # moved as the handles say, the rest following like the body's right edge
    ratio = (after[part == 0, 0] + 0.4) / 0.5
    after[part == 0, 0] = -0.4 + ratio * (0.2 + 0.015 + 0.4)  # stretch the body rigidly in x
    left = inside & ~template_mask(after, faces, cam)
    assert np.count_nonzero(left) < 0.05 * np.count_nonzero(gap)


def test_no_gap_no_handles():
    pts, faces, part, cam, _ = _scene()
    inside = template_mask(pts, faces, cam)
    v, t = gap_handles(pts, faces, np.zeros(0, int), cam, inside, part, np.array([0, 1]))
    assert len(v) == 0 and t.shape == (0, 2)


def test_spill_handles_bring_outside_vertices_to_the_nearest_inside_pixel():
    cam = PictureCamera(40, 40, 1.0, (20.0, -20.0), 0.0)  # pixel (u, v) = world (u, -v)
    inside = np.zeros((40, 40), bool)
    inside[10:30, 10:30] = True
    xy = np.array([[15.0, -15.0], [35.5, -20.5], [10.2, -20.5], [5.5, -5.5]])
    v, t = spill_handles(xy, np.array([3]), cam, inside)  # vertex 3 is a handle: not moved
    assert v.tolist() == [1]
    assert np.allclose(cam.world_to_pixel(t), [[29.5, 20.5]])


@pytest.mark.parametrize(("k", "low"), [(17, 0.98), (22, 0.98), (36, 0.98)])
def test_family_arm_over_the_body_is_covered(k, low):
    """Family cases with an arm lying over a wide body: IoU 0.905 / 0.897 / 0.893 without
    the step (measured; the gap between arm and body uncovered), >= 0.98 with it."""
    from fit_family import family_case

    from usdanim.app.fit_run import builtin, fit_contour
    from usdanim.fit.body.options import FitOptions
    from usdanim.fit.body.pipeline import fit_template
    from usdanim.fit.quality import joint_residual, mesh_iou

    tpl = builtin()
    case = family_case(k)
    loop = fit_contour(case.mask)
    size = (case.mask.shape[1], case.mask.shape[0])
    scores = []
    for close in (False, True):
        r = fit_template(tpl, loop.points, size, joints2d=case.joints, mask=case.mask,
                         options=FitOptions(close_gaps=close))  # fmt: skip
        scores.append(mesh_iou(r.points, tpl.faces, r.camera, case.mask))
        assert joint_residual(r.joints, tpl.skeleton.names, r.camera, case.joints) <= 1.0
    print(f"\n{case.name}: IoU {scores[0]:.4f} -> {scores[1]:.4f}")
    assert scores[0] < 0.95 and scores[1] >= low
