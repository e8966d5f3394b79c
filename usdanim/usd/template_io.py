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
from usdanim.names import (
    ATTR_BONE_TAIL_JOINTS,
    ATTR_BONE_TAILS,
    ATTR_TEMPLATE_CONVERSION,
    ATTR_TEMPLATE_SOURCE,
    BODY_NAME,
    CHARACTER_PATH,
    LOOKS_NAME,
    SKELETON_NAME,
    sanitize_names,
)
from usdanim.template.model import Material, Template
from usdanim.usd.geometry import set_computed_extent, vertex_normals
from usdanim.usd.skel import define_skel_root, define_skeleton
from usdanim.usd.stage import new_stage, save_stage
from usdanim.usd.template_read import read_template

__all__ = [
    "ATTR_BONE_TAILS",
    "ATTR_BONE_TAIL_JOINTS",
    "ATTR_CONVERSION",
    "ATTR_SOURCE",
    "define_character_mesh",
    "define_material",
    "define_uv_texture",
    "author_template",
    "write_template_stage",
    "read_template",
]

logger = logging.getLogger(__name__)

# Custom attributes keeping what UsdSkel has no slot for (so templates round-trip; names.py).
ATTR_CONVERSION = ATTR_TEMPLATE_CONVERSION
ATTR_SOURCE = ATTR_TEMPLATE_SOURCE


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
        Vertex normals; default area-weighted ones of the bind pose
        (:func:`usdanim.usd.geometry.vertex_normals`; UsdSkel skins them with the points).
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
    uv_arr = None if uv is None else np.ascontiguousarray(uv, dtype=np.float32)
    if uv_arr is not None and uv_indices is None and uv_arr.shape != (n, 2):
        raise ValueError("per-vertex uv must be (V, 2)")

    mesh = UsdGeom.Mesh.Define(stage, Sdf.Path(path))
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(tri), 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tri.ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    set_computed_extent(mesh)
    if normals is None:
        normals = vertex_normals(pts, tri)
    mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(normals, np.float32)))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    api = UsdGeom.PrimvarsAPI(mesh)
    if uv_arr is not None:
        interp = UsdGeom.Tokens.vertex if uv_indices is None else UsdGeom.Tokens.faceVarying
        st = api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, interp)
        values = np.asarray(uv_arr, np.float32)
        if uv_indices is not None:
            # each stored value once (validators flag repeated values of an indexed primvar)
            values, inverse = np.unique(values, axis=0, return_inverse=True)
            corners = inverse.reshape(-1)[np.asarray(uv_indices, np.int64).ravel()]
            st.SetIndices(Vt.IntArray.FromNumpy(np.ascontiguousarray(corners, np.int32)))
        st.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(values)))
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
    diffuse.ConnectToSource(define_uv_texture(stage, mat.GetPath(), texture_asset))
    return mat


def define_uv_texture(
    stage: Usd.Stage,
    material_path: Sdf.Path,
    asset: str,
    *,
    reader_name: str = "PrimvarReader",
    texture_name: str = "DiffuseTexture",
    wrap: str | None = None,
) -> UsdShade.Output:
    """An sRGB UsdUVTexture of ``asset`` read through ``primvars:st`` (a
    UsdPrimvarReader_float2), both under ``material_path``; ``wrap`` sets wrapS and
    wrapT. Returns its ``rgb`` output, to connect to a surface input."""
    reader = UsdShade.Shader.Define(stage, material_path.AppendChild(reader_name))
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    tex = UsdShade.Shader.Define(stage, material_path.AppendChild(texture_name))
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(asset))
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
        reader.ConnectableAPI(), "result"
    )
    if wrap is not None:
        tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set(wrap)
        tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set(wrap)
    return tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)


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
        tails = np.asarray(template.bone_tails, dtype=np.float64)
        known = np.flatnonzero(np.all(np.isfinite(tails), axis=1)).astype(np.int32)
        attr = skel.GetPrim().CreateAttribute(
            ATTR_BONE_TAILS, Sdf.ValueTypeNames.Point3dArray, custom=True
        )
        attr.Set(Vt.Vec3dArray.FromNumpy(np.ascontiguousarray(tails[known])))
        joints = skel.GetPrim().CreateAttribute(
            ATTR_BONE_TAIL_JOINTS, Sdf.ValueTypeNames.IntArray, custom=True
        )
        joints.Set(Vt.IntArray.FromNumpy(known))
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
            copies.append((material.texture_data or material.texture, dst))
            assets[i] = dst.name
    author_template(stage, template, texture_assets=assets)
    set_computed_extent(stage.GetPrimAtPath(CHARACTER_PATH))
    for data, dst in copies:
        if isinstance(data, bytes):
            dst.write_bytes(data)
        else:
            _copy_asset(data, dst)
    try:
        return save_stage(stage, target)
    finally:
        if target.suffix.lower() == ".usdz":
            for _src, dst in copies:
                dst.unlink(missing_ok=True)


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
