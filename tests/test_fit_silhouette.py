"""The outer silhouette loop (usdanim.fit.body.silhouette), against analytic outlines."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from fit_shapes import (
    capsule_outline_distance,
    capsule_union,
    ellipsoid,
    ellipsoid_outline,
)

from usdanim.errors import InputError
from usdanim.fit.body.silhouette import (
    outer_silhouette_loop,
    projected_signed_areas,
    silhouette_edges,
)
from usdanim.fit.polyline import project_onto, signed_area


def _octahedron():
    v = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    top = [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]
    bottom = [[1, 0, 5], [2, 1, 5], [3, 2, 5], [0, 3, 5]]
    return v, np.array(top + bottom)


def test_octahedron_silhouette_is_its_equator():
    v, f = _octahedron()
    areas = projected_signed_areas(v, f)
    assert np.all(areas[:4] > 0) and np.all(areas[4:] < 0)  # outward = counter-clockwise
    edges = silhouette_edges(v, f)
    assert edges.tolist() == [[0, 1], [0, 3], [1, 2], [2, 3]]
    loop = outer_silhouette_loop(v, f)
    # +x, +y, -x, -y is counter-clockwise seen from +z; any starting vertex
    start = int(np.flatnonzero(loop == 0)[0])
    assert np.roll(loop, -start).tolist() == [0, 1, 2, 3]


def _ellipse_radius(points: np.ndarray, quadric: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ij,jk,ik->i", points, quadric, points))


@pytest.mark.parametrize("angles", [(20.0, 35.0, 10.0), (0.0, 0.0, 0.0), (70.0, -20.0, 45.0)])
def test_ellipsoid_loop_lies_on_the_analytic_outline(angles):
    axes = (0.5, 0.8, 0.3)
    v, f = ellipsoid(axes, angles)
    loop = outer_silhouette_loop(v, f)
    xy = v[loop, :2]
    assert len(np.unique(loop)) == len(loop) > 50
    assert set(loop.tolist()) <= set(np.unique(silhouette_edges(v, f)).tolist())
    # on the outline ellipse x^T P x = 1 (the vertices are on the ellipsoid, so <= 1)
    rho = _ellipse_radius(xy, ellipsoid_outline(axes, angles))
    assert rho.max() <= 1 + 1e-12 and rho.min() > 0.999
    # ordered counter-clockwise seen from the camera: the polar angle about the
    # centre increases from each vertex to the next (a convex outline); it only
    # stays put where two vertices project to one point (an edge seen end-on)
    nxt = np.roll(xy, -1, axis=0)
    cross = xy[:, 0] * nxt[:, 1] - xy[:, 1] * nxt[:, 0]
    same = np.linalg.norm(nxt - xy, axis=1) < 1e-12
    assert np.all((cross > 0) | same) and np.mean(same) < 0.5
    assert signed_area(xy) > 0
    # ... which in picture pixels (y down) is a negative shoelace area
    assert signed_area(xy * [1, -1]) < 0
    # closed and complete: it goes round exactly once, no big gaps
    ang = np.arctan2(xy[:, 1], xy[:, 0])
    turn = np.sum(np.angle(np.exp(1j * (np.roll(ang, -1) - ang))))
    assert turn == pytest.approx(2 * np.pi)
    step = np.linalg.norm(xy - np.roll(xy, -1, axis=0), axis=1)
    assert step.max() < 3 * np.median(step)


def _analytic_outline(pixel: float) -> np.ndarray:
    """Outer outline of the figure's projection from its exact 2D distance, world (K, 2)."""
    x = np.arange(-0.9, 0.9, pixel)
    y = np.arange(-0.1, 1.9, pixel)
    gx, gy = np.meshgrid(x, y)
    d = capsule_outline_distance(np.stack([gx.ravel(), gy.ravel()], 1)).reshape(gx.shape)
    contours, _ = cv2.findContours(
        (d < 0).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
    )
    c = max(contours, key=cv2.contourArea).reshape(-1, 2)
    return np.stack([x[c[:, 0]], y[c[:, 1]]], axis=1)


def test_figure_loop_is_only_the_outer_boundary():
    v, f = capsule_union()
    loop = outer_silhouette_loop(v, f)
    xy = v[loop, :2]
    assert len(np.unique(loop)) == len(loop)
    assert signed_area(xy) > 0
    sil = np.unique(silhouette_edges(v, f))
    assert set(loop.tolist()) <= set(sil.tolist())
    # The figure's silhouette edges include interior ones (the forearm crossing
    # the belly, the chin); none of those is on the loop, every loop vertex is
    # on the analytic outline within the marching-cubes error (voxel 0.02 m).
    depth = capsule_outline_distance(v[sil, :2])
    interior = sil[depth < -0.03]
    assert len(interior) > 30
    assert not set(interior.tolist()) & set(loop.tolist())
    assert np.all(np.abs(capsule_outline_distance(xy)) < 0.011)
    # Complete: every point of the exact outer outline is near the loop.
    outline = _analytic_outline(0.002)
    dist, _ = project_onto(outline, xy)
    assert dist.max() < 0.02
    # Ordered along the outline: the loop's foot points on the exact outline
    # advance (cyclically) and go round once.
    _, arc = project_onto(xy, outline)
    total = np.sum(np.linalg.norm(outline - np.roll(outline, -1, axis=0), axis=1))
    if signed_area(outline) < 0:
        arc = total - arc
    step = np.mod(np.diff(np.r_[arc, arc[0]]) + total / 2, total) - total / 2
    assert np.sum(step) == pytest.approx(total, rel=1e-6)
    assert np.all(step > -0.011)  # no step back beyond the mesh error


def test_figure_loop_matches_opencv_contour_of_the_projection():
    v, f = capsule_union()
    loop = outer_silhouette_loop(v, f)
    # OpenCV's own fill of the loop polygon vs. its fill of every projected
    # triangle with holes filled (the outer contour), at 2 mm pixels.
    pixel = 0.002
    org = np.array([-0.95, 1.95])

    def px(p):
        return np.round(
            np.stack([(p[:, 0] - org[0]) / pixel, (org[1] - p[:, 1]) / pixel], 1) * 16
        ).astype(np.int32)

    shape = (1050, 950)
    mesh = np.zeros(shape, np.uint8)
    for tri in px(v[:, :2])[f]:
        cv2.fillConvexPoly(mesh, tri, 255, shift=4)
    contours, _ = cv2.findContours(mesh, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    outer = np.zeros(shape, np.uint8)
    cv2.drawContours(outer, [max(contours, key=cv2.contourArea)], -1, 255, thickness=-1)
    poly = np.zeros(shape, np.uint8)
    cv2.fillPoly(poly, [px(v[loop, :2])], 255, shift=4)
    a, b = outer > 0, poly > 0
    iou = np.sum(a & b) / np.sum(a | b)
    assert iou > 0.995


def test_open_mesh_facing_away_has_no_silhouette():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    away = np.array([[0, 2, 1], [0, 3, 2]])  # clockwise seen from +z: faces -z
    with pytest.raises(InputError, match="no front-facing triangle"):
        outer_silhouette_loop(v, away)
    edge_on = v[:, [2, 1, 0]]  # the square in the plane x = 0, seen edge-on
    with pytest.raises(InputError, match="no front-facing triangle"):
        outer_silhouette_loop(edge_on, np.array([[0, 1, 2], [0, 2, 3]]))


def test_open_square_facing_the_camera_is_its_own_outline():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    loop = outer_silhouette_loop(v, np.array([[0, 1, 2], [0, 2, 3]]))
    start = int(np.flatnonzero(loop == 0)[0])
    assert np.roll(loop, -start).tolist() == [0, 1, 2, 3]
