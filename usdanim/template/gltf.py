"""Rigged glTF 2.0 (``.gltf``/``.glb``) templates, read with pygltflib.

What is read (the default scene, nodes in their rest TRS, no animation):

- the **first skin**: its joints (parents = nearest ancestor node that is a
  joint; order made topological) and inverseBindMatrices, whose inverses are
  the bind-pose world transforms (``bind_world``);
- every mesh the skin deforms: meshes of any skin whose joints are all joints
  of the first skin (JOINTS_0/WEIGHTS_0 and JOINTS_1/WEIGHTS_1), skinned into
  world space as ``Σ w · globalJoint · IBM · v`` (the spec ignores the skinned
  node's own transform); meshes on non-skinned nodes *under* a joint move
  rigidly with that joint (weight 1), placed in the bind pose;
- triangles (also strips and fans), TEXCOORD_0 (``st = (u, 1 - v)``), base
  colour factor and texture (embedded images are kept as bytes); morph targets
  are ignored (base shape).

glTF is metres, +Y up, +Z front, which is our frame: no conversion. Matrices
from glTF (column-major, column vectors) read as row-major 4x4 are already
USD row-vector matrices.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from usdanim.errors import InputError
from usdanim.skeleton import Skeleton, quat_to_matrix
from usdanim.template.model import Material, Template

if TYPE_CHECKING:
    from pygltflib import GLTF2, Node

__all__ = ["read_gltf_template", "read_accessor", "node_local_matrix"]

logger = logging.getLogger(__name__)

_COMPONENT = {
    5120: np.int8,
    5121: np.uint8,
    5122: np.int16,
    5123: np.uint16,
    5125: np.uint32,
    5126: np.float32,
}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def _load(path: Path):
    import pygltflib

    try:
        gltf = pygltflib.GLTF2().load(str(path))
    except Exception as exc:  # pygltflib raises many kinds on bad files
        raise InputError(f"cannot read as glTF: {exc}", path=path) from None
    if gltf is None:
        raise InputError("cannot read as glTF", path=path)
    if path.suffix.lower() == ".gltf" and gltf.buffers:
        try:
            gltf.convert_buffers(pygltflib.BufferFormat.BINARYBLOB)
        except Exception as exc:
            raise InputError(f"cannot load the glTF buffers: {exc}", path=path) from None
    return gltf


def read_accessor(gltf: GLTF2, index: int, blob: bytes) -> np.ndarray:
    """An accessor's elements as an (count, width) array (normalised ints -> floats).

    InputError (naming the accessor) if an index or a byte range points outside
    the file's arrays or its binary buffer (a truncated or inconsistent file).
    """
    where = f"accessor {index}"
    if not (isinstance(index, int) and 0 <= index < len(gltf.accessors)):
        raise InputError("no such accessor (a truncated or inconsistent glTF file)", element=where)
    acc = gltf.accessors[index]
    if acc.type not in _WIDTH or acc.componentType not in _COMPONENT or not acc.count >= 1:
        raise InputError("unknown element type or no elements", element=where)
    width = _WIDTH[acc.type]
    dtype = np.dtype(_COMPONENT[acc.componentType])
    out = np.zeros((acc.count, width), dtype=dtype)

    def view_at(i, offset, nbytes, stride=None):
        if not (isinstance(i, int) and 0 <= i < len(gltf.bufferViews)):
            raise InputError(f"bufferView {i} does not exist", element=where)
        v = gltf.bufferViews[i]
        start = (v.byteOffset or 0) + (offset or 0)
        end = start + nbytes
        if start < 0 or end > len(blob) or (offset or 0) + nbytes > (v.byteLength or 0):
            raise InputError(
                f"bytes {start}..{end} lie outside the buffer ({len(blob)} bytes): the file "
                "is truncated or its bufferView is wrong",
                element=where,
            )
        return v, start

    if acc.bufferView is not None:
        elem = dtype.itemsize * width
        if not (isinstance(acc.bufferView, int) and 0 <= acc.bufferView < len(gltf.bufferViews)):
            raise InputError(f"bufferView {acc.bufferView} does not exist", element=where)
        stride = gltf.bufferViews[acc.bufferView].byteStride or elem
        _, start = view_at(acc.bufferView, acc.byteOffset, stride * (acc.count - 1) + elem)
        raw = np.frombuffer(
            blob, dtype=np.uint8, count=stride * (acc.count - 1) + elem, offset=start
        )
        rows = np.lib.stride_tricks.as_strided(raw, shape=(acc.count, elem), strides=(stride, 1))
        out = np.ascontiguousarray(rows).view(dtype).reshape(acc.count, width).copy()
    if acc.sparse is not None and acc.sparse.count:
        sp = acc.sparse
        idt = np.dtype(_COMPONENT.get(sp.indices.componentType, np.uint32))
        _, istart = view_at(sp.indices.bufferView, sp.indices.byteOffset, sp.count * idt.itemsize)
        idx = np.frombuffer(blob, idt, sp.count, istart).astype(np.int64)
        _, vstart = view_at(sp.values.bufferView, sp.values.byteOffset,
                            sp.count * width * dtype.itemsize)  # fmt: skip
        vals = np.frombuffer(blob, dtype, sp.count * width, vstart).reshape(sp.count, width)
        if idx.size and (idx.min() < 0 or idx.max() >= acc.count):
            raise InputError("sparse indices out of range", element=where)
        out[idx] = vals
    if acc.normalized and dtype.kind in "iu":
        scale = float(np.iinfo(dtype.type).max)
        return np.maximum(out.astype(np.float64) / scale, -1.0)
    return out


def node_local_matrix(node: Node) -> np.ndarray:
    """(4, 4) row-vector local transform of a glTF node (matrix, or T * R * S)."""
    if node.matrix is not None and len(node.matrix) == 16:
        return np.array(node.matrix, dtype=np.float64).reshape(4, 4)
    m = np.eye(4)
    rot = quat_to_matrix(np.array(node.rotation if node.rotation else [0, 0, 0, 1], float))
    scale = np.array(node.scale if node.scale else [1, 1, 1], dtype=np.float64)
    m[:3, :3] = scale[:, None] * rot
    m[3, :3] = node.translation if node.translation else [0, 0, 0]
    return m


def _scene_worlds(gltf, path: Path) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """World matrices and parents of all nodes, and the nodes of the default scene."""
    n = len(gltf.nodes)
    parent = np.full(n, -1, dtype=np.int64)
    for i, node in enumerate(gltf.nodes):
        for c in node.children or []:
            parent[c] = i
    scene = gltf.scenes[gltf.scene or 0] if gltf.scenes else None
    roots = list(scene.nodes) if scene else [i for i in range(n) if parent[i] < 0]
    world = np.tile(np.eye(4), (n, 1, 1))
    order, stack = [], list(reversed(roots))
    seen = np.zeros(n, dtype=bool)
    while stack:
        i = stack.pop()
        if seen[i]:
            raise InputError("the node hierarchy has a cycle", path=path, element=f"node {i}")
        seen[i] = True
        order.append(i)
        local = node_local_matrix(gltf.nodes[i])
        world[i] = local if parent[i] < 0 else local @ world[parent[i]]
        stack.extend(reversed(gltf.nodes[i].children or []))
    return world, parent, order


def _name(gltf, i: int) -> str:
    return gltf.nodes[i].name or f"node{i}"


def _skeleton(gltf, skin, world, parent, path):
    joints = list(skin.joints)
    if not joints:
        raise InputError("the first skin has no joints", path=path, element="skin 0")
    joint_set = set(joints)

    def joint_parent(node: int) -> int:
        p = parent[node]
        while p >= 0 and p not in joint_set:
            p = parent[p]
        return p

    parent_node = [joint_parent(j) for j in joints]
    order: list[int] = []
    placed: set[int] = set()
    while len(order) < len(joints):
        for k, node in enumerate(joints):
            if node not in placed and (parent_node[k] < 0 or parent_node[k] in placed):
                order.append(k)
                placed.add(node)
    nodes = [joints[k] for k in order]
    new_index = {node: i for i, node in enumerate(nodes)}
    parents = np.array([new_index[parent_node[k]] if parent_node[k] >= 0 else -1 for k in order])
    w = world[nodes]
    local = np.array([w[i] if p < 0 else w[i] @ np.linalg.inv(w[p]) for i, p in enumerate(parents)])
    skeleton = Skeleton(tuple(_name(gltf, n) for n in nodes), parents, local)
    if skin.inverseBindMatrices is not None:
        ibm = read_accessor(gltf, skin.inverseBindMatrices, gltf.binary_blob()).astype(np.float64)
        ibm = ibm.reshape(-1, 4, 4)[order]
        if len(ibm) != len(joints):
            raise InputError(
                f"inverseBindMatrices has {len(ibm)} matrices for {len(joints)} joints",
                path=path,
                element="skin 0",
            )
    else:
        ibm = np.tile(np.eye(4), (len(joints), 1, 1))
    bind = _bind_world(gltf, ibm, w, world, path)
    # First-skin joint position -> our index.
    return skeleton, bind, {joints[k]: new_index[joints[k]] for k in range(len(joints))}, nodes


def _bind_world(gltf, ibm, rest_world, world, path) -> np.ndarray:
    """World joint transforms at bind time for the first skin.

    A skinned vertex ``v`` lands at ``v @ IBM_j @ W_j``. When the rest pose is
    the bind pose, ``IBM_j @ W_j`` is one matrix for every joint (the mesh's
    placement) and the bind transforms are the rest world transforms. Otherwise
    the mesh is taken where the first node using the skin puts it (``M``), so
    ``bind_j = IBM_j^-1 @ M``.
    """
    placement = ibm @ rest_world
    scale = max(1.0, float(np.abs(placement).max()))
    if np.abs(placement - placement[0]).max() <= 1e-5 * scale:
        return rest_world.copy()
    users = [i for i, n in enumerate(gltf.nodes) if n.skin == 0 and n.mesh is not None]
    mesh_world = world[users[0]] if users else np.eye(4)
    logger.info("%s: the rest pose is not the bind pose; binding at the skin's bind pose", path)
    try:
        return np.linalg.inv(ibm) @ mesh_world
    except np.linalg.LinAlgError:
        raise InputError(
            "an inverse bind matrix is singular", path=path, element="skin 0"
        ) from None


def _triangles(gltf, prim, blob, n_vert) -> np.ndarray | None:
    if prim.indices is not None:
        idx = read_accessor(gltf, prim.indices, blob).ravel().astype(np.int64)
    else:
        idx = np.arange(n_vert, dtype=np.int64)
    mode = 4 if prim.mode is None else prim.mode
    if mode == 4:
        return idx[: len(idx) // 3 * 3].reshape(-1, 3)
    if mode == 5:  # strip: alternate winding
        k = np.arange(len(idx) - 2)
        tri = np.stack([idx[k], idx[k + 1], idx[k + 2]], axis=1)
        tri[1::2] = tri[1::2][:, [1, 0, 2]]
        return tri
    if mode == 6:  # fan
        k = np.arange(1, len(idx) - 1)
        return np.stack([np.full(len(k), idx[0]), idx[k], idx[k + 1]], axis=1)
    return None


def _material(gltf, index, path: Path, cache: dict) -> tuple[int, Material]:
    key = -1 if index is None else int(index)
    if key in cache:
        return cache[key]
    if index is None:
        mat = Material(name="Default", diffuse_color=(0.8, 0.8, 0.8))
    else:
        src = gltf.materials[index]
        pbr = src.pbrMetallicRoughness
        color = tuple(pbr.baseColorFactor[:3]) if pbr and pbr.baseColorFactor else (1.0, 1.0, 1.0)
        texture, data = None, None
        if pbr and pbr.baseColorTexture is not None:
            tex = gltf.textures[pbr.baseColorTexture.index]
            if tex.source is not None:
                image = gltf.images[tex.source]
                if image.bufferView is not None:
                    view = gltf.bufferViews[image.bufferView]
                    start = view.byteOffset or 0
                    data = bytes(gltf.binary_blob()[start : start + view.byteLength])
                    ext = ".jpg" if image.mimeType == "image/jpeg" else ".png"
                    texture = f"image{tex.source}{ext}"
                elif image.uri and image.uri.startswith("data:"):
                    import base64

                    data = base64.b64decode(image.uri.split(",", 1)[1])
                    texture = (
                        f"image{tex.source}.jpg"
                        if "jpeg" in image.uri[:30]
                        else f"image{tex.source}.png"
                    )
                elif image.uri:
                    texture = str((path.parent / image.uri).resolve())
        mat = Material(
            name=src.name or f"material{index}",
            diffuse_color=color,
            texture=texture,
            texture_data=data,
        )
    cache[key] = (len(cache), mat)
    return cache[key]


def read_gltf_template(path: str | os.PathLike[str]) -> Template:
    """Read a rigged glTF 2.0 file as a Template (see the module docstring)."""

    p = Path(path)
    try:
        return _read_gltf_template(p)
    except InputError as exc:
        if exc.path is not None:
            raise
        raise InputError(exc.message, path=p, element=exc.element) from None


def _read_gltf_template(p: Path) -> Template:
    from usdanim.template.repair import RawTemplate, finish

    gltf = _load(p)
    if not gltf.skins:
        raise InputError("no skin: the glTF file is not rigged", path=p)
    blob = gltf.binary_blob() or b""
    world, parent, scene_nodes = _scene_worlds(gltf, p)
    skeleton, bind, joint_index, joint_nodes = _skeleton(gltf, gltf.skins[0], world, parent, p)
    rest_world = world[joint_nodes]
    joint_set = set(joint_index)

    points, faces, idx_all, wts_all, uv_all, face_mat, parts = [], [], [], [], [], [], []
    mat_cache: dict = {}
    n_points = 0
    any_uv = False
    for node_i in scene_nodes:
        node = gltf.nodes[node_i]
        if node.mesh is None:
            continue
        label = f"node {node_i} ({_name(gltf, node_i)})"
        rigid_joint = None
        if node.skin is not None:
            skin = gltf.skins[node.skin]
            if not set(skin.joints) <= joint_set:
                logger.warning("%s: skipping %s: its skin has joints outside skin 0", p, label)
                continue
            remap = np.array([joint_index[j] for j in skin.joints])
            ibm = (
                read_accessor(gltf, skin.inverseBindMatrices, blob)
                .astype(np.float64)
                .reshape(-1, 4, 4)
                if skin.inverseBindMatrices is not None
                else np.tile(np.eye(4), (len(skin.joints), 1, 1))
            )
        else:
            a = node_i
            while a >= 0 and a not in joint_set:
                a = parent[a]
            if a < 0:
                logger.warning(
                    "%s: skipping %s: a mesh neither skinned nor under a joint", p, label
                )
                continue
            rigid_joint = joint_index[a]
            remap, ibm = np.zeros(0, np.int64), np.zeros((0, 4, 4))  # no skin: rigid
        for prim_i, prim in enumerate(gltf.meshes[node.mesh].primitives):
            attrs = prim.attributes
            if attrs.POSITION is None:
                continue
            pos = read_accessor(gltf, attrs.POSITION, blob).astype(np.float64)
            tri = _triangles(gltf, prim, blob, len(pos))
            if tri is None:
                logger.warning("%s: skipping %s primitive %d: not triangles", p, label, prim_i)
                continue
            homog = np.c_[pos, np.ones(len(pos))]
            if rigid_joint is None:
                ji, jw = [], []
                for jname, wname in (("JOINTS_0", "WEIGHTS_0"), ("JOINTS_1", "WEIGHTS_1")):
                    ja, wa = getattr(attrs, jname, None), getattr(attrs, wname, None)
                    if ja is not None and wa is not None:
                        ji.append(read_accessor(gltf, ja, blob).astype(np.int64))
                        jw.append(read_accessor(gltf, wa, blob).astype(np.float64))
                if not ji:
                    raise InputError(
                        "skinned mesh without JOINTS_0/WEIGHTS_0", path=p, element=label
                    )
                local_idx = np.concatenate(ji, axis=1)
                w = np.concatenate(jw, axis=1)
                bad = (local_idx < 0) | (local_idx >= len(remap))
                if np.any(bad & (w > 0)):
                    v = int(np.argwhere(bad & (w > 0))[0, 0])
                    raise InputError(
                        f"JOINTS_0 names joint {local_idx[v].max()} of a {len(remap)}-joint skin",
                        path=p,
                        element=f"{label} vertex {v}",
                    )
                local_idx = np.where(bad, 0, local_idx)
                # World position at bind: Σ w · v @ IBM_j @ bindWorld_j (mesh node ignored).
                skin_mats = ibm[local_idx] @ bind[remap[local_idx]]
                moved = np.einsum("vi,vkij->vkj", homog, skin_mats)[..., :3]
                total = w.sum(axis=1, keepdims=True)
                pts = (moved * w[..., None]).sum(axis=1) / np.where(total > 0, total, 1.0)
                idx = remap[local_idx]
            else:
                # Rigid: rest world, carried into the bind pose of its joint.
                carry = world[node_i] @ np.linalg.inv(rest_world[rigid_joint]) @ bind[rigid_joint]
                pts = (homog @ carry)[:, :3]
                idx = np.full((len(pos), 1), rigid_joint)
                w = np.ones((len(pos), 1))
            if attrs.TEXCOORD_0 is not None:
                uv = read_accessor(gltf, attrs.TEXCOORD_0, blob).astype(np.float64)
                uv = np.c_[uv[:, 0], 1.0 - uv[:, 1]]
                any_uv = True
            else:
                uv = np.zeros((len(pos), 2))
            m_index, _ = _material(gltf, prim.material, p, mat_cache)
            points.append(pts)
            faces.append(tri + n_points)
            idx_all.append(idx)
            wts_all.append(w)
            uv_all.append(uv)
            face_mat.append(np.full(len(tri), m_index))
            parts.append((f"{label} primitive {prim_i}", n_points, len(pos)))
            n_points += len(pos)
    if not points:
        raise InputError("the skin deforms no mesh", path=p, element="skin 0")
    k = max(i.shape[1] for i in idx_all)
    idx_all = [np.pad(i, ((0, 0), (0, k - i.shape[1]))) for i in idx_all]
    wts_all = [np.pad(w, ((0, 0), (0, k - w.shape[1]))) for w in wts_all]
    materials = [m for _, m in sorted(mat_cache.values(), key=lambda x: x[0])]
    raw = RawTemplate(
        points=np.concatenate(points),
        faces=np.concatenate(faces),
        skeleton=skeleton,
        bind_world=bind,
        joint_indices=np.concatenate(idx_all),
        joint_weights=np.concatenate(wts_all),
        uv=np.concatenate(uv_all) if any_uv else None,
        materials=tuple(materials),
        face_material=np.concatenate(face_mat) if len(materials) > 1 else None,
        source=str(p),
        parts=parts,
    )
    logger.info(
        "%s: %d mesh primitives, %d points, %d joints", p, len(parts), n_points, skeleton.n_joints
    )
    return finish(raw)
