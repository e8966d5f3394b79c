"""Reading stages for the raster: OpenUSD's skinning, meshes, primvars, textures, cameras, plate.

The skinning reference is ``UsdSkel.BakeSkinning`` on a separate copy of the
stage, drawn through the independent ray caster of tests/raster_reference.py
with the camera matrix built from the camera's definition in the test.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt
from raster_reference import ray_cast
from render_stages import (
    PICTURE_SIZE,
    column,
    picture_matrix,
    plate_pixels,
    quads_to_triangles,
    save_with_plate,
    textured_material,
    two_bone_stage,
    write_texture,
)

from usdanim import names
from usdanim.errors import InputError
from usdanim.render import render
from usdanim.render.camera_views import camera_axes
from usdanim.render.color import srgb8_to_linear
from usdanim.usd.evaluate import StageScene, read_camera, time_range, triangulate
from usdanim.usd.render_stage import RenderSession
from usdanim.usd.stage import open_stage


def baked_world_points(time: float) -> np.ndarray:
    """Points of /Character/Body after UsdSkel.BakeSkinning, in world space."""
    stage = two_bone_stage(picture=False)
    assert UsdSkel.BakeSkinning(UsdSkel.Root(stage.GetPrimAtPath("/Character")), Gf.Interval(0, 1))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Character/Body"))
    pts = np.array(mesh.GetPointsAttr().Get(time), dtype=np.float64)
    m = np.array(mesh.ComputeLocalToWorldTransform(time))
    return pts @ m[:3, :3] + m[3, :3]


@pytest.mark.parametrize("time", [0.0, 1.0])
def test_skinned_points_are_openusds(time):
    scene = StageScene(two_bone_stage(picture=False))
    (pts,) = scene.points(time)
    np.testing.assert_allclose(pts, baked_world_points(time), atol=1e-5)
    assert scene.meshes[0].skinned


def test_skinned_silhouette_matches_baked_skinning():
    w, h = PICTURE_SIZE
    stage = two_bone_stage(picture=True, plate_texture=None)
    cam = read_camera(stage, f"{names.PICTURE_PATH}/Camera", 1.0, w / h)
    np.testing.assert_allclose(cam.world_to_clip, picture_matrix(), atol=1e-9)
    scene = StageScene(stage)
    silhouettes = {}
    for t in (0.0, 1.0):
        res = render(scene.raster_meshes(t), picture_matrix(), w, h, samples=1, light=None)
        silhouettes[t] = res.alpha > 0
    _, quads = column()
    tri, _, _, _ = ray_cast(
        baked_world_points(1.0), quads_to_triangles(quads), picture_matrix(), w, h
    )
    reference = tri >= 0
    assert reference.sum() > 150
    assert (silhouettes[1.0] == reference).mean() >= 0.99
    # The bend is visible: frame 0 and frame 1 differ by far more than the tolerance.
    assert (silhouettes[0.0] != silhouettes[1.0]).mean() > 0.05


def test_triangulation_fans_holes_and_orientation():
    counts = [3, 4, 5, 4]
    indices = [0, 1, 2, 0, 2, 3, 4, 1, 5, 6, 7, 8, 0, 3, 6, 8]
    faces, corners, polygon = triangulate(counts, indices, holes=[3])
    np.testing.assert_array_equal(
        faces, [[0, 1, 2], [0, 2, 3], [0, 3, 4], [1, 5, 6], [1, 6, 7], [1, 7, 8]]
    )
    np.testing.assert_array_equal(corners[3], [7, 8, 9])
    np.testing.assert_array_equal(polygon, [0, 1, 1, 2, 2, 2])
    left, _, _ = triangulate(counts, indices, left_handed=True)
    np.testing.assert_array_equal(left[0], [0, 2, 1])
    with pytest.raises(InputError, match="faceVertexCounts add up to 17 but there are 16") as err:
        triangulate([4, 4, 5, 4], indices, path="/Body", source="shot.usda")
    assert str(err.value).startswith("shot.usda: /Body: ")


def test_static_mesh_time_samples_and_transform():
    stage = Usd.Stage.CreateInMemory()
    mesh = UsdGeom.Mesh.Define(stage, "/M")
    mesh.GetFaceVertexCountsAttr().Set([3])
    mesh.GetFaceVertexIndicesAttr().Set([0, 1, 2])
    mesh.GetPointsAttr().Set(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0), (0, 1, 0)]), 0)
    mesh.GetPointsAttr().Set(Vt.Vec3fArray([(0, 0, 0), (2, 0, 0), (0, 1, 0)]), 10)
    op = mesh.AddTranslateOp()
    op.Set(Gf.Vec3d(0, 0, 0), 0)
    op.Set(Gf.Vec3d(0, 0, 4), 10)
    (pts,) = StageScene(stage).points(5.0)
    np.testing.assert_allclose(pts, [[0, 0, 2], [1.5, 0, 2], [0, 1, 2]], atol=1e-6)


def test_invisible_guide_and_proxy_meshes_are_left_out():
    stage = Usd.Stage.CreateInMemory()
    for name in ("Shown", "Hidden", "Guide"):
        m = UsdGeom.Mesh.Define(stage, f"/{name}")
        m.GetFaceVertexCountsAttr().Set([3])
        m.GetFaceVertexIndicesAttr().Set([0, 1, 2])
        m.GetPointsAttr().Set(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0), (0, 1, 0)]))
    UsdGeom.Imageable(stage.GetPrimAtPath("/Hidden")).MakeInvisible()
    UsdGeom.Imageable(stage.GetPrimAtPath("/Guide")).GetPurposeAttr().Set(UsdGeom.Tokens.guide)
    scene = StageScene(stage)
    assert [m.name for m in scene.raster_meshes(0.0)] == ["/Shown"]


def quad_stage(st_interpolation: str):
    stage = Usd.Stage.CreateInMemory()
    mesh = UsdGeom.Mesh.Define(stage, "/Q")
    mesh.GetFaceVertexCountsAttr().Set([4])
    mesh.GetFaceVertexIndicesAttr().Set([0, 1, 2, 3])
    mesh.GetPointsAttr().Set(Vt.Vec3fArray([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)]))
    pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, st_interpolation
    )
    if st_interpolation == "faceVarying":  # indexed: corner k uses value idx[k]
        pv.Set(Vt.Vec2fArray([(0, 1), (0, 0), (1, 0), (1, 1)]))
        pv.SetIndices(Vt.IntArray([1, 2, 3, 0]))
    else:
        pv.Set(Vt.Vec2fArray([(0, 0), (1, 0), (1, 1), (0, 1)]))
    return stage, mesh


@pytest.mark.parametrize("interp", ["vertex", "faceVarying"])
def test_texture_coordinates_and_file_are_read(tmp_path, interp):
    pixels = plate_pixels()
    (tmp_path / "tex").mkdir()
    write_texture(tmp_path / "tex" / "pattern.png", pixels)
    stage, mesh = quad_stage(interp)
    mat = textured_material(stage, "/Looks/M", "tex/pattern.png")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    path = tmp_path / "q.usda"
    stage.GetRootLayer().Export(str(path))
    scene = StageScene(open_stage(path))
    (src,) = scene.meshes
    expected_st = np.array([[0, 0], [1, 0], [1, 1], [0, 0], [1, 1], [0, 1]], np.float32)
    np.testing.assert_allclose(src.uv.reshape(-1, 2), expected_st)
    np.testing.assert_allclose(src.surface.texture, srgb8_to_linear(pixels), atol=1e-6)
    assert src.surface.wrap == ("clamp", "clamp")
    # The quad filling an orthographic view shows the texture upright, texel = pixel.
    h, w = pixels.shape[:2]
    m = np.diag([1.0, 1.0, -0.5, 1.0])
    res = render(scene.raster_meshes(0.0), m, w, h, samples=1, light=None)
    np.testing.assert_allclose(res.rgba[..., :3], srgb8_to_linear(pixels), atol=1e-4)


def test_display_color_without_material_and_missing_texture(tmp_path, caplog):
    stage, mesh = quad_stage("vertex")
    mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex).Set(
        Vt.Vec3fArray([(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)])
    )
    (src,) = StageScene(stage).meshes
    np.testing.assert_allclose(src.surface.color[1], [[1, 0, 0], [0, 0, 1], [1, 1, 1]])
    mat = textured_material(stage, "/Looks/M", "no_such_file.png")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    with caplog.at_level(logging.WARNING):
        (src,) = StageScene(stage).meshes
    assert src.surface.texture is None and "not found" in caplog.text
    np.testing.assert_allclose(src.surface.color, [0.18, 0.18, 0.18])  # the shader's default


def test_perspective_camera_and_aspect_conform():
    stage = Usd.Stage.CreateInMemory()
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.GetFocalLengthAttr().Set(50.0)
    cam.GetHorizontalApertureAttr().Set(36.0)
    cam.GetVerticalApertureAttr().Set(24.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(1, 2, 10))
    c = read_camera(stage, None, 0.0)
    assert not c.orthographic and c.aperture_aspect == pytest.approx(1.5)
    # A point 10 m in front at x offset d lands at NDC x = d / 10 * focal / (aperture / 2).
    p = np.array([1 + 1.0, 2 + 0.5, 0.0, 1.0]) @ c.world_to_clip
    np.testing.assert_allclose(p[:2] / p[3], [1.0 / 10 * 50 / 18, 0.5 / 10 * 50 / 12], atol=1e-9)
    wide = read_camera(stage, "/Cam", 0.0, aspect=3.0)  # window widened in x, y unchanged
    q = np.array([2.0, 2.5, 0.0, 1.0]) @ wide.world_to_clip
    np.testing.assert_allclose(q[:2] / q[3], [1.0 / 10 * 50 / 36, 0.5 / 10 * 50 / 12], atol=1e-9)


def test_time_range():
    assert time_range(two_bone_stage(picture=False)) == (0.0, 1.0, 24.0)
    assert time_range(Usd.Stage.CreateInMemory())[:2] == (0.0, 0.0)


def test_plate_is_composited_pixel_for_pixel(tmp_path):
    path = save_with_plate(tmp_path)
    stage = open_stage(path)
    session = RenderSession(stage, [0.0, 1.0], transparent=False)
    assert session.size == PICTURE_SIZE and session.camera_path == f"{names.PICTURE_PATH}/Camera"
    assert f"{names.PICTURE_PATH}/Plate" in session.skip and session.background is not None
    rgba = session.render(1.0)
    plate = srgb8_to_linear(plate_pixels())
    # Where the character is not (by the baked-skinning reference), the plate shows exactly.
    _, quads = column()
    w, h = PICTURE_SIZE
    tri, _, _, _ = ray_cast(
        baked_world_points(1.0), quads_to_triangles(quads), picture_matrix(), w, h
    )
    pad = np.pad(tri >= 0, 1)
    near = np.zeros_like(tri, bool)  # within one pixel of the silhouette (antialiased edge)
    for dy in range(3):
        for dx in range(3):
            near |= pad[dy : dy + h, dx : dx + w]
    free = ~near
    np.testing.assert_allclose(rgba[free][:, :3], plate[free], atol=1e-6)
    assert np.all(rgba[..., 3] == 1.0)
    # The character is drawn where the reference says, in its displayColor (lit).
    inside = rgba[tri >= 0]
    assert (inside[:, 0] > 2 * inside[:, 1]).mean() > 0.95


def test_plate_card_is_drawn_when_it_does_not_fill_the_view(tmp_path):
    path = save_with_plate(tmp_path)
    session = RenderSession(open_stage(path), [0.0], size=(96, 48), samples=1)
    assert session.background is None and f"{names.PICTURE_PATH}/Plate" not in session.skip
    rgba = session.render(0.0)
    # The card covers the middle 64 columns (the aperture), unlit: texel (i, j) at pixel
    # (16 + i, j), sampled at its centre.
    plate = srgb8_to_linear(plate_pixels())
    assert np.all(rgba[:, 16:80, 3] == 1.0) and np.all(rgba[:, :16, 3] == 0.0)
    np.testing.assert_allclose(rgba[:10, 16:40, :3], plate[:10, :24], atol=1e-4)


def test_no_plate_and_free_view_leave_the_picture_out(tmp_path):
    path = save_with_plate(tmp_path)
    stage = open_stage(path)
    bare = RenderSession(stage, [0.0], plate=False)
    assert bare.skip == {f"{names.PICTURE_PATH}/Plate"} and bare.background is None
    rgba = bare.render(0.0)
    assert 0 < (rgba[..., 3] > 0).mean() < 0.5
    free = RenderSession(stage, [0.0, 1.0], view="side")
    assert free.skip == {f"{names.PICTURE_PATH}/Plate"} and free.size == (512, 512)
    lo, hi = free.bbox
    assert lo[1] == pytest.approx(0.05, abs=1e-5) and free.ground == pytest.approx(lo[1])


def test_orbit_turns_a_quarter_per_frame_of_four(tmp_path):
    """The free orbit's phase is the frame's index over the frame count (keyword ``phase``)."""
    stage = open_stage(save_with_plate(tmp_path))
    orbit = RenderSession(stage, [0.0, 0.25, 0.5, 0.75], view="orbit", size=(64, 64))
    for i in range(4):
        back = camera_axes(orbit.matrix(i))[2]  # towards the camera; azimuth 0 = +z, 90 = +x
        azimuth = np.degrees(np.arctan2(back[0], back[2]))
        assert (azimuth - 90 * i + 180) % 360 - 180 == pytest.approx(0, abs=1e-6), i


def test_plate_written_by_usdanim_picture_is_composited(tmp_path):
    """The plate as usdanim.usd.picture writes it (emissive, unlit) is found and shown as is."""
    from usdanim.camera import PictureCamera
    from usdanim.usd.picture import define_picture_camera, define_plate
    from usdanim.usd.stage import new_stage

    pixels = plate_pixels()
    h, w = pixels.shape[:2]
    write_texture(tmp_path / "plate.png", pixels)
    stage = new_stage()
    camera = PictureCamera(w, h, 0.01, center=(0.0, 1.0))
    define_picture_camera(stage, camera)
    define_plate(stage, camera, "plate.png")
    path = tmp_path / "picture.usda"
    stage.GetRootLayer().Export(str(path))
    session = RenderSession(open_stage(path), [0.0])
    assert session.size == (w, h) and session.background is not None
    np.testing.assert_allclose(session.render(0.0)[..., :3], srgb8_to_linear(pixels), atol=1e-6)
    # Through a wider image the card is drawn as geometry: unlit, its texels at pixel centres.
    wide = RenderSession(open_stage(path), [0.0], size=(w + 32, h), samples=1)
    assert wide.background is None
    rgba = wide.render(0.0)
    np.testing.assert_allclose(rgba[:, 16 : 16 + w, :3], srgb8_to_linear(pixels), atol=1e-4)


def test_z_up_stage_is_seen_upright_and_its_camera_as_authored():
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    pts, quads = column(width=0.3, height=1.8)
    pts = pts[:, [0, 2, 1]] * [1, -1, 1]  # stand the column along +z (y-up -> z-up)
    mesh = UsdGeom.Mesh.Define(stage, "/Column")
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray([4] * len(quads)))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(quads.ravel().astype(np.int32)))
    cam = UsdGeom.Camera.Define(stage, "/Cam")  # looks along +y from y = -10, z up
    cam.AddTranslateOp().Set(Gf.Vec3d(0.2, -10, 0.9))
    cam.AddRotateXOp().Set(90.0)
    cam.GetProjectionAttr().Set(UsdGeom.Tokens.orthographic)
    cam.GetHorizontalApertureAttr().Set(30.0)
    cam.GetVerticalApertureAttr().Set(30.0)
    front = RenderSession(stage, [0.0], view="front", size=(64, 64)).render(0.0)
    ys, xs = np.nonzero(front[..., 3] > 0)
    assert np.ptp(ys) > 4 * np.ptp(xs)  # upright: tall and thin
    through = RenderSession(stage, [0.0], size=(64, 64), samples=1).render(0.0)
    # Reference: the stage as authored (no up-axis turn), through its own camera.
    raw = StageScene(stage).raster_meshes(0.0)
    m = read_camera(stage, "/Cam", 0.0, 1.0).world_to_clip
    direct = render(raw, m, 64, 64, samples=1, light=None)
    np.testing.assert_array_equal(through[..., 3], direct.alpha)
    assert direct.alpha.sum() > 100


def test_material_subsets_become_parts_with_their_own_colour():
    stage, mesh = quad_stage("vertex")
    mesh.GetFaceVertexCountsAttr().Set([3, 3])  # two triangles: left-bottom and right-top
    mesh.GetFaceVertexIndicesAttr().Set([0, 1, 3, 1, 2, 3])
    for name, colour, face in (("Red", (1, 0, 0), 0), ("Blue", (0, 0, 1), 1)):
        mat = UsdShade.Material.Define(stage, f"/Looks/{name}")
        surf = UsdShade.Shader.Define(stage, f"/Looks/{name}/Surface")
        surf.CreateIdAttr("UsdPreviewSurface")
        surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*colour))
        mat.CreateSurfaceOutput().ConnectToSource(
            surf.CreateOutput("surface", Sdf.ValueTypeNames.Token)
        )
        subset = UsdShade.MaterialBindingAPI(mesh.GetPrim()).CreateMaterialBindSubset(
            name, Vt.IntArray([face])
        )
        UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(mat)
    scene = StageScene(stage)
    assert [m.subset for m in scene.meshes] == ["/Q/Red", "/Q/Blue"]
    res = render(scene.raster_meshes(0.0), np.diag([1, 1, -0.5, 1.0]), 32, 32, light=None)
    assert np.allclose(res.rgba[28, 3, :3], [1, 0, 0]) and np.allclose(
        res.rgba[3, 28, :3], [0, 0, 1]
    )
