"""Bone-heat weights: the operators against independent formulas, and the weights on
shapes whose answer is known."""

import numpy as np
import pymeshlab
import pytest

from usdanim.template.model import Bones
from usdanim.template.weights import (
    cotangent_laplacian,
    heat_weights,
    limit_influences,
    point_segment_distance,
    vertex_areas,
)


def _sphere():
    ms = pymeshlab.MeshSet()
    ms.create_sphere(subdiv=3)
    m = ms.current_mesh()
    return np.array(m.vertex_matrix()), np.array(m.face_matrix(), dtype=np.int64)


def _capsule(length=2.0, radius=0.25, target=0.05):
    """A closed capsule along +x from 0 to ``length``, triangulated by pymeshlab."""
    from usdanim.template.isosurface import marching_tetrahedra

    h = 0.04
    g = [np.arange(-0.4, length + 0.4, h), np.arange(-0.4, 0.4, h), np.arange(-0.4, 0.4, h)]
    X, Y, Z = np.meshgrid(*g, indexing="ij")
    t = np.clip(X / length, 0, 1)
    f = np.sqrt((X - t * length) ** 2 + Y**2 + Z**2) - radius
    pts, faces = marching_tetrahedra(f, np.array([g[0][0], g[1][0], g[2][0]]), h)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(pts, faces.astype(np.int32)))
    ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(target), iterations=4)
    m = ms.current_mesh()
    return np.array(m.vertex_matrix()), np.array(m.face_matrix(), dtype=np.int64)


def test_laplacian_is_dirichlet_energy():
    pts, faces = _sphere()
    lap = cotangent_laplacian(pts, faces)
    assert abs(lap - lap.T).max() < 1e-12
    assert np.abs(lap @ np.ones(len(pts))).max() < 1e-10
    # w^T L w equals the integral of |grad w|^2 of the piecewise-linear w.
    w = np.random.default_rng(0).normal(size=len(pts))
    tri = pts[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(n, axis=1)
    unit = n / area2[:, None]
    grad = np.zeros((len(faces), 3))
    for k in range(3):
        edge = tri[:, (k + 2) % 3] - tri[:, (k + 1) % 3]  # opposite corner k
        grad += w[faces[:, k], None] * np.cross(unit, edge) / area2[:, None]
    energy = np.sum(0.5 * area2 * np.einsum("ij,ij->i", grad, grad))
    assert w @ (lap @ w) == pytest.approx(energy, rel=1e-10)


def test_vertex_areas_add_up():
    pts, faces = _sphere()
    tri = pts[faces]
    total = (
        0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    )
    assert vertex_areas(pts, faces).sum() == pytest.approx(total)


def test_point_segment_distance():
    d, q = point_segment_distance(
        np.array([[0.5, 1, 0], [3, 0, 0], [-1, 0, 0]]), np.zeros((1, 3)), np.array([[1.0, 0, 0]])
    )
    assert np.allclose(d.ravel(), [1, 2, 1])
    assert np.allclose(q[:, 0], [[0.5, 0, 0], [1, 0, 0], [0, 0, 0]])


def test_two_bone_capsule():
    pts, faces = _capsule()
    bones = Bones(
        np.array([[0.0, 0, 0], [1, 0, 0]]), np.array([[1.0, 0, 0], [2, 0, 0]]), np.array([0, 1])
    )
    idx, w = heat_weights(pts, faces, bones, n_joints=2, max_influences=2)
    dense = np.zeros((len(pts), 2))
    np.put_along_axis(dense, idx, w, axis=1)
    x = pts[:, 0]
    assert np.allclose(w.sum(axis=1), 1) and np.all(np.diff(w, axis=1) <= 0)
    # Far from the joint each half belongs to its bone; weights change monotonically.
    assert dense[x < 0.5, 0].min() > 0.95 and dense[x > 1.5, 1].min() > 0.95
    order = np.argsort(x)
    smooth = np.convolve(dense[order, 1], np.ones(25) / 25, mode="valid")
    assert np.all(np.diff(smooth) > -1e-3)
    # Symmetric about the joint: w1(x) = w0(2 - x) for mirrored points, so about 1/2 at
    # the joint. The band is half an edge length (2.5 cm): the transition narrows as the
    # heat constant grows (at c = 4 a vertex 5 cm from the joint already has about 0.68).
    mid = np.abs(x - 1.0) < 0.025
    assert mid.sum() > 20
    assert np.abs(dense[mid, 0] - 0.5).max() < 0.15


def test_hidden_bone_gets_no_heat():
    """A bone outside the surface, near one side of a capsule: the side's vertices are
    nearer to it, but the segments to it leave the solid, so they keep the inner bone."""
    pts, faces = _capsule(length=1.0, radius=0.25)
    bones = Bones(
        np.array([[0.0, 0, 0], [0.0, 0.45, 0]]),
        np.array([[1.0, 0, 0], [1.0, 0.45, 0]]),
        np.array([0, 1]),
    )
    dist, _ = point_segment_distance(pts, bones.start, bones.end)
    nearer_outside = dist[:, 1] < dist[:, 0]
    assert nearer_outside.sum() > 20  # the case is real
    idx, w = heat_weights(pts, faces, bones, n_joints=2)
    assert np.all(idx[:, 0] == 0)


def test_limit_influences():
    dense = np.array([[0.1, 0.5, 0.2, 0.15, 0.05], [0, 0, 0, 0, 0], [-0.1, 0.3, 0.3, 0, 0]])
    idx, w = limit_influences(dense, 3, fallback=np.array([0, 4, 0]))
    assert idx[0].tolist() == [1, 2, 3] and np.allclose(w[0], np.array([0.5, 0.2, 0.15]) / 0.85)
    assert idx[1, 0] == 4 and w[1].tolist() == [1, 0, 0]
    assert np.allclose(w[2], [0.5, 0.5, 0]) and set(idx[2, :2]) == {1, 2}
    with pytest.raises(ValueError):
        limit_influences(dense, 3)
