"""Skeleton fitting (paper section 4.3): joints keep barycentric coordinates.

Before the skin fit every joint, projected on the view plane (x, y; the camera
looks down -z), is recorded by the barycentric coordinates ``(a, b, c)`` of a
projected triangle; after the fit its new position is ``a v1' + b v2' + c v3'``
in the fitted triangle. Since barycentric coordinates are affine invariants,
a joint follows any affine map of the mesh exactly.

Which triangle (the paper: "the one nearest to the joint in original 3D space,
and belongs to that bone"), defined precisely:

- A triangle **contains** the joint when the projected joint lies inside or on
  it (all barycentric coordinates >= -``eps``); triangles seen edge-on (zero
  projected area) contain nothing.
- A triangle's **dominant joint** is the joint with the largest sum of skin
  weights over its three vertices. Weights on joint ``k`` move a vertex with
  ``k``'s frame, i.e. with the bone that *starts* at ``k``; the joints ``j``
  and ``parent(j)`` are the two whose bones meet at ``j``. So a triangle
  **belongs** to joint ``j`` when its dominant joint is ``j`` or ``parent(j)``.
- Its **3D distance** to the joint is the depth difference between the joint
  and the triangle's point on the same view ray (same x, y),
  ``|a z1 + b z2 + c z3 - z_joint|``.

The chosen triangle is, in order of preference: the nearest (3D) containing
triangle that belongs to the joint; the nearest containing triangle of any
joint; when no triangle contains the projected joint (a joint outside the
projected mesh, e.g. between the legs), the triangle nearest to it in the view
plane, preferring those that belong to it. In that last case the coordinates
are the affine (possibly negative) barycentric coordinates, which still follow
an affine map exactly.

Given 2D joints (:func:`obey_joints`): the joints the user gave are put on
their given positions, and every other joint moves by the correction
interpolated along the skeleton (harmonic on the joint tree with edge
weights 1 / bone length: linear along a chain between two given joints,
constant on a branch beyond the last given one), added to its barycentric
transfer. A clavicle between a given neck and a given shoulder so stays
between them, and a toe moves with its given ankle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "JointBinding",
    "dominant_joints",
    "bind_joints",
    "apply_binding",
    "obey_joints",
    "align_frames",
    "settle_free_joints",
]


@dataclass(frozen=True)
class JointBinding:
    """Where each joint sits in the projected mesh.

    Attributes
    ----------
    triangles : (J,) int64
        Index of each joint's triangle in ``faces``.
    barycentric : (J, 3) float64
        Coordinates with respect to that triangle's vertices, summing to 1.
    inside : (J,) bool
        False for joints that no triangle contained (nearest-triangle fallback).
    belongs : (J,) bool
        Whether the triangle belongs to the joint (see the module docstring).
    """

    triangles: np.ndarray
    barycentric: np.ndarray
    inside: np.ndarray
    belongs: np.ndarray


def dominant_joints(
    faces: np.ndarray, joint_indices: np.ndarray, joint_weights: np.ndarray, n_joints: int
) -> np.ndarray:
    """(F,) int64 joint with the largest summed weight over each triangle's vertices.

    ``joint_indices`` and ``joint_weights`` are (V, k): k influences per
    vertex (UsdSkel's ``jointIndices``/``jointWeights`` with elementSize k).
    Ties go to the lower joint index.
    """
    import scipy.sparse as sp

    f = np.asarray(faces, dtype=np.int64)
    idx = np.asarray(joint_indices, dtype=np.int64)
    w = np.asarray(joint_weights, dtype=np.float64)
    if idx.ndim == 1:
        idx, w = idx[:, None], w[:, None]
    n_v, k = idx.shape
    vw = sp.csr_matrix(
        (w.ravel(), (np.repeat(np.arange(n_v), k), idx.ravel())), shape=(n_v, n_joints)
    )
    inc = sp.csr_matrix(
        (np.ones(f.size), (np.repeat(np.arange(len(f)), 3), f.ravel())), shape=(len(f), n_v)
    )
    tw = (inc @ vw).toarray() if n_joints * len(f) <= 50_000_000 else None
    if tw is not None:
        return np.argmax(tw, axis=1).astype(np.int64)
    return np.asarray((inc @ vw).argmax(axis=1)).ravel().astype(np.int64)


def _barycentric(p: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Affine coordinates (T, 3) of point p (2,) in triangles (T, 3, 2), and doubled areas."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    e1, e2, q = b - a, c - a, p - a
    den = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    safe = np.where(den != 0, den, 1.0)
    lb = (q[:, 0] * e2[:, 1] - q[:, 1] * e2[:, 0]) / safe
    lc = (e1[:, 0] * q[:, 1] - e1[:, 1] * q[:, 0]) / safe
    return np.stack([1 - lb - lc, lb, lc], axis=1), den


def _point_triangle_distance(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """2D distance (T,) from point p to each triangle (0 inside)."""
    bary, den = _barycentric(p, tri)
    inside = np.all(bary >= 0, axis=1) & (den != 0)
    d = np.full(len(tri), np.inf)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        a, b = tri[:, i], tri[:, j]
        ab = b - a
        den2 = np.einsum("ij,ij->i", ab, ab)
        u = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(den2 > 0, den2, 1.0), 0, 1)
        d = np.minimum(d, np.linalg.norm(p - (a + u[:, None] * ab), axis=1))
    return np.where(inside, 0.0, d)


def bind_joints(
    points: np.ndarray,
    faces: np.ndarray,
    joints: np.ndarray,
    parents: np.ndarray,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    *,
    eps: float = 1e-9,
    min_area: float = 1e-10,
) -> JointBinding:
    """Record each joint in a projected triangle (see the module docstring).

    Parameters
    ----------
    points : (V, 3) float
        Rest mesh, world metres (as placed in front of the picture camera).
    faces : (F, 3) int
        Triangles.
    joints : (J, 3) float
        Joint world positions in the same pose.
    parents : (J,) int
        Parent of each joint, -1 for roots.
    joint_indices, joint_weights : (V, k)
        Skin influences.
    eps
        Tolerance on barycentric coordinates for "inside or on".
    min_area
        Triangles with projected area at most this times the mean are ignored.
    """
    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    jt = np.asarray(joints, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    n_j = len(jt)
    if jt.ndim != 2 or jt.shape[1] != 3 or par.shape != (n_j,):
        raise ValueError("joints must be (J, 3) and parents (J,)")
    dom = dominant_joints(f, joint_indices, joint_weights, n_j)
    tri2 = p[f][:, :, :2]
    tri_z = p[f][:, :, 2]
    area2 = np.abs(
        (tri2[:, 1, 0] - tri2[:, 0, 0]) * (tri2[:, 2, 1] - tri2[:, 0, 1])
        - (tri2[:, 1, 1] - tri2[:, 0, 1]) * (tri2[:, 2, 0] - tri2[:, 0, 0])
    )
    valid = area2 > 2 * min_area * float(area2.mean()) if len(f) else np.zeros(0, bool)
    lo, hi = tri2.min(axis=1), tri2.max(axis=1)
    span = float(np.max(hi - lo)) if len(f) else 0.0
    tri_out = np.zeros(n_j, dtype=np.int64)
    bary_out = np.zeros((n_j, 3))
    inside_out = np.zeros(n_j, dtype=bool)
    belongs_out = np.zeros(n_j, dtype=bool)
    for j in range(n_j):
        q = jt[j, :2]
        own = (dom == j) | ((dom == par[j]) if par[j] >= 0 else False)
        slack = eps * span
        box = valid & np.all(lo <= q + slack, axis=1) & np.all(hi >= q - slack, axis=1)
        cand = np.flatnonzero(box)
        chosen = None
        if len(cand):
            bary, _ = _barycentric(q, tri2[cand])
            ok = np.all(bary >= -eps, axis=1)
            cand, bary = cand[ok], bary[ok]
            if len(cand):
                depth = np.abs(np.einsum("ij,ij->i", bary, tri_z[cand]) - jt[j, 2])
                pool = own[cand] if np.any(own[cand]) else np.ones(len(cand), dtype=bool)
                k = np.flatnonzero(pool)[np.argmin(depth[pool])]
                chosen, inside_out[j] = cand[k], True
        if chosen is None:
            pool = np.flatnonzero(valid & own)
            if not len(pool):
                pool = np.flatnonzero(valid)
            d = _point_triangle_distance(q, tri2[pool])
            chosen = pool[int(np.argmin(d))]
        tri_out[j] = chosen
        bary_out[j] = _barycentric(q, tri2[[chosen]])[0][0]
        belongs_out[j] = bool(own[chosen])
    for arr in (tri_out, bary_out, inside_out, belongs_out):
        arr.setflags(write=False)
    return JointBinding(tri_out, bary_out, inside_out, belongs_out)


def apply_binding(binding: JointBinding, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(J, 2) joint positions in the view plane after the mesh moved to ``points`` (V, 2|3)."""
    f = np.asarray(faces, dtype=np.int64)
    p = np.asarray(points, dtype=np.float64)[:, :2]
    tri = p[f[binding.triangles]]
    return np.einsum("jk,jkd->jd", binding.barycentric, tri)


def obey_joints(
    joints_xy: np.ndarray,
    parents: np.ndarray,
    given: dict[int, np.ndarray],
    *,
    min_length: float = 1e-9,
) -> np.ndarray:
    """(J, 2) joints with the ``given`` ones ``{joint index: (2,) x, y}`` exactly placed.

    The others move by the harmonic interpolation of the given joints' corrections
    over the joint tree (module docstring); joints in a tree with no given joint
    do not move. Units are the caller's (world metres in the fit).
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    xy = np.array(joints_xy, dtype=np.float64)[:, :2]
    par = np.asarray(parents, dtype=np.int64)
    n = len(par)
    if not given:
        return xy
    fixed = np.zeros(n, dtype=bool)
    corr = np.zeros((n, 2))
    for j, t in given.items():
        fixed[int(j)] = True
        corr[int(j)] = np.asarray(t, dtype=np.float64)[:2] - xy[int(j)]
    child = np.flatnonzero(par >= 0)
    size = float(np.ptp(xy, axis=0).max()) or 1.0
    length = np.linalg.norm(xy[child] - xy[par[child]], axis=1)
    w = 1.0 / np.maximum(length, max(min_length, 1e-6 * size))
    lap = sp.coo_matrix(
        (np.r_[w, w, -w, -w], (np.r_[child, par[child], child, par[child]],
                               np.r_[child, par[child], par[child], child])), shape=(n, n)
    ).tocsr()  # fmt: skip
    free = np.flatnonzero(~fixed)
    out = corr.copy()
    if len(free):
        a = lap[free][:, free].tocsc()
        rhs = -(lap[free][:, np.flatnonzero(fixed)] @ corr[fixed])
        # joints of a tree with no given joint: a singular block; a tiny pull to zero
        a = a + sp.identity(len(free), format="csc") * 1e-12 * float(w.max())
        out[free] = np.asarray(spsolve(a, rhs)).reshape(-1, 2)
    return xy + out


def _rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(3, 3) smallest rotation turning direction u to v, as a row-vector matrix
    (``u @ R`` is along v)."""
    a = u / np.linalg.norm(u)
    b = v / np.linalg.norm(v)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        perp /= np.linalg.norm(perp)
        return 2 * np.outer(perp, perp) - np.eye(3)  # half turn about a perpendicular
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    col = np.eye(3) + s * kx + (1 - c) * kx @ kx  # column-vector rotation a -> b
    return col.T


def align_frames(
    bind_world: np.ndarray, before: np.ndarray, after: np.ndarray, parents: np.ndarray
) -> np.ndarray:
    """(J, 3, 3) joint rotations turned so each joint's bones point, in its own frame,
    where they pointed before the fit (row-vector convention).

    ``bind_world`` (J, 4, 4) holds the rotations as posed, ``before``/``after``
    (J, 3) the joint positions before and after steps 5-7. For a joint with one
    child (through nothing: zero-length children are skipped) the smallest
    rotation turning its old bone onto the new; with several, the best rotation
    of the old child offsets onto the new ones (Kabsch, weighted by length); a
    leaf takes its parent's turn. Skinning is unchanged by the choice of joint
    frames (``inverse(bind) @ pose`` per joint), but retargeting reads bones in
    these frames: kept, the fitted character's rest pose (template rest rotations,
    fitted offsets) has bones up to 60 degrees from the template's.
    """
    w = np.asarray(bind_world, dtype=np.float64)
    b = np.asarray(before, dtype=np.float64)
    a = np.asarray(after, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    n = len(par)
    size = float(np.ptp(b, axis=0).max()) or 1.0
    turn = np.tile(np.eye(3), (n, 1, 1))
    done = np.zeros(n, dtype=bool)
    for j in range(n):
        kids = [c for c in np.flatnonzero(par == j)
                if np.linalg.norm(b[c] - b[j]) > 1e-6 * size
                and np.linalg.norm(a[c] - a[j]) > 1e-6 * size]  # fmt: skip
        if len(kids) == 1:
            c = kids[0]
            turn[j] = _rotation_between(b[c] - b[j], a[c] - a[j])
            done[j] = True
        elif len(kids) > 1:
            u = b[kids] - b[j]
            v = a[kids] - a[j]
            wts = np.linalg.norm(u, axis=1)
            h = (u / wts[:, None] * wts[:, None]).T @ (v / np.linalg.norm(v, axis=1)[:, None])
            uu, _, vt = np.linalg.svd(h)
            d = np.sign(np.linalg.det(uu @ vt))
            turn[j] = uu @ np.diag([1.0, 1.0, d]) @ vt  # row vectors: u @ R ~ v
            done[j] = True
    for j in range(n):  # leaves and joints on their children turn with their parent
        if not done[j] and par[j] >= 0:
            turn[j] = turn[par[j]]
    return w[:, :3, :3] @ turn


def _parents_first(parents: np.ndarray) -> list[int]:
    order: list[int] = []
    seen = np.zeros(len(parents), dtype=bool)
    for j in range(len(parents)):
        chain = []
        while j >= 0 and not seen[j]:
            chain.append(j)
            j = int(parents[j])
        for k in reversed(chain):
            seen[k] = True
            order.append(k)
    return order


def settle_free_joints(
    bind_world: np.ndarray,
    before: np.ndarray,
    after: np.ndarray,
    parents: np.ndarray,
    rest_local: np.ndarray,
    given: set[int],
    *,
    collapse: float = 0.25,
) -> tuple[np.ndarray, np.ndarray]:
    """Joints and bind rotations of a fit to given 2D joints, with no pose where none was drawn.

    ``bind_world`` (J, 4, 4) holds the posed template's transforms (step 2),
    ``before``/``after`` (J, 3) the joints before and after steps 5-7,
    ``rest_local`` the template's rest local transforms, ``given`` the indices
    of the given joints. Returns the (J, 3) joints and the (J, 3, 3) bind
    rotations (row-vector convention) replacing :func:`align_frames`'.

    Retargeting aims each fitted bone like the source's and skinning turns a
    joint's vertices by ``inverse(bind) @ pose``, so any turn the fit gives a
    joint in the bind pose is played back, against its neighbours, in every
    frame. For the given joints that turn is the drawing's pose. For the others
    the barycentric transfer (4.3) and the per-bone depth ratios (4.4) made
    turns nobody drew: a clavicle aimed from the base of the neck down to an
    arm drawn half-way down a cone-shaped body (72 degrees), a neck whose drawn
    length is zero pointing along the view axis (84 degrees), a foot turned by
    wherever its toe landed (18 degrees). Here:

    - **No drawn bone, no pose**: a joint whose bones lead to no given joint
      (toes, fingers; the hand, foot and head then have no bone to aim)
      keeps its template rest rotation relative to its parent, and the joints
      below the last given one are carried rigidly by it, their offsets
      scaled by that given joint's bone stretch (clipped to 0.5-2).
    - **Side branches translate**: a joint that is not given and branches
      off its parent's chain (a clavicle off the spine, whose chain goes on
      to the neck) keeps its rest rotation; it moves along its template bone
      direction, through its given child, to the distance its fitted bone
      has along that direction (clipped to 0.25-2 template lengths).
    - **Collapsed chains collapse**: joints between two given joints whose
      drawn distance is under ``collapse`` of the template's (a neckless
      figure's ``Neck1`` between ``Neck`` and ``Head``) sit on the upper given
      joint, the lower takes its depth: zero-length bones, which retargeting
      looks through.
    - **No bone leans out of the picture more than the template's**: a bone's
      depth difference is at most its template slope times its drawn length.

    Zero-length helpers (``LHipJoint`` on ``Hips``) stay on their parents.
    Measured on the evaluation family (tools/eval_fit.py; BENCHMARKS.md).
    """
    par = np.asarray(parents, dtype=np.int64)
    n = len(par)
    pose = np.asarray(bind_world, dtype=np.float64)
    b = np.asarray(before, dtype=np.float64)
    p_out = np.array(after, dtype=np.float64)
    rl = np.asarray(rest_local, dtype=np.float64)
    off = rl[:, 3, :3]
    from usdanim.skeleton import local_to_world

    tpos = local_to_world(rl, par)[:, 3, :3]
    size = float(np.ptp(tpos, axis=0).max()) or 1.0
    tiny = 1e-6 * size
    order = _parents_first(par)
    kids = [[int(c) for c in np.flatnonzero(par == j)] for j in range(n)]
    helper = np.array([par[j] >= 0 and np.linalg.norm(off[j]) <= tiny for j in range(n)])
    below_given = np.zeros(n, dtype=bool)
    for j in reversed(order):
        if par[j] >= 0 and (below_given[j] or j in given):
            below_given[par[j]] = True
    # the child continuing each branching joint's chain (as retargeting picks a bone)
    cont = np.full(n, -1)
    for j in range(n):
        ks = [c for c in kids[j] if np.linalg.norm(off[c]) > tiny]
        if len(ks) >= 2 and par[j] >= 0 and np.linalg.norm(off[j]) > tiny:
            inc = off[j] / np.linalg.norm(off[j])
            cont[j] = max(ks, key=lambda c: float(np.dot(off[c], inc) / np.linalg.norm(off[c])))
    mode = np.zeros(n, dtype=np.int8)  # 0 drawn/determined, 1 free subtree, 2 side branch
    for j in range(n):
        if par[j] < 0 or helper[j] or j in given:
            continue
        if not below_given[j]:
            mode[j] = 1
        elif cont[par[j]] >= 0 and cont[par[j]] != j and len(kids[j]) == 1:
            mode[j] = 2

    for g in sorted(given):  # collapsed chains between two given joints
        chain, a = [], int(par[g])
        while a >= 0 and a not in given and len(kids[a]) == 1 and not helper[a]:
            chain.append(a)
            a = int(par[a])
        if a < 0 or a not in given or not chain:
            continue
        drawn = np.linalg.norm(p_out[g, :2] - p_out[a, :2])
        if drawn < collapse * np.linalg.norm(b[g, :2] - b[a, :2]):
            p_out[chain] = p_out[a]
            p_out[g, 2] = p_out[a, 2]
    for c in order:  # slopes out of the picture plane
        j = int(par[c])
        if j < 0 or mode[c]:
            continue
        t = b[c] - b[j]
        lt = float(np.linalg.norm(t[:2]))
        if lt < max(0.5 * float(np.linalg.norm(t)), tiny):
            continue
        lim = abs(t[2]) / lt * float(np.linalg.norm(p_out[c, :2] - p_out[j, :2]))
        dz = p_out[c, 2] - p_out[j, 2]
        if abs(dz) > lim:
            p_out[c, 2] = p_out[j, 2] + np.sign(dz) * lim

    def stretch(g: int) -> float:
        while par[g] >= 0 and helper[g]:
            g = int(par[g])
        p = int(par[g])
        if p < 0 or np.linalg.norm(off[g]) <= tiny:
            return 1.0
        return float(np.clip(np.linalg.norm(p_out[g] - p_out[p]) / np.linalg.norm(off[g]), 0.5, 2))

    rot = np.tile(np.eye(3), (n, 1, 1))
    scale = np.ones(n)
    for j in order:
        p = int(par[j])
        rest_turn = rl[j, :3, :3] @ rot[p] if p >= 0 else pose[j, :3, :3]
        drawn_kids = [
            c
            for c in kids[j]
            if mode[c] == 0
            and np.linalg.norm(b[c] - b[j]) > tiny
            and np.linalg.norm(p_out[c] - p_out[j]) > tiny
        ]
        if mode[j]:
            rot[j] = rest_turn
        elif len(drawn_kids) == 1:
            c = drawn_kids[0]
            rot[j] = pose[j, :3, :3] @ _rotation_between(b[c] - b[j], p_out[c] - p_out[j])
        elif len(drawn_kids) > 1:
            u, v = b[drawn_kids] - b[j], p_out[drawn_kids] - p_out[j]
            h = u.T @ (v / np.linalg.norm(v, axis=1)[:, None])
            uu, _, vt = np.linalg.svd(h)
            d = np.sign(np.linalg.det(uu @ vt))
            rot[j] = pose[j, :3, :3] @ (uu @ np.diag([1.0, 1.0, d]) @ vt)
        elif p >= 0 and (not kids[j] or any(mode[c] == 1 for c in kids[j])):
            rot[j] = rest_turn  # no drawn bone (a hand, a foot, the head): no pose
        elif p >= 0:  # children on it: turn with the parent, as align_frames does
            rot[j] = pose[j, :3, :3] @ np.linalg.inv(pose[p, :3, :3]) @ rot[p]
        else:
            rot[j] = pose[j, :3, :3]
        for c in kids[j]:
            if mode[c] == 1:
                scale[c] = scale[j] if mode[j] == 1 else stretch(j)
                p_out[c] = p_out[j] + (off[c] @ rot[j]) * scale[c]
            elif mode[c] == 2:
                g = kids[c][0]
                d = off[g] @ (rl[c, :3, :3] @ rot[j])
                length = float(np.linalg.norm(d))
                d = d / length
                along = float(np.clip(np.dot(p_out[g] - p_out[c], d), 0.25 * length, 2 * length))
                p_out[c] = p_out[g] - d * along
    return p_out, rot
