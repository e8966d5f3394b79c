"""2D joints found from the character's shape alone (no learned model).

:func:`shape_joints` takes a cut-out mask (picture pixels, x right, y down,
pixel centres at +0.5) of an upright figure facing the viewer and returns
``{role: (x, y)}`` (the roles of :mod:`usdanim.motion.joint_map`: ``hips``,
``neck.0``, ``head``, ``upper_arm.L`` ...) and a confidence in [0, 1] per
joint. The method is geometric:

1. The mask (largest part, holes filled, smoothed a little) at a working
   size of about :data:`WORK_HEIGHT` pixels; its distance transform D and its
   thinned skeleton (OpenCV's Guo-Hall thinning) as a graph of pixels.
2. A shortest-path tree of the skeleton, pruned: a side branch is kept when
   it reaches further than :data:`PRUNE` times D at its fork (shorter ones
   are bumps of the outline inside the fork's inscribed disc). The leaves
   left are the extremities; the tree is re-rooted at its graph centre.
3. Roles by topology and direction: the feet are the two lowest leaves; the
   head is the leaf most nearly straight above the centre; the deepest
   narrowing of D on the path from it (the neck) splits the head from the
   body, and leaves joining above it (hair, ears) are not limbs. The arms are,
   per side of the spine, of the leaves joining below the neck and reaching at
   least half as far as the farthest, the one joining highest (so not a
   skirt's corner).
4. Joints along each limb's path. Shoulders: where the arm's path enters the
   body's core (the mask opened by a disc of :data:`CORE` times the torso's
   radius), the upper arm's line carried on into the body by at most an arm's
   width; an arm hanging down has its shoulder raised to the top of the torso
   (the first row below the neck more than three necks wide). Hips: a leg's
   radius above the crotch (the outline's highest point between the feet) on
   each leg's line, or, when the body overhangs the legs there (a skirt), where
   the legs' paths meet. Elbows and wrists, knees and ankles by the template's
   bone lengths (:class:`BodyRatios`) along the paths, the skeleton's tips
   extended by D to the outline; ankles the template's ankle height above the
   sole. An arm with no branch of its own (lying along the body) hangs
   straight down the body's side from the top of the torso, with a low
   confidence (0.2).

Left and right follow the joints files (:mod:`usdanim.app.inputs`): the figure faces the
viewer, so its left (``.L``) is on the picture's right.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from usdanim.skeleton import Skeleton
    from usdanim.template.model import Template

__all__ = [
    "WORK_HEIGHT",
    "PRUNE",
    "CORE",
    "NEEDED_ROLES",
    "BodyRatios",
    "ShapeJoints",
    "ratios_from_template",
    "shape_joints",
    "roles_to_names",
]

#: The template roles the joints are placed by (ratios_from_template needs them).
NEEDED_ROLES = ("hips", "neck.0", "head", "upper_arm.L", "forearm.L", "hand.L", "thigh.L",
                "thigh.R", "shin.L", "foot.L")  # fmt: skip
#: The body's core: the mask opened by a disc of CORE x the torso's radius.
CORE = 0.8
#: Working height (pixels) of the figure's bounding box: the mask is scaled to it.
WORK_HEIGHT = 400
#: A side branch shorter than PRUNE x D(fork) is a bump of the outline, not a limb.
PRUNE = 1.5


@dataclass(frozen=True)
class BodyRatios:
    """Bone lengths of the template, metres (defaults: the built-in template).

    ``upper_arm`` shoulder to elbow, ``forearm`` elbow to wrist, ``hand`` wrist
    to finger tip; ``thigh`` hip to knee, ``shin`` knee to ankle, ``ankle``
    ankle above the sole; ``pelvis`` the hips joint above the thighs; ``neck``
    the head joint (chin) above the neck base; ``height`` sole to crown.
    """

    upper_arm: float = 0.28
    forearm: float = 0.25
    hand: float = 0.189
    thigh: float = 0.42
    shin: float = 0.405
    ankle: float = 0.085
    pelvis: float = 0.07
    neck: float = 0.14
    height: float = 1.75


@dataclass(frozen=True)
class ShapeJoints:
    """Joints found from a shape: ``joints`` {role: (x, y) pixels}, ``confidence``
    {role: 0..1}, ``how`` {role: a few words on how it was found}."""

    joints: dict
    confidence: dict
    how: dict


def ratios_from_template(template: Template) -> BodyRatios:
    """The :class:`BodyRatios` of a template (its bind pose; roles by joint_map)."""
    from usdanim.motion.joint_map import joint_roles

    roles = joint_roles(template.skeleton)
    names = list(template.skeleton.names)
    pos = template.joint_positions()
    at = {r: pos[names.index(n)] for n, r in roles.items()}
    pts = np.asarray(template.points)

    def d(a, b):
        return float(np.linalg.norm(at[a][:2] - at[b][:2]))

    height = float(np.ptp(pts[:, 1]))
    hand = 0.1 * height
    if "hand.L" in at:  # the farthest vertex skinned mostly to the hand or below it
        kids = {j for j, r in roles.items() if r.startswith("finger.L") or r == "hand.L"}
        idx = [names.index(k) for k in kids]
        sel = np.isin(np.asarray(template.joint_indices)[:, 0], idx)
        if sel.any():
            hand = float(np.max(np.linalg.norm(pts[sel, :2] - at["hand.L"][:2], axis=1)))
    return BodyRatios(
        upper_arm=d("upper_arm.L", "forearm.L"),
        forearm=d("forearm.L", "hand.L"),
        hand=hand,
        thigh=d("thigh.L", "shin.L"),
        shin=d("shin.L", "foot.L"),
        ankle=float(at["foot.L"][1] - pts[:, 1].min()),
        pelvis=float(at["hips"][1] - 0.5 * (at["thigh.L"][1] + at["thigh.R"][1])),
        neck=float(at["head"][1] - at["neck.0"][1]),
        height=height,
    )


def roles_to_names(joints: dict, skeleton: Skeleton) -> dict:
    """``{role: v}`` -> ``{template joint name: v}`` for the roles the skeleton has."""
    from usdanim.motion.joint_map import joint_roles

    by_role = {role: name for name, role in joint_roles(skeleton).items()}
    return {by_role[r]: v for r, v in joints.items() if r in by_role}


# -- the skeleton graph -------------------------------------------------------------------


def _prepared(mask: np.ndarray):
    """Largest part, holes filled, at the working scale: (mask u8, scale, (x0, y0) offset)."""
    import cv2

    m = (np.asarray(mask) > 0.5).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n < 2:
        raise ValueError("the mask is empty")
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, w, h = (int(v) for v in stats[big, :4])
    m = (labels[y : y + h, x : x + w] == big).astype(np.uint8)
    scale = min(1.0, WORK_HEIGHT / max(h, 1))
    pad = 4
    if scale < 1.0:
        m = cv2.resize(m * 255, (max(1, round(w * scale)), max(1, round(h * scale))),
                       interpolation=cv2.INTER_AREA)  # fmt: skip
        m = (m >= 128).astype(np.uint8)
    m = cv2.copyMakeBorder(m, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros_like(m)
    cv2.drawContours(filled, [max(contours, key=cv2.contourArea)], -1, 1, thickness=-1)
    k = max(1, round(0.006 * filled.shape[0]))
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * k + 1, 2 * k + 1))
    smooth = cv2.morphologyEx(filled, cv2.MORPH_OPEN, disc)
    if smooth.sum() > 0.9 * filled.sum():
        filled = smooth
    return filled, scale, (x - pad / scale, y - pad / scale)


def _graph(skel: np.ndarray):
    """Pixels of a skeleton and their 8-neighbour graph (Euclidean edge weights)."""
    from scipy.sparse import coo_matrix

    ys, xs = np.nonzero(skel)
    index = -np.ones(skel.shape, dtype=np.int64)
    index[ys, xs] = np.arange(len(ys))
    h, w = skel.shape
    rows, cols, wts = [], [], []
    for dy, dx in ((0, 1), (1, -1), (1, 0), (1, 1)):
        ny, nx = ys + dy, xs + dx
        ok = (ny >= 0) & (ny < h) & (nx >= 0) & (nx < w)
        j = np.full(len(ys), -1)
        j[ok] = index[ny[ok], nx[ok]]
        sel = j >= 0
        rows.append(np.arange(len(ys))[sel])
        cols.append(j[sel])
        wts.append(np.full(int(sel.sum()), float(np.hypot(dy, dx))))
    r, c, wv = np.concatenate(rows), np.concatenate(cols), np.concatenate(wts)
    n = len(ys)
    g = coo_matrix((np.r_[wv, wv], (np.r_[r, c], np.r_[c, r])), shape=(n, n)).tocsr()
    return np.c_[xs, ys].astype(np.float64) + 0.5, g


def _tree(g, root: int):
    """Shortest-path tree from ``root``: (distances, parent per node, -1 at the root)."""
    from scipy.sparse.csgraph import dijkstra

    dist, pred = dijkstra(g, indices=root, return_predecessors=True)
    pred = np.where(pred < 0, -1, pred)
    return dist, pred


def _children(parent: np.ndarray, alive: np.ndarray) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in range(len(parent))]
    for j in np.flatnonzero(alive):
        p = parent[j]
        if p >= 0 and alive[p]:
            kids[p].append(int(j))
    return kids


def _prune(dist, parent, radius, alive) -> np.ndarray:
    """Alive nodes after removing side branches shorter than PRUNE x D(fork)."""
    order = np.argsort(-dist)
    reach = np.where(alive, dist, -np.inf)  # farthest distance reached in each subtree
    for j in order:
        p = parent[j]
        if alive[j] and p >= 0:
            reach[p] = max(reach[p], reach[j])
    keep = alive.copy()
    kids = _children(parent, alive)
    for j in np.argsort(dist):  # parents first
        if not keep[j] or len(kids[j]) < 2:
            continue
        best = max(kids[j], key=lambda c: reach[c])
        for c in kids[j]:
            if c != best and reach[c] - dist[j] < PRUNE * radius[j] + 2.0:
                stack = [c]
                while stack:  # drop the whole side branch
                    n = stack.pop()
                    keep[n] = False
                    stack.extend(kids[n])
    return keep


def _path(parent, a: int) -> list[int]:
    out = [a]
    while parent[out[-1]] >= 0:
        out.append(int(parent[out[-1]]))
    return out


def _along(points: np.ndarray, length: float) -> np.ndarray:
    """The point at arc length ``length`` along a polyline (clamped to its ends)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    cum = np.r_[0.0, np.cumsum(seg)]
    if length <= 0 or len(points) < 2:
        return points[0].copy()
    if length >= cum[-1]:
        return points[-1].copy()
    k = int(np.searchsorted(cum, length) - 1)
    t = (length - cum[k]) / max(seg[k], 1e-12)
    return points[k] + t * (points[k + 1] - points[k])


def _arc(points: np.ndarray) -> np.ndarray:
    return np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]


def _extend(limb: np.ndarray, by: float) -> np.ndarray:
    """The end of a polyline pushed on by ``by`` in its last direction."""
    d = limb[-1] - limb[max(0, len(limb) - 6)]
    nd = float(np.linalg.norm(d))
    return limb[-1] + d / nd * by if nd > 0 else limb[-1].copy()


def _run_width(row: np.ndarray, x: float) -> int:
    """Width of the run of set pixels of a mask row through column ``x`` (0 if unset)."""
    c = int(np.clip(x, 0, len(row) - 1))
    if not row[c]:
        return 0
    off = np.flatnonzero(row == 0)
    left = off[off < c]
    right = off[off > c]
    lo = int(left.max()) + 1 if len(left) else 0
    hi = int(right.min()) if len(right) else len(row)
    return hi - lo


def _crotch(m: np.ndarray, foot_a: np.ndarray, foot_b: np.ndarray) -> float:
    """y of the outline's highest point between two feet (the crotch), working pixels."""
    import cv2

    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(contours, key=cv2.contourArea)[:, 0, :].astype(np.float64) + 0.5
    ia = int(np.argmin(np.linalg.norm(c - foot_a, axis=1)))
    ib = int(np.argmin(np.linalg.norm(c - foot_b, axis=1)))
    lo, hi = sorted((ia, ib))
    inner, outer = c[lo : hi + 1], np.vstack([c[hi:], c[: lo + 1]])
    arc = inner if inner[:, 1].min() > outer[:, 1].min() else outer  # not over the head
    return float(arc[:, 1].min())


# -- the joints ---------------------------------------------------------------------------


def shape_joints(mask: np.ndarray, ratios: BodyRatios | None = None) -> ShapeJoints:
    """2D joints of an upright, viewer-facing figure from its mask (module notes).

    Parameters
    ----------
    mask : (H, W)
        The cut-out, bool or a matte in [0, 1] (> 0.5 is the figure).
    ratios
        The template's bone lengths (default: the built-in template's).

    Returns
    -------
    ShapeJoints
        Roles ``hips``, ``neck.0``, ``head`` and per side ``upper_arm``,
        ``forearm``, ``hand``, ``thigh``, ``shin``, ``foot`` in the mask's
        pixels, each with a confidence.

    Raises
    ------
    ValueError
        An empty mask, or a shape with fewer than three extremities (no head
        and two feet to be found).
    """
    import cv2

    r = ratios or BodyRatios()
    m, scale, (ox, oy) = _prepared(mask)
    dt = cv2.distanceTransform(m, cv2.DIST_L2, 5)
    skel = cv2.ximgproc.thinning(m * 255, thinningType=cv2.ximgproc.THINNING_GUOHALL) > 0
    xy, g = _graph(skel)
    if len(xy) < 8:
        raise ValueError("the shape is too small to find joints in")
    rad = dt[(xy[:, 1] - 0.5).astype(int), (xy[:, 0] - 0.5).astype(int)].astype(np.float64)
    from scipy.sparse.csgraph import connected_components

    _, comp = connected_components(g, directed=False)
    first = int(np.argmax(rad))
    alive = comp == comp[first]
    dist, parent = _tree(g, first)
    alive &= np.isfinite(dist)
    alive = _prune(dist, parent, rad, alive)
    # the graph centre of the pruned tree: least farthest distance to a leaf
    kids = _children(parent, alive)
    leaves = [int(j) for j in np.flatnonzero(alive) if not kids[j] and j != first]
    sub = g[alive][:, alive]
    alive_idx = np.flatnonzero(alive)
    pos = {int(j): k for k, j in enumerate(alive_idx)}
    from scipy.sparse.csgraph import dijkstra

    dl = dijkstra(sub, indices=[pos[j] for j in leaves])
    centre = int(alive_idx[int(np.argmin(dl.max(axis=0)))])
    dist, parent = _tree(sub, pos[centre])
    xy, rad = xy[alive_idx], rad[alive_idx]
    centre = pos[centre]
    kids = _children(parent, np.ones(len(xy), bool))
    leaves = [j for j in range(len(xy)) if not kids[j] and j != centre]
    if len(leaves) < 3:
        raise ValueError(f"the shape has {len(leaves)} extremities; a head and two feet are needed")
    height = float(np.ptp(np.flatnonzero(m.any(axis=1))) + 1)
    px_per_m = height / r.height
    conf: dict[str, float] = {}
    how: dict[str, str] = {}
    out: dict[str, np.ndarray] = {}

    # feet: the two lowest leaves; head: the leaf most nearly straight up from the centre
    c_xy = xy[centre]
    feet = sorted(leaves, key=lambda j: -xy[j, 1])[:2]
    rest = [j for j in leaves if j not in feet]
    if not rest:
        raise ValueError("the shape has no extremity above its feet for the head")
    up = [(np.arctan2(abs(xy[j, 0] - c_xy[0]), c_xy[1] - xy[j, 1]), j) for j in rest]
    head_leaf = min(up)[1]
    spine = _path(parent, head_leaf)  # head leaf ... centre
    s_rad = rad[spine]
    # the neck: the deepest narrowing of D between the head's widest point and the body
    left_max = np.maximum.accumulate(s_rad)
    right_max = np.maximum.accumulate(s_rad[::-1])[::-1]
    depth = np.minimum(left_max, right_max) - s_rad
    neck_k = int(np.argmax(depth))
    head_k = int(np.argmax(s_rad[: neck_k + 1]))
    on_spine = {j: k for k, j in enumerate(spine)}
    neck_depth = float(depth[neck_k] / max(s_rad[head_k], 1e-6))
    # the chin: the head's widest point moved towards the neck by its radius
    s_xy = xy[spine]
    arc = _arc(s_xy)
    chin_at = min(arc[head_k] + s_rad[head_k], arc[neck_k])
    out["head"] = _along(s_xy, chin_at)
    conf["head"] = float(np.clip(0.5 + neck_depth, 0.3, 1.0))
    how["head"] = "the head's widest point on the medial axis, less its radius (the chin)"

    def junction(j: int) -> int:
        """Index on the spine where the path from leaf j meets it (len(spine) if never)."""
        for n in _path(parent, j):
            if n in on_spine:
                return on_spine[n]
        return len(spine)

    # arms: per side, of the leaves joining the spine below the neck and reaching at
    # least half as far as the farthest, the one joining highest (skirt corners join lower)
    cands: dict[str, list[tuple[int, int, float]]] = {"L": [], "R": []}
    for j in rest:
        if j == head_leaf:
            continue
        k = junction(j)
        if k <= neck_k:  # hair, ears: joins above the neck
            continue
        at = spine[min(k, len(spine) - 1)]
        side = "L" if xy[j, 0] > xy[at, 0] else "R"
        cands[side].append((j, k, float(dist[j] - dist[at])))
    arms: dict[str, int] = {}
    for side, found in cands.items():
        found = [c for c in found if c[2] > 0.12 * height]
        if found:
            far = max(c[2] for c in found)
            arms[side] = min((c for c in found if c[2] >= 0.5 * far), key=lambda c: c[1])[0]
    # the body's core: the mask opened by a disc of CORE x the torso's radius (limbs fall away)
    torso_r = float(np.max(s_rad[neck_k:])) if neck_k < len(spine) else float(rad.max())
    rho = max(1, int(round(CORE * torso_r)))
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * rho + 1, 2 * rho + 1))
    core = cv2.morphologyEx(m, cv2.MORPH_OPEN, disc) > 0

    def inside_core(p) -> bool:
        x, y = int(p[0]), int(p[1])
        return 0 <= y < core.shape[0] and 0 <= x < core.shape[1] and bool(core[y, x])

    # the top of the torso: the first row below the neck where the figure is more than
    # three necks wide (the shoulders' line)
    neck_xy, neck_w = s_xy[neck_k], 2.0 * float(s_rad[neck_k])
    y_top = float(neck_xy[1])
    for yy in range(int(neck_xy[1]), m.shape[0]):
        if _run_width(m[yy], neck_xy[0]) > 3.0 * neck_w:
            y_top = float(yy)
            break
    shoulders = {}
    for side, j in arms.items():
        path = _path(parent, j)
        pxy = xy[path]
        bk = next((k for k in range(len(path)) if inside_core(pxy[k])), len(path) - 1)
        limb = pxy[: bk + 1][::-1]  # from where the path enters the body, to the tip
        # the shoulder: the upper arm's line (the path just outside the body) carried on
        # into the body until it enters the body's core, at most an arm's width
        arm_r = float(np.median(rad[path][: max(3, bk)]))
        if bk < len(path) - 1 and len(limb) > 3:
            outside = limb[: max(3, len(limb) // 4)][::-1]  # towards the body
            d = outside[-1] - outside[0]
            d = d / max(float(np.linalg.norm(d)), 1e-9)
            start = limb[0]
            steps = np.arange(0.0, 2.0 * arm_r + 1.0, 1.0)
            line = start + steps[:, None] * d
            hit = next((k for k, q in enumerate(line) if inside_core(q)), len(line) - 1)
            limb = np.vstack([line[1 : hit + 1][::-1], limb])
        if limb[0, 1] > y_top + arm_r:  # an arm hanging down: the shoulder at the top
            limb = np.vstack([[limb[0, 0], y_top + arm_r], limb])
        limb = np.vstack([limb, _extend(limb, rad[j])])  # out to the outline
        total = _arc(limb)[-1]
        a, b, c = r.upper_arm, r.forearm, r.hand
        base, elbow = limb[0], _along(limb, total * a / (a + b + c))
        wrist = _along(limb, total * (a + b) / (a + b + c))
        shoulders[side] = base
        out[f"upper_arm.{side}"], out[f"forearm.{side}"], out[f"hand.{side}"] = base, elbow, wrist
        c = 0.9 if bk < len(path) - 1 else 0.5
        conf[f"upper_arm.{side}"], conf[f"forearm.{side}"], conf[f"hand.{side}"] = c, 0.7, 0.85
        how[f"hand.{side}"] = "the arm branch of the medial axis, less the hand's length"
        how[f"forearm.{side}"] = "on the arm's path by the template's bone lengths"
        how[f"upper_arm.{side}"] = "where the arm's path enters the body"

    # legs: the ankle where the leg's path rises the template's ankle height above the
    # sole; the thigh joint a leg's radius above the crotch (the outline's highest point
    # between the feet) on the leg's line, or where the legs' paths meet when the body
    # overhangs the legs there (a skirt); the knee between by the bones' ratio
    fa, fb = feet
    side_of = {fa: "L", fb: "R"} if xy[fa, 0] > xy[fb, 0] else {fa: "R", fb: "L"}
    pa = set(_path(parent, fa))
    meet = next((n for n in _path(parent, fb) if n in pa), centre)
    crotch_y = _crotch(m, xy[fa], xy[fb])
    row = int(np.clip(round(crotch_y - 2), 0, m.shape[0] - 1))
    legs_w = abs(xy[fa, 0] - xy[fb, 0]) + rad[fa] + rad[fb]
    cols = np.flatnonzero(m[row])
    skirt = len(cols) > 0 and (cols.max() - cols.min()) > 1.6 * legs_w
    for j in feet:
        side = side_of[j]
        path = _path(parent, j)
        pxy = xy[path]
        sole = float(pxy[0, 1] + rad[j])
        ankle_y = sole - r.ankle * px_per_m
        ka = next((k for k in range(len(path)) if pxy[k, 1] <= ankle_y), 0)
        leg_r = float(np.median(rad[path][ka : max(ka + 3, len(path) // 2)]))
        hip_y = xy[meet, 1] if skirt else crotch_y - leg_r
        below = crotch_y + leg_r if not skirt else xy[meet, 1] + leg_r
        kb = next((k for k in range(ka, len(path)) if pxy[k, 1] <= below), len(path) - 1)
        leg = pxy[ka : kb + 1]  # ankle ... top of the visible thigh
        top = leg[-1]
        low = _along(leg[::-1], 0.3 * _arc(leg)[-1])
        d = top - low
        hip = top + d * (hip_y - top[1]) / d[1] if abs(d[1]) > 1e-6 else top.copy()
        line = np.vstack([hip, leg[::-1]])
        knee = _along(line, _arc(line)[-1] * r.thigh / (r.thigh + r.shin))
        out[f"thigh.{side}"], out[f"shin.{side}"], out[f"foot.{side}"] = hip, knee, leg[0]
        conf[f"thigh.{side}"] = 0.5 if skirt else 0.75
        conf[f"shin.{side}"], conf[f"foot.{side}"] = 0.7, 0.9
        how[f"foot.{side}"] = "on a lowest extremity's path, the template's ankle height up"
        how[f"shin.{side}"] = "between hip and ankle by the template's bone lengths"
        how[f"thigh.{side}"] = (
            "where the legs' paths meet (a skirt hides the crotch)"
            if skirt
            else "on the leg's line, a leg's radius above the crotch"
        )
    hips = 0.5 * (out["thigh.L"] + out["thigh.R"])
    out["hips"] = hips - np.array([0.0, r.pelvis * px_per_m])
    conf["hips"], how["hips"] = 0.7, "between the thighs, raised by the template's pelvis"

    # the neck base: between the shoulders, else on the spine below the chin
    neck_len = r.neck * px_per_m
    below_chin = _along(s_xy, chin_at + neck_len)
    if len(shoulders) == 2:
        out["neck.0"] = 0.5 * (shoulders["L"] + shoulders["R"])
        conf["neck.0"] = 0.8
        how["neck.0"] = "between the shoulders"
    else:
        out["neck.0"] = below_chin
        conf["neck.0"] = 0.5
        how["neck.0"] = "on the medial axis below the chin by the template's neck"

    # an arm with no branch of its own: hanging down the body's side from the shoulder line
    for side in ("L", "R"):
        if side in arms:
            continue
        y0 = out["neck.0"][1] + 0.02 * height
        row = int(np.clip(round(y0 - 0.5), 0, m.shape[0] - 1))
        cols = np.flatnonzero(m[row])
        sx = 1.0 if side == "L" else -1.0
        edge = (cols.max() + 1.0) if side == "L" else float(cols.min())
        arm_r = 0.035 * height
        top = np.array([edge - sx * arm_r, y0])
        lengths = np.array([r.upper_arm, r.forearm]) * px_per_m
        ys = top[1] + np.r_[0.0, lengths[0], lengths.sum()]
        pts = []
        for yy in ys:
            rr = int(np.clip(round(yy - 0.5), 0, m.shape[0] - 1))
            cc = np.flatnonzero(m[rr])
            e = (cc.max() + 1.0) if side == "L" else float(cc.min())
            pts.append(np.array([e - sx * arm_r, yy]))
        out[f"upper_arm.{side}"], out[f"forearm.{side}"], out[f"hand.{side}"] = pts
        for part in ("upper_arm", "forearm", "hand"):
            conf[f"{part}.{side}"] = 0.2
            how[f"{part}.{side}"] = "no arm branch: hanging along the body's side (a guess)"

    joints = {k: (float(v[0] / scale + ox), float(v[1] / scale + oy)) for k, v in out.items()}
    order = ["head", "neck.0", "hips"] + [
        f"{p}.{s}" for s in "LR" for p in ("upper_arm", "forearm", "hand", "thigh", "shin", "foot")
    ]
    return ShapeJoints(
        joints={k: joints[k] for k in order},
        confidence={k: round(conf[k], 3) for k in order},
        how={k: how[k] for k in order},
    )
