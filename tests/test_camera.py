"""The picture camera: pixel <-> world mapping, and USD's own camera agreeing with it."""

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom

from usdanim.camera import PictureCamera


def _cam() -> PictureCamera:
    return PictureCamera(640, 425, 0.004, center=(0.3, 0.9), plane_z=0.2, distance=8.0)


def test_pixel_world_round_trip_and_axes():
    cam = _cam()
    rng = np.random.default_rng(1)
    px = rng.uniform([0, 0], [640, 425], size=(50, 2))
    world = cam.pixel_to_world(px, z=rng.normal(size=50))
    assert world.shape == (50, 3)
    np.testing.assert_allclose(cam.world_to_pixel(world), px, atol=1e-9)
    np.testing.assert_allclose(cam.world_to_pixel(world[:, :2]), px, atol=1e-9)
    # picture centre -> world centre; y down in pixels is y up in the world
    np.testing.assert_allclose(cam.pixel_to_world(np.array([[320.0, 212.5]])), [[0.3, 0.9]])
    a, b = cam.pixel_to_world(np.array([[10.0, 10.0], [11.0, 12.0]]))
    assert b[0] - a[0] == pytest.approx(0.004)
    assert b[1] - a[1] == pytest.approx(-0.008)
    # the top-left corner of the picture
    np.testing.assert_allclose(
        cam.pixel_to_world(np.array([[0.0, 0.0]])), [[0.3 - 320 * 0.004, 0.9 + 212.5 * 0.004]]
    )


def test_corners_face_the_camera():
    corners = _cam().corners()
    e1, e2 = corners[1] - corners[0], corners[2] - corners[0]
    assert np.cross(e1, e2)[2] > 0  # counter-clockwise seen from +z


def test_fit_to_pixels_recovers_a_known_camera():
    cam = _cam()
    px = np.array([[100.0, 30.0], [250.0, 400.0], [180.0, 200.0]])
    world = cam.pixel_to_world(px)
    fitted = PictureCamera.fit_to_pixels(640, 425, px, world, plane_z=0.2, distance=8.0)
    assert fitted.meters_per_pixel == pytest.approx(0.004)
    np.testing.assert_allclose(fitted.center, cam.center, atol=1e-12)


@pytest.mark.parametrize("bad", [dict(width=0), dict(meters_per_pixel=0.0), dict(distance=-1.0)])
def test_invalid_cameras_are_rejected(bad):
    args = dict(width=10, height=10, meters_per_pixel=0.01)
    args.update(bad)
    with pytest.raises(ValueError):
        PictureCamera(**args)


def _usd_projection(cam: PictureCamera, meters_per_unit: float) -> Gf.Matrix4d:
    """World -> NDC matrix of a UsdGeom.Camera authored from ``cam`` (OpenUSD evaluates it)."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    ucam = UsdGeom.Camera.Define(stage, Sdf.Path("/Cam"))
    ucam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    h_ap, v_ap = cam.apertures(meters_per_unit)
    ucam.CreateHorizontalApertureAttr(h_ap)
    ucam.CreateVerticalApertureAttr(v_ap)
    ucam.CreateClippingRangeAttr(Gf.Vec2f(*(np.array(cam.clipping_range()) / meters_per_unit)))
    pos = np.array(cam.position) / meters_per_unit
    ucam.AddTranslateOp().Set(Gf.Vec3d(*pos))
    frustum = ucam.GetCamera(Usd.TimeCode.Default()).frustum
    return frustum.ComputeViewMatrix() * frustum.ComputeProjectionMatrix()


@pytest.mark.parametrize("meters_per_unit", [1.0, 0.01])
def test_usd_camera_projects_world_points_onto_their_pixels(meters_per_unit):
    cam = _cam()
    m = _usd_projection(cam, meters_per_unit)
    rng = np.random.default_rng(2)
    px = rng.uniform([0, 0], [640, 425], size=(20, 2))
    world = cam.pixel_to_world(px, z=rng.uniform(-0.5, 0.5, size=20)) / meters_per_unit
    for (u, v), w in zip(px, world, strict=True):
        ndc = m.Transform(Gf.Vec3d(*w))
        assert -1 < ndc[2] < 1  # inside the clipping range
        got = ((ndc[0] + 1) / 2 * cam.width, (1 - ndc[1]) / 2 * cam.height)
        # apertures are stored as 32-bit floats: a few 1e-5 px of rounding
        assert got == pytest.approx((u, v), abs=1e-3)
