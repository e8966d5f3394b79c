"""A character stage with retargeted motions baked in (``usdanim animate``'s output).

Reading (:func:`load_character`): the character is read through
:func:`usdanim.usd.template_io.read_template` (any UsdSkel asset). A stage in
usdanim's own layout (``/Character`` SkelRoot, its ``Skeleton`` and the skinned
``Body``, metres, Y up, no transforms above the skeleton, the mesh exactly as
the template reads it: every ``usdanim template`` and fitted stage) is
*flattened* and kept whole, so ``/Character/Picture``, ``/Character/Fit`` and everything else
survive. Any other asset is re-authored in that layout from the template
(:func:`usdanim.usd.template_io.author_template`), in metres, Y up.

Writing (:func:`write_animated_stage`): each motion becomes a SkelAnimation at
``<Skeleton>/Motion`` bound through ``skel:animationSource``
(:mod:`usdanim.usd.anim`), or, with ``variants``, one per variant of a
``motion`` variant set on the SkelRoot (USD allows one animationSource per
skeleton; the first motion is selected). The SkelRoot's extent is authored at
every frame as UsdSkel computes it (:func:`usdanim.usd.geometry.author_skel_root_extent`;
inside each variant). Stage
metadata gets timeCodesPerSecond = framesPerSecond and the start/end time
codes.

``bake_points`` writes a point cache instead of UsdSkel skinning, like
``UsdSkel.BakeSkinning`` but from :mod:`usdanim.skinning`: the Body's points
(and extent) are time-sampled at every frame and its skinning properties and
SkelBindingAPI are removed, so tools that do not read UsdSkel play the same
motion. The Skeleton and its animation stay, for tools that do.

Asset paths (textures, the picture record's images) are rewritten relative to
the output; assets inside a package (``.usdz``) are extracted beside it as
``<output stem>.<name>``; a ``.usdz`` output packages them all.
"""

from __future__ import annotations

import logging
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Ar, Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdanim import names
from usdanim.errors import InputError
from usdanim.motion.blend import core_joints, with_blend_rows
from usdanim.skeleton import Motion
from usdanim.template.model import Template
from usdanim.usd.anim import define_skel_animation
from usdanim.usd.geometry import author_skel_root_extent, vertex_normals
from usdanim.usd.skel import vt_to_matrices
from usdanim.usd.stage import check_usd_suffix, new_stage, open_stage, package_usdz, save_stage

__all__ = [
    "Clip",
    "CharacterStage",
    "load_character",
    "write_animated_stage",
    "package_usdz",
    "VARIANT_SET",
]

log = logging.getLogger(__name__)

#: Name of the variant set holding one motion per variant.
VARIANT_SET = "motion"
_SKELETON_PATH = f"{names.CHARACTER_PATH}/{names.SKELETON_NAME}"
_BODY_PATH = f"{names.CHARACTER_PATH}/{names.BODY_NAME}"
# Frames skinned at once for a point cache (a 20k-vertex chunk is ~50 MB).
_BAKE_CHUNK = 100
_SKIN_PROPERTIES = (
    "primvars:skel:jointIndices",
    "primvars:skel:jointWeights",
    "primvars:skel:geomBindTransform",
    "skel:skeleton",
    "skel:joints",
    "skel:skinningMethod",
    "skel:blendShapes",
    "skel:blendShapeTargets",
)


@dataclass(frozen=True)
class Clip:
    """One motion to write.

    Attributes
    ----------
    name : str
        Variant name (a valid identifier) and label in messages.
    motion : Motion
        On the character's skeleton (its joint order), metres, Y up.
    times : (F,) float64
        Time code of each frame.
    comment : str
        Where it came from (written into the layer's comment).
    """

    name: str
    motion: Motion
    times: np.ndarray
    comment: str = ""


@dataclass
class CharacterStage:
    """A character ready to receive motions.

    Attributes
    ----------
    template : Template
        The character as arrays (metres, Y up); its joint order is the motions'.
    stage : Usd.Stage
        An in-memory stage in usdanim's layout (flattened or re-authored).
    source : Path
        The character file.
    tokens : list of str
        The Skeleton's joint token of each template joint.
    rebuilt : bool
        Whether the stage was re-authored from the template.
    template_rest : (J, 4, 4) float64 or None
        The template's own rest pose from a fitting record
        (``usdanim:fit:templateRestTransforms``), in template joint order.
    flat_plane : float or None
        A flat character's picture plane (world z, metres: ``usdanim:camera:planeZ`` of a
        record with ``usdanim:fit:shape = flat``), None for any other character.
    """

    template: Template
    stage: Usd.Stage
    source: Path
    tokens: list[str]
    rebuilt: bool
    template_rest: np.ndarray | None = None
    flat_plane: float | None = None


def _skeleton_prim(stage: Usd.Stage, source: Path) -> Usd.Prim:
    predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    skeletons = [p for p in stage.Traverse(predicate) if p.IsA(UsdSkel.Skeleton)]
    if not skeletons:
        raise InputError(
            "no Skeleton in this stage: animate needs a rigged character "
            "(make one with 'usdanim template')",
            path=source,
        )
    return skeletons[0]


def _joint_labels(skel_prim: Usd.Prim, tokens: list[str]) -> list[str]:
    attr = skel_prim.GetAttribute(names.ATTR_ORIGINAL_JOINT_NAMES)
    labels = list(attr.Get() or []) if attr and attr.HasAuthoredValue() else []
    if len(labels) != len(tokens):
        labels = [t.rsplit("/", 1)[-1] for t in tokens]
    return [str(n) for n in labels]


def _is_our_layout(stage: Usd.Stage, template: Template) -> list[str] | None:
    """The joint tokens in template order if ``stage`` is in our layout, else None."""
    skel = stage.GetPrimAtPath(_SKELETON_PATH)
    body = stage.GetPrimAtPath(_BODY_PATH)
    root = stage.GetPrimAtPath(names.CHARACTER_PATH)
    if not (root and root.IsA(UsdSkel.Root) and skel and skel.IsA(UsdSkel.Skeleton)):
        return None
    if not (body and body.IsA(UsdGeom.Mesh)):
        return None
    if UsdGeom.GetStageUpAxis(stage) != UsdGeom.Tokens.y:
        return None
    if abs(float(UsdGeom.GetStageMetersPerUnit(stage)) - 1.0) > 1e-12:
        return None
    if not template.conversion.is_identity:
        return None
    xf = UsdGeom.XformCache(Usd.TimeCode.Default())
    if not np.allclose(np.array(xf.GetLocalToWorldTransform(skel)), np.eye(4), atol=1e-12):
        return None
    tokens = [str(t) for t in UsdSkel.Skeleton(skel).GetJointsAttr().Get() or []]
    labels = _joint_labels(skel, tokens)
    if len(set(labels)) != len(labels) or sorted(labels) != sorted(template.skeleton.names):
        return None
    by_label = dict(zip(labels, tokens, strict=True))
    ordered = [by_label[n] for n in template.skeleton.names]
    # The Body must be the template's mesh as is (no repair changed it).
    binding = UsdSkel.BindingAPI(body)
    points = np.asarray(UsdGeom.Mesh(body).GetPointsAttr().Get() or [], dtype=np.float64)
    indices = binding.GetJointIndicesPrimvar()
    weights = binding.GetJointWeightsPrimvar()
    if points.shape != template.points.shape or not indices or not weights:
        return None
    if not np.allclose(points, template.points, atol=1e-6):
        return None
    k = indices.GetElementSize()
    idx = np.asarray(indices.Get() or [], dtype=np.int64)
    if k != template.joint_indices.shape[1] or idx.size != template.joint_indices.size:
        return None
    # Body indices refer to the USD joint order; compare in template order.
    usd_to_template = {t: i for i, t in enumerate(ordered)}
    remap = np.array([usd_to_template[t] for t in tokens])
    if not np.array_equal(remap[idx.reshape(-1, k)], template.joint_indices):
        return None
    gbt = binding.GetGeomBindTransformAttr()
    if gbt and gbt.HasAuthoredValue() and not np.allclose(np.array(gbt.Get()), np.eye(4)):
        return None
    return ordered


def load_character(path: str | os.PathLike[str]) -> CharacterStage:
    """Read a character stage (see the module notes); InputError if it is not one."""
    from usdanim.usd.template_io import author_template, read_template

    source = Path(path)
    stage = open_stage(source)
    _skeleton_prim(stage, source)  # a clear error before the template reader's
    if stage.GetPrimAtPath(names.CHARACTER_PATH) and stage.GetPrimAtPath(
        names.CHARACTER_PATH
    ).GetVariantSets().HasVariantSet(VARIANT_SET):
        raise InputError(
            f"this stage already has a '{VARIANT_SET}' variant set (an animate output); "
            "animate the character stage it was made from",
            path=source,
        )
    # A stage in our layout is animated as written, its mesh vertex for vertex (a fit can
    # squeeze triangles to nothing; repairing them would drop vertices and, with them,
    # the layout: the picture, its cameras and the record); any other is repaired.
    template = read_template(source, repair_faces=False)
    tokens = _is_our_layout(stage, template)
    if tokens is None:
        template = read_template(source)
        tokens = _is_our_layout(stage, template)
    template_rest = None
    if tokens is not None:
        flat = Usd.Stage.Open(stage.Flatten())
        _relocate_assets(flat, stage)
        fit = stage.GetPrimAtPath(names.FIT_PATH)
        attr = fit.GetAttribute(names.ATTR_FIT_TEMPLATE_REST) if fit else None
        if attr and attr.HasAuthoredValue():
            rest = vt_to_matrices(attr.Get())
            if template.skeleton.blends and len(rest) == len(core_joints(template.skeleton)):
                # the record holds the template's joints: the blend joints follow their drivers
                rest = with_blend_rows(template.skeleton, rest)
            if len(rest) == len(tokens):
                usd_tokens = [
                    str(t)
                    for t in UsdSkel.Skeleton(stage.GetPrimAtPath(_SKELETON_PATH))
                    .GetJointsAttr()
                    .Get()
                ]
                template_rest = rest[[usd_tokens.index(t) for t in tokens]]
        return CharacterStage(template, flat, source, tokens, False, template_rest,
                              _flat_plane(fit))  # fmt: skip
    log.info(
        "%s is not in usdanim's layout (%s); re-authoring it from its template",
        source,
        template.conversion.note,
    )
    out = new_stage(up_axis="Y", meters_per_unit=1.0)
    assets = {i: m.texture for i, m in enumerate(template.materials) if m.texture}
    author_template(out, template, texture_assets=assets)
    from usdanim.skeleton import joint_paths

    return CharacterStage(template, out, source, joint_paths(template.skeleton), True)


def _flat_plane(fit: Usd.Prim) -> float | None:
    """The picture plane's world z (metres) of a flat character's record, else None."""
    if not fit:
        return None
    shape = fit.GetAttribute(names.ATTR_FIT_SHAPE)
    if not (shape and shape.HasAuthoredValue() and shape.Get() == names.SHAPE_FLAT):
        return None
    plane = fit.GetAttribute(names.ATTR_CAMERA_PLANE_Z)
    value = plane.Get() if plane and plane.HasAuthoredValue() else 0.0
    mpu = float(UsdGeom.GetStageMetersPerUnit(fit.GetStage()))
    return float(value) * mpu


def _relocate_assets(flat: Usd.Stage, composed: Usd.Stage) -> None:
    """Make every asset path of the flattened stage absolute (resolved in ``composed``).

    :func:`write_animated_stage` makes them relative to the output again.
    """
    for prim in flat.Traverse(Usd.PrimAllPrimsPredicate):
        src = composed.GetPrimAtPath(prim.GetPath())
        if not src:
            continue
        for attr in prim.GetAttributes():
            if attr.GetTypeName() != Sdf.ValueTypeNames.Asset or not attr.HasAuthoredValue():
                continue
            value = src.GetAttribute(attr.GetName()).Get()
            if value is not None and value.resolvedPath:
                attr.Set(Sdf.AssetPath(value.resolvedPath))


def _bind_pose_reach(template: Template) -> float:
    """Largest distance of a vertex from its strongest joint in the bind pose (metres)."""
    joints = template.bind_world[:, 3, :3]
    strongest = template.joint_indices[:, 0]
    return float(np.linalg.norm(template.points - joints[strongest], axis=1).max(initial=0.0))


def _extent(template: Template, clips: list[Clip]) -> np.ndarray:
    pad = _bind_pose_reach(template)
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for clip in clips:
        pts = clip.motion.world_matrices()[..., 3, :3].reshape(-1, 3)
        lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))
    return np.stack([lo - pad, hi + pad])


def _write_point_cache(stage, body, template: Template, clip: Clip) -> None:
    from usdanim.skinning import skin_frames, skinning_matrices

    mesh = UsdGeom.Mesh(body)
    points, extent = mesh.GetPointsAttr(), mesh.GetExtentAttr()
    normals = mesh.CreateNormalsAttr()
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
    if np.any(counts != 3):
        raise ValueError("a point cache needs a triangle Body")
    faces = indices.reshape(-1, 3)
    world = clip.motion.world_matrices()
    with Sdf.ChangeBlock():
        for a in range(0, len(world), _BAKE_CHUNK):
            skin = skinning_matrices(template.bind_world, world[a : a + _BAKE_CHUNK])
            frames = skin_frames(
                template.points, template.joint_indices, template.joint_weights, skin
            )
            for f, p in enumerate(frames):
                code = Usd.TimeCode(float(clip.times[a + f]))
                p32 = p.astype(np.float32)
                points.Set(Vt.Vec3fArray.FromNumpy(p32), code)
                normals.Set(
                    Vt.Vec3fArray.FromNumpy(vertex_normals(p32, faces).astype(np.float32)), code
                )
                extent.Set(UsdGeom.PointBased.ComputeExtent(points.Get(code)), code)


def _warn_behind_plate(stage: Usd.Stage, box: np.ndarray) -> None:
    """Warn when the motion's bounds reach behind the picture's plate card."""
    plate = stage.GetPrimAtPath(f"{names.PICTURE_PATH}/{names.PLATE_NAME}")
    if not plate:
        return
    purposes = [UsdGeom.Tokens.default_, UsdGeom.Tokens.render, UsdGeom.Tokens.proxy]
    bound = UsdGeom.BBoxCache(Usd.TimeCode.Default(), purposes).ComputeWorldBound(plate)
    plate_z = float(bound.ComputeAlignedRange().GetMax()[2])
    if float(box[0, 2]) < plate_z:
        log.warning(
            "the motion reaches %.2f m behind the picture's plate (z %.2f): the character "
            "will disappear behind the background; try --in-place",
            plate_z - float(box[0, 2]),
            plate_z,
        )


def _take_points(template: Template, clips: list[Clip], max_vertices: int = 4000) -> np.ndarray:
    """(N, 3) the skinned mesh (every k-th vertex, at most ``max_vertices``) at every frame."""
    from usdanim.skinning import skin_frames, skinning_matrices

    step = max(1, -(-len(template.points) // max_vertices))
    keep = np.arange(0, len(template.points), step)
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    extremes = []
    for clip in clips:
        world = clip.motion.world_matrices()
        for a in range(0, len(world), _BAKE_CHUNK):
            skin = skinning_matrices(template.bind_world, world[a : a + _BAKE_CHUNK])
            frames = skin_frames(
                template.points[keep], template.joint_indices[keep], template.joint_weights[keep],
                skin,
            )  # fmt: skip
            flat = frames.reshape(-1, 3)
            lo, hi = np.minimum(lo, flat.min(axis=0)), np.maximum(hi, flat.max(axis=0))
            extremes.append(flat[np.argmin(flat, axis=0)])
            extremes.append(flat[np.argmax(flat, axis=0)])
    return np.concatenate(extremes) if extremes else np.zeros((0, 3))


def _plate_texture(stage: Usd.Stage) -> Sdf.AssetPath | None:
    """The file of the UsdUVTexture on the picture's plate card (None: no plate)."""
    from pxr import UsdShade

    plate = stage.GetPrimAtPath(f"{names.PICTURE_PATH}/{names.PLATE_NAME}")
    if not plate:
        return None
    material, _ = UsdShade.MaterialBindingAPI(plate).ComputeBoundMaterial()
    if not material:
        return None
    for prim in Usd.PrimRange(material.GetPrim()):
        shader = UsdShade.Shader(prim)
        if shader and shader.GetIdAttr().Get() == "UsdUVTexture":
            value = shader.GetInput("file").Get() if shader.GetInput("file") else None
            if value is not None and value.path:
                return value
    return None


def _author_shot(stage: Usd.Stage, template: Template, clips: list[Clip]) -> None:
    """``<picture>/ShotCamera`` framing the whole take, and ``ShotPlate`` behind it.

    For a character with a picture camera (a fitted character): the picture
    camera widened and shifted to the union of the picture and the take's
    screen bounds plus a margin (:mod:`usdanim.framing`); the plate card
    extended to fill it, its texture mirrored beyond the picture (UsdUVTexture
    ``wrap = mirror``), a centimetre behind the picture's own plate. Nothing
    for a character without a picture.
    """
    from usdanim.framing import screen_bounds, shot_camera, shot_window
    from usdanim.usd.picture import (
        PLATE_OFFSET,
        define_picture_camera,
        define_plate,
        read_picture_record,
    )

    camera_path = f"{names.PICTURE_PATH}/{names.PICTURE_CAMERA_NAME}"
    if not stage.GetPrimAtPath(camera_path) or not stage.GetPrimAtPath(names.FIT_PATH):
        return
    try:
        picture = read_picture_record(stage).camera
    except InputError:
        return
    if float(UsdGeom.GetStageMetersPerUnit(stage)) != 1.0:
        return  # our layout is metres; another stage keeps its own cameras
    points = _take_points(template, clips)
    bounds = screen_bounds(picture, points) if len(points) else None
    window = shot_window(picture.width, picture.height, bounds)
    shot = shot_camera(picture, window)
    define_picture_camera(stage, shot, f"{names.PICTURE_PATH}/{names.SHOT_CAMERA_NAME}")
    log.info(
        "shot camera: picture pixels x %d..%d, y %d..%d (the picture is %dx%d)",
        window[0], window[2], window[1], window[3], picture.width, picture.height,
    )  # fmt: skip
    texture = _plate_texture(stage)
    if texture is None:
        return
    x0, y0, x1, y1 = window
    # Corners BL, BR, TR, TL of the shot in picture pixels, as st of the picture's texture.
    px = np.array([[x0, y1], [x1, y1], [x1, y0], [x0, y0]], dtype=np.float64)
    st = np.stack([px[:, 0] / picture.width, 1.0 - px[:, 1] / picture.height], axis=1)
    define_plate(
        stage, shot, texture.path, f"{names.PICTURE_PATH}/{names.SHOT_PLATE_NAME}",
        offset=PLATE_OFFSET + 0.01, st=st, wrap="mirror", material_name="ShotPlateMaterial",
    )  # fmt: skip


def _unskin(body: Usd.Prim) -> None:
    for name in _SKIN_PROPERTIES:
        if body.HasProperty(name):
            body.RemoveProperty(name)
    if body.HasAPI(UsdSkel.BindingAPI):
        body.RemoveAPI(UsdSkel.BindingAPI)
    if body.HasAttribute("normals"):  # bind-pose normals: the point cache samples its own
        body.RemoveProperty("normals")


def _localise(stage: Usd.Stage, output: Path, packaging: bool) -> list[Path]:
    """Asset paths relative to ``output``; package members extracted (returns new files)."""
    written: list[Path] = []
    folder = output.parent.resolve()
    taken: dict[str, str] = {}
    for prim in stage.Traverse(Usd.PrimAllPrimsPredicate):
        for attr in prim.GetAttributes():
            if attr.GetTypeName() != Sdf.ValueTypeNames.Asset or not attr.HasAuthoredValue():
                continue
            value = attr.Get()
            if value is None or not value.path:
                continue
            resolved = value.resolvedPath or value.path
            if resolved in taken:
                attr.Set(Sdf.AssetPath(taken[resolved]))
                continue
            inside_package = resolved.endswith("]") and "[" in resolved
            if not inside_package and not os.path.isabs(resolved):
                continue  # unresolved: left as authored (validate reports it)
            if inside_package or packaging:
                base = Path(resolved.rstrip("]").split("[")[-1]).name
                name, k = f"{output.stem}.{base}", 1
                while (folder / name).exists() and not (
                    not inside_package and (folder / name).resolve() == Path(resolved).resolve()
                ):
                    k += 1
                    name = f"{output.stem}.{k}.{base}"
                dst = folder / name
                if inside_package:
                    asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved))
                    if asset is None:
                        log.warning("cannot read %s; left as is", resolved)
                        continue
                    dst.write_bytes(bytes(asset.GetBuffer()))
                    written.append(dst)
                elif not dst.exists():
                    shutil.copyfile(resolved, dst)
                    written.append(dst)
                new = name
            else:
                new = Path(os.path.relpath(resolved, folder)).as_posix()
            taken[resolved] = new
            attr.Set(Sdf.AssetPath(new))
    return written


def write_animated_stage(
    character: CharacterStage,
    clips: list[Clip],
    output: str | os.PathLike[str],
    *,
    time_codes_per_second: float,
    variants: bool = False,
    bake_points: bool = False,
) -> Path:
    """Author ``clips`` onto the character and save it to ``output`` (see the module notes).

    The character's in-memory stage is modified. Nothing is written on
    failure; ``output`` may be .usda, .usdc or .usdz.
    """
    target = Path(output)
    suffix = check_usd_suffix(target)
    if not clips:
        raise ValueError("no motion to write")
    if len(clips) > 1 and not variants:
        raise ValueError("several motions need variants=True (or one stage each)")
    template = character.template
    for clip in clips:
        if clip.motion.skeleton.names != template.skeleton.names:
            raise ValueError(f"motion {clip.name!r} is not on the character's skeleton")
    stage = character.stage
    skel_prim = _skeleton_prim(stage, character.source)
    skel = UsdSkel.Skeleton(skel_prim)
    root = stage.GetPrimAtPath(names.CHARACTER_PATH)
    body = stage.GetPrimAtPath(_BODY_PATH)
    anim_path = skel_prim.GetPath().AppendChild(names.ANIMATION_NAME)

    first = min(float(c.times[0]) for c in clips)
    last = max(float(c.times[-1]) for c in clips)
    stage.SetTimeCodesPerSecond(float(time_codes_per_second))
    stage.SetFramesPerSecond(float(time_codes_per_second))
    stage.SetStartTimeCode(first)
    stage.SetEndTimeCode(last)
    box = _extent(template, clips)
    _warn_behind_plate(stage, box)
    _author_shot(stage, template, clips)
    # UsdSkel bounds the SkelRoot per time: its extent is authored at every frame of the
    # motion (inside each variant), never once for the whole take
    root.GetAttribute(UsdGeom.Tokens.extent).Clear()
    if stage.GetPrimAtPath(anim_path):
        stage.RemovePrim(anim_path)
    binding = UsdSkel.BindingAPI.Apply(skel_prim)
    if bake_points:
        _unskin(body)

    def author(clip: Clip) -> None:
        anim = define_skel_animation(
            stage, str(anim_path), clip.motion, times=clip.times, joints=character.tokens
        )
        binding.CreateAnimationSourceRel().SetTargets([anim.GetPath()])
        if bake_points:
            _write_point_cache(stage, body, template, clip)
        author_skel_root_extent(UsdSkel.Root(root), clip.times)

    if variants:
        vset = root.GetVariantSets().AddVariantSet(VARIANT_SET)
        for clip in clips:
            vset.AddVariant(clip.name)
            vset.SetVariantSelection(clip.name)
            with vset.GetVariantEditContext():
                author(clip)
        vset.SetVariantSelection(clips[0].name)
    else:
        author(clips[0])
    comments = [c.comment for c in clips if c.comment]
    if comments:
        stage.GetRootLayer().comment = "; ".join(comments)
    if not skel:
        raise InputError("the Skeleton is not valid", path=character.source)

    copies = _localise(stage, target, packaging=suffix == ".usdz")
    try:
        return save_stage(stage, target)
    except BaseException:
        for path in copies:
            path.unlink(missing_ok=True)
        raise
    finally:
        if suffix == ".usdz":
            for path in copies:
                path.unlink(missing_ok=True)
