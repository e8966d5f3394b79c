"""Templates to and from UsdSkel stages.

Writing (:func:`write_template_stage`, built from :func:`define_character_mesh`
and :func:`define_material`, which the fitting stage reuses)::

    /Character            SkelRoot (kind component)
      Skeleton            joints, restTransforms, bindTransforms (= Template.bind_world)
      Body                Mesh + SkelBindingAPI: primvars:skel:jointIndices/jointWeights
                          (vertex, elementSize K), geomBindTransform (identity: the points
                          are already in bind-pose world space), primvars:st, extent
      Looks/<name>        UsdPreviewSurface (+ UsdUVTexture reading primvars:st when the
                          material has a texture); several materials bind per GeomSubset

Reading (:func:`read_template`): any UsdSkel asset (.usda/.usdc/.usdz) with
one SkelRoot and one Skeleton. Every skinned mesh under the SkelRoot is read
through ``UsdSkel.Cache`` / ``SkinningQuery`` (joint order, a mesh's own
``skel:joints`` subset, influences of any elementSize, vertex or constant
interpolation, geomBindTransform), triangulated, moved into skeleton space and
merged into one body; UVs, materials and diffuse textures are kept. Units and
up axis are converted to metres / y up (recorded in ``Template.conversion``).
"""

from __future__ import annotations

import logging
import os
import shutil
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from usdanim.errors import InputError
from usdanim.names import BODY_NAME, CHARACTER_PATH, LOOKS_NAME, SKELETON_NAME, sanitize_names
from usdanim.template.model import Material, Template
from usdanim.usd.skel import define_skel_root, define_skeleton
from usdanim.usd.stage import new_stage, save_stage

__all__ = [
    "ATTR_BONE_TAILS",
    "ATTR_CONVERSION",
    "ATTR_SOURCE",
    "define_character_mesh",
    "define_material",
    "author_template",
    "write_template_stage",
]

logger = logging.getLogger(__name__)

# Custom attributes keeping what UsdSkel has no slot for (so templates round-trip).
ATTR_BONE_TAILS = "usdanim:boneTails"
ATTR_CONVERSION = "usdanim:importConversion"
ATTR_SOURCE = "usdanim:templateSource"


def define_character_mesh(
    stage: Usd.Stage,
    path: str,
    points: np.ndarray,
    faces: np.ndarray,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    skeleton: UsdSkel.Skeleton,
    *,
    uv: np.ndarray | None = None,
    uv_indices: np.ndarray | None = None,
    normals: np.ndarray | None = None,
    display_color: tuple[float, float, float] | None = None,
) -> UsdGeom.Mesh:
    """Define a skinned triangle Mesh bound to ``skeleton``.

    Parameters
    ----------
    points : (V, 3) float
        Bind-pose points in skeleton (= world) space; geomBindTransform is identity.
    faces : (F, 3) int
        Triangles.
    joint_indices, joint_weights : (V, K)
        Influences, indices into the skeleton's joint order.
    skeleton : UsdSkel.Skeleton
        Target of ``skel:skeleton``.
    uv : (V, 2) or (U, 2) float, optional
        ``primvars:st`` (vertex interpolation, or faceVarying through ``uv_indices``).
    uv_indices : (F, 3) int, optional
        Face-varying indices into ``uv`` (``primvars:st:indices``).
    normals : (V, 3) float, optional
        Vertex normals.
    display_color : (3,) float, optional
        Constant ``primvars:displayColor``.
    """
    pts = np.ascontiguousarray(points, dtype=np.float32)
    tri = np.ascontiguousarray(faces, dtype=np.int32)
    idx = np.ascontiguousarray(joint_indices, dtype=np.int32)
    wts = np.ascontiguousarray(joint_weights, dtype=np.float32)
    n = len(pts)
    if pts.ndim != 2 or pts.shape[1] != 3 or tri.ndim != 2 or tri.shape[1] != 3:
        raise ValueError("points must be (V, 3) and faces (F, 3)")
    if idx.shape != wts.shape or idx.ndim != 2 or idx.shape[0] != n:
        raise ValueError("joint_indices and joint_weights must both be (V, K)")
    if len(tri) and (tri.min() < 0 or tri.max() >= n):
        raise ValueError("faces index points that do not exist")
    if uv is not None:
        uv_arr = np.ascontiguousarray(uv, dtype=np.float32)
        if uv_indices is None and uv_arr.shape != (n, 2):
            raise ValueError("per-vertex uv must be (V, 2)")

    mesh = UsdGeom.Mesh.Define(stage, Sdf.Path(path))
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(tri), 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tri.ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    if normals is not None:
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(normals, np.float32)))
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    api = UsdGeom.PrimvarsAPI(mesh)
    if uv is not None:
        interp = UsdGeom.Tokens.vertex if uv_indices is None else UsdGeom.Tokens.faceVarying
        st = api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, interp)
        st.Set(Vt.Vec2fArray.FromNumpy(uv_arr))
        if uv_indices is not None:
            st.SetIndices(Vt.IntArray.FromNumpy(np.ascontiguousarray(uv_indices, np.int32).ravel()))
    if display_color is not None:
        mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(
            Vt.Vec3fArray([Gf.Vec3f(*map(float, display_color))])
        )
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skeleton.GetPath()])
    k = idx.shape[1]
    binding.CreateJointIndicesPrimvar(False, k).Set(Vt.IntArray.FromNumpy(idx.ravel()))
    binding.CreateJointWeightsPrimvar(False, k).Set(Vt.FloatArray.FromNumpy(wts.ravel()))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    return mesh


def define_material(
    stage: Usd.Stage,
    path: str,
    material: Material,
    *,
    texture_asset: str | None = None,
) -> UsdShade.Material:
    """Define a UsdPreviewSurface material; ``texture_asset`` (a relative asset path) is
    read through ``primvars:st`` by a UsdUVTexture into diffuseColor."""
    mat = UsdShade.Material.Define(stage, Sdf.Path(path))
    shader = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("PreviewSurface"))
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.8)
    shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    diffuse = shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    if texture_asset is None:
        diffuse.Set(Gf.Vec3f(*material.diffuse_color))
        return mat
    reader = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("PrimvarReader"))
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    tex = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("DiffuseTexture"))
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(texture_asset))
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
        reader.ConnectableAPI(), "result"
    )
    tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    diffuse.ConnectToSource(tex.ConnectableAPI(), "rgb")
    return mat


def author_template(
    stage: Usd.Stage,
    template: Template,
    *,
    texture_assets: dict[int, str] | None = None,
    root: str = CHARACTER_PATH,
) -> UsdGeom.Mesh:
    """Author ``template`` under ``root`` (SkelRoot, Skeleton, Body, Looks) and return Body.

    ``texture_assets`` maps a material index to the asset path to write for its
    texture (default: the template's path as is).
    """
    skel_root = define_skel_root(stage, root)
    if not stage.GetDefaultPrim():
        stage.SetDefaultPrim(skel_root.GetPrim())
    skel_path = f"{root}/{SKELETON_NAME}"
    skel = define_skeleton(stage, skel_path, template.skeleton, bind_world=template.bind_world)
    if template.bone_tails is not None:
        attr = skel.GetPrim().CreateAttribute(
            ATTR_BONE_TAILS, Sdf.ValueTypeNames.Point3dArray, custom=True
        )
        attr.Set(Vt.Vec3dArray.FromNumpy(np.ascontiguousarray(template.bone_tails)))
    conv = skel.GetPrim().CreateAttribute(ATTR_CONVERSION, Sdf.ValueTypeNames.String, custom=True)
    conv.Set(template.conversion.note)
    if template.source:
        src = skel.GetPrim().CreateAttribute(ATTR_SOURCE, Sdf.ValueTypeNames.String, custom=True)
        src.Set(template.source)

    textured = any(m.texture for m in template.materials)
    mesh = define_character_mesh(
        stage,
        f"{root}/{BODY_NAME}",
        template.points,
        template.faces,
        template.joint_indices,
        template.joint_weights,
        skel,
        uv=template.uv,
        uv_indices=template.uv_indices,
        display_color=None if textured else template.materials[0].diffuse_color,
    )
    assets = texture_assets or {}
    names = sanitize_names([m.name or "Material" for m in template.materials])
    looks = f"{root}/{LOOKS_NAME}"
    UsdGeom.Scope.Define(stage, Sdf.Path(looks))
    mats = []
    for i, (material, name) in enumerate(zip(template.materials, names, strict=True)):
        asset = assets.get(i, material.texture) if material.texture else None
        if asset is not None and template.uv is None:
            logger.warning("material %s has a texture but the mesh has no UVs", material.name)
            asset = None
        mats.append(define_material(stage, f"{looks}/{name}", material, texture_asset=asset))
    binding = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim())
    if template.face_material is None or len(mats) == 1:
        binding.Bind(mats[0])
        return mesh
    binding.Bind(mats[0])
    for i, (mat, name) in enumerate(zip(mats, names, strict=True)):
        faces = np.flatnonzero(template.face_material == i).astype(np.int32)
        if not len(faces):
            continue
        subset = UsdGeom.Subset.Define(stage, mesh.GetPath().AppendChild(name))
        subset.CreateElementTypeAttr(UsdGeom.Tokens.face)
        subset.CreateFamilyNameAttr(UsdShade.Tokens.materialBind)
        subset.CreateIndicesAttr(Vt.IntArray.FromNumpy(faces))
        UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(mat)
    UsdGeom.Subset.SetFamilyType(mesh, UsdShade.Tokens.materialBind, UsdGeom.Tokens.nonOverlapping)
    return mesh


def write_template_stage(template: Template, path: str | os.PathLike[str]) -> Path:
    """Write ``template`` as a UsdSkel stage at ``path`` (.usda/.usdc/.usdz), atomically.

    Textures are copied beside the output as ``<stem>.<material>.<ext>`` and
    referenced by relative path (packaged into a .usdz).
    """
    target = Path(path)
    stage = new_stage(up_axis="Y", meters_per_unit=1.0)
    copies: list[tuple[str | bytes, Path]] = []
    assets: dict[int, str] = {}
    names = sanitize_names([m.name or "Material" for m in template.materials])
    for i, material in enumerate(template.materials):
        if material.texture:
            src = material.texture
            suffix = Path(src.rstrip("]").replace("[", "/")).suffix.lower() or ".png"
            dst = target.parent / f"{target.stem}.{names[i]}{suffix}"
            copies.append((material.texture_data or src, dst))
            assets[i] = dst.name
    author_template(stage, template, texture_assets=assets)
    for src, dst in copies:
        if isinstance(src, bytes):
            dst.write_bytes(src)
        else:
            _copy_asset(src, dst)
    try:
        return save_stage(stage, target)
    finally:
        if target.suffix.lower() == ".usdz":
            for _src, dst in copies:
                dst.unlink(missing_ok=True)


# --- reading --------------------------------------------------------------------------

_PREDICATE = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
_UV_NAMES = ("st", "st0", "st_0", "UVMap", "map1", "uv", "texcoord0")


def _copy_asset(src: str, dst: Path) -> None:
    """Copy a texture (a file, or a resolved path inside a package such as a .usdz)."""
    if Path(src).is_file():
        if Path(src).resolve() != dst.resolve():
            shutil.copyfile(src, dst)
        return
    from pxr import Ar

    asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(src))
    if asset is None:
        raise InputError("texture not found", path=src)
    dst.write_bytes(bytes(asset.GetBuffer()))


def read_template(path: str | os.PathLike[str]) -> Template:
    """Read a Template from a UsdSkel asset (see the module docstring).

    Raises InputError (naming the file and prim) when the stage has no
    Skeleton, no SkelRoot, several skinned Skeletons, or a Skeleton with no
    skinned mesh; defects in the mesh or weights are repaired or reported by
    :func:`usdanim.template.repair.finish`.
    """
    from usdanim.template.repair import finish
    from usdanim.usd.stage import open_stage

    stage = open_stage(path)
    return finish(read_raw_template(stage, source=str(path)))


def _conversion(stage: Usd.Stage):
    from usdanim.template.model import Conversion

    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    up = str(UsdGeom.GetStageUpAxis(stage)).upper()
    c = np.eye(4)
    notes = []
    if up == "Z":
        c[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # Z up -> Y up, -Y front -> +Z front
        notes.append("Z up -> Y up")
    if abs(mpu - 1.0) > 1e-12:
        c[:3, :3] *= mpu
        notes.append(f"{mpu:g} m per unit -> metres")
    return Conversion(c, mpu, up, ", ".join(notes) or "none")


def _skinned_skeleton(stage: Usd.Stage, source: str):
    """The one Skeleton with skinned meshes and its skinning queries (InputError otherwise)."""
    skeletons = [p for p in stage.Traverse(_PREDICATE) if p.IsA(UsdSkel.Skeleton)]
    if not skeletons:
        raise InputError("no Skeleton prim: this is not a UsdSkel rig", path=source)
    roots = [p for p in stage.Traverse(_PREDICATE) if p.IsA(UsdSkel.Root)]
    if not roots:
        raise InputError(
            "no SkelRoot: the Skeleton and its meshes must sit under a SkelRoot prim",
            path=source,
            element=str(skeletons[0].GetPath()),
        )
    cache = UsdSkel.Cache()
    bound: dict[str, tuple] = {}
    for prim in roots:
        root = UsdSkel.Root(prim)
        cache.Populate(root, _PREDICATE)
        for binding in cache.ComputeSkelBindings(root, _PREDICATE):
            targets = [t for t in binding.GetSkinningTargets() if t.GetPrim().IsA(UsdGeom.Mesh)]
            if targets:
                skel = binding.GetSkeleton()
                bound.setdefault(str(skel.GetPath()), (skel, []))[1].extend(targets)
    if not bound:
        raise InputError(
            "the Skeleton has no skinned mesh (no Mesh under the SkelRoot binds it with "
            "skel:skeleton, joint indices and weights)",
            path=source,
            element=str(skeletons[0].GetPath()),
        )
    if len(bound) > 1:
        raise InputError(
            f"several skeletons have skinned meshes ({', '.join(sorted(bound))}); "
            "a template needs one: keep one SkelRoot/Skeleton",
            path=source,
        )
    ((skel_path, (skel, targets)),) = bound.items()
    for other in skeletons:
        if str(other.GetPath()) != skel_path:
            logger.warning(
                "%s: ignoring Skeleton %s: no mesh is bound to it", source, other.GetPath()
            )
    return cache, skel, targets


def _topological_order(parents: np.ndarray) -> np.ndarray:
    """A joint order in which every parent precedes its children (the given one if it does)."""
    if np.all(parents < np.arange(len(parents))):
        return np.arange(len(parents))
    order, placed = [], np.zeros(len(parents), dtype=bool)
    while len(order) < len(parents):
        ready = [
            j
            for j in range(len(parents))
            if not placed[j] and (parents[j] < 0 or placed[parents[j]])
        ]
        for j in ready:
            placed[j] = True
        order += ready
    return np.array(order, dtype=np.int64)


def _read_skeleton(skel: UsdSkel.Skeleton, source: str, time):
    from usdanim.names import ATTR_ORIGINAL_JOINT_NAMES
    from usdanim.skeleton import Skeleton
    from usdanim.usd.skel import vt_to_matrices

    element = str(skel.GetPath())
    tokens = [str(t) for t in (skel.GetJointsAttr().Get() or [])]
    if not tokens:
        raise InputError("the Skeleton has no joints", path=source, element=element)
    ok, why = UsdSkel.Topology(tokens).Validate()
    if not ok:
        raise InputError(f"invalid joint hierarchy: {why}", path=source, element=element)
    parents = np.array(UsdSkel.Topology(tokens).GetParentIndices(), dtype=np.int64)
    bind_attr = skel.GetBindTransformsAttr().Get()
    rest_attr = skel.GetRestTransformsAttr().Get()
    if bind_attr is None or len(bind_attr) != len(tokens):
        raise InputError(
            f"bindTransforms must hold one matrix per joint ({len(tokens)})",
            path=source,
            element=element,
        )
    bind = vt_to_matrices(bind_attr)
    if rest_attr is not None and len(rest_attr) == len(tokens):
        rest = vt_to_matrices(rest_attr)
    else:
        logger.warning("%s: %s has no restTransforms; using the bind pose", source, element)
        rest = np.array(
            [bind[j] @ np.linalg.inv(bind[p]) if p >= 0 else bind[j] for j, p in enumerate(parents)]
        )
    names_attr = skel.GetPrim().GetAttribute(ATTR_ORIGINAL_JOINT_NAMES)
    names = list(names_attr.Get()) if names_attr and names_attr.HasAuthoredValue() else []
    if len(names) != len(tokens):
        names = [t.rsplit("/", 1)[-1] for t in tokens]
    order = _topological_order(parents)
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    new_parents = np.array([inverse[parents[j]] if parents[j] >= 0 else -1 for j in order])
    skeleton = Skeleton(tuple(names[j] for j in order), new_parents, rest[order])
    return skeleton, bind[order], {tokens[j]: int(inverse[j]) for j in range(len(tokens))}


def _fan(counts: np.ndarray, corner_values: np.ndarray) -> np.ndarray:
    """Triangulate polygons (fan from each face's first corner): (T, 3) corner values."""
    starts = np.cumsum(counts) - counts
    n_tri = np.maximum(counts - 2, 0)
    face = np.repeat(np.arange(len(counts)), n_tri)
    k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    base = starts[face]
    tri = np.stack([base, base + k + 1, base + k + 2], axis=1)
    return corner_values[tri]


def _material_of(mat: UsdShade.Material | None, fallback_color) -> Material:
    if not mat:
        return Material(name="Default", diffuse_color=fallback_color)
    color, texture = fallback_color, None
    shader = mat.ComputeSurfaceSource()[0]
    diffuse = shader.GetInput("diffuseColor") if shader else None
    if diffuse:
        sources = diffuse.GetConnectedSources()[0]
        if sources:
            tex = UsdShade.Shader(sources[0].source.GetPrim())
            file_input = tex.GetInput("file")
            asset = file_input.Get() if file_input else None
            if asset is not None:
                texture = asset.resolvedPath or None
                if texture is None:
                    logger.warning("texture %s of %s not found", asset.path, mat.GetPath())
            fallback = tex.GetInput("fallback")
            if fallback and fallback.Get() is not None:
                color = tuple(float(c) for c in fallback.Get())[:3]
        elif diffuse.Get() is not None:
            color = tuple(float(c) for c in diffuse.Get())
    return Material(name=mat.GetPrim().GetName(), diffuse_color=color, texture=texture)


def _uv_primvar(mesh: UsdGeom.Mesh):
    primvars = UsdGeom.PrimvarsAPI(mesh).GetPrimvars()
    texcoords = [
        p
        for p in primvars
        if p.GetTypeName()
        in (
            Sdf.ValueTypeNames.TexCoord2fArray,
            Sdf.ValueTypeNames.Float2Array,
            Sdf.ValueTypeNames.TexCoord2dArray,
            Sdf.ValueTypeNames.Double2Array,
        )
        and p.HasValue()
    ]
    for name in _UV_NAMES:
        for p in texcoords:
            if p.GetPrimvarName() == name:
                return p
    return texcoords[0] if texcoords else None


def read_raw_template(stage: Usd.Stage, *, source: str = ""):
    """Read the skinned body of ``stage`` as a RawTemplate (unchecked; see ``finish``)."""
    from usdanim.template.repair import RawTemplate

    time = Usd.TimeCode.EarliestTime()
    cache, skel, targets = _skinned_skeleton(stage, source)
    skeleton, bind, token_index = _read_skeleton(skel, source, time)
    conv = _conversion(stage)
    c, c_inv = conv.matrix, np.linalg.inv(conv.matrix)
    xf = UsdGeom.XformCache(time)
    skel_world = np.array(xf.GetLocalToWorldTransform(skel.GetPrim()), dtype=np.float64)
    bind_world = c_inv @ bind @ skel_world @ c
    rest = c_inv @ skeleton.rest_local @ c
    roots = skeleton.parents < 0
    rest[roots] = c_inv @ skeleton.rest_local[roots] @ skel_world @ c
    from usdanim.skeleton import Skeleton

    skeleton = Skeleton(skeleton.names, skeleton.parents, rest)
    to_world = skel_world @ c

    points, faces, idx_all, wts_all, parts = [], [], [], [], []
    uv_tables, uv_faces, any_uv = [], [], False
    materials: list[Material] = []
    material_keys: dict[str, int] = {}
    face_mats = []
    n_points = n_uv = 0
    k_max = max(t.GetNumInfluencesPerComponent() for t in targets)
    for query in targets:
        prim = query.GetPrim()
        element = str(prim.GetPath())
        mesh = UsdGeom.Mesh(prim)
        pts = np.array(mesh.GetPointsAttr().Get(time) or [], dtype=np.float64).reshape(-1, 3)
        counts = np.array(mesh.GetFaceVertexCountsAttr().Get(time) or [], dtype=np.int64)
        corners = np.array(mesh.GetFaceVertexIndicesAttr().Get(time) or [], dtype=np.int64)
        if not len(pts) or not len(counts):
            logger.warning("%s: skipping %s: it has no points or faces", source, element)
            continue
        if counts.sum() != len(corners):
            raise InputError(
                f"faceVertexCounts add up to {counts.sum()} but there are {len(corners)} "
                "faceVertexIndices",
                path=source,
                element=element,
            )
        holes = np.array(mesh.GetHoleIndicesAttr().Get(time) or [], dtype=np.int64)
        keep_face = np.ones(len(counts), dtype=bool)
        keep_face[holes[(holes >= 0) & (holes < len(counts))]] = False
        tri_face = np.repeat(np.arange(len(counts)), np.maximum(counts - 2, 0))
        tri = _fan(counts, corners)
        corner_tri = _fan(counts, np.arange(len(corners)))
        sel = keep_face[tri_face]
        tri, corner_tri, tri_face = tri[sel], corner_tri[sel], tri_face[sel]
        geom_bind = np.array(query.GetGeomBindTransform(time), dtype=np.float64)
        m = geom_bind @ to_world
        flip = (mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded) != (
            np.linalg.det(m[:3, :3]) < 0
        )
        if flip:
            tri, corner_tri = tri[:, ::-1], corner_tri[:, ::-1]
        influences = query.ComputeVaryingJointInfluences(len(pts), time)
        if influences is None:
            raise InputError("cannot read joint influences", path=source, element=element)
        k = query.GetNumInfluencesPerComponent()
        idx = np.array(influences[0], dtype=np.int64).reshape(len(pts), k)
        wts = np.array(influences[1], dtype=np.float64).reshape(len(pts), k)
        order = query.GetJointOrder()
        if order:
            lookup = []
            for token in order:
                if str(token) not in token_index:
                    raise InputError(
                        f"skel:joints names joint {token!r}, which the Skeleton does not have",
                        path=source,
                        element=element,
                    )
                lookup.append(token_index[str(token)])
            lookup = np.array(lookup)
            inside = (idx >= 0) & (idx < len(lookup))
            idx = np.where(inside, lookup[np.clip(idx, 0, len(lookup) - 1)], -1 - idx)
        else:
            # Skeleton order -> our (topologically sorted) order.
            perm = np.array([token_index[t] for t in token_index])
            inside = (idx >= 0) & (idx < len(perm))
            idx = np.where(inside, perm[np.clip(idx, 0, len(perm) - 1)], idx)
        if k < k_max:
            idx = np.pad(idx, ((0, 0), (0, k_max - k)))
            wts = np.pad(wts, ((0, 0), (0, k_max - k)))
        homog = np.c_[pts, np.ones(len(pts))]
        points.append((homog @ m)[:, :3])
        faces.append(tri + n_points)
        idx_all.append(idx)
        wts_all.append(wts)
        parts.append((element, n_points, len(pts)))
        n_points += len(pts)

        uv = _uv_primvar(mesh)
        if uv is not None:
            any_uv = True
            values = np.array(uv.ComputeFlattened(time), dtype=np.float64).reshape(-1, 2)
            interp = uv.GetInterpolation()
            if interp == UsdGeom.Tokens.faceVarying and len(values) == len(corners):
                uv_tri = corner_tri
            elif interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying) and len(values) == len(
                pts
            ):
                uv_tri = tri
            else:
                logger.warning("%s: ignoring %s's UVs (%s interpolation)", source, element, interp)
                values, uv_tri = np.zeros((1, 2)), np.zeros_like(tri)
        else:
            values, uv_tri = np.zeros((1, 2)), np.zeros_like(tri)
        uv_tables.append(values)
        uv_faces.append(uv_tri + n_uv)
        n_uv += len(values)

        face_mats.append(_face_materials(mesh, len(counts), tri_face, materials, material_keys))
    if not points:
        raise InputError(
            "no skinned mesh has points and faces", path=source, element=str(skel.GetPath())
        )
    return RawTemplate(
        points=np.concatenate(points),
        faces=np.concatenate(faces),
        skeleton=skeleton,
        bind_world=bind_world,
        joint_indices=np.concatenate(idx_all),
        joint_weights=np.concatenate(wts_all),
        uv=np.concatenate(uv_tables) if any_uv else None,
        uv_indices=np.concatenate(uv_faces) if any_uv else None,
        materials=tuple(materials) if materials else (Material(),),
        face_material=np.concatenate(face_mats) if len(materials) > 1 else None,
        bone_tails=_bone_tails(skel, skeleton, token_index, c),
        conversion=conv,
        source=source,
        parts=parts,
    )


def _face_materials(mesh, n_faces, tri_face, materials, keys) -> np.ndarray:
    """(T,) material index per triangle, registering new materials in ``materials``."""

    def index_of(mat) -> int:
        key = str(mat.GetPath()) if mat else "<none>"
        if key not in keys:
            color = (0.8, 0.8, 0.8)
            dc = mesh.GetDisplayColorPrimvar()
            if dc and dc.HasValue() and len(dc.Get()) >= 1:
                color = tuple(float(x) for x in dc.Get()[0])
            keys[key] = len(materials)
            materials.append(_material_of(mat, color))
        return keys[key]

    api = UsdShade.MaterialBindingAPI(mesh.GetPrim())
    per_face = np.full(n_faces, index_of(api.ComputeBoundMaterial()[0]), dtype=np.int64)
    for subset in api.GetMaterialBindSubsets():
        ids = np.array(subset.GetIndicesAttr().Get() or [], dtype=np.int64)
        mat = UsdShade.MaterialBindingAPI(subset.GetPrim()).ComputeBoundMaterial()[0]
        per_face[ids[(ids >= 0) & (ids < n_faces)]] = index_of(mat)
    return per_face[tri_face]


def _bone_tails(skel, skeleton, token_index, c) -> np.ndarray | None:
    attr = skel.GetPrim().GetAttribute(ATTR_BONE_TAILS)
    if not attr or not attr.HasAuthoredValue():
        return None
    tips = np.array(attr.Get(), dtype=np.float64).reshape(-1, 3)
    if len(tips) != skeleton.n_joints:
        return None
    out = np.full_like(tips, np.nan)
    for j_old, j_new in enumerate(token_index.values()):
        out[j_new] = tips[j_old]
    ok = np.all(np.isfinite(out), axis=1)
    out[ok] = out[ok] @ c[:3, :3] + c[3, :3]
    return out
