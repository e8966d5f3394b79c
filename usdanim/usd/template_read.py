"""Reading templates from UsdSkel assets (.usda/.usdc/.usdz).

Any asset with one SkelRoot and one Skeleton that skinned meshes bind: every
skinned mesh under the SkelRoot is read through ``UsdSkel.Cache`` /
``SkinningQuery`` (joint order, a mesh's own ``skel:joints`` subset, influences
of any elementSize, vertex or constant interpolation, geomBindTransform),
triangulated (fans; holes skipped; left-handed meshes flipped), moved into
world space (``p @ geomBindTransform @ skeletonLocalToWorld``; UsdSkel ignores
the mesh's own transform) and merged into one body; UVs (face-varying after
merging), materials (GeomSubsets too) and diffuse textures are kept. Units and
up axis are converted to metres / Y up by a change of basis ``C`` (points
``p @ C``, joint transforms ``C^-1 @ M @ C``), recorded in ``Template.conversion``.
"""

from __future__ import annotations

import logging
import os
from typing import TYPE_CHECKING

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdShade, UsdSkel

from usdanim.errors import InputError
from usdanim.names import ATTR_BONE_TAIL_JOINTS, ATTR_BONE_TAILS
from usdanim.template.model import Material, Template
from usdanim.template.polygons import fan_triangles

if TYPE_CHECKING:
    from usdanim.template.repair import RawTemplate

__all__ = ["read_template", "read_raw_template"]

logger = logging.getLogger(__name__)

_PREDICATE = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
_UV_NAMES = ("st", "st0", "st_0", "UVMap", "map1", "uv", "texcoord0")


def read_template(path: str | os.PathLike[str], *, repair_faces: bool = True) -> Template:
    """Read a Template from a UsdSkel asset (see the module docstring).

    Raises InputError (naming the file and prim) when the stage has no
    Skeleton, no SkelRoot, several skinned Skeletons, or a Skeleton with no
    skinned mesh; defects in the mesh or weights are repaired or reported by
    :func:`usdanim.template.repair.finish` (the faces kept as they are without
    ``repair_faces``).
    """
    from usdanim.template.repair import finish
    from usdanim.usd.stage import open_stage

    stage = open_stage(path)
    return finish(read_raw_template(stage, source=str(path)), repair_faces=repair_faces)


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
    order: list[int] = []
    placed = np.zeros(len(parents), dtype=bool)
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


def read_raw_template(stage: Usd.Stage, *, source: str = "") -> RawTemplate:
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
    from usdanim.usd.skel import read_blends

    blends = read_blends(skel.GetPrim(), list(skeleton.names), skeleton.parents, bind_world)
    skeleton = Skeleton(skeleton.names, skeleton.parents, rest, blends)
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
        corner_tri, tri_face = fan_triangles(counts)
        tri = corners[corner_tri]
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
            table = np.array(lookup)
            inside = (idx >= 0) & (idx < len(table))
            idx = np.where(inside, table[np.clip(idx, 0, len(table) - 1)], -1 - idx)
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
                r, g, b = (float(x) for x in dc.Get()[0])
                color = (r, g, b)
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
    which = skel.GetPrim().GetAttribute(ATTR_BONE_TAIL_JOINTS)
    if which and which.HasAuthoredValue():  # the tails that exist, by joint index
        joints = np.asarray(which.Get(), dtype=np.int64)
        ok = (joints >= 0) & (joints < skeleton.n_joints)
        if len(joints) != len(tips) or not ok.all():
            return None
        full = np.full((skeleton.n_joints, 3), np.nan)
        full[joints] = tips
        tips = full
    if len(tips) != skeleton.n_joints:
        return None
    out = np.full_like(tips, np.nan)
    for j_old, j_new in enumerate(token_index.values()):
        out[j_new] = tips[j_old]
    ok = np.all(np.isfinite(out), axis=1)
    out[ok] = out[ok] @ c[:3, :3] + c[3, :3]
    return out
