"""Binding a fitted character: which skin weights and blend joints its stage gets.

The paper keeps the template's weights on the fitted mesh. After the fit the
mesh and the joints moved differently (the joints by their barycentric
transfer and the given 2D joints, the mesh by the contour), so a vertex
weighted to the upper arm in the template may now lie beside the forearm,
or on the torso. With ``weights="fitted"`` :func:`fitted_weights` recomputes the
weights on the fitted geometry with bone heat
(:func:`usdanim.template.weights.heat_weights`): each vertex is weighted by
the bones it lies next to *as fitted*. Bone tails (head top, hands, feet
ends) move with their joint: the template's tail offset, turned by the pose
and scaled by the fitted parent bone's length change.

With the template's weights (``weights="template"``, the default) and
:attr:`BindingOptions.output`, the character is bound after the fit with
:func:`output_binding`: the template's bone heat recomputed with its zero-length
helpers' bones owned by the joint they sit on (``Hips``), a lower heat constant and
eight influences (:func:`pelvis_heat`), then smoothed over the fitted mesh with a
coupling that grows as an edge was squeezed (:func:`smooth_on_fitted`), while the pose
step keeps the template's own four (BENCHMARKS.md, "Stretch: skinning and weights
(session 5)" and "Stretch: binding, round 2 (session 5)"). Without it, the template's
weights with the helpers' merged (:func:`merge_helpers`). Then the joints
:attr:`BindingOptions.blend_drivers` (the shoulders, elbows, hips and knees) get blend
joints (:mod:`usdanim.motion.blend`) and their weights are spread over them
(:func:`blend_weights`). :func:`bind` does all of it from arrays; which options a
template gets is chosen by the application (:func:`usdanim.app.binding.binding_options`).

``tools/eval_fit.py`` measures the choices on the evaluation family
(BENCHMARKS.md, "weights" rows).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "WEIGHTS",
    "Binding",
    "BindingOptions",
    "FitBinding",
    "bind",
    "blend_weights",
    "fitted_tails",
    "fitted_weights",
    "helper_owner",
    "merge_helpers",
    "output_binding",
    "pelvis_heat",
    "smooth_on_fitted",
]

#: The ``--weights`` choices of ``usdanim fit``.
WEIGHTS = ("fitted", "template")


@dataclass(frozen=True)
class BindingOptions:
    """How a fitted character is bound (:func:`bind`); the defaults are the measured ones.

    Attributes
    ----------
    weights
        ``"template"`` (the paper: the template's weights, :attr:`output` and the blend
        joints on top) or ``"fitted"`` (bone heat on the fitted mesh and skeleton,
        :func:`fitted_weights`; the other options are unused).
    output
        Bind with :func:`output_binding` (bone heat of the unposed template with
        :attr:`heat`, :attr:`influences`, smoothed by :attr:`smooth`) instead of the
        template's weights with the helpers' merged (:func:`merge_helpers`).
    heat, influences
        Heat constant and influences per vertex of the output binding
        (:func:`pelvis_heat`); the template's own weights (what the pose step skins with)
        use :func:`usdanim.template.weights.heat_weights`' defaults, 4.0 and 4. Chosen
        on the evaluation family (BENCHMARKS.md, "Stretch: skinning and weights (session
        5)"; the heat re-chosen with the smoothing below, "Stretch: binding, round 2
        (session 5)": on 24 family cases, smoothing 0.01, heat 1 / 1.5 / 2 / 3 / 4
        torn-edge means 1.36 / 1.26 / 1.21 / 1.19 / 1.20 % on the 12 hard ones (stick
        figures, coats, wide boxes: a higher heat keeps a stick figure's squeezed chest
        off its arms, a lower one spreads a coat's bends) and 0.55 / 0.54 / 0.55 / - / - %
        on 12 middle ones; medians 0.76 / 0.78 / 0.85 / 0.94 / 0.98 % on the hard ones,
        cases at <= 0.6 % 10 / 11 / 11 / - / - of 24). :attr:`influences` is also the
        most joints per vertex after the blend joints' spreading.
    smooth
        Length of the output binding's smoothing over the fitted mesh
        (:func:`smooth_on_fitted`), as a share of the fitted mesh's height. On 12 hard
        family cases (heat 1): 0 / 0.0025 / 0.005 / 0.0075 / 0.01 / 0.015 give torn-edge
        means 1.56 / 1.37 / 1.32 / 1.33 / 1.36 / 1.45 % and medians 1.03 / 0.89 / 0.79 /
        0.77 / 0.76 / 0.80 % (the stick figures best at 0.005, the coats and boxes at
        0.01-0.015); on 12 middle cases 0 / 0.0075 / 0.01 give 0.66 / 0.55 / 0.55 % (3, 7,
        7 of 12 at <= 0.6 %). On the whole family at heat 1.5, 0.0075 / 0.01 / 0.0125 give
        means 0.793 / 0.800 / 0.824 %, medians 0.52 / 0.51 / 0.49 %, maxima 4.35 / 4.86 /
        5.30 %, 37 / 37 / 39 of 56 at <= 0.6 %. Capping the coupling at 4 or 16 (squeezed
        edges less tied), scaling the length by the distance to the nearest bone, or
        weighing the vertices by area were worse (BENCHMARKS.md).
    blend_drivers, blend_fractions, blend_smooth
        The joints given blend joints (:mod:`usdanim.motion.blend`, :func:`blend_weights`;
        empty: none), the shares of their turn the blend joints take, and the length the
        bend is spread over (share of the mesh height). The defaults are the built-in
        template's shoulders, elbows, hips and knees, chosen on the whole family of 56 and
        reported on the three real pictures (worst frame of the three captures;
        BENCHMARKS.md "Stretch: blend joints (session 6)"): without blend joints 37 of 56
        at <= 0.6 %, median 0.51 %; shoulders and elbows at 1/4, 1/2, 3/4 and length
        0.05 / 0.07: 50 / 51 of 56, medians 0.26 / 0.25 %, 90th percentiles 0.58 / 0.55 %,
        real pictures at most 0.59 / 0.57 %. Length 0.03 was worse everywhere, 0.10 tore
        the real pictures more (up to 0.77 %); one, two or three fractions changed no
        count; the clavicles too: 50 of 56 (the kicks' walk worse). The hips and knees
        too, at 1/3 and 2/3 (the defaults): 51 of 56 again, median 0.22 %, real pictures
        at most 0.58 %, and on the two captures not used to choose (a dance, a mocap bank)
        the family's median 0.60 / 0.59 % against 0.68 / 0.93 % with the arms' only; a
        length scaled by each limb's radius: 51 of 56, sensitive on ad_char1 (0.46-0.81 %
        for 1.25-2 radii).
    """

    weights: str = "template"
    output: bool = True
    heat: float = 1.5
    influences: int = 8
    smooth: float = 0.01
    blend_drivers: tuple[str, ...] = (
        "LeftArm",
        "RightArm",
        "LeftForeArm",
        "RightForeArm",
        "LeftUpLeg",
        "RightUpLeg",
        "LeftLeg",
        "RightLeg",
    )
    blend_fractions: tuple[float, ...] = (1 / 3, 2 / 3)
    blend_smooth: float = 0.07

    def __post_init__(self) -> None:
        if self.weights not in WEIGHTS:
            raise ValueError(f"weights must be one of {WEIGHTS}, got {self.weights!r}")
        object.__setattr__(self, "blend_drivers", tuple(str(d) for d in self.blend_drivers))
        object.__setattr__(self, "blend_fractions", tuple(float(f) for f in self.blend_fractions))
        if not (self.heat > 0 and self.influences >= 1 and self.smooth >= 0):
            raise ValueError("heat must be > 0, influences >= 1 and smooth >= 0")
        if self.blend_smooth < 0:
            raise ValueError("blend_smooth must be >= 0")
        f = self.blend_fractions
        if any(not 0 < x < 1 for x in f) or any(b <= a for a, b in zip(f, f[1:], strict=False)):
            raise ValueError(f"blend_fractions must increase strictly within (0, 1), got {f}")
        if len(set(self.blend_drivers)) != len(self.blend_drivers):
            raise ValueError(f"blend_drivers name a joint twice: {self.blend_drivers}")


@dataclass(frozen=True)
class FitBinding:
    """What a fitted stage records of its character's binding (``usdanim:fit:binding:*``):
    the ``options`` it was bound with and whether the unposed template it was bound
    against is the built-in one (else the file the record names, else the record's own)."""

    options: BindingOptions
    builtin_template: bool = False


@dataclass(frozen=True, eq=False)
class Binding:
    """What a fitted mesh is bound with (:func:`bind`).

    Attributes
    ----------
    joint_indices, joint_weights : (V, K) or None
        Over the fitted skeleton's joints followed by the blend joints (appended in
        :attr:`blend_drivers` order, :func:`usdanim.motion.blend.add_blend_joints`);
        None for the posed template's own weights, unchanged.
    blend_drivers, blend_fractions
        The joints given blend joints and the shares of their turn (empty: none).
    options
        The options it was bound with.
    """

    joint_indices: np.ndarray | None
    joint_weights: np.ndarray | None
    blend_drivers: tuple[str, ...]
    blend_fractions: tuple[float, ...]
    options: BindingOptions


def fitted_tails(template, posed_world: np.ndarray, fitted_world: np.ndarray) -> np.ndarray | None:
    """(J, 3) bone tails of the fitted skeleton, or None when the template has none.

    ``template`` is the *unposed* template (its ``bone_tails`` are bind-pose world
    points); ``posed_world`` the posed bind transforms, ``fitted_world`` the fitted.
    """
    tails = template.bone_tails
    if tails is None:
        return None
    bind = np.asarray(template.bind_world, dtype=np.float64)
    posed = np.asarray(posed_world, dtype=np.float64)
    fit = np.asarray(fitted_world, dtype=np.float64)
    par = template.skeleton.parents
    out = np.full((len(par), 3), np.nan)
    for j, tail in enumerate(np.asarray(tails, dtype=np.float64)):
        if not np.all(np.isfinite(tail)):
            continue
        local = np.r_[tail, 1.0] @ np.linalg.inv(bind[j])
        offset = (local @ posed[j])[:3] - posed[j, 3, :3]
        s = 1.0
        p = par[j]
        if p >= 0:
            before = np.linalg.norm(posed[j, 3, :3] - posed[p, 3, :3])
            after = np.linalg.norm(fit[j, 3, :3] - fit[p, 3, :3])
            if before > 1e-9:
                s = float(np.clip(after / before, 0.5, 2.0))
        out[j] = fit[j, 3, :3] + s * offset
    return out


def fitted_weights(template, posed, points: np.ndarray, bind_world: np.ndarray,
                   joints: np.ndarray, *,
                   pelvis_to_root: bool = True) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Bone-heat ``(joint_indices, joint_weights)`` (V, max(4, K)) on the fitted mesh and
    skeleton.

    ``template`` is the *unposed* template the fit started from (for the bone tails;
    None: no tails, the leaves continue their parent bone), ``posed`` the template as
    the fit posed it (faces, skeleton, (V, K) weights, posed bind transforms),
    ``points`` (V, 3) the fitted mesh, ``bind_world`` (J, 4, 4) and ``joints`` (J, 3)
    the fitted skeleton (metres). With ``pelvis_to_root`` the bones of zero-length
    helpers belong to the joint they sit on (:func:`helper_owner`).
    """
    from dataclasses import replace

    from usdanim.template.model import bones
    from usdanim.template.weights import heat_weights

    tails = None
    if template is not None:
        tails = fitted_tails(template, posed.bind_world, bind_world)
    bare = replace(posed, points=points, bind_world=bind_world, bone_tails=tails)
    segs = bones(bare)
    if pelvis_to_root:
        segs = replace(segs, joint=helper_owner(joints, posed.skeleton.parents)[segs.joint])
    k = max(4, int(np.asarray(posed.joint_indices).shape[1]))
    return heat_weights(points, posed.faces, segs, n_joints=posed.skeleton.n_joints,
                        max_influences=k)  # fmt: skip


def helper_owner(joints: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(J,) int64: each joint, or for a zero-length helper (a joint on its parent, like
    CMU's ``LHipJoint``/``LowerBack`` at the hips) the first ancestor it does not sit on.

    A helper's bone (hips -> thigh top) is part of its parent's rigid block (the
    pelvis); retargeting turns helpers to aim their bones like the source's, tens
    of degrees from the parent, and vertices blending the two tear.
    """
    j3 = np.asarray(joints, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    size = float(np.ptp(j3, axis=0).max()) or 1.0
    out = np.arange(len(par))
    for j, p in enumerate(par):
        if p >= 0 and np.linalg.norm(j3[j] - j3[p]) <= 1e-6 * size:
            out[j] = out[p]
    return out


def merge_helpers(posed, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The weights of ``posed`` (the template as the fit posed it) with each zero-length
    helper's weight moved to the joint it sits on (:func:`helper_owner` of the fitted
    ``joints``, (J, 3)), or None when the template has no weighted helper.

    The built-in template's ``Hips`` has no bone of its own (``LHipJoint``,
    ``RHipJoint`` and ``LowerBack`` sit on it), so bone heat gave the pelvis to
    the helpers, which retargeting turns apart (21 degrees each way under
    the CMU walk): the pelvis tore. Merged after the fit (so the pose step, which
    turns the helpers to the drawn thigh tops, still carries the pelvis with
    them), the pelvis is rigid with ``Hips``. Measured on the family with
    tools/eval_fit.py (BENCHMARKS.md).
    """
    from usdanim.template.weights import limit_influences

    idx = np.asarray(posed.joint_indices, dtype=np.int64)
    w = np.asarray(posed.joint_weights, dtype=np.float64)
    owner = helper_owner(joints, posed.skeleton.parents)
    moved = owner[idx] != idx
    if not np.any(moved & (w > 0)):
        return None
    dense = np.zeros((len(idx), posed.skeleton.n_joints))
    np.add.at(dense, (np.repeat(np.arange(len(idx)), idx.shape[1]), owner[idx].ravel()), w.ravel())
    return limit_influences(dense, idx.shape[1])


def pelvis_heat(template, heat: float, influences: int) -> tuple[np.ndarray, np.ndarray]:
    """Bone-heat ``(joint_indices, joint_weights)`` (V, ``influences``) of the *unposed*
    ``template`` with each zero-length helper's bones owned by the joint it sits on
    (:func:`helper_owner`), heat constant ``heat`` (:func:`~usdanim.template.weights.heat_weights`).

    Heat is linear in the bones' owners, so before truncation this is :func:`merge_helpers`
    of the template's own heat; truncated after the merge, the pelvis no longer spends up
    to three of its slots on ``Hips``' helpers. A lower ``heat`` spreads each joint's
    weight over a wider band (a bend is shared by more edges), which pays only with more
    influences kept (BENCHMARKS.md). It depends on the template alone (1-3 s at 10k
    vertices): a caller fitting many pictures computes it once and passes it to
    :func:`bind`.
    """
    from dataclasses import replace

    from usdanim.template.model import bones
    from usdanim.template.weights import heat_weights

    segs = bones(template)
    owner = helper_owner(template.joint_positions(), template.skeleton.parents)
    segs = replace(segs, joint=owner[segs.joint])
    return heat_weights(template.points, template.faces, segs,
                        n_joints=template.skeleton.n_joints, max_influences=int(influences),
                        heat=float(heat))  # fmt: skip


def bind(template, posed, points: np.ndarray, bind_world: np.ndarray, joints: np.ndarray,
         options: BindingOptions, *,
         heat: tuple[np.ndarray, np.ndarray] | None = None) -> Binding:  # fmt: skip
    """Bind a fitted mesh as ``options`` say.

    ``template`` is the *unposed* template the fit started from, ``posed`` the template
    as the fit posed it (same topology and joints), ``points`` (V, 3) the fitted mesh,
    ``bind_world`` (J, 4, 4) its fitted bind transforms (world) and ``joints`` (J, 3)
    its fitted joints (metres, y up). ``heat``: :func:`pelvis_heat` of ``template`` with
    ``options.heat`` and ``options.influences``, when the caller has it (else computed).

    ``weights="fitted"``: :func:`fitted_weights`, no blend joints. ``"template"``: with
    ``options.output`` :func:`output_binding`, else :func:`merge_helpers` (None: the
    template's own); then blend joints for ``options.blend_drivers`` (all must be
    non-root joints of the skeleton) spread by :func:`blend_weights`.
    """
    from usdanim.fit.rig import bind_local
    from usdanim.motion.blend import add_blend_joints
    from usdanim.skeleton import Skeleton

    p = np.asarray(points, dtype=np.float64)
    if options.weights == "fitted":
        idx, w = fitted_weights(template, posed, p, bind_world, joints)
        return Binding(idx, w, (), (), options)
    weights: tuple[np.ndarray, np.ndarray] | None
    if options.output:
        if len(np.asarray(template.points)) != len(p):
            raise ValueError(
                f"the output binding needs the unposed template's points: it has "
                f"{len(np.asarray(template.points))}, the fitted mesh {len(p)}"
            )
        if heat is None:
            heat = pelvis_heat(template, options.heat, options.influences)
        weights = output_binding(template.faces, p, heat, template.skeleton.n_joints,
                                 options.smooth)  # fmt: skip
    else:
        weights = merge_helpers(posed, joints)
    drivers, fractions = options.blend_drivers, options.blend_fractions
    if not drivers or not fractions:
        if weights is None:
            return Binding(None, None, (), (), options)
        return Binding(weights[0], weights[1], (), (), options)
    sk = posed.skeleton
    missing = [d for d in drivers if d not in sk.names]
    if missing:
        raise ValueError(f"blend drivers not in the skeleton: {', '.join(missing)}")
    if weights is None:  # the template's own, spread over the blend joints
        weights = (np.asarray(posed.joint_indices), np.asarray(posed.joint_weights))
    core = Skeleton(sk.names, sk.parents, bind_local(bind_world, sk.parents))
    skeleton = add_blend_joints(core, bind_world, drivers, fractions)[0]
    height = float(np.ptp(p[:, 1])) if len(p) else 0.0
    spread = blend_weights(p, posed.faces, weights, skeleton, options.blend_smooth * height,
                           options.influences)  # fmt: skip
    return Binding(spread[0], spread[1], drivers, fractions, options)


def smooth_on_fitted(points: np.ndarray, faces: np.ndarray, weights: tuple[np.ndarray, np.ndarray],
                     n_joints: int, length: float,
                     influences: int | None = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """``weights`` smoothed over the mesh as it lies in ``points``: ``W`` solves
    ``(I + L) W = H``, ``H`` the dense (V, ``n_joints``) ``weights``, ``L`` the graph
    Laplacian of ``faces`` with edge coupling ``(length / l_e)**2``, ``l_e`` the edge's
    length in ``points`` (the same unit as ``length``), then cut to the strongest
    ``influences`` (None: as many as ``weights`` has).

    This is the discrete ``min  sum_e length^2 (dW_e / l_e)^2 + sum_v |W_v - H_v|^2``: the
    first term is the strain a bend puts on an edge whose two ends carry weights ``dW``
    apart (the torn-edge measure is relative to the edge's bind length), so an edge the
    fit squeezed (a stick figure's limb drawn a tenth of the template's width across)
    gets its two ends' weights nearly equal, and on an unsqueezed mesh a weight transition
    is spread over about ``length``. ``L`` annihilates constants and ``I + L`` is an
    M-matrix, so before the cut every vertex's weights are non-negative and sum to 1.
    One sparse LU (scipy ``splu``) for all joints: 0.1-0.5 s at 10k vertices.
    """
    from scipy.sparse.linalg import splu

    from usdanim.template.weights import limit_influences

    p = np.asarray(points, dtype=np.float64)
    idx = np.asarray(weights[0], dtype=np.int64)
    w = np.asarray(weights[1], dtype=np.float64)
    k = idx.shape[1] if influences is None else int(influences)
    n = len(p)
    dense = np.zeros((n, n_joints))
    np.add.at(dense, (np.repeat(np.arange(n), idx.shape[1]), idx.ravel()), w.ravel())
    if length <= 0:
        return limit_influences(dense, k)
    used = np.flatnonzero(dense.any(axis=0))
    lu = splu((_identity(n) + _laplacian(p, faces, length)).tocsc())
    out = np.zeros_like(dense)
    out[:, used] = lu.solve(np.asfortranarray(dense[:, used]))
    return limit_influences(out, k)


def _laplacian(points: np.ndarray, faces: np.ndarray, length: float):
    """(V, V) sparse graph Laplacian of ``faces`` with edge coupling ``(length / l_e)**2``."""
    import scipy.sparse as sp

    from usdanim.fit.quality import mesh_edges

    n = len(points)
    e = mesh_edges(faces)
    le = np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)
    floor = 1e-6 * float(length)  # a collapsed edge: its ends tied, not an infinite coupling
    c = (float(length) / np.maximum(le, floor)) ** 2
    rows, cols = np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]]
    lap = sp.coo_matrix((-np.r_[c, c], (rows, cols)), shape=(n, n)).tocsr()
    return lap - sp.diags(np.asarray(lap.sum(axis=1)).ravel())


def blend_weights(
    points: np.ndarray,
    faces: np.ndarray,
    weights: tuple[np.ndarray, np.ndarray],
    skeleton,
    length: float,
    influences: int = BindingOptions.influences,
) -> tuple[np.ndarray, np.ndarray]:
    """``weights`` (V, K) over ``skeleton``'s joints spread over its blend joints
    (:mod:`usdanim.motion.blend`), for a mesh lying in ``points`` (V, 3, metres).

    For each driver ``c`` (parent ``p``) with blend joints at fractions ``f_1 < .. < f_n``:
    of a vertex's weight on ``p`` and on ``c``'s subtree, the subtree's share ``s`` is
    smoothed over the mesh (``(I + L) s' = s``, :func:`smooth_on_fitted`'s Laplacian,
    ``length`` in metres) so the bend is spread over about ``length`` on either side of the
    joint, then ``s'`` is placed on the chain ``p, h_1 .. h_n, c`` by linear interpolation
    between the knots ``0, f_1 .. f_n, 1`` (the subtree keeps its joints' proportions), so
    a vertex is weighted to two neighbours whose turns differ by a share of the driver's.
    Weight on other joints (the spine beside a shoulder, the head above it) stays: the
    chain turns between ``p`` and ``c`` only, and pulling the chest or a big head along
    with the arm tore them (a skier's chest, family013's head: BENCHMARKS.md).
    Returns the strongest ``influences`` per vertex (normalised).
    """
    from scipy.sparse.linalg import splu

    from usdanim.skeleton import descends
    from usdanim.template.weights import limit_influences

    p = np.asarray(points, dtype=np.float64)
    idx = np.asarray(weights[0], dtype=np.int64)
    w = np.asarray(weights[1], dtype=np.float64)
    n, n_j = len(p), skeleton.n_joints
    dense = np.zeros((n, n_j))
    np.add.at(dense, (np.repeat(np.arange(n), idx.shape[1]), idx.ravel()), w.ravel())
    groups: dict[int, list] = {}
    for b in skeleton.blends:
        groups.setdefault(b.driver, []).append(b)
    lu = splu((_identity(n) + _laplacian(p, faces, length)).tocsc()) if length > 0 else None
    parents = skeleton.parents
    eps = 1e-9
    for c, members in groups.items():
        members = sorted(members, key=lambda b: b.fraction)
        sub = np.array([j == c or descends(parents, j, c) for j in range(n_j)])
        w_sub = dense[:, sub].sum(axis=1)
        w_up = dense[:, parents[c]]
        total = w_sub + w_up
        share = np.divide(w_sub, total, out=np.zeros(n), where=total > eps)
        if lu is not None:
            share = np.clip(lu.solve(share), 0.0, 1.0)
        knots = np.array([0.0] + [b.fraction for b in members] + [1.0])
        k = np.clip(np.searchsorted(knots, share, side="right") - 1, 0, len(knots) - 2)
        t = (share - knots[k]) / (knots[k + 1] - knots[k])
        coef = np.zeros((n, len(knots)))
        coef[np.arange(n), k] = 1.0 - t
        coef[np.arange(n), k + 1] += t
        # the subtree keeps its joints' proportions (all on c where it had no weight)
        down = coef[:, -1] * total
        keep = w_sub > eps
        dense[:, sub] *= np.divide(down, w_sub, out=np.zeros(n), where=keep)[:, None]
        dense[~keep, c] += down[~keep]
        dense[:, parents[c]] = coef[:, 0] * total
        for m, b in enumerate(members):
            dense[:, b.joint] = coef[:, m + 1] * total
    return limit_influences(dense, influences)


def _identity(n: int):
    import scipy.sparse as sp

    return sp.identity(n, format="csc")


def output_binding(faces: np.ndarray, points: np.ndarray, heat: tuple[np.ndarray, np.ndarray],
                   n_joints: int, smooth: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The output binding of a mesh lying in ``points`` (V, 3, metres, Y up; the fitted
    mesh) with ``faces``: ``heat`` (:func:`pelvis_heat` of the unposed template) smoothed
    over ``points`` (:func:`smooth_on_fitted`) with length ``smooth`` times the mesh's
    height (its Y extent)."""
    p = np.asarray(points, dtype=np.float64)
    height = float(np.ptp(p[:, 1])) if len(p) else 0.0
    return smooth_on_fitted(p, faces, heat, n_joints, smooth * height)
