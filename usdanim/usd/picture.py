"""Writing and reading the picture side of a stage: camera, plate card, contour record.

Layout (docs/DESIGN.md, "USD layout"), under the one root ``/Character`` (the default prim;
the SkelRoot of a fitted stage, an Xform in a cut-out stage)::

    /Character
      Picture               Xform (names.PICTURE_PATH)
        Camera              UsdGeom.Camera, orthographic, seeing the picture exactly
        Plate               Mesh quad filling the camera's view, behind the character
        Looks/PlateMaterial UsdPreviewSurface (emissive, unlit) + UsdUVTexture of the plate
      Fit                   Scope with UsdanimPictureAPI: assets, sizes, camera, contour loops
        Contours/<part>     BasisCurves (purpose guide) drawing each loop in the picture plane

Stages written before this layout keep ``/Picture`` and ``/Fit`` at the top; the
readers find the record there too (:func:`fit_record_path`).

World values in :class:`~usdanim.camera.PictureCamera` are metres; they are
divided by the stage's metersPerUnit when authored. Asset paths are
authored as given (relative to the stage file for our writers).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

from usdanim import names
from usdanim.camera import PictureCamera
from usdanim.errors import InputError
from usdanim.image.contour import ContourLoop
from usdanim.usd.geometry import set_computed_extent
from usdanim.usd.template_io import define_uv_texture

__all__ = [
    "PictureRecord",
    "PLATE_OFFSET",
    "define_picture_camera",
    "define_plate",
    "write_picture_record",
    "read_picture_record",
    "fit_record_path",
    "write_picture_stage",
]

#: How far (metres) behind the picture plane the plate card sits.
PLATE_OFFSET = 2.0
_KINDS = ("photo", "drawing")
_METHODS = ("mask", "alpha", "grabcut", "drawing", "guess")


@dataclass(frozen=True)
class PictureRecord:
    """The picture side of a fitting record, as stored on ``/Character/Fit``.

    Attributes
    ----------
    camera
        The picture camera (its width/height are the working picture's).
    loops
        Contour loops in working pixels, one per part (part names unique).
    source, mask, plate
        Asset paths (as authored: relative to the stage) or None.
    original_size
        (width, height) of the source picture; default the camera's size.
    working_scale
        Working pixels per source pixel.
    kind
        ``"photo"`` or ``"drawing"``.
    method
        How the cut-out was made: mask, alpha, grabcut, drawing or guess.
    rect
        (x, y, w, h) working pixels the cut-out started from, or None.
    """

    camera: PictureCamera
    loops: tuple[ContourLoop, ...]
    source: str | None = None
    mask: str | None = None
    plate: str | None = None
    original_size: tuple[int, int] | None = None
    working_scale: float = 1.0
    kind: str = "photo"
    method: str = "mask"
    rect: tuple[int, int, int, int] | None = field(default=None)

    def __post_init__(self) -> None:
        loops = tuple(self.loops)
        if not loops:
            raise ValueError("a picture record needs at least one contour loop")
        parts = [loop.part for loop in loops]
        if len(set(parts)) != len(parts):
            raise ValueError(f"contour part names must be unique, got {parts}")
        if self.kind not in _KINDS:
            raise ValueError(f"kind must be one of {_KINDS}, got {self.kind!r}")
        if self.method not in _METHODS:
            raise ValueError(f"method must be one of {_METHODS}, got {self.method!r}")
        if not self.working_scale > 0:
            raise ValueError("working_scale must be > 0")
        object.__setattr__(self, "loops", loops)
        if self.original_size is None:
            object.__setattr__(self, "original_size", (self.camera.width, self.camera.height))


def _mpu(stage: Usd.Stage) -> float:
    return float(UsdGeom.GetStageMetersPerUnit(stage))


def define_picture_camera(
    stage: Usd.Stage, camera: PictureCamera, path: str | None = None
) -> UsdGeom.Camera:
    """An orthographic UsdGeom.Camera through which the picture plane fills the view.

    Rendered at ``camera.width`` x ``camera.height`` pixels, a world point
    lands on the picture pixel it came from (tests/test_camera.py checks this
    with ``GfCamera``'s frustum).
    """
    path = path or f"{names.PICTURE_PATH}/{names.PICTURE_CAMERA_NAME}"
    mpu = _mpu(stage)
    cam = UsdGeom.Camera.Define(stage, Sdf.Path(path))
    cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    h_ap, v_ap = camera.apertures(mpu)
    cam.CreateHorizontalApertureAttr(float(h_ap))
    cam.CreateVerticalApertureAttr(float(v_ap))
    cam.CreateFocalLengthAttr(50.0)  # unused by an orthographic projection
    near, far = camera.clipping_range(PLATE_OFFSET + 1.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(near / mpu, far / mpu))
    xform = UsdGeom.Xformable(cam.GetPrim())
    xform.ClearXformOpOrder()
    xform.AddTranslateOp().Set(Gf.Vec3d(*(np.array(camera.position) / mpu)))
    return cam


def define_plate(
    stage: Usd.Stage,
    camera: PictureCamera,
    plate_asset: str,
    path: str | None = None,
    *,
    offset: float = PLATE_OFFSET,
    st: np.ndarray | None = None,
    wrap: str = "clamp",
    material_name: str = "PlateMaterial",
) -> UsdGeom.Mesh:
    """A card filling the camera's view, ``offset`` metres behind the picture plane,
    textured with ``plate_asset`` (an unlit UsdPreviewSurface: emissive texture).

    ``st`` (4, 2): the texture coordinates of the corners (bottom-left,
    bottom-right, top-right, top-left; default the whole image once), read
    with ``wrap`` (UsdUVTexture's wrapS/wrapT) outside [0, 1]; the material is
    ``<picture>/Looks/<material_name>``."""
    if not plate_asset:
        raise ValueError("plate_asset must be a file path")
    path = path or f"{names.PICTURE_PATH}/{names.PLATE_NAME}"
    mpu = _mpu(stage)
    corners = camera.corners(camera.plane_z - offset) / mpu  # BL, BR, TR, TL
    mesh = UsdGeom.Mesh.Define(stage, Sdf.Path(path))
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(corners.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 2, 3]))
    set_computed_extent(mesh)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDoubleSidedAttr(False)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    # the card faces the camera (+z); BL, BR, TR, TL is counter-clockwise seen from it
    mesh.CreateNormalsAttr(Vt.Vec3fArray([Gf.Vec3f(0, 0, 1)] * 4))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    primvar = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex
    )
    # UsdUVTexture's t runs from the bottom of the image (t = 0) to its top (t = 1)
    corners_st = [(0, 0), (1, 0), (1, 1), (0, 1)] if st is None else np.asarray(st).tolist()
    primvar.Set(Vt.Vec2fArray([Gf.Vec2f(*map(float, c)) for c in corners_st]))

    looks = f"{names.PICTURE_PATH}/{names.LOOKS_NAME}"
    UsdGeom.Scope.Define(stage, Sdf.Path(looks))
    material = UsdShade.Material.Define(stage, Sdf.Path(f"{looks}/{material_name}"))
    surface = UsdShade.Shader.Define(stage, material.GetPath().AppendChild("Surface"))
    surface.CreateIdAttr("UsdPreviewSurface")
    rgb = define_uv_texture(stage, material.GetPath(), plate_asset, reader_name="StReader",
                            texture_name="PlateTexture", wrap=wrap)  # fmt: skip
    surface.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(rgb)
    surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0, 0, 0))
    surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(1.0)
    material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    return mesh


def _attr(prim: Usd.Prim, name: str, type_name, value) -> None:
    prim.CreateAttribute(name, type_name, custom=False).Set(value)


def write_picture_record(
    stage: Usd.Stage,
    record: PictureRecord,
    path: str = names.FIT_PATH,
    *,
    camera_path: str | None = None,
) -> Usd.Prim:
    """Author ``record`` on ``path`` (a Scope) with UsdanimPictureAPI applied, and
    draw its loops as guide BasisCurves under ``path/Contours``."""
    parts_tokens = [loop.part for loop in record.loops]
    # unique prim names: the parts are unique (PictureRecord) and sanitize_name is reversible
    curve_names = {loop.part: names.sanitize_name(loop.part) for loop in record.loops}
    mpu = _mpu(stage)
    cam = record.camera
    prim = stage.GetPrimAtPath(path)
    if not prim:
        prim = UsdGeom.Scope.Define(stage, Sdf.Path(path)).GetPrim()
    prim.AddAppliedSchema(names.PICTURE_API)
    t = Sdf.ValueTypeNames
    for name, value in (
        (names.ATTR_PICTURE_SOURCE, record.source),
        (names.ATTR_PICTURE_MASK, record.mask),
        (names.ATTR_PICTURE_PLATE, record.plate),
    ):
        if value:
            _attr(prim, name, t.Asset, Sdf.AssetPath(value))
    assert record.original_size is not None  # PictureRecord.__post_init__ fills it in
    _attr(prim, names.ATTR_PICTURE_SIZE, t.Int2, Gf.Vec2i(*record.original_size))
    _attr(prim, names.ATTR_PICTURE_WORKING_SIZE, t.Int2, Gf.Vec2i(cam.width, cam.height))
    _attr(prim, names.ATTR_PICTURE_WORKING_SCALE, t.Double, float(record.working_scale))
    _attr(prim, names.ATTR_PICTURE_KIND, t.Token, record.kind)
    _attr(prim, names.ATTR_PICTURE_CUTOUT_METHOD, t.Token, record.method)
    if record.rect is not None:
        _attr(prim, names.ATTR_PICTURE_RECT, t.Int4, Gf.Vec4i(*(int(v) for v in record.rect)))
    camera_path = camera_path or f"{names.PICTURE_PATH}/{names.PICTURE_CAMERA_NAME}"
    if stage.GetPrimAtPath(camera_path):
        prim.CreateRelationship(names.REL_CAMERA, custom=False).SetTargets([camera_path])
    _attr(prim, names.ATTR_CAMERA_METERS_PER_PIXEL, t.Double, cam.meters_per_pixel)
    _attr(prim, names.ATTR_CAMERA_CENTER, t.Double2, Gf.Vec2d(*cam.center))
    _attr(prim, names.ATTR_CAMERA_PLANE_Z, t.Double, cam.plane_z)
    _attr(prim, names.ATTR_CAMERA_DISTANCE, t.Double, cam.distance)
    points = np.vstack([loop.points for loop in record.loops]).astype(np.float32)
    _attr(prim, names.ATTR_CONTOUR_POINTS, t.Float2Array, Vt.Vec2fArray.FromNumpy(points))
    _attr(
        prim, names.ATTR_CONTOUR_COUNTS, t.IntArray, Vt.IntArray([len(lp) for lp in record.loops])
    )
    _attr(prim, names.ATTR_CONTOUR_PARTS, t.TokenArray, Vt.TokenArray(parts_tokens))

    group = UsdGeom.Scope.Define(stage, prim.GetPath().AppendChild(names.CONTOURS_NAME))
    for loop in record.loops:
        curves = UsdGeom.BasisCurves.Define(
            stage, group.GetPath().AppendChild(curve_names[loop.part])
        )
        world = cam.pixel_to_world(loop.points, z=cam.plane_z) / mpu
        curves.CreateTypeAttr(UsdGeom.Tokens.linear)
        curves.CreateWrapAttr(UsdGeom.Tokens.periodic)
        curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(world.astype(np.float32)))
        curves.CreateCurveVertexCountsAttr(Vt.IntArray([len(loop)]))
        curves.CreateWidthsAttr(Vt.FloatArray([2.0 * cam.meters_per_pixel / mpu]))
        curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        set_computed_extent(curves)  # widths included
        curves.CreatePurposeAttr(UsdGeom.Tokens.guide)
        curves.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(1.0, 0.85, 0.0)]))
    return prim


def _get(prim: Usd.Prim, name: str, *, required: bool = True):
    attr = prim.GetAttribute(name)
    value = attr.Get() if attr else None
    if value is None and required:
        raise InputError(
            f"missing {name}; was this stage written by usdanim? (re-run 'usdanim fit' "
            "to write a complete picture record)",
            path=prim.GetStage().GetRootLayer().identifier,
            element=str(prim.GetPath()),
        )
    return value


def fit_record_path(stage: Usd.Stage) -> str:
    """Where ``stage`` keeps its record: ``names.FIT_PATH``, or ``/Fit`` in an older file."""
    if not stage.GetPrimAtPath(names.FIT_PATH) and stage.GetPrimAtPath(names.LEGACY_FIT_PATH):
        return names.LEGACY_FIT_PATH
    return names.FIT_PATH


def read_picture_record(stage: Usd.Stage, path: str | None = None) -> PictureRecord:
    """Read back what :func:`write_picture_record` wrote (InputError if absent or broken).

    ``path`` defaults to :func:`fit_record_path`.
    """
    path = path or fit_record_path(stage)
    prim = stage.GetPrimAtPath(path)
    where = stage.GetRootLayer().identifier
    if not prim:
        raise InputError(f"no {path} prim with a picture record", path=where)
    elem = str(prim.GetPath())
    size = _get(prim, names.ATTR_PICTURE_WORKING_SIZE)
    try:
        camera = PictureCamera(
            int(size[0]),
            int(size[1]),
            float(_get(prim, names.ATTR_CAMERA_METERS_PER_PIXEL)),
            tuple(_get(prim, names.ATTR_CAMERA_CENTER)),
            float(_get(prim, names.ATTR_CAMERA_PLANE_Z)),
            float(_get(prim, names.ATTR_CAMERA_DISTANCE)),
        )
    except ValueError as exc:
        raise InputError(f"bad picture camera: {exc}", path=where, element=elem) from None
    points = np.array(_get(prim, names.ATTR_CONTOUR_POINTS), dtype=np.float64).reshape(-1, 2)
    counts = [int(c) for c in _get(prim, names.ATTR_CONTOUR_COUNTS)]
    parts = [str(p) for p in _get(prim, names.ATTR_CONTOUR_PARTS)]
    if len(parts) != len(counts) or sum(counts) != len(points) or min(counts, default=0) < 3:
        raise InputError(
            f"contour record is inconsistent: {len(points)} points, counts {counts}, "
            f"{len(parts)} part names (counts must sum to the points, each >= 3)",
            path=where,
            element=elem,
        )
    starts = np.concatenate([[0], np.cumsum(counts)])
    loops = tuple(
        ContourLoop(points[starts[i] : starts[i + 1]], parts[i]) for i in range(len(counts))
    )

    def asset(name: str) -> str | None:
        value = _get(prim, name, required=False)
        return value.path if value is not None and value.path else None

    rect = _get(prim, names.ATTR_PICTURE_RECT, required=False)
    original = _get(prim, names.ATTR_PICTURE_SIZE, required=False)
    try:
        return PictureRecord(
            camera=camera,
            loops=loops,
            source=asset(names.ATTR_PICTURE_SOURCE),
            mask=asset(names.ATTR_PICTURE_MASK),
            plate=asset(names.ATTR_PICTURE_PLATE),
            original_size=None if original is None else (int(original[0]), int(original[1])),
            working_scale=float(
                _get(prim, names.ATTR_PICTURE_WORKING_SCALE, required=False) or 1.0
            ),
            kind=str(_get(prim, names.ATTR_PICTURE_KIND, required=False) or "photo"),
            method=str(_get(prim, names.ATTR_PICTURE_CUTOUT_METHOD, required=False) or "mask"),
            rect=None if rect is None else (int(rect[0]), int(rect[1]), int(rect[2]), int(rect[3])),
        )
    except ValueError as exc:
        raise InputError(f"bad picture record: {exc}", path=where, element=elem) from None


def write_picture_stage(record: PictureRecord, path: str | os.PathLike[str]) -> Path:
    """A stage holding only the picture side (what ``usdanim cutout`` writes), saved atomically.

    ``/Character`` (an Xform, kind component) is the default prim, with ``Picture``
    (camera and, if ``record.plate`` is set, the plate card) and ``Fit`` (the record)
    beneath it, where the fitted stage has them.
    """
    from usdanim.usd.stage import check_usd_suffix, new_stage, save_stage

    check_usd_suffix(path)
    stage = new_stage()
    root = UsdGeom.Xform.Define(stage, Sdf.Path(names.CHARACTER_PATH))
    Usd.ModelAPI(root.GetPrim()).SetKind("component")
    stage.SetDefaultPrim(root.GetPrim())
    UsdGeom.Xform.Define(stage, Sdf.Path(names.PICTURE_PATH))
    define_picture_camera(stage, record.camera)
    if record.plate:
        define_plate(stage, record.camera, record.plate)
    write_picture_record(stage, record)
    return save_stage(stage, path)
