"""The T => I skin fit (usdanim.fit.body.skin): exact transforms, fitting an ellipse, oracle."""

from __future__ import annotations

import numpy as np
import pytest
from fit_shapes import capsule_union, ellipsoid, ellipsoid_outline

from usdanim.fit.body.correspond import auto_anchors, spread
from usdanim.fit.body.silhouette import outer_silhouette_loop, projected_signed_areas
from usdanim.fit.body.skin import conformal_matrix, fit_skin, keep_orientation, prepare_skin_fit


@pytest.fixture(scope="module")
def meshes():
    out = {}
    for name, (v, f) in {"ellipsoid": ellipsoid(), "figure": capsule_union()}.items():
        loop = outer_silhouette_loop(v, f)
        out[name] = (v, f, loop, prepare_skin_fit(v, f, loop))
    return out


@pytest.mark.parametrize("name", ["ellipsoid", "figure"])
def test_identity_moves_nothing(meshes, name):
    v, f, loop, fit = meshes[name]
    out = fit.solve(v[loop, :2])
    assert np.abs(out - v[:, :2]).max() <= 1e-9


@pytest.mark.parametrize("name", ["ellipsoid", "figure"])
@pytest.mark.parametrize(
    "angle, scale, shift",
    [(0.0, 1.0, (0.3, -0.2)), (0.7, 1.0, (0.0, 0.0)), (-0.4, 1.8, (2.0, 1.0)), (0.0, 0.6, (0, 0))],
)
def test_similarity_of_all_handles_is_reproduced_exactly(meshes, name, angle, scale, shift):
    v, f, loop, fit = meshes[name]
    c, s = np.cos(angle), np.sin(angle)
    m = scale * np.array([[c, -s], [s, c]])
    out = fit.solve(v[loop, :2] @ m.T + shift)
    expected = v[:, :2] @ m.T + shift
    assert np.abs(out - expected).max() <= 1e-9


def test_affine_move_of_a_convex_outline_is_reproduced(meshes):
    # linear precision: an ellipsoid's two sheets are discs bounded by the loop
    v, f, loop, fit = meshes["ellipsoid"]
    a = np.array([[1.3, 0.25], [-0.1, 0.9]])
    out = fit.solve(v[loop, :2] @ a.T)
    assert np.abs(out - v[:, :2] @ a.T).max() < 1e-6


def _ellipse_polyline(quadric: np.ndarray, n: int = 8192) -> np.ndarray:
    w, u = np.linalg.eigh(quadric)
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    circle = np.stack([np.cos(t), np.sin(t)], 1) / np.sqrt(w)
    pts = circle @ u.T
    return pts if np.linalg.det(u) > 0 else pts[::-1]


def test_ellipsoid_fitted_to_a_wider_ellipse(meshes):
    v, f, loop, fit = meshes["ellipsoid"]
    quadric = ellipsoid_outline()
    # the target: the outline ellipse 40 % wider and 15 % taller, moved
    widen = np.diag([1.4, 1.15])
    target_q = np.linalg.inv(widen).T @ quadric @ np.linalg.inv(widen)
    contour = _ellipse_polyline(target_q) + [0.2, -0.1]
    pos, arcs = auto_anchors(v[loop, :2] @ widen.T + [0.2, -0.1], contour)
    targets = spread(len(loop), pos, arcs, contour)
    out = fit.solve(targets)
    assert np.all(np.isfinite(out))
    # the silhouette lies on the analytic target ellipse
    q = out[loop] - [0.2, -0.1]
    rho = np.sqrt(np.einsum("ij,jk,ik->i", q, target_q, q))
    assert np.abs(rho - 1).max() < 1e-6
    # no triangle flips, front or back (signed projected areas keep their sign)
    before = projected_signed_areas(v, f)
    after = projected_signed_areas(np.c_[out, v[:, 2]], f)
    assert np.sum((before > 0) & (after <= 0)) == 0
    assert np.sum((before < 0) & (after >= 0)) == 0
    # the interior stays inside, and smooth: its departure from the affine map
    # that widens the outline is largest on the silhouette (where the 4.1 rule
    # slides vertices along the contour), as for a harmonic map
    p = out - [0.2, -0.1]
    assert np.sqrt(np.einsum("ij,jk,ik->i", p, target_q, p)).max() <= 1 + 1e-6
    deviation = np.linalg.norm(p - v[:, :2] @ widen.T, axis=1)
    inner = np.setdiff1d(np.arange(len(v)), loop)
    print("deviation: silhouette", deviation[loop].max(), "interior", deviation[inner].max())
    assert deviation[inner].max() <= deviation[loop].max()


def test_z_is_kept_and_degenerate_triangles_do_not_break_the_solve():
    v, f = capsule_union()  # marching cubes: many triangles seen exactly edge-on
    loop = outer_silhouette_loop(v, f)
    areas = np.abs(projected_signed_areas(v, f))
    assert np.sum(areas < 1e-12) > 100
    rng = np.random.default_rng(5)
    targets = v[loop, :2] * [1.2, 0.95] + rng.normal(0, 0.002, (len(loop), 2))
    out = fit_skin(v, f, loop, targets)
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(out[:, 2], v[:, 2])
    np.testing.assert_allclose(out[loop, :2], targets, atol=1e-12)


def _igarashi_energy(points2d, faces, z):
    """Igarashi's step-one error with the documented weights, one vertex at a time.

    For vertex a of each triangle, opposite edge (o, b): local coordinates
    x, y with p_a = p_o + x e + y R90 e (e = p_b - p_o); error
    |v_a - v_o - x e' - y R90 e'|², weighted by |e|² / (48 |A_t|).
    """
    r90 = np.array([[0.0, -1.0], [1.0, 0.0]])
    total = 0.0
    for t in faces:
        p = points2d[t]
        u, w = p[1] - p[0], p[2] - p[0]
        area = 0.5 * abs(u[0] * w[1] - u[1] * w[0])
        for k in range(3):
            a, o, b = t[k], t[(k + 1) % 3], t[(k + 2) % 3]
            e = points2d[b] - points2d[o]
            d = points2d[a] - points2d[o]
            x = d @ e / (e @ e)
            y = d @ (r90 @ e) / (e @ e)
            e2 = z[b] - z[o]
            err = z[a] - z[o] - x * e2 - y * (r90 @ e2)
            total += (e @ e) / (48 * area) * (err @ err)
    return total


def test_matrix_equals_igarashi_error_written_per_vertex():
    v, f = ellipsoid(subdiv=1)
    m, kept = conformal_matrix(v, f)
    assert kept.all()
    rng = np.random.default_rng(0)
    for _ in range(3):
        z = rng.normal(size=(len(v), 2))
        zc = z[:, 0] + 1j * z[:, 1]
        ours = float(np.real(np.vdot(zc, m @ zc)))
        assert ours == pytest.approx(_igarashi_energy(v[:, :2], f, z), rel=1e-10)
    # Hermitian, and zero exactly on similarities of the rest shape
    assert abs(m - m.conj().T).max() < 1e-12
    rest = (0.3 - 1.1j) * (v[:, 0] + 1j * v[:, 1]) + (2 + 1j)
    assert abs(np.vdot(rest, m @ rest)) < 1e-9


def test_bad_handles_are_refused():
    v, f = ellipsoid(subdiv=1)
    with pytest.raises(ValueError, match="distinct"):
        prepare_skin_fit(v, f, [0, 0, 1])
    with pytest.raises(ValueError, match="out of range"):
        prepare_skin_fit(v, f, [0, len(v)])
    fit = prepare_skin_fit(v, f, [0, 1, 2])
    with pytest.raises(ValueError, match="shape"):
        fit.solve(np.zeros((2, 2)))


def _area(p):
    u, v = p[1] - p[0], p[2] - p[0]
    return 0.5 * (u[0] * v[1] - u[1] * v[0])


def test_keep_orientation_lifts_a_flipped_sliver_by_the_smallest_move():
    rest = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 0.01]])  # area +0.05
    fitted = np.array([[0.0, 0.0], [10.0, 0.0], [5.3, -0.02]])  # flipped
    faces = np.array([[0, 1, 2]])
    out, left = keep_orientation(fitted, rest, faces, [0, 1], min_area=0.01, max_step=1.0,
                                 handle_step=0.1)  # fmt: skip
    assert left == 0
    np.testing.assert_array_equal(out[:2], fitted[:2])  # the handles stay
    # the free vertex goes straight up (the normal of its opposite edge) to area min(0.05, 0.01)
    np.testing.assert_allclose(out[2], [5.3, 2 * 0.01 / 10], atol=1e-12)
    assert _area(out) == pytest.approx(0.01)


def test_keep_orientation_moves_a_handle_only_when_it_must_and_barely():
    rest = np.array([[0.0, 0.0], [10.0, 0.0], [4.0, 0.001]])
    fitted = np.array([[0.0, 0.0], [10.0, 0.0], [4.0, -0.001]])  # all three on the contour
    out, left = keep_orientation(fitted, rest, [[0, 1, 2]], [0, 1, 2], min_area=0.01,
                                 max_step=1.0, handle_step=0.01)  # fmt: skip
    assert left == 0 and _area(out) == pytest.approx(0.005)  # the rest area (under the margin)
    moved = np.linalg.norm(out - fitted, axis=1)
    assert moved[2] == pytest.approx(0.002) and moved[:2].max() == 0  # the middle one, 0.002
    # a handle that would have to move further than handle_step stays: reported, not forced
    out, left = keep_orientation(fitted, rest, [[0, 1, 2]], [0, 1, 2], min_area=0.01,
                                 max_step=1.0, handle_step=0.001)  # fmt: skip
    assert left == 1 and np.array_equal(out, fitted)


def test_keep_orientation_repairs_a_fit_without_breaking_neighbours(meshes):
    """The figure fitted to a hard target flips edge-on slivers (front and back); the repair
    leaves none, moves handles by at most their step and nothing else further than its."""
    v, f, loop, fit = meshes["figure"]
    rng = np.random.default_rng(5)
    targets = v[loop, :2] * [1.3, 1.0] + rng.normal(0.0, 2e-4, (len(loop), 2))
    out = fit.solve(targets)
    before = projected_signed_areas(v, f)

    def flips(xy):
        after = projected_signed_areas(np.c_[xy, v[:, 2]], f)
        return int(np.sum((before > 0) & (after <= 0))), int(np.sum((before < 0) & (after >= 0)))

    unit = np.sqrt(np.abs(before).mean())  # about a triangle's size
    fixed, left = keep_orientation(out, v, f, loop, min_area=1e-4 * unit**2,
                                   max_step=0.5 * unit, handle_step=0.2 * unit)  # fmt: skip
    moved = np.linalg.norm(fixed - out, axis=1)
    is_handle = np.zeros(len(v), bool)
    is_handle[loop] = True
    print(
        f"flips (front, back) {flips(out)} -> {flips(fixed)}; {left} left; moved "
        f"{np.sum(moved > 0)} vertices, handles by <= {moved[is_handle].max() / unit:.2e}"
    )
    assert sum(flips(out)) > 0  # the case is a real one
    assert flips(fixed) == (0, 0)
    assert left == 0
    assert moved[is_handle].max() <= 0.2 * unit * 10  # at most handle_step per round
    assert moved.max() <= 0.5 * unit * 10  # at most max_step per round
    # tighter steps repair fewer and never make it worse
    tight, _ = keep_orientation(out, v, f, loop, min_area=1e-4 * unit**2, max_step=0.1 * unit,
                                handle_step=0.01 * unit)  # fmt: skip
    assert all(a <= b for a, b in zip(flips(tight), flips(out), strict=True))
