"""The picture side of a stage: camera, plate card and contour record, read back through OpenUSD."""

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdShade

from usdanim import names
from usdanim.camera import PictureCamera
from usdanim.errors import InputError
from usdanim.image.contour import ContourLoop
from usdanim.usd.picture import PictureRecord, read_picture_record, write_picture_stage
from usdanim.usd.stage import open_stage


def _record() -> PictureRecord:
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    body = ContourLoop(np.stack([100 + 50 * np.sin(t), 80 - 60 * np.cos(t)], 1), "body")
    arm = ContourLoop(
        np.array([[10.0, 10.0], [12.0, 30.0], [30.0, 28.0], [25.0, 12.0]]), "left Arm"
    )
    return PictureRecord(
        camera=PictureCamera(200, 150, 0.0125, center=(0.1, 0.9), plane_z=0.05),
        loops=(body, arm),
        source="pic.png",
        mask="cut_mask.png",
        plate="cut_plate.png",
        original_size=(400, 300),
        working_scale=0.5,
        kind="drawing",
        method="grabcut",
        rect=(5, 6, 180, 140),
    )


def _ndc_to_pixel(stage, world, cam):
    frustum = (
        UsdGeom.Camera(stage.GetPrimAtPath(f"{names.PICTURE_PATH}/Camera"))
        .GetCamera(Usd.TimeCode.Default())
        .frustum
    )
    m = frustum.ComputeViewMatrix() * frustum.ComputeProjectionMatrix()
    out = []
    for p in world:
        ndc = m.Transform(Gf.Vec3d(*map(float, p)))
        assert -1 <= ndc[2] <= 1  # inside the clipping range
        out.append(((ndc[0] + 1) / 2 * cam.width, (1 - ndc[1]) / 2 * cam.height))
    return np.array(out)


def test_round_trip(tmp_path):
    record = _record()
    write_picture_stage(record, tmp_path / "cut.usda")
    back = read_picture_record(open_stage(tmp_path / "cut.usda"))
    assert back.camera == record.camera
    for a, b in zip(back.loops, record.loops, strict=True):
        assert a.part == b.part
        np.testing.assert_allclose(a.points, b.points, atol=1e-4)  # stored as float2
    for field in ("source", "mask", "plate", "original_size", "working_scale", "kind", "method"):
        assert getattr(back, field) == getattr(record, field), field
    assert back.rect == record.rect


def test_contour_curves_and_plate_project_through_the_usd_camera(tmp_path):
    record = _record()
    write_picture_stage(record, tmp_path / "cut.usda")
    stage = open_stage(tmp_path / "cut.usda")
    cam = record.camera
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath(f"{names.FIT_PATH}/Contours/body"))
    assert UsdGeom.Imageable(curves).ComputePurpose() == UsdGeom.Tokens.guide
    assert curves.GetWrapAttr().Get() == UsdGeom.Tokens.periodic
    world = np.array(curves.GetPointsAttr().Get())
    np.testing.assert_allclose(_ndc_to_pixel(stage, world, cam), record.loops[0].points, atol=2e-3)
    assert stage.GetPrimAtPath(f"{names.FIT_PATH}/Contours/{names.sanitize_name('left Arm')}")
    # the plate card fills the view exactly, behind the picture plane
    plate = UsdGeom.Mesh(stage.GetPrimAtPath(f"{names.PICTURE_PATH}/Plate"))
    corners = np.array(plate.GetPointsAttr().Get())
    np.testing.assert_allclose(
        _ndc_to_pixel(stage, corners, cam), [[0, 150], [200, 150], [200, 0], [0, 0]], atol=2e-3
    )
    assert corners[:, 2].max() < cam.plane_z
    # its material reads the plate file by relative path, st (0, 1) at the top-left corner
    material, _ = UsdShade.MaterialBindingAPI(plate.GetPrim()).ComputeBoundMaterial()
    texture = UsdShade.Shader(material.GetPrim().GetChild("PlateTexture"))
    assert texture.GetInput("file").Get().path == "cut_plate.png"
    st = UsdGeom.PrimvarsAPI(plate).GetPrimvar("st").Get()
    assert tuple(st[3]) == (0.0, 1.0)


def test_fit_prim_has_the_applied_schema(tmp_path):
    write_picture_stage(_record(), tmp_path / "cut.usda")
    stage = open_stage(tmp_path / "cut.usda")
    fit = stage.GetPrimAtPath(names.FIT_PATH)
    assert fit.HasAPI(names.PICTURE_API)
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(names.PICTURE_API)
    for attr in fit.GetAuthoredAttributes():
        attr_def = definition.GetAttributeDefinition(attr.GetName())
        assert attr_def, attr.GetName()
        assert attr.GetTypeName() == attr_def.GetTypeName(), attr.GetName()
    rel = fit.GetRelationship(names.REL_CAMERA)
    assert [str(t) for t in rel.GetTargets()] == [f"{names.PICTURE_PATH}/Camera"]
    assert stage.GetDefaultPrim().GetPath() == names.CHARACTER_PATH


def test_stage_passes_usd_validation(tmp_path):
    from usdanim.image.io import write_image
    from usdanim.usd.validate import errors_only, validate_stage

    for name in ("pic.png", "cut_mask.png", "cut_plate.png"):  # the assets it references
        write_image(tmp_path / name, np.zeros((4, 4, 3), np.uint8))
    write_picture_stage(_record(), tmp_path / "cut.usda")
    errors = errors_only(validate_stage(open_stage(tmp_path / "cut.usda")))
    assert errors == [], [e.format() for e in errors]


def test_broken_records_are_input_errors(tmp_path):
    write_picture_stage(_record(), tmp_path / "cut.usda")
    stage = open_stage(tmp_path / "cut.usda")
    stage.GetPrimAtPath(names.FIT_PATH).GetAttribute(names.ATTR_CONTOUR_COUNTS).Set([40, 3])
    with pytest.raises(InputError, match="inconsistent"):
        read_picture_record(stage)
    with pytest.raises(InputError, match="no /Nope prim"):
        read_picture_record(stage, "/Nope")
    # a missing attribute names the file and the prim
    stage.GetPrimAtPath(names.FIT_PATH).RemoveProperty(names.ATTR_CONTOUR_POINTS)
    with pytest.raises(InputError, match="missing") as err:
        read_picture_record(stage)
    assert str(err.value).startswith(f"{stage.GetRootLayer().identifier}: {names.FIT_PATH}: ")


def test_records_validate():
    record = _record()
    with pytest.raises(ValueError, match="unique"):
        PictureRecord(camera=record.camera, loops=(record.loops[0], record.loops[0]))
    with pytest.raises(ValueError):
        PictureRecord(camera=record.camera, loops=())
    with pytest.raises(ValueError):
        PictureRecord(camera=record.camera, loops=record.loops, kind="painting")
