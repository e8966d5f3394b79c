"""The raster against an independent per-pixel ray caster (Moller-Trumbore) and analytic cases.

The reference (tests/raster_reference.py) casts one ray per pixel centre
through the inverse of the camera matrix and intersects it with every
triangle in 3D; nothing of the raster's screen-space scan, edge functions or
z-buffer is shared.
"""

from __future__ import annotations

import numpy as np
import pytest
from raster_reference import ray_cast

from usdanim.render import GroundShadow, Light, RasterMesh, project, rasterize, render
from usdanim.render.color import linear_to_srgb, linear_to_srgb8, srgb8_to_linear, srgb_to_linear

# ---------------------------------------------------------------- cameras (inputs)


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """Row-vector world -> camera matrix (camera looks down its -z)."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    upv = np.cross(back, right)
    cam_to_world = np.eye(4)
    cam_to_world[0, :3], cam_to_world[1, :3], cam_to_world[2, :3] = right, upv, back
    cam_to_world[3, :3] = eye
    return np.linalg.inv(cam_to_world)


def ortho(half_w, half_h, near, far) -> np.ndarray:
    p = np.diag([1 / half_w, 1 / half_h, -2 / (far - near), 1.0])
    p[2, 3] = -(far + near) / (far - near)
    return p.T  # column-vector OpenGL matrix -> row-vector


def perspective(fov_y_deg, aspect, near, far) -> np.ndarray:
    f = 1 / np.tan(np.radians(fov_y_deg) / 2)
    p = np.zeros((4, 4))
    p[0, 0], p[1, 1] = f / aspect, f
    p[2, 2], p[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    p[3, 2] = -1
    return p.T


CAMERAS = {
    "ortho": look_at((0.3, 0.4, 5.0), (0, 0, 0)) @ ortho(1.6, 1.6, 0.5, 10.0),
    "persp": look_at((1.0, 0.8, 4.0), (0, 0, 0)) @ perspective(45.0, 1.0, 0.5, 20.0),
}

# ---------------------------------------------------------------- scenes


def triangle_soup(seed: int, n: int = 60):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-0.9, 0.9, (n, 1, 3))
    points = (centres + rng.normal(0, 0.35, (n, 3, 3))).reshape(-1, 3)
    return points, np.arange(3 * n).reshape(n, 3)


def icosphere(subdivisions: int = 2):
    t = (1 + 5**0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t)]
    v += [(0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4)]
    f += [(11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8)]
    f += [(3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    pts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    faces = f
    for _ in range(subdivisions):
        cache, new = {}, []

        def mid(a, b, cache=cache):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = pts[a] + pts[b]
                pts.append(m / np.linalg.norm(m))
                cache[key] = len(pts) - 1
            return cache[key]

        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return np.array(pts), np.array(faces)


def spheres_scene(seed: int):
    """Two closed spheres, one partly hiding the other, plus a plane through them."""
    rng = np.random.default_rng(seed)
    p, f = icosphere(2)
    a = p * 0.8 + rng.uniform(-0.2, 0.2, 3)
    b = p * 0.5 + np.array([0.5, 0.3, 0.9]) + rng.uniform(-0.1, 0.1, 3)
    plane = np.array([[-1.5, -1.5, 0.2], [1.5, -1.5, -0.4], [1.5, 1.5, 0.2], [-1.5, 1.5, 0.5]])
    points = np.concatenate([a, b, plane])
    n = len(p)
    faces = np.concatenate([f, f + n, np.array([[0, 1, 2], [0, 2, 3]]) + 2 * n])
    return points, faces


def compare_ids(points, faces, cam, size, *, cull_back=False):
    xy, z, w = project(points, cam, size, size)
    frag = rasterize(xy, z, faces, size, size, w=w, cull_back=cull_back)
    ref_tri, _, _, ref_depth = ray_cast(points, faces, cam, size, size)
    same = frag.triangle == ref_tri
    both = same & (ref_tri >= 0)
    return frag, ref_tri, ref_depth, same, both


# ---------------------------------------------------------------- tests


@pytest.mark.parametrize("cam", sorted(CAMERAS))
@pytest.mark.parametrize("size", [48, 64])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_triangle_soup_matches_ray_caster(seed, size, cam):
    points, faces = triangle_soup(seed)
    frag, ref_tri, ref_depth, same, both = compare_ids(points, faces, CAMERAS[cam], size)
    covered = (ref_tri >= 0).mean()
    assert 0.2 < covered < 0.95, "the scene should have both coverage and background"
    assert same.mean() >= 0.99, f"only {same.mean():.4f} of pixels see the same triangle"
    np.testing.assert_allclose(frag.depth[both], ref_depth[both], atol=1e-6)


@pytest.mark.parametrize("cam", sorted(CAMERAS))
@pytest.mark.parametrize("size", [48, 64])
@pytest.mark.parametrize("seed", [3, 4])
def test_closed_meshes_with_culling_match_ray_caster(seed, size, cam):
    points, faces = spheres_scene(seed)
    # Spheres are closed, so culling their back faces cannot change what is visible;
    # the plane is two-sided (seen from behind in one camera) and must not be culled.
    cull = np.ones(len(faces), bool)
    cull[-2:] = False
    frag, ref_tri, _, same, _ = compare_ids(points, faces, CAMERAS[cam], size, cull_back=cull)
    assert same.mean() >= 0.99
    # The small sphere occludes part of the big one and of the plane.
    n = (len(faces) - 2) // 2
    visible = set(np.unique(frag.triangle)) - {-1}
    assert any(t < n for t in visible) and any(n <= t < 2 * n for t in visible)


def test_culling_removes_back_faces_only():
    points = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0.0]])
    cam = CAMERAS["ortho"]
    ccw, cw = np.array([[0, 1, 2]]), np.array([[0, 2, 1]])
    xy, z, w = project(points, cam, 32, 32)
    assert (rasterize(xy, z, ccw, 32, 32, cull_back=True).triangle == 0).any()
    assert (rasterize(xy, z, cw, 32, 32, cull_back=True).triangle == -1).all()
    assert (rasterize(xy, z, cw, 32, 32, cull_back=False).triangle == 0).any()


def ramp_texture(size=32):
    """A texture whose bilinear interpolation is exactly (s, t, 0.5) inside the texel centres."""
    i = (np.arange(size) + 0.5) / size
    s = np.broadcast_to(i[None, :], (size, size))
    t = np.broadcast_to(1 - i[:, None], (size, size))  # row 0 is the top of the image (t = 1)
    return np.stack([s, t, np.full((size, size), 0.5)], -1).astype(np.float32)


@pytest.mark.parametrize("cam", sorted(CAMERAS))
def test_texture_colours_match_ray_caster(cam):
    points, faces = triangle_soup(7, n=40)
    rng = np.random.default_rng(7)
    uv = rng.uniform(0.05, 0.95, (len(faces), 3, 2))
    mesh = RasterMesh(points, faces, uv=uv, texture=ramp_texture(), double_sided=True)
    size = 64
    res = render([mesh], CAMERAS[cam], size, size, light=None, samples=1)
    tri, u, v, _ = ray_cast(points, faces, CAMERAS[cam], size, size)
    same = res.fragments.triangle == tri
    assert same.mean() >= 0.99
    hit = same & (tri >= 0)
    # Expected colour: the st interpolated at the 3D hit point (perspective-correct).
    t = tri[hit]
    b = np.stack([1 - u[hit] - v[hit], u[hit], v[hit]], 1)
    st = np.einsum("pk,pkc->pc", b, uv[t])
    np.testing.assert_allclose(res.rgba[hit][:, :2], st, atol=2e-3)
    assert np.allclose(res.rgba[hit][:, 2], 0.5, atol=1e-5)
    np.testing.assert_array_equal(res.rgba[..., 3], (tri >= 0) | (res.alpha > 0))


def bilinear_reference(tex, s, t):
    """Plain bilinear look-up with clamping (texel centres at +0.5, t up)."""
    h, w = tex.shape[:2]
    x = np.clip(s * w - 0.5, 0, w - 1)
    y = np.clip((1 - t) * h - 0.5, 0, h - 1)
    x0, y0 = np.minimum(np.floor(x).astype(int), w - 2), np.minimum(np.floor(y).astype(int), h - 2)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    return (
        tex[y0, x0] * (1 - fx) * (1 - fy)
        + tex[y0, x0 + 1] * fx * (1 - fy)
        + tex[y0 + 1, x0] * (1 - fx) * fy
        + tex[y0 + 1, x0 + 1] * fx * fy
    )


def test_checker_texture_is_filtered_bilinearly():
    points, faces = triangle_soup(11, n=30)
    rng = np.random.default_rng(11)
    uv = rng.uniform(0.0, 1.0, (len(faces), 3, 2))
    checker = ((np.indices((8, 8)).sum(0) % 2)[..., None] * [0.9, 0.2, 0.6] + 0.05).astype(
        np.float32
    )
    mesh = RasterMesh(
        points, faces, uv=uv, texture=checker, double_sided=True, wrap=("clamp", "clamp")
    )
    cam = CAMERAS["persp"]
    res = render([mesh], cam, 64, 64, light=None, samples=1)
    tri, u, v, _ = ray_cast(points, faces, cam, 64, 64)
    hit = (res.fragments.triangle == tri) & (tri >= 0)
    b = np.stack([1 - u[hit] - v[hit], u[hit], v[hit]], 1)
    st = np.einsum("pk,pkc->pc", b, uv[tri[hit]])
    expected = bilinear_reference(checker, st[:, 0], st[:, 1])
    err = np.abs(res.rgba[hit][:, :3] - expected).max(1)
    assert np.quantile(err, 0.99) < 1e-2 and np.median(err) < 2e-3


def quad(z=0.0, size=1.0):
    p = np.array([[-1, -1, z], [1, -1, z], [1, 1, z], [-1, 1, z]], float) * [size, size, 1]
    return p, np.array([[0, 1, 2], [0, 2, 3]])


@pytest.mark.parametrize("angle", [0.0, 60.0, 120.0])
def test_lambert_plus_ambient(angle):
    p, f = quad()
    colour = np.array([0.8, 0.5, 0.2], np.float32)
    mesh = RasterMesh(p, f, color=colour)
    a = np.radians(angle)
    light = Light(direction=[np.sin(a), 0.0, np.cos(a)], ambient=0.35)
    res = render([mesh], CAMERAS["ortho"], 32, 32, light=light, samples=1)
    expected = colour * (0.35 + 0.65 * max(0.0, np.cos(a)))
    inside = res.alpha == 1
    assert inside.sum() > 100
    got = res.rgba[inside][:, :3]
    np.testing.assert_allclose(got, np.broadcast_to(expected, got.shape), atol=1e-5)


def test_double_sided_back_is_lit_from_its_own_side():
    p, f = quad()
    back = f[:, ::-1]  # facing away from the camera
    light = Light(direction=[0, 0, 1.0], ambient=0.2)
    single = render([RasterMesh(p, back)], CAMERAS["ortho"], 32, 32, light=light)
    assert single.alpha.max() == 0  # culled
    double = render([RasterMesh(p, back, double_sided=True)], CAMERAS["ortho"], 32, 32, light=light)
    inside = double.alpha == 1
    # The visible side faces the camera and the light: fully lit.
    assert np.allclose(double.rgba[inside][:, 0], 0.18, atol=1e-5)


def test_supersampling_coverage_is_the_area_fraction():
    # A triangle with known pixel area, fully inside a 64x64 orthographic view of [-1, 1]^2.
    p = np.array([[-0.83, -0.71, 0], [0.77, -0.52, 0], [-0.11, 0.88, 0.0]])
    cam = ortho(1.0, 1.0, -1.0, 1.0)
    xy, _, _ = project(p, cam, 64, 64)
    e1, e2 = xy[1] - xy[0], xy[2] - xy[0]
    area = abs(e1[0] * e2[1] - e1[1] * e2[0]) / 2
    res = render([RasterMesh(p, [[0, 1, 2]])], cam, 64, 64, samples=4, light=None)
    assert set(np.unique(res.alpha * 16).round(4)) <= set(range(17))
    assert abs(res.alpha.sum() - area) / area < 0.01
    partial = (res.alpha > 0) & (res.alpha < 1)
    assert partial.sum() > 50  # edges are antialiased


def test_composite_over_background_and_transparent():
    p, f = quad(size=0.5)
    bg = np.full((32, 32, 3), [0.1, 0.2, 0.3], np.float32)
    over = render([RasterMesh(p, f, color=[1, 1, 1])], CAMERAS["ortho"], 32, 32, background=bg)
    clear = render([RasterMesh(p, f, color=[1, 1, 1])], CAMERAS["ortho"], 32, 32)
    outside = clear.alpha == 0
    assert outside.sum() > 300
    got = over.rgba[outside]
    np.testing.assert_allclose(got, np.broadcast_to([0.1, 0.2, 0.3, 1.0], got.shape), atol=1e-6)
    np.testing.assert_array_equal(clear.rgba[outside], 0.0)
    edge = (clear.alpha > 0) & (clear.alpha < 1)
    a = clear.alpha[edge][:, None]
    np.testing.assert_allclose(over.rgba[edge][:, :3], clear.rgba[edge][:, :3] + (1 - a) * bg[edge])


def test_ground_shadow_falls_below_a_lifted_square():
    # A horizontal square at y = 1 seen from straight above; light from straight above.
    sq = np.array([[-0.4, 1, -0.4], [0.4, 1, -0.4], [0.4, 1, 0.4], [-0.4, 1, 0.4]])
    f = np.array([[0, 2, 1], [0, 3, 2]])  # facing +y
    cam = look_at((0.3, 5.0, 0.0), (0.3, 0.0, 0.0), up=(0, 0, -1)) @ ortho(1, 1, 0.1, 10)
    light = Light(direction=[0, 1, 0])
    shadow = GroundShadow(ground=0.0, strength=0.5, softness=0.0)
    bg = np.full((64, 64, 3), 0.8, np.float32)
    res = render([RasterMesh(sq, f)], cam, 64, 64, light=light, background=bg, shadow=shadow)
    # With the light straight above, the shadow is the square's footprint, hidden by the square.
    shifted = render(
        [RasterMesh(sq, f)],
        cam,
        64,
        64,
        light=Light(direction=[-1, 1, 0]),  # shadow moved by +1 in x: beside the square
        background=bg,
        shadow=shadow,
    )
    free = shifted.alpha == 0
    dark = np.isclose(shifted.rgba[..., 0], 0.4, atol=0.02) & free
    xs = np.nonzero(dark)[1]
    # World x 0.6..1.3 is pixel 41.6..64: ~22 x 26 pixels of shadow, all right of the square.
    assert 450 < dark.sum() < 650 and xs.min() >= 40
    assert np.all(shifted.rgba[..., 3] == 1.0)  # the background stays opaque under the shadow
    # Over nothing, the shadow is black with alpha = strength.
    clear = render(
        [RasterMesh(sq, f)], cam, 64, 64, light=Light(direction=[-1, 1, 0]), shadow=shadow
    )
    np.testing.assert_allclose(
        clear.rgba[dark], np.broadcast_to([0, 0, 0, 0.5], (dark.sum(), 4)), atol=0.02
    )
    assert np.isclose(res.rgba[res.alpha == 0][:, 0], 0.8).mean() > 0.95


def test_srgb_round_trip():
    v = np.linspace(0, 1, 1001, dtype=np.float32)
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(v)), v, atol=1e-6)
    levels = np.arange(256, dtype=np.uint8)
    np.testing.assert_array_equal(linear_to_srgb8(srgb8_to_linear(levels)), levels)
    assert srgb_to_linear(np.float32(0.5)) == pytest.approx(0.21404, abs=1e-4)
