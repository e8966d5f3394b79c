"""A skinned UsdSkel character as glTF 2.0 (``.glb`` or a self-contained ``.gltf``).

Everything is read through OpenUSD (``UsdSkel.Cache``, ``SkeletonQuery``,
``SkinningQuery``, ``AnimQuery``, ``UsdShade``), so any stage of ours (a fitted
character, a template, an animated stage, with or without a ``motion`` variant set)
and most UsdSkel assets export. What is written:

- one node per joint (names = the original joint names), its TRS = the Skeleton's
  rest transforms, under a root node that carries the Skeleton's world transform and
  the stage's units and up axis (glTF is metres, Y up);
- the skinned mesh: triangles (polygons fanned), POSITION (the points with
  geomBindTransform applied, skeleton space), NORMAL, TEXCOORD_0 (t flipped: glTF's v
  runs down the image), JOINTS_0 / WEIGHTS_0: the four strongest influences of each
  point, normalised to sum 1 (faceVarying UVs split points along seams; a character
  fitted from the built-in template has 8, and its glTF plays the four strongest:
  BENCHMARKS.md, "Stretch: skinning and weights");
- inverseBindMatrices = the inverses of the Skeleton's bindTransforms;
- one animation per motion (each variant of a ``motion`` variant set, else the bound
  SkelAnimation): LINEAR samplers of every joint's translation, rotation and scale at
  the animation's time samples, in seconds from the stage's start time code;
- a PBR metallic-roughness material from the bound UsdPreviewSurface: diffuseColor
  (or its UsdUVTexture, embedded as PNG or JPEG) as baseColor, metallic, roughness.

A point cache (``animate --bake-points``) has no skinning to export; it is refused.
"""

from __future__ import annotations

import base64
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Ar, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from usdanim import names
from usdanim.errors import InputError

__all__ = ["GLTF_SUFFIXES", "MAX_INFLUENCES", "export_gltf"]

log = logging.getLogger(__name__)

GLTF_SUFFIXES = (".glb", ".gltf")
#: Influences per vertex glTF's JOINTS_0/WEIGHTS_0 hold.
MAX_INFLUENCES = 4

_FLOAT, _USHORT, _UINT = 5126, 5123, 5125
_ARRAY, _ELEMENTS = 34962, 34963


@dataclass
class _Builder:
    """Accumulates the binary buffer and the glTF JSON lists."""

    blob: bytearray = field(default_factory=bytearray)
    views: list = field(default_factory=list)
    accessors: list = field(default_factory=list)

    def view(self, data: bytes, target: int | None = None) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        entry = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target is not None:
            entry["target"] = target
        self.blob.extend(data)
        self.views.append(entry)
        return len(self.views) - 1

    def accessor(self, array: np.ndarray, kind: str, *, target=None, bounds=False) -> int:
        arr = np.ascontiguousarray(array)
        component = {np.float32: _FLOAT, np.uint16: _USHORT, np.uint32: _UINT}[arr.dtype.type]
        count = arr.shape[0]
        entry = {
            "bufferView": self.view(arr.tobytes(), target),
            "componentType": component,
            "count": int(count),
            "type": kind,
        }
        if bounds:
            flat = arr.reshape(count, -1)
            entry["min"] = [float(v) for v in flat.min(axis=0)]
            entry["max"] = [float(v) for v in flat.max(axis=0)]
        self.accessors.append(entry)
        return len(self.accessors) - 1


def _skinned_mesh(stage: Usd.Stage, where: str):
    """(SkelRoot, Skeleton prim, SkeletonQuery, mesh prim, SkinningQuery, cache)."""
    predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    roots = [p for p in stage.Traverse(predicate) if p.IsA(UsdSkel.Root)]
    cache = UsdSkel.Cache()
    for root in roots:
        cache.Populate(UsdSkel.Root(root), predicate)
        for binding in cache.ComputeSkelBindings(UsdSkel.Root(root), predicate):
            meshes = [t for t in binding.GetSkinningTargets() if t.GetPrim().IsA(UsdGeom.Mesh)]
            if meshes:
                if len(meshes) > 1:
                    log.warning("%d skinned meshes; exporting %s", len(meshes), meshes[0].GetPrim())
                skel = binding.GetSkeleton()
                return root, skel.GetPrim(), cache.GetSkelQuery(skel), meshes[0], cache
    body = stage.GetPrimAtPath(f"{names.CHARACTER_PATH}/{names.BODY_NAME}")
    if body and body.GetAttribute("points").GetNumTimeSamples():
        raise InputError(
            "this stage is a point cache (animate --bake-points): there is no skinning to "
            "export; export the character or an animate output made without --bake-points",
            path=where,
        )
    raise InputError(
        "no skinned mesh (a Mesh bound to a Skeleton under a SkelRoot) to export",
        path=where,
    )


def _triangles(counts: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) corner indices into the face-vertex list (fans), and each one's face."""
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    corners, faces = [], []
    for f, (s, n) in enumerate(zip(starts, counts, strict=True)):
        for k in range(1, n - 1):
            corners.append((s, s + k, s + k + 1))
            faces.append(f)
    return np.array(corners, dtype=np.int64).reshape(-1, 3), np.array(faces, dtype=np.int64)


def _influences(skinning: UsdSkel.SkinningQuery, n_points: int, where: str):
    """(V, 4) joint indices (skeleton order) and (V, 4) weights summing to 1."""
    indices, weights = skinning.ComputeJointInfluences()
    if indices is None:
        raise InputError("the mesh's joint influences cannot be read", path=where)
    k = skinning.GetNumInfluencesPerComponent()
    idx = np.asarray(indices, dtype=np.int64).reshape(-1, k)
    wts = np.asarray(weights, dtype=np.float64).reshape(-1, k)
    if skinning.IsRigidlyDeformed():
        idx, wts = np.repeat(idx, n_points, axis=0), np.repeat(wts, n_points, axis=0)
    mapper = skinning.GetJointMapper()
    if mapper and not mapper.IsIdentity():
        order = np.asarray(skinning.GetJointOrder() or [], dtype=object)
        raise InputError(
            f"the mesh binds its own joint subset ({len(order)} joints, skel:joints); "
            "export supports meshes on the Skeleton's joint order",
            path=where,
        )
    order = np.argsort(-wts, axis=1, kind="stable")[:, :MAX_INFLUENCES]
    idx = np.take_along_axis(idx, order, axis=1)
    wts = np.take_along_axis(wts, order, axis=1)
    if k < MAX_INFLUENCES:
        pad = MAX_INFLUENCES - k
        idx = np.pad(idx, ((0, 0), (0, pad)))
        wts = np.pad(wts, ((0, 0), (0, pad)))
    wts[wts < 0] = 0.0
    total = wts.sum(axis=1, keepdims=True)
    if np.any(total <= 0):
        raise InputError("some points have no joint weight", path=where)
    wts = wts / total
    idx[wts == 0] = 0
    return idx, wts


def _material(stage: Usd.Stage, mesh: Usd.Prim, builder: _Builder, gltf: dict) -> int | None:
    mat, _ = UsdShade.MaterialBindingAPI(mesh).ComputeBoundMaterial()
    if not mat:
        return None
    surface = mat.ComputeSurfaceSource()[0]
    if not surface:
        return None
    pbr: dict = {"metallicFactor": 0.0, "roughnessFactor": 0.8}
    for name, key in (("metallic", "metallicFactor"), ("roughness", "roughnessFactor")):
        value = surface.GetInput(name)
        if value and not value.HasConnectedSource() and value.Get() is not None:
            pbr[key] = float(value.Get())
    diffuse = surface.GetInput("diffuseColor")
    if diffuse and diffuse.HasConnectedSource():
        source = diffuse.GetConnectedSource()[0]
        texture = UsdShade.Shader(source.GetPrim())
        file_input = texture.GetInput("file")
        asset = file_input.Get() if file_input else None
        image = _image_bytes(asset) if asset is not None else None
        if image is not None:
            data, mime = image
            view = builder.view(data)
            gltf["images"].append({"bufferView": view, "mimeType": mime})
            gltf["samplers"].append({"magFilter": 9729, "minFilter": 9987})
            gltf["textures"].append(
                {"source": len(gltf["images"]) - 1, "sampler": len(gltf["samplers"]) - 1}
            )
            pbr["baseColorTexture"] = {"index": len(gltf["textures"]) - 1, "texCoord": 0}
    elif diffuse and diffuse.Get() is not None:
        pbr["baseColorFactor"] = [float(c) for c in diffuse.Get()] + [1.0]
    gltf["materials"].append(
        {"name": names.unsanitize_name(mat.GetPrim().GetName()), "pbrMetallicRoughness": pbr}
    )
    return len(gltf["materials"]) - 1


def _image_bytes(asset: Sdf.AssetPath) -> tuple[bytes, str] | None:
    """The texture's bytes as PNG or JPEG (other formats re-encoded as PNG), or None."""
    resolved = asset.resolvedPath
    if not resolved:
        log.warning("texture %s not found; exported without it", asset.path)
        return None
    handle = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved))
    data = bytes(handle.GetBuffer()) if handle is not None else b""
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return data, "image/png"
    if data[:3] == b"\xff\xd8\xff":
        return data, "image/jpeg"
    import cv2

    pixels = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if pixels is None:
        log.warning("texture %s cannot be read; exported without it", asset.path)
        return None
    ok, png = cv2.imencode(".png", pixels)
    return bytes(png), "image/png"


def _decompose(matrices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 4, 4) row-vector transforms -> translations (N, 3), xyzw quaternions, scales."""
    vt = Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(matrices, dtype=np.float64))
    t, r, s = UsdSkel.DecomposeTransforms(vt)
    quats = np.array([(*q.GetImaginary(), q.GetReal()) for q in r], dtype=np.float64)
    return np.array(t, np.float64), quats, np.array(s, np.float64)


def _stage_to_gltf(stage: Usd.Stage) -> np.ndarray:
    """(4, 4) row-vector map from stage units and up axis to glTF's metres, Y up."""
    m = np.eye(4) * float(UsdGeom.GetStageMetersPerUnit(stage))
    m[3, 3] = 1.0
    if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z:
        turn = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], float)
        m = m @ turn  # z up -> y up, y -> -z (row vectors)
    return m


def _motions(stage: Usd.Stage, root: Usd.Prim) -> list[tuple[str, str | None]]:
    """[(animation name, variant or None)]: one per 'motion' variant, else the bound one."""
    vset = root.GetVariantSets().GetVariantSet("motion")
    if vset and vset.GetVariantNames():
        return [(v, v) for v in vset.GetVariantNames()]
    return [("motion", None)]


def _animation(query: UsdSkel.SkeletonQuery, start: float, tcps: float, builder, nodes):
    anim = query.GetAnimQuery()
    if not anim:
        return None
    times = list(anim.GetJointTransformTimeSamples())
    if not times:
        return None
    seconds = ((np.asarray(times, dtype=np.float64) - start) / tcps).astype(np.float32)
    local = np.array(
        [np.array(query.ComputeJointLocalTransforms(Usd.TimeCode(t)), np.float64) for t in times]
    ).reshape(len(times), -1, 4, 4)
    n_t, n_j = local.shape[:2]
    t, r, s = _decompose(local.reshape(-1, 4, 4))
    t, r, s = t.reshape(n_t, n_j, 3), r.reshape(n_t, n_j, 4), s.reshape(n_t, n_j, 3)
    r = _continuous(r)
    time_accessor = builder.accessor(seconds, "SCALAR", bounds=True)
    samplers, channels = [], []
    for j in range(n_j):
        for path, values, kind in (
            ("translation", t[:, j], "VEC3"),
            ("rotation", r[:, j], "VEC4"),
            ("scale", s[:, j], "VEC3"),
        ):
            out = builder.accessor(values.astype(np.float32), kind)
            samplers.append({"input": time_accessor, "output": out, "interpolation": "LINEAR"})
            channels.append(
                {"sampler": len(samplers) - 1, "target": {"node": nodes[j], "path": path}}
            )
    return {"samplers": samplers, "channels": channels}


def _continuous(quats: np.ndarray) -> np.ndarray:
    """(T, J, 4) quaternions with signs flipped so each follows the previous (shortest lerp)."""
    out = quats.copy()
    for f in range(1, len(out)):
        flip = np.sum(out[f] * out[f - 1], axis=-1) < 0
        out[f, flip] *= -1
    return out


def export_gltf(stage_path: str | os.PathLike[str], output: str | os.PathLike[str]) -> Path:
    """Export the skinned character of ``stage_path`` to ``output`` (.glb or .gltf), atomically.

    Raises InputError for an output suffix other than .glb/.gltf or a stage without
    a skinned mesh.
    """
    from usdanim.fileio import atomic_output
    from usdanim.usd.stage import open_stage

    target = Path(output)
    suffix = target.suffix.lower()
    if suffix not in GLTF_SUFFIXES:
        raise InputError(
            f"unsupported output format {suffix or '(none)'!r}; use .glb or .gltf", path=target
        )
    where = str(stage_path)
    stage = open_stage(stage_path)
    root, skel_prim, query, mesh_schema, cache = _skinned_mesh(stage, where)
    mesh_prim = mesh_schema.GetPrim()
    skinning = cache.GetSkinningQuery(mesh_prim)
    skel = UsdSkel.Skeleton(skel_prim)
    topology = query.GetTopology()
    parents = np.array(topology.GetParentIndices(), dtype=np.int64)
    tokens = [str(t) for t in query.GetJointOrder()]
    original = skel_prim.GetAttribute(names.ATTR_ORIGINAL_JOINT_NAMES)
    labels = [str(n) for n in (original.Get() or [])] if original else []
    if len(labels) != len(tokens):
        labels = [names.unsanitize_name(t.rsplit("/", 1)[-1]) for t in tokens]
    rest = np.array(skel.GetRestTransformsAttr().Get(), dtype=np.float64).reshape(-1, 4, 4)
    bind = np.array(skel.GetBindTransformsAttr().Get(), dtype=np.float64).reshape(-1, 4, 4)
    if len(rest) != len(tokens) or len(bind) != len(tokens):
        raise InputError("the Skeleton needs restTransforms and bindTransforms", path=where)

    mesh = UsdGeom.Mesh(mesh_prim)
    points = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64)
    gbt = np.array(skinning.GetGeomBindTransform(), dtype=np.float64)
    points = points @ gbt[:3, :3] + gbt[3, :3]
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
    fv = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
    corners, tri_face = _triangles(counts, fv)
    point_of_corner = fv  # face-vertex -> point
    joint_idx, joint_wts = _influences(skinning, len(points), where)

    # Per-corner attributes decide the glTF vertices: (point, uv index, normal index).
    keys = [point_of_corner]
    st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    uv_values = np.zeros((0, 2))
    uv_of_corner = None
    if st and st.HasValue():
        uv_values = np.array(st.Get(), dtype=np.float64).reshape(-1, 2)
        interp = st.GetInterpolation()
        st_idx = np.asarray(st.GetIndices(), dtype=np.int64) if st.IsIndexed() else None
        if interp == UsdGeom.Tokens.faceVarying:
            uv_of_corner = st_idx if st_idx is not None else np.arange(len(fv))
        elif interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
            uv_of_corner = (st_idx if st_idx is not None else np.arange(len(points)))[fv]
        if uv_of_corner is not None:
            keys.append(uv_of_corner)
    normals = np.array(mesh.GetNormalsAttr().Get() or [], dtype=np.float64).reshape(-1, 3)
    n_of_corner = None
    if len(normals):
        n_interp = mesh.GetNormalsInterpolation()
        if n_interp == UsdGeom.Tokens.faceVarying and len(normals) == len(fv):
            n_of_corner = np.arange(len(fv))
        elif len(normals) == len(points):
            n_of_corner = fv
        if n_of_corner is not None and n_interp == UsdGeom.Tokens.faceVarying:
            keys.append(n_of_corner)
    key = np.stack(keys, axis=1)
    unique, vertex_of_corner = np.unique(key, axis=0, return_inverse=True)
    vertex_of_corner = vertex_of_corner.reshape(-1)
    first_corner = np.zeros(len(unique), dtype=np.int64)
    first_corner[vertex_of_corner[::-1]] = np.arange(len(fv))[::-1]
    vpoint = point_of_corner[first_corner]
    tris = vertex_of_corner[corners]

    builder = _Builder()
    gltf: dict = {
        "asset": {"version": "2.0", "generator": "usdanim export"},
        "scene": 0,
        "images": [],
        "samplers": [],
        "textures": [],
        "materials": [],
    }
    attributes = {
        "POSITION": builder.accessor(
            points[vpoint].astype(np.float32), "VEC3", target=_ARRAY, bounds=True
        )
    }
    if n_of_corner is not None:
        nrm = normals[n_of_corner[first_corner]]
        length = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.where(length > 1e-12, nrm / np.maximum(length, 1e-12), [0.0, 1.0, 0.0])
        nrm = nrm @ np.linalg.inv(gbt[:3, :3]).T
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        attributes["NORMAL"] = builder.accessor(nrm.astype(np.float32), "VEC3", target=_ARRAY)
    if uv_of_corner is not None:
        uv = uv_values[uv_of_corner[first_corner]].copy()
        uv[:, 1] = 1.0 - uv[:, 1]
        attributes["TEXCOORD_0"] = builder.accessor(uv.astype(np.float32), "VEC2", target=_ARRAY)
    attributes["JOINTS_0"] = builder.accessor(
        joint_idx[vpoint].astype(np.uint16), "VEC4", target=_ARRAY
    )
    attributes["WEIGHTS_0"] = builder.accessor(
        joint_wts[vpoint].astype(np.float32), "VEC4", target=_ARRAY
    )
    primitive = {
        "attributes": attributes,
        "indices": builder.accessor(tris.reshape(-1).astype(np.uint32), "SCALAR", target=_ELEMENTS),
        "mode": 4,
    }
    material = _material(stage, mesh_prim, builder, gltf)
    if material is not None:
        primitive["material"] = material

    # Nodes: 0 the character root (joints beneath), 1 the mesh, then one per joint.
    xf = UsdGeom.XformCache(Usd.TimeCode.Default())
    skel_world = np.array(xf.GetLocalToWorldTransform(skel_prim), dtype=np.float64)
    root_matrix = skel_world @ _stage_to_gltf(stage)
    joint_nodes = [2 + j for j in range(len(tokens))]
    # the skinned mesh node at the scene's root (its parents' transforms would not apply)
    nodes: list[dict] = [
        {"name": root.GetName(), "children": []},
        {"name": mesh_prim.GetName(), "mesh": 0, "skin": 0},
    ]
    if not np.allclose(root_matrix, np.eye(4), atol=1e-12):
        nodes[0]["matrix"] = [float(v) for v in root_matrix.reshape(-1)]
    t_rest, r_rest, s_rest = _decompose(rest)
    for j, label in enumerate(labels):
        node: dict[str, object] = {"name": label}
        if not np.allclose(t_rest[j], 0):
            node["translation"] = [float(v) for v in t_rest[j]]
        if not np.allclose(r_rest[j], (0, 0, 0, 1)):
            node["rotation"] = [float(v) for v in r_rest[j] / np.linalg.norm(r_rest[j])]
        if not np.allclose(s_rest[j], 1):
            node["scale"] = [float(v) for v in s_rest[j]]
        children = [joint_nodes[c] for c in np.flatnonzero(parents == j)]
        if children:
            node["children"] = children
        nodes.append(node)
    nodes[0]["children"] += [joint_nodes[j] for j in np.flatnonzero(parents < 0)]
    inverse_bind = np.linalg.inv(bind)  # row-vector, row-major = glTF's column-major
    inverse_bind[:, :3, 3], inverse_bind[:, 3, 3] = 0.0, 1.0  # affine exactly
    skin = {
        "joints": joint_nodes,
        "inverseBindMatrices": builder.accessor(
            inverse_bind.reshape(-1, 16).astype(np.float32), "MAT4"
        ),
        "skeleton": joint_nodes[int(np.flatnonzero(parents < 0)[0])],
        "name": skel_prim.GetName(),
    }

    animations = []
    tcps = float(stage.GetTimeCodesPerSecond())
    start = float(stage.GetStartTimeCode()) if stage.HasAuthoredTimeCodeRange() else 0.0
    for name, variant in _motions(stage, root):
        if variant is not None:
            root.GetVariantSets().GetVariantSet("motion").SetVariantSelection(variant)
            cache = UsdSkel.Cache()
            cache.Populate(UsdSkel.Root(root), Usd.TraverseInstanceProxies())
            query = cache.GetSkelQuery(skel)
        animation = _animation(query, start, tcps, builder, joint_nodes)
        if animation is not None:
            animation["name"] = name
            animations.append(animation)

    gltf.update(
        {
            "scenes": [{"name": stage.GetDefaultPrim().GetName() or "Scene", "nodes": [0, 1]}],
            "nodes": nodes,
            "meshes": [{"name": mesh_prim.GetName(), "primitives": [primitive]}],
            "skins": [skin],
            "accessors": builder.accessors,
            "bufferViews": builder.views,
        }
    )
    if animations:
        gltf["animations"] = animations
    for name in ("images", "samplers", "textures", "materials"):
        if not gltf[name]:
            del gltf[name]
    while len(builder.blob) % 4:
        builder.blob.append(0)
    blob = bytes(builder.blob)
    gltf["buffers"] = [{"byteLength": len(blob)}]
    with atomic_output(target) as tmp:
        tmp.write_bytes(_encode(gltf, blob, binary=suffix == ".glb"))
    log.info(
        "wrote %s: %d vertices, %d triangles, %d joints, %d animation(s)",
        target,
        len(vpoint),
        len(tris),
        len(tokens),
        len(animations),
    )
    return target


def _encode(gltf: dict, blob: bytes, *, binary: bool) -> bytes:
    """The file's bytes through pygltflib: a GLB, or JSON with the buffer as a data URI."""
    import json

    from pygltflib import GLTF2

    if not binary:
        uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode("ascii")
        gltf["buffers"][0]["uri"] = uri
    document = GLTF2.from_json(json.dumps(gltf))
    if not binary:
        return document.gltf_to_json(separators=(",", ":"), indent=None).encode("utf-8")
    document.set_binary_blob(blob)
    return b"".join(document.save_to_bytes())
