"""The fitted stage: the character on its picture, and the complete fitting record.

Layout (docs/DESIGN.md, "USD layout")::

    /Character              SkelRoot (kind component), the default prim; everything below
      Skeleton              joints in the template's order and names, then the blend
                            joints (usdanim.motion.blend; usdanim:blend:drivers/fractions);
                            bindTransforms = the fitted picture pose (world),
                            restTransforms = the same pose (local)
      Body                  Mesh + SkelBindingAPI: the fitted points, the template's
                            jointIndices/jointWeights, geomBindTransform identity,
                            primvars:st (face-varying, the texture step) when textured
      Looks/<material>      UsdPreviewSurface (+ UsdUVTexture of the texture file)
      Picture               Xform (names.PICTURE_PATH)
        Camera              the picture camera (orthographic, aperture = the picture)
        Plate, Looks        the inpainted plate on a card filling the view
      Fit                   Scope with UsdanimPictureAPI and UsdanimFitAPI (names.FIT_PATH)
        Contours/<part>     guide BasisCurves: the contour loops (yellow)
        Silhouettes/<part>  guide BasisCurves: the silhouette loop before the fit (blue)
        Anchors             guide Points: the correspondences on the contour (red)

A shot referencing the file (its defaultPrim) so gets the character with its picture
camera, plate and fitting record. Files written before this layout (``/Picture`` and
``/Fit`` beside ``/Character``) are still read by :func:`read_fit_record`.

Through ``Picture/Camera`` at the picture's working resolution every world
point lands on the picture pixel it came from (:mod:`usdanim.camera`).

The fitting record (:mod:`usdanim.names` has every name; ``schemas/schema.usda``
documents each attribute). What is not obvious from the schema:

- ``usdanim:fit:placement`` is the world -> picture-pixel map of the fit, a
  row-vector matrix ``M`` with ``[x, y, z, 1] @ M = [u, v, z, 1]`` (u right,
  v down, working pixels): the template kept its metric size and place, the
  camera absorbed the picture's scale (docs/DESIGN.md), so the placement is the
  camera's.
- The record's per-joint attributes are the template's joints only (the Skeleton's
  first joints); the blend joints after them follow their drivers.
- ``usdanim:fit:templateRestTransforms``: local transforms of the fitted
  character in the template's rest pose (template rest rotations, fitted bone
  offsets; :func:`usdanim.fit.character.fitted_rest_transforms`). Retargeting starts
  from it.
- ``usdanim:fit:templatePoints`` / ``templateBindTransforms``: the template as
  the fit started from (placed and posed, before step 3), what ``--from``
  re-runs from.
- ``usdanim:fit:bones:*`` lists the bones whose ratio was measured (D and D'
  defined); ``ratio`` is D'/D. The ratio *applied* is clamped to [0.25, 4]
  and inherited by unmeasured bones (:mod:`usdanim.fit.body.thickness`);
  ``usdanim:fit:vertices:thicknessRatio`` is what each vertex got.
- Joint barycentrics may be negative for a joint outside every projected
  triangle (the nearest-triangle fallback of :mod:`usdanim.fit.body.skeleton_fit`).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from usdanim import names
from usdanim.camera import PictureCamera
from usdanim.errors import InputError
from usdanim.fit.bind import BindingOptions
from usdanim.fit.body.pipeline import BodyFit
from usdanim.fit.flat.pipeline import FlatFit
from usdanim.skeleton import Skeleton
from usdanim.template.model import Material, Template
from usdanim.usd.geometry import set_computed_extent
from usdanim.usd.picture import (
    PictureRecord,
    define_picture_camera,
    define_plate,
    fit_record_path,
    read_picture_record,
    write_picture_record,
)
from usdanim.usd.skel import (
    define_skel_root,
    define_skeleton,
    matrices_to_vt,
    recorded_blends,
    vt_to_matrices,
)

if TYPE_CHECKING:
    from usdanim.fit.body.texture import TextureAtlas
    from usdanim.fit.character import FittedCharacter
    from usdanim.fit.flat.pipeline import FlatTexture
    from usdanim.fit.rig import CharacterRig

__all__ = ["StoredFit", "placement_matrix", "write_fit_stage", "read_fit_record"]

log = logging.getLogger(__name__)

_BLUE = (0.15, 0.45, 1.0)
_RED = (1.0, 0.1, 0.05)


def placement_matrix(camera: PictureCamera) -> np.ndarray:
    """(4, 4) row-vector world -> working-pixel map of a :class:`PictureCamera` (z kept)."""
    s = camera.meters_per_pixel
    m = np.eye(4)
    m[0, 0], m[1, 1] = 1.0 / s, -1.0 / s
    m[3, 0] = camera.width / 2 - camera.center[0] / s
    m[3, 1] = camera.height / 2 + camera.center[1] / s
    return m


def _relative(target: str, folder: Path) -> str:
    try:
        return Path(os.path.relpath(Path(target).resolve(), folder.resolve())).as_posix()
    except ValueError:  # another drive on Windows
        return Path(target).resolve().as_posix()


def _set(prim: Usd.Prim, name: str, type_name, value) -> None:
    prim.CreateAttribute(name, type_name, custom=False).Set(value)


def _check(character: FittedCharacter) -> None:
    rig, r = character.rig, character.fit
    n_v, n_j = len(rig.points), rig.skeleton.n_joints
    if rig.points.shape != (n_v, 3) or not np.all(np.isfinite(rig.points)):
        raise ValueError("the fitted points must be finite")
    if rig.bind_world.shape != (n_j, 4, 4) or rig.rest_transforms.shape != (n_j, 4, 4):
        raise ValueError("bind and rest transforms must be (J, 4, 4)")
    if len(rig.joint_indices) != n_v or rig.joint_indices.shape != rig.joint_weights.shape:
        raise ValueError("one row of joint indices and weights per point")
    if isinstance(r, FlatFit):
        if len(r.points) != n_v or r.posed.n_joints != rig.n_core_joints:
            raise ValueError("the flat fit must have the rig's points and joints")
        if not character.picture.loops:
            raise ValueError("no contour loop")
        return
    if r.posed.n_points != n_v or r.posed.n_joints != rig.n_core_joints:
        raise ValueError("the fit record's template must have the rig's points and joints")
    if len(r.anchors) != len(r.anchor_names):
        raise ValueError("one anchor name per anchor")
    if r.anchor_source not in ("auto", "user"):
        raise ValueError("anchor_source must be 'auto' or 'user'")
    if not character.picture.loops:
        raise ValueError("no contour loop")


def _guide_curve(stage, path: str, world: np.ndarray, width: float, colour) -> None:
    curves = UsdGeom.BasisCurves.Define(stage, Sdf.Path(path))
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateWrapAttr(UsdGeom.Tokens.periodic)
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(world.astype(np.float32)))
    curves.CreateCurveVertexCountsAttr(Vt.IntArray([len(world)]))
    curves.CreateWidthsAttr(Vt.FloatArray([width]))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    set_computed_extent(curves)  # widths included
    curves.CreatePurposeAttr(UsdGeom.Tokens.guide)
    curves.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*colour)]))


def _author_rig(
    stage, rig: CharacterRig, atlas: TextureAtlas | FlatTexture | None, assets
) -> tuple[UsdSkel.Skeleton, UsdGeom.Mesh]:
    """The rig under the SkelRoot: Skeleton, Body (textured by ``atlas``) and Looks."""
    from usdanim.usd.template_io import define_character_mesh, define_material

    root = define_skel_root(stage, names.CHARACTER_PATH)
    stage.SetDefaultPrim(root.GetPrim())
    skel = define_skeleton(
        stage,
        f"{names.CHARACTER_PATH}/{names.SKELETON_NAME}",
        rig.skeleton,
        bind_world=rig.bind_world,
    )
    mesh = define_character_mesh(
        stage,
        f"{names.CHARACTER_PATH}/{names.BODY_NAME}",
        rig.points,
        rig.faces,
        rig.joint_indices,
        rig.joint_weights,
        skel,
        uv=None if atlas is None else atlas.uv,
        uv_indices=None if atlas is None else atlas.uv_indices,
        display_color=None if atlas is not None else rig.material.diffuse_color,
    )
    looks = f"{names.CHARACTER_PATH}/{names.LOOKS_NAME}"
    UsdGeom.Scope.Define(stage, Sdf.Path(looks))
    name = names.sanitize_name(rig.material.name or "Material")
    mat = define_material(
        stage,
        f"{looks}/{name}",
        rig.material,
        texture_asset=None if atlas is None else assets["texture"],
    )
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    return skel, mesh


def _write_record(
    stage,
    character: FittedCharacter,
    skel,
    mesh,
    template_asset: str | None,
) -> Usd.Prim:
    """The fitting record on ``names.FIT_PATH``: what every shape has (the placement,
    the given joints, the binding, the quality), then the shape's own."""
    cam = character.camera
    prim = stage.GetPrimAtPath(names.FIT_PATH)
    prim.AddAppliedSchema(names.FIT_API)
    v = Sdf.ValueTypeNames
    if template_asset:
        _set(prim, names.ATTR_FIT_TEMPLATE, v.Asset, Sdf.AssetPath(template_asset))
    prim.CreateRelationship(names.REL_FIT_SKELETON, custom=False).SetTargets([skel.GetPath()])
    prim.CreateRelationship(names.REL_FIT_MESH, custom=False).SetTargets([mesh.GetPath()])
    _set(prim, names.ATTR_FIT_PLACEMENT, v.Matrix4d, Gf.Matrix4d(placement_matrix(cam).tolist()))
    _set(prim, names.ATTR_FIT_SHAPE, v.Token, character.shape)
    fit = character.fit
    if isinstance(fit, BodyFit):
        _write_body_record(stage, prim, fit, character.rig, character.picture.loops[0].part)
    else:
        _write_flat_record(stage, prim, fit)
    _set(prim, names.ATTR_WEIGHTS_SOURCE, v.Token, character.weights_source)
    if character.binding is not None:
        if character.binding.builtin_template:
            _set(prim, names.ATTR_BINDING_BUILTIN_TEMPLATE, v.Bool, True)
        _write_binding(prim, character.binding.options)
    given = character.fit.given_joints
    if given:
        _set(prim, names.ATTR_GIVEN_JOINT_NAMES, v.TokenArray, Vt.TokenArray(list(given)))
        pts = np.array([given[n] for n in given], dtype=np.float32).reshape(-1, 2)
        _set(prim, names.ATTR_GIVEN_JOINT_POINTS, v.Float2Array, Vt.Vec2fArray.FromNumpy(pts))
    quality = character.quality
    if quality is not None:
        for name, value in (
            (names.ATTR_QUALITY_IOU, quality.iou),
            (names.ATTR_QUALITY_JOINT_RESIDUAL, quality.joint_residual),
            (names.ATTR_QUALITY_DISTORTION, quality.distortion),
            (names.ATTR_QUALITY_STRETCH, quality.stretch),
        ):
            _set(prim, name, v.Float, float(value))
        _set(prim, names.ATTR_QUALITY_FORCED, v.String, character.refusal or "")
    if isinstance(fit, BodyFit):
        _write_body_guides(stage, prim, fit, character.picture.loops[0].part)
    return prim


def _write_flat_record(stage, prim: Usd.Prim, r: FlatFit) -> None:
    """The flat character's record: the template's rest transforms with the flat
    skeleton's bone offsets (what ``animate`` retargets from), the template as placed and
    posed (its bind transforms). The picture plane's depth is the camera's
    (``usdanim:camera:planeZ``)."""
    v = Sdf.ValueTypeNames
    _set(prim, names.ATTR_FIT_TEMPLATE_REST, v.Matrix4dArray, matrices_to_vt(r.rest_transforms))
    _set(prim, names.ATTR_FIT_TEMPLATE_BIND, v.Matrix4dArray, matrices_to_vt(r.posed.bind_world))


def _write_body_record(stage, prim: Usd.Prim, r: BodyFit, rig: CharacterRig, part: str) -> None:
    """The inflated body's record (paper 4.1-4.4): the template as the fit started, the
    silhouette loop, the correspondences, the joints' triangles, the thickness ratios,
    and the template's own weights when the rig is bound with others (for ``--from``)."""
    t = r.posed
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    v = Sdf.ValueTypeNames
    _set(prim, names.ATTR_FIT_TEMPLATE_REST, v.Matrix4dArray, matrices_to_vt(r.rest_transforms))
    _set(
        prim,
        names.ATTR_FIT_TEMPLATE_POINTS,
        v.Point3dArray,
        Vt.Vec3dArray.FromNumpy(np.ascontiguousarray(t.points, dtype=np.float64)),
    )
    _set(prim, names.ATTR_FIT_TEMPLATE_BIND, v.Matrix4dArray, matrices_to_vt(t.bind_world))
    loop = np.asarray(r.silhouette, dtype=np.int32)
    _set(prim, names.ATTR_SILHOUETTE_INDICES, v.IntArray, Vt.IntArray.FromNumpy(loop))
    _set(prim, names.ATTR_SILHOUETTE_COUNTS, v.IntArray, Vt.IntArray([len(loop)]))
    _set(prim, names.ATTR_SILHOUETTE_PARTS, v.TokenArray, Vt.TokenArray([part]))
    _set(
        prim,
        names.ATTR_SILHOUETTE_TARGETS,
        v.Float2Array,
        Vt.Vec2fArray.FromNumpy(r.targets_pixels.astype(np.float32)),
    )
    anchors = loop[np.asarray(r.anchors, dtype=np.int64)]
    _set(prim, names.ATTR_ANCHOR_VERTICES, v.IntArray, Vt.IntArray.FromNumpy(anchors))
    _set(
        prim,
        names.ATTR_ANCHOR_POINTS,
        v.Float2Array,
        Vt.Vec2fArray.FromNumpy(r.anchor_pixels.astype(np.float32)),
    )
    _set(prim, names.ATTR_ANCHOR_NAMES, v.TokenArray, Vt.TokenArray(list(r.anchor_names)))
    _set(prim, names.ATTR_ANCHOR_SOURCE, v.Token, r.anchor_source)
    tri = r.welded_faces[r.binding.triangles].astype(np.int32)
    _set(prim, names.ATTR_JOINT_TRIANGLES, v.Int3Array, Vt.Vec3iArray.FromNumpy(tri))
    _set(
        prim,
        names.ATTR_JOINT_BARYCENTRICS,
        v.Float3Array,
        Vt.Vec3fArray.FromNumpy(r.binding.barycentric.astype(np.float32)),
    )
    th = r.thickness
    measured = np.flatnonzero(th.measured)
    clamped = measured[~np.isclose(th.ratio[measured], th.after[measured] / th.before[measured])]
    if len(clamped):
        log.warning(
            "thickness ratio clamped for %s", ", ".join(t.skeleton.names[j] for j in clamped)
        )
    _set(
        prim,
        names.ATTR_BONE_NAMES,
        v.TokenArray,
        Vt.TokenArray([t.skeleton.names[j] for j in measured]),
    )
    for name, values in (
        (names.ATTR_BONE_DISTANCE_BEFORE, th.before[measured] / mpu),
        (names.ATTR_BONE_DISTANCE_AFTER, th.after[measured] / mpu),
        (names.ATTR_BONE_RATIO, th.after[measured] / th.before[measured]),
    ):
        _set(prim, name, v.FloatArray, Vt.FloatArray.FromNumpy(values.astype(np.float32)))
    _set(
        prim,
        names.ATTR_VERTEX_THICKNESS_RATIO,
        v.FloatArray,
        Vt.FloatArray.FromNumpy(r.vertex_ratio.astype(np.float32)),
    )
    own = np.asarray(t.joint_indices), np.asarray(t.joint_weights)
    bound = rig.joint_indices, rig.joint_weights
    same = (a.shape == b.shape and np.array_equal(a, b) for a, b in zip(own, bound, strict=True))
    if not all(same):
        # the rig is bound with other weights than the template's: keep these for --from
        k = own[0].shape[1]
        ti = np.zeros((len(t.points), max(k, bound[0].shape[1])), np.int32)
        tw = np.zeros(ti.shape, np.float32)
        ti[:, :k], tw[:, :k] = t.joint_indices, t.joint_weights
        _set(prim, names.ATTR_FIT_TEMPLATE_JOINT_INDICES, v.IntArray,
             Vt.IntArray.FromNumpy(ti.ravel()))  # fmt: skip
        _set(prim, names.ATTR_FIT_TEMPLATE_JOINT_WEIGHTS, v.FloatArray,
             Vt.FloatArray.FromNumpy(tw.ravel()))  # fmt: skip


def _write_body_guides(stage, prim: Usd.Prim, r: BodyFit, part: str) -> None:
    """Guide prims of the body's record: the silhouette loop before the fit (blue) and
    the correspondences on the contour (red)."""
    t, cam = r.posed, r.camera
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    loop = np.asarray(r.silhouette, dtype=np.int32)
    width = 2.0 * cam.meters_per_pixel / mpu
    group = UsdGeom.Scope.Define(stage, prim.GetPath().AppendChild(names.SILHOUETTES_NAME))
    sil = cam.pixel_to_world(cam.world_to_pixel(t.points[loop]), z=cam.plane_z) / mpu
    _guide_curve(
        stage, str(group.GetPath().AppendChild(names.sanitize_name(part))), sil, width, _BLUE
    )
    pts = UsdGeom.Points.Define(stage, prim.GetPath().AppendChild(names.ANCHORS_NAME))
    where = cam.pixel_to_world(r.anchor_pixels, z=cam.plane_z) / mpu
    pts.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(where.astype(np.float32)))
    # per-point widths: OpenUSD computes no extent for Points with a constant width
    pts.CreateWidthsAttr(Vt.FloatArray.FromNumpy(np.full(len(where), 4.0 * width, np.float32)))
    pts.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    set_computed_extent(pts)
    pts.CreatePurposeAttr(UsdGeom.Tokens.guide)
    pts.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*_RED)]))


def _write_binding(prim: Usd.Prim, binding: BindingOptions) -> None:
    """``usdanim:fit:binding:*``: the options the character was bound with."""
    v = Sdf.ValueTypeNames
    _set(prim, names.ATTR_BINDING_OUTPUT, v.Bool, bool(binding.output))
    _set(prim, names.ATTR_BINDING_HEAT, v.Double, float(binding.heat))
    _set(prim, names.ATTR_BINDING_INFLUENCES, v.Int, int(binding.influences))
    _set(prim, names.ATTR_BINDING_SMOOTH, v.Double, float(binding.smooth))
    _set(prim, names.ATTR_BINDING_BLEND_DRIVERS, v.TokenArray,
         Vt.TokenArray(list(binding.blend_drivers)))  # fmt: skip
    _set(prim, names.ATTR_BINDING_BLEND_FRACTIONS, v.DoubleArray,
         Vt.DoubleArray(list(binding.blend_fractions)))  # fmt: skip
    _set(prim, names.ATTR_BINDING_BLEND_SMOOTH, v.Double, float(binding.blend_smooth))


def _read_binding(
    prim: Usd.Prim, weights: str, where: str, skeleton: Skeleton
) -> BindingOptions | None:
    """The options ``usdanim:fit:binding:*`` record, None on a stage written before them;
    their blend drivers must be joints of ``skeleton`` (the template's) with a parent."""
    attr = prim.GetAttribute(names.ATTR_BINDING_OUTPUT)
    if not (attr and attr.HasAuthoredValue()):
        return None
    defaults = BindingOptions()

    def get(name, default):
        a = prim.GetAttribute(name)
        return a.Get() if a and a.HasAuthoredValue() else default

    try:
        out = BindingOptions(
            weights=weights,
            output=bool(attr.Get()),
            heat=float(get(names.ATTR_BINDING_HEAT, defaults.heat)),
            influences=int(get(names.ATTR_BINDING_INFLUENCES, defaults.influences)),
            smooth=float(get(names.ATTR_BINDING_SMOOTH, defaults.smooth)),
            blend_drivers=tuple(str(d) for d in get(names.ATTR_BINDING_BLEND_DRIVERS, ())),
            blend_fractions=tuple(float(f) for f in get(names.ATTR_BINDING_BLEND_FRACTIONS, ())),
            blend_smooth=float(get(names.ATTR_BINDING_BLEND_SMOOTH, defaults.blend_smooth)),
        )
        for d in out.blend_drivers:
            if d not in skeleton.names or skeleton.parents[skeleton.index(d)] < 0:
                raise ValueError(f"blend driver {d!r} is not a joint of the template with a parent")
    except ValueError as exc:
        raise InputError(
            f"the recorded binding is not usable: {exc}; fit from the picture again",
            path=where,
            element=str(prim.GetPath()),
        ) from None
    return out


def write_fit_stage(
    character: FittedCharacter,
    path: str | os.PathLike[str],
    *,
    assets: dict[str, str],
) -> Path:
    """Write a :class:`usdanim.fit.character.FittedCharacter` as a stage (atomically).

    The character's :attr:`~usdanim.fit.character.FittedCharacter.binding` is recorded
    under ``usdanim:fit:binding:*`` (what ``--from`` re-binds with).
    ``assets`` names the files beside the stage (paths relative to it):
    ``"plate"`` and ``"mask"`` (required) and ``"texture"`` (when the character
    has one). The picture and template files are referenced relative to the
    stage too; a ``.usdz`` leaves them out (it packages every file it
    references, and ``--from`` re-runs from the ``.usda``).
    """
    from usdanim.usd.stage import check_usd_suffix, new_stage, save_stage

    suffix = check_usd_suffix(path)
    for key in ("plate", "mask") + (("texture",) if character.texture is not None else ()):
        if not assets.get(key):
            raise ValueError(f"assets[{key!r}] (a file beside the stage) is required")
    _check(character)
    folder = Path(path).parent
    packaged = suffix == ".usdz"
    stage = new_stage(up_axis="Y", meters_per_unit=1.0)
    skel, mesh = _author_rig(stage, character.rig, character.texture, assets)
    UsdGeom.Xform.Define(stage, Sdf.Path(names.PICTURE_PATH))
    cam = character.camera
    define_picture_camera(stage, cam)
    define_plate(stage, cam, assets["plate"])
    pic = character.picture
    width, height = pic.original_size
    record = PictureRecord(
        camera=cam,
        loops=pic.loops,
        source=None if packaged else _relative(pic.source, folder),
        mask=assets["mask"],
        plate=assets["plate"],
        original_size=(width, height),
        working_scale=pic.working_scale,
        kind=pic.kind,
        method=pic.method,
        rect=pic.rect,
    )
    write_picture_record(stage, record)
    template_asset = None
    if character.template_source and not packaged:
        template_asset = _relative(character.template_source, folder)
    _write_record(stage, character, skel, mesh, template_asset)
    set_computed_extent(stage.GetPrimAtPath(names.CHARACTER_PATH))
    return save_stage(stage, path)


@dataclass(frozen=True, eq=False)
class StoredFit:
    """A fitting record read back (:func:`read_fit_record`); working pixels, metres.

    Attributes
    ----------
    picture
        The picture side (camera, contour loops, asset paths as authored).
    template
        The template as the fit started from (``templatePoints``,
        ``templateBindTransforms``; topology and weights from the Body mesh;
        the skeleton's rest = ``templateRestTransforms``).
    template_rest : (J, 4, 4)
        ``usdanim:fit:templateRestTransforms``.
    material
        The Body's material (name, constant colour).
    fitted_points : (V, 3)
        The Body's points.
    silhouette : (n,) ; targets : (n, 2)
        The silhouette loop and where each vertex was sent.
    anchor_vertices : (m,) ; anchor_points : (m, 2) ; anchor_names ; anchor_source
        The correspondences.
    joint_triangles : (J, 3) ; joint_barycentrics : (J, 3)
    bone_names ; bone_before, bone_after, bone_ratio : (B,)
    vertex_ratio : (V,)
    placement : (4, 4)
    source_path, mask_path, plate_path, template_path
        Resolved files (absolute) or None where not authored or not found.
    weights_source
        ``usdanim:fit:weights``, the ``--weights`` the fit was bound with
        (``"template"`` where not authored).
    binding
        The options the fit was bound with (``usdanim:fit:binding:*``), None on a stage
        written before they were recorded.
    builtin_template
        ``usdanim:fit:binding:builtinTemplate``: the fit started from the built-in template.
    """

    picture: PictureRecord
    template: Template
    template_rest: np.ndarray
    material: Material
    fitted_points: np.ndarray
    silhouette: np.ndarray
    targets: np.ndarray
    anchor_vertices: np.ndarray
    anchor_points: np.ndarray
    anchor_names: tuple[str, ...]
    anchor_source: str
    joint_triangles: np.ndarray
    joint_barycentrics: np.ndarray
    given_joints: dict
    bone_names: tuple[str, ...]
    bone_before: np.ndarray
    bone_after: np.ndarray
    bone_ratio: np.ndarray
    vertex_ratio: np.ndarray
    placement: np.ndarray
    source_path: str | None
    mask_path: str | None
    plate_path: str | None
    template_path: str | None
    weights_source: str
    binding: BindingOptions | None = None
    builtin_template: bool = False


def _read_material(stage: Usd.Stage, mesh: Usd.Prim) -> Material:
    mat, _ = UsdShade.MaterialBindingAPI(mesh).ComputeBoundMaterial()
    colour = (0.8, 0.65, 0.55)
    name = "Skin"
    if mat:
        name = names.unsanitize_name(mat.GetPrim().GetName())
        for child in mat.GetPrim().GetChildren():
            shader = UsdShade.Shader(child)
            diffuse = shader.GetInput("diffuseColor") if shader else None
            if diffuse and not diffuse.HasConnectedSource() and diffuse.Get() is not None:
                r, g, b = (float(c) for c in diffuse.Get())
                colour = (r, g, b)
    return Material(name=name, diffuse_color=colour)


def _given_joints(prim) -> dict:
    """``{joint name: (x, y) working pixels}`` of ``usdanim:fit:givenJoints:*`` ({} if absent)."""
    n_attr = prim.GetAttribute(names.ATTR_GIVEN_JOINT_NAMES)
    p_attr = prim.GetAttribute(names.ATTR_GIVEN_JOINT_POINTS)
    if not (n_attr and n_attr.HasAuthoredValue() and p_attr and p_attr.HasAuthoredValue()):
        return {}
    pts = np.asarray(p_attr.Get(), dtype=np.float64).reshape(-1, 2)
    labels = [str(t) for t in n_attr.Get()]
    return {n: (float(x), float(y)) for n, (x, y) in zip(labels, pts, strict=False)}


def read_fit_record(path: str | os.PathLike[str]) -> StoredFit:
    """Read a stage written by :func:`write_fit_stage` (InputError naming what is missing)."""
    from usdanim.usd.stage import open_stage

    stage = open_stage(path)
    where = str(path)
    elem = fit_record_path(stage)
    picture = read_picture_record(stage, elem)
    prim = stage.GetPrimAtPath(elem)
    if names.FIT_API not in prim.GetAppliedSchemas():
        raise InputError(
            f"{elem} has no {names.FIT_API} record; was this stage written by usdanim fit?",
            path=where,
            element=elem,
        )

    def get(name: str, required: bool = True):
        attr = prim.GetAttribute(name)
        value = attr.Get() if attr and attr.HasAuthoredValue() else None
        if value is None and required:
            raise InputError(f"the fitting record lacks {name}", path=where, element=elem)
        return value

    if str(get(names.ATTR_FIT_SHAPE, False) or names.SHAPE_INFLATED) == names.SHAPE_FLAT:
        raise InputError(
            "this stage holds a flat character (usdanim:fit:shape = flat); --from re-runs "
            "the inflated body's fit only: fit the picture again with --shape flat",
            path=where,
            element=elem,
        )

    def target(rel: str, kind) -> Usd.Prim:
        targets = (
            prim.GetRelationship(rel).GetForwardedTargets() if prim.HasRelationship(rel) else []
        )
        found = stage.GetPrimAtPath(targets[0]) if len(targets) == 1 else None
        if not found or not found.IsA(kind):
            raise InputError(
                f"{rel} must target the fitted {kind.__name__}", path=where, element=elem
            )
        return found

    skel = UsdSkel.Skeleton(target(names.REL_FIT_SKELETON, UsdSkel.Skeleton))
    mesh_prim = target(names.REL_FIT_MESH, UsdGeom.Mesh)
    mesh = UsdGeom.Mesh(mesh_prim)
    tokens = [str(t) for t in skel.GetJointsAttr().Get() or []]
    topology = UsdSkel.Topology(Vt.TokenArray(tokens))
    parents = np.array(topology.GetParentIndices(), dtype=np.int64)
    original = skel.GetPrim().GetAttribute(names.ATTR_ORIGINAL_JOINT_NAMES)
    joint_names = (
        list(original.Get())
        if original and original.HasAuthoredValue()
        else [names.unsanitize_name(t.rsplit("/", 1)[-1]) for t in tokens]
    )
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get() or [], dtype=np.int64)
    if not len(counts) or np.any(counts != 3):
        raise InputError(
            "the fitted mesh must be triangles", path=where, element=str(mesh_prim.GetPath())
        )
    faces = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
    fitted = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
    binding = UsdSkel.BindingAPI(mesh_prim)
    idx_pv, wts_pv = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
    k = idx_pv.GetElementSize()
    idx = np.asarray(idx_pv.Get(), dtype=np.int64).reshape(-1, k)
    wts = np.asarray(wts_pv.Get(), dtype=np.float64).reshape(-1, k)
    own_i = prim.GetAttribute(names.ATTR_FIT_TEMPLATE_JOINT_INDICES)
    own_w = prim.GetAttribute(names.ATTR_FIT_TEMPLATE_JOINT_WEIGHTS)
    if own_i and own_i.HasAuthoredValue() and own_w and own_w.HasAuthoredValue():
        ti = np.asarray(own_i.Get(), dtype=np.int64)
        tw = np.asarray(own_w.Get(), dtype=np.float64)
        if len(ti) == len(tw) == k * len(fitted):  # the Body has fitted weights
            idx, wts = ti.reshape(-1, k), tw.reshape(-1, k)
            # zero-padded to the Body's width: the template's own are as wide as they were
            used = max(1, int(np.flatnonzero(wts.any(axis=0)).max(initial=0)) + 1)
            idx, wts = idx[:, :used], wts[:, :used]

    rest = vt_to_matrices(get(names.ATTR_FIT_TEMPLATE_REST))
    bind = vt_to_matrices(get(names.ATTR_FIT_TEMPLATE_BIND))
    tpl_points = np.asarray(get(names.ATTR_FIT_TEMPLATE_POINTS), dtype=np.float64)
    n_j = len(tokens)
    # The template the fit started from has no blend joints (the fit adds them after its
    # joints): drop them.
    blend = sorted(j for j, _, _ in recorded_blends(skel.GetPrim(), joint_names, parents))
    if blend and blend == list(range(n_j - len(blend), n_j)):
        n_j -= len(blend)
        joint_names, parents = joint_names[:n_j], parents[:n_j]
    if (
        len(rest) != n_j
        or len(bind) != n_j
        or len(tpl_points) != len(fitted)
        or len(idx) != len(fitted)
    ):
        raise InputError(
            f"the fitting record does not match the character: {len(tpl_points)} template "
            f"points for {len(fitted)} mesh points, {len(rest)}/{len(bind)} transforms for "
            f"{n_j} joints",
            path=where,
            element=elem,
        )
    try:
        template = Template(
            points=tpl_points,
            faces=faces,
            skeleton=Skeleton(tuple(joint_names), parents, rest),
            bind_world=bind,
            joint_indices=idx,
            joint_weights=wts,
            materials=(_read_material(stage, mesh_prim),),
        )
    except ValueError as exc:
        raise InputError(
            f"the fitted character is not usable: {exc}",
            path=where,
            element=str(mesh_prim.GetPath()),
        ) from None

    def arr(name, dtype, shape=None, required=True):
        value = get(name, required)
        if value is None:
            return None
        out = np.asarray(value, dtype=dtype)
        if out.dtype.kind == "f" and not np.all(np.isfinite(out)):
            bad = int(out.size - np.count_nonzero(np.isfinite(out)))
            raise InputError(
                f"{bad} NaN or infinite value(s) in the fitting record; give finite numbers "
                "(usdanim validate lists them)",
                path=where,
                element=name,
            )
        return out.reshape(shape) if shape is not None else out

    def resolved(attr_prim: Usd.Prim, name: str) -> str | None:
        attr = attr_prim.GetAttribute(name)
        value = attr.Get() if attr and attr.HasAuthoredValue() else None
        return value.resolvedPath or None if value is not None and value.path else None

    anchor_vertices = arr(names.ATTR_ANCHOR_VERTICES, np.int64)
    anchor_points = arr(names.ATTR_ANCHOR_POINTS, np.float64, (-1, 2))
    anchor_names = tuple(str(s) for s in get(names.ATTR_ANCHOR_NAMES))
    if not (len(anchor_vertices) == len(anchor_points) == len(anchor_names)):
        raise InputError(
            f"the anchors need one vertex, point and name each (got {len(anchor_vertices)}, "
            f"{len(anchor_points)}, {len(anchor_names)})",
            path=where,
            element=names.ATTR_ANCHOR_POINTS,
        )
    bone_names = tuple(str(s) for s in get(names.ATTR_BONE_NAMES, False) or [])
    weights_source = str(get(names.ATTR_WEIGHTS_SOURCE, False) or "template")
    return StoredFit(
        picture=picture,
        template=template,
        template_rest=rest,
        material=template.materials[0],
        fitted_points=fitted,
        silhouette=arr(names.ATTR_SILHOUETTE_INDICES, np.int64),
        targets=arr(names.ATTR_SILHOUETTE_TARGETS, np.float64, (-1, 2)),
        anchor_vertices=anchor_vertices,
        anchor_points=anchor_points,
        anchor_names=anchor_names,
        anchor_source=str(get(names.ATTR_ANCHOR_SOURCE, False) or "auto"),
        joint_triangles=arr(names.ATTR_JOINT_TRIANGLES, np.int64, (-1, 3)),
        joint_barycentrics=arr(names.ATTR_JOINT_BARYCENTRICS, np.float64, (-1, 3)),
        given_joints=_given_joints(prim),
        bone_names=bone_names,
        bone_before=np.asarray(get(names.ATTR_BONE_DISTANCE_BEFORE, False) or [], np.float64),
        bone_after=np.asarray(get(names.ATTR_BONE_DISTANCE_AFTER, False) or [], np.float64),
        bone_ratio=np.asarray(get(names.ATTR_BONE_RATIO, False) or [], np.float64),
        vertex_ratio=arr(names.ATTR_VERTEX_THICKNESS_RATIO, np.float64),
        placement=np.array(get(names.ATTR_FIT_PLACEMENT), dtype=np.float64).reshape(4, 4),
        source_path=resolved(prim, names.ATTR_PICTURE_SOURCE),
        mask_path=resolved(prim, names.ATTR_PICTURE_MASK),
        plate_path=resolved(prim, names.ATTR_PICTURE_PLATE),
        template_path=resolved(prim, names.ATTR_FIT_TEMPLATE),
        weights_source=weights_source,
        binding=_read_binding(prim, weights_source, where, template.skeleton),
        builtin_template=bool(get(names.ATTR_BINDING_BUILTIN_TEMPLATE, False)),
    )
