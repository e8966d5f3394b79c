"""Bare meshes (OBJ, PLY, STL, OFF) plus a skeleton JSON, with given or automatic weights.

Skeleton files (``--skeleton``):

- **joints JSON** (ours)::

      {"joints": [{"name": "Hips", "parent": null, "position": [0, 0.98, 0]},
                  {"name": "Head", "parent": "Neck1", "position": [...], "tail": [...]}]}

  positions (and optional bone tails) in the mesh's own coordinates; any order.
- **MakeHuman / MPFB2 rig JSON** (``rig.<name>.json``): bones with a ``head`` and
  a ``tail`` placed by ``strategy``: ``CUBE`` (the centre of the OBJ group
  ``cube_name``, the ``joint-*`` marker cubes of the MakeHuman base mesh),
  ``MEAN`` (mean of ``vertex_indices``), ``VERTEX`` (``vertex_index``), else
  ``default_position`` (Blender coordinates, MPFB's 1/10 scale). Each bone
  becomes a joint at its head with identity rest rotation; its tail is kept as
  the bone tail.

Weights (``--weights``): a MakeHuman/MPFB2 weights JSON, ``{"weights": {bone:
[[vertex, weight], ...]}}``, vertex indices into the file's vertex list. Without
it, bone-heat weights are computed (:mod:`usdanim.template.weights`).

OBJ files are parsed here (not through pymeshlab) to keep the file's vertex
order, which weight files index, and its groups: the MakeHuman proxy and
marker groups (``helper-*``, ``joint-*``) are dropped from the body. PLY, STL
and OFF go through pymeshlab.

Units and axes: a MakeHuman base mesh (``# basemesh hm08``) is in decimetres;
otherwise the unit is guessed from the height (m, dm, cm or mm for a figure of
roughly 0.3-3 m) and logged. Y up, +Z front is assumed unless the mesh is much
taller along Z (then Z up, -Y front). The conversion is recorded.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import numpy as np

from usdanim.errors import InputError
from usdanim.fileio import check_readable
from usdanim.skeleton import Skeleton
from usdanim.template.model import Conversion, Template
from usdanim.template.polygons import fan_triangles

__all__ = ["read_mesh_template", "read_obj", "DROPPED_GROUP_PREFIXES"]

logger = logging.getLogger(__name__)

DROPPED_GROUP_PREFIXES = ("helper-", "joint-")
_UNITS = ((3.0, 1.0, "m"), (30.0, 0.1, "dm"), (300.0, 0.01, "cm"), (3000.0, 0.001, "mm"))


def read_obj(path: Path) -> dict:
    """Parse an OBJ: ``points`` (N, 3), ``faces`` (list of corner index arrays),
    ``uv`` (M, 2) or None, ``face_uv`` (corner uv indices, -1 if none), ``group``
    (per face), ``header`` (comment lines)."""
    points, uvs, faces, face_uv, groups, header = [], [], [], [], [], []
    group = "default"
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=path) from None
    for number, line in enumerate(text.splitlines(), 1):
        words = line.split()
        if not words:
            continue
        key = words[0]
        try:
            if key == "v":
                points.append([float(w) for w in words[1:4]])
            elif key == "vt":
                uvs.append([float(w) for w in words[1:3]])
            elif key == "f":
                corners = [w.split("/") for w in words[1:]]
                vi = [int(c[0]) for c in corners]
                ti = [int(c[1]) if len(c) > 1 and c[1] else 0 for c in corners]
                vi = [v - 1 if v > 0 else len(points) + v for v in vi]
                ti = [t - 1 if t > 0 else (len(uvs) + t if t < 0 else -1) for t in ti]
                if not all(0 <= v < len(points) for v in vi):
                    bad = next(v for v in vi if not 0 <= v < len(points))
                    raise InputError(
                        f"face refers to vertex {bad + 1}, but only {len(points)} vertices "
                        "come before it",
                        path=path,
                        line=number,
                    )
                if len(vi) < 3 or not all(-1 <= t < len(uvs) for t in ti):
                    raise InputError(
                        "a face needs 3 or more corners whose texture indices exist",
                        path=path,
                        line=number,
                    )
                faces.append(vi)
                face_uv.append(ti)
                groups.append(group)
            elif key in ("g", "o"):
                group = " ".join(words[1:]) or "default"
            elif key.startswith("#"):
                header.append(line)
        except InputError:
            raise
        except (ValueError, IndexError):
            raise InputError(f"cannot parse {key!r} line", path=path, line=number) from None
    if not points or not faces:
        raise InputError("no vertices or faces in the OBJ file", path=path)
    return {
        "points": np.array(points, dtype=np.float64).reshape(-1, 3),
        "faces": faces,
        "uv": np.array(uvs, dtype=np.float64).reshape(-1, 2) if uvs else None,
        "face_uv": face_uv,
        "group": groups,
        "header": header,
    }


def _load_mesh(path: Path) -> dict:
    suffix = path.suffix.lower()
    if suffix == ".obj":
        obj = read_obj(path)
        keep = [not g.startswith(DROPPED_GROUP_PREFIXES) for g in obj["group"]]
        dropped = sorted({g for g, k in zip(obj["group"], keep, strict=True) if not k})
        if dropped:
            logger.info(
                "%s: dropped %d helper/marker groups (%s ...)", path, len(dropped), dropped[0]
            )
        faces = [f for f, k in zip(obj["faces"], keep, strict=True) if k]
        face_uv = [f for f, k in zip(obj["face_uv"], keep, strict=True) if k]
        if not faces:
            raise InputError("every face is in a helper-*/joint-* group", path=path)
        corners = np.concatenate([np.asarray(f) for f in faces])
        corner_uv = np.concatenate([np.asarray(f) for f in face_uv])
        tri, _ = fan_triangles([len(f) for f in faces])
        obj["tri"] = corners[tri]
        if obj["uv"] is not None and np.all(corner_uv >= 0):
            obj["tri_uv"] = corner_uv[tri]
        else:
            obj["tri_uv"] = None
        return obj
    import pymeshlab

    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(str(path))
    except pymeshlab.PyMeshLabException as exc:
        raise InputError(f"cannot read the mesh: {exc}", path=path) from None
    if suffix == ".stl":  # STL stores each triangle's corners separately
        ms.meshing_merge_close_vertices(threshold=pymeshlab.PercentageValue(0.0001))
    m = ms.current_mesh()
    uv = m.vertex_tex_coord_matrix() if m.has_vertex_tex_coord() else None
    tri = np.array(m.face_matrix(), dtype=np.int64)
    return {
        "points": np.array(m.vertex_matrix(), dtype=np.float64),
        "tri": tri,
        "uv": None if uv is None else np.array(uv, dtype=np.float64),
        "tri_uv": None if uv is None else tri,
        "header": [],
        "group": None,
        "faces": None,
    }


def _group_centres(obj: dict) -> dict[str, np.ndarray]:
    centres: dict[str, list] = {}
    if obj.get("group") is None:
        return {}
    for f, g in zip(obj["faces"], obj["group"], strict=True):
        centres.setdefault(g, []).extend(f)
    return {g: obj["points"][np.unique(v)].mean(axis=0) for g, v in centres.items()}


def _blender_default(pos) -> np.ndarray:
    x, y, z = (float(v) for v in pos)
    return np.array([x, z, -y]) * 10.0  # MPFB: Blender Z up, 1/10 scale -> OBJ Y up


def _place(spec: dict, obj: dict, centres, where: str, path: Path) -> np.ndarray:
    strategy = spec.get("strategy", "")
    pts = obj["points"]
    try:
        if strategy == "CUBE" and spec.get("cube_name") in centres:
            return centres[spec["cube_name"]]
        if strategy == "MEAN" and spec.get("vertex_indices"):
            return pts[np.asarray(spec["vertex_indices"], dtype=np.int64)].mean(axis=0)
        if strategy == "VERTEX" and "vertex_index" in spec:
            return pts[int(spec["vertex_index"])]
        if "default_position" in spec:
            return _blender_default(spec["default_position"])
    except (IndexError, TypeError, ValueError):
        pass
    raise InputError("cannot place this bone end (no usable strategy)", path=path, element=where)


def _topological(names, parents_by_name, path):
    """The file's order when parents come first, else depth first in file order."""
    for name, parent in parents_by_name.items():
        if parent and parent not in parents_by_name:
            raise InputError(f"parent {parent!r} is not a joint", path=path, element=name)
    position = {n: i for i, n in enumerate(names)}
    if all(not parents_by_name[n] or position[parents_by_name[n]] < i for i, n in enumerate(names)):
        return list(names)
    children: dict[str, list[str]] = {}
    for n in names:
        children.setdefault(parents_by_name[n], []).append(n)
    order: list[str] = []
    stack = list(reversed(children.get("", [])))
    while stack:
        n = stack.pop()
        order.append(n)
        stack.extend(reversed(children.get(n, [])))
    if len(order) < len(names):
        rest = sorted(set(names) - set(order))
        raise InputError("the joint hierarchy has a cycle", path=path, element=rest[0])
    return order


def _read_skeleton_json(path: Path, obj: dict) -> tuple[list[str], dict, np.ndarray, np.ndarray]:
    """Names (topological), parent names, head positions and tails in mesh coordinates."""
    check_readable(path, "skeleton JSON")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read as JSON: {exc}", path=path) from None
    if isinstance(data, dict) and isinstance(data.get("joints"), list):
        entries = data["joints"]
        parents, heads, tails = {}, {}, {}
        for i, joint in enumerate(entries):
            try:
                name = str(joint["name"])
                parents[name] = joint.get("parent") or ""
                heads[name] = np.array(joint["position"], dtype=np.float64).reshape(3)
                tails[name] = np.array(joint.get("tail", [np.nan] * 3), dtype=np.float64).reshape(3)
            except (KeyError, TypeError, ValueError):
                raise InputError(
                    "each joint needs a name, a parent (or null) and a 3-number position",
                    path=path,
                    element=f"joints[{i}]",
                ) from None
    elif (
        isinstance(data, dict)
        and data
        and all(isinstance(b, dict) and "head" in b for b in data.values())
    ):
        centres = _group_centres(obj)
        parents, heads, tails = {}, {}, {}
        for name, bone in data.items():
            parents[name] = bone.get("parent") or ""
            heads[name] = _place(bone["head"], obj, centres, f"{name}.head", path)
            tails[name] = (
                _place(bone["tail"], obj, centres, f"{name}.tail", path)
                if "tail" in bone
                else np.full(3, np.nan)
            )
    else:
        raise InputError(
            'not a skeleton JSON: expected {"joints": [...]} or a MakeHuman/MPFB2 rig', path=path
        )
    if not parents:
        raise InputError("the skeleton has no joints", path=path)
    names = _topological(list(parents), parents, path)
    head = np.array([heads[n] for n in names])
    tail = np.array([tails[n] for n in names])
    if not np.all(np.isfinite(head)):
        raise InputError("a joint position is not finite", path=path)
    return names, parents, head, tail


def _read_weights(path: Path, names: list[str], n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Dense-free (N, K) indices and weights from a MakeHuman weights JSON."""
    check_readable(path, "weights JSON")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read as JSON: {exc}", path=path) from None
    table = data.get("weights") if isinstance(data, dict) else None
    if not isinstance(table, dict):
        raise InputError(
            'not a weights JSON: expected {"weights": {bone: [[vertex, weight], ...]}}', path=path
        )
    index = {n: i for i, n in enumerate(names)}
    rows, cols, vals = [], [], []
    for bone, pairs in table.items():
        if bone not in index:
            raise InputError("bone not in the skeleton", path=path, element=bone)
        try:
            arr = np.array(pairs, dtype=np.float64).reshape(-1, 2)
        except ValueError:
            raise InputError("expected [vertex, weight] pairs", path=path, element=bone) from None
        v = arr[:, 0].astype(np.int64)
        if len(v) and (v.min() < 0 or v.max() >= n_points):
            raise InputError(
                f"vertex index {int(v.max() if v.max() >= n_points else v.min())} out of range "
                f"(the mesh has {n_points} vertices)",
                path=path,
                element=bone,
            )
        rows.append(v)
        cols.append(np.full(len(v), index[bone]))
        vals.append(arr[:, 1])
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    order = np.lexsort((-w, r))
    r, c, w = r[order], c[order], w[order]
    counts = np.bincount(r, minlength=n_points)
    k = max(int(counts.max()), 1)
    slot = np.arange(len(r)) - np.repeat(np.cumsum(counts) - counts, counts)
    idx = np.zeros((n_points, k), dtype=np.int64)
    wts = np.zeros((n_points, k))
    idx[r, slot] = c
    wts[r, slot] = w
    return idx, wts


def _conversion(points: np.ndarray, header: list[str], path: Path) -> Conversion:
    ext = np.ptp(points, axis=0)
    up = "Z" if ext[2] > 1.5 * ext[1] else "Y"
    height = ext[2] if up == "Z" else ext[1]
    if any("basemesh hm08" in h for h in header):
        scale, unit = 0.1, "dm"
    else:
        scale, unit = next(((s, u) for lim, s, u in _UNITS if height < lim), (0.001, "mm"))
        logger.info("%s: %.3g units tall: taken as %s (%.2f m)", path, height, unit, height * scale)
    c = np.eye(4)
    if up == "Z":
        c[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    c[:3, :3] *= scale
    notes = [f"{unit} -> m"] if unit != "m" else []
    if up == "Z":
        notes.append("Z up -> Y up")
    return Conversion(c, scale, up, ", ".join(notes) or "none")


def read_mesh_template(
    mesh: str | os.PathLike[str],
    skeleton: str | os.PathLike[str],
    *,
    weights: str | os.PathLike[str] | None = None,
    max_influences: int = 4,
) -> Template:
    """A bare mesh + skeleton JSON (+ weights JSON) as a Template (see the module docstring).

    Without ``weights``, bone-heat weights (at most ``max_influences`` per vertex).
    """
    from usdanim.template.repair import RawTemplate, finish

    path = check_readable(mesh, "mesh")
    obj = _load_mesh(path)
    pts_all = obj["points"]
    names, parents, head, tail = _read_skeleton_json(Path(skeleton), obj)
    idx = wts = None
    if weights is not None:
        idx, wts = _read_weights(Path(weights), names, len(pts_all))
    # Keep only the vertices the body's faces use (weight files index the full list).
    used = np.zeros(len(pts_all), dtype=bool)
    used[obj["tri"].ravel()] = True
    remap = np.cumsum(used) - 1
    pts = pts_all[used]
    conv = _conversion(pts, obj["header"], path)
    c = conv.matrix
    world = np.c_[pts, np.ones(len(pts))] @ c
    head_w = head @ c[:3, :3] + c[3, :3]
    tail_w = tail @ c[:3, :3] + c[3, :3]
    index = {n: i for i, n in enumerate(names)}
    par = np.array([index[parents[n]] if parents[n] else -1 for n in names])
    local = np.tile(np.eye(4), (len(names), 1, 1))
    local[:, 3, :3] = head_w - np.where(par[:, None] >= 0, head_w[np.maximum(par, 0)], 0.0)
    skel = Skeleton(tuple(names), par, local)
    uv = uv_idx = None
    if obj.get("uv") is not None and obj.get("tri_uv") is not None:
        uv, uv_idx = obj["uv"], obj["tri_uv"]
    raw = RawTemplate(
        points=world[:, :3],
        faces=remap[obj["tri"]],
        skeleton=skel,
        bind_world=skel.rest_world(),
        joint_indices=None if idx is None else idx[used],
        joint_weights=None if wts is None else wts[used],
        uv=uv,
        uv_indices=uv_idx,
        bone_tails=tail_w,
        conversion=conv,
        source=str(path),
        parts=[(path.name, 0, len(pts))],
    )
    if obj.get("tri_uv") is None and uv is None and obj.get("uv") is not None:
        logger.warning("%s: some faces have no UVs; UVs dropped", path)
    return finish(raw, max_influences=max_influences)
