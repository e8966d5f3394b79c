"""Skin weights that follow the fitted shape: bone heat on the fitted mesh and skeleton.

The paper keeps the template's weights on the fitted mesh. After the fit the
mesh and the joints moved differently (the joints by their barycentric
transfer and the given 2D joints, the mesh by the contour), so a vertex
weighted to the upper arm in the template may now lie beside the forearm,
or on the torso. :func:`fitted_weights` recomputes the weights on the fitted
geometry with the same bone heat the built-in template uses
(:func:`usdanim.template.weights.heat_weights`): each vertex is weighted by
the bones it lies next to *as fitted*. Bone tails (head top, hands, feet
ends) move with their joint: the template's tail offset, turned by the pose
and scaled by the fitted parent bone's length change.

``tools/eval_fit.py`` measures both choices on the evaluation family
(BENCHMARKS.md, "weights" rows).

With the template's weights (the default), the built-in template's character is
bound after the fit with :func:`binding_weights`: the template's bone heat
recomputed with ``Hips`` owning its helpers' bones, a lower heat constant and
eight influences (:data:`BINDING_HEAT`, :data:`BINDING_INFLUENCES`), while the
pose step keeps the template's own four (BENCHMARKS.md, "Stretch: skinning and
weights (session 5)").
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "WEIGHTS",
    "BINDING_HEAT",
    "BINDING_INFLUENCES",
    "binding_weights",
    "fitted_tails",
    "fitted_weights",
    "helper_owner",
    "merge_helpers",
    "pelvis_heat",
]

#: The ``--weights`` choices of ``usdanim fit``.
WEIGHTS = ("fitted", "template")
#: Heat constant and influences per vertex of the built-in template's output binding
#: (:func:`pelvis_heat`); the template's own weights (what the pose step skins with) use
#: :func:`usdanim.template.weights.heat_weights`' defaults, 4.0 and 4. Chosen on the
#: evaluation family (BENCHMARKS.md, "Stretch: skinning and weights (session 5)").
BINDING_HEAT = 1.0
BINDING_INFLUENCES = 8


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


def fitted_weights(character, template=None, *,
                   pelvis_to_root: bool = True) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Bone-heat ``(joint_indices, joint_weights)`` (V, 4) on the fitted mesh and skeleton.

    ``character`` is a :class:`~usdanim.fit.character.FittedCharacter`; ``template`` the
    unposed template it was fitted from (for the bone tails; None: no tails, the
    leaves continue their parent bone). With ``pelvis_to_root`` the bones of
    zero-length helpers belong to the joint they sit on (:func:`helper_owner`).
    """
    from dataclasses import replace

    from usdanim.template.model import bones
    from usdanim.template.weights import heat_weights

    r = character.result
    t = character.template
    tails = None
    if template is not None:
        tails = fitted_tails(template, t.bind_world, r.bind_world)
    bare = replace(t, points=r.points, bind_world=r.bind_world, bone_tails=tails)
    segs = bones(bare)
    if pelvis_to_root:
        segs = replace(segs, joint=helper_owner(r.joints, t.skeleton.parents)[segs.joint])
    k = max(4, int(np.asarray(t.joint_indices).shape[1]))
    return heat_weights(r.points, t.faces, segs, n_joints=t.skeleton.n_joints,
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


def merge_helpers(character) -> tuple[np.ndarray, np.ndarray] | None:
    """The template's weights with each zero-length helper's weight moved to the joint it
    sits on (:func:`helper_owner`), or None when the template has no weighted helper.

    The built-in template's ``Hips`` has no bone of its own (``LHipJoint``,
    ``RHipJoint`` and ``LowerBack`` sit on it), so bone heat gave the pelvis to
    the helpers, which retargeting turns apart (21 degrees each way under
    the CMU walk): the pelvis tore. Merged after the fit (so the pose step, which
    turns the helpers to the drawn thigh tops, still carries the pelvis with
    them), the pelvis is rigid with ``Hips``. Measured on the family with
    tools/eval_fit.py (BENCHMARKS.md).
    """
    from usdanim.template.weights import limit_influences

    r = character.result
    t = character.template
    idx = np.asarray(t.joint_indices, dtype=np.int64)
    w = np.asarray(t.joint_weights, dtype=np.float64)
    owner = helper_owner(r.joints, t.skeleton.parents)
    moved = owner[idx] != idx
    if not np.any(moved & (w > 0)):
        return None
    dense = np.zeros((len(idx), t.skeleton.n_joints))
    np.add.at(dense, (np.repeat(np.arange(len(idx)), idx.shape[1]), owner[idx].ravel()), w.ravel())
    return limit_influences(dense, idx.shape[1])


#: id(template) -> (template, (heat, influences), weights), for the last template only
_PELVIS_HEAT: dict[int, tuple] = {}


def pelvis_heat(template, *, heat: float | None = None,
                influences: int | None = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Bone-heat ``(joint_indices, joint_weights)`` (V, ``influences``) of the *unposed*
    ``template`` with each zero-length helper's bones owned by the joint it sits on
    (:func:`helper_owner`), heat constant ``heat`` (:func:`~usdanim.template.weights.heat_weights`;
    None: :data:`BINDING_HEAT` and :data:`BINDING_INFLUENCES` as they are at the call,
    which ``tools/eval_fit.py --binding`` sets).

    Heat is linear in the bones' owners, so before truncation this is :func:`merge_helpers`
    of the template's own heat; truncated after the merge, the pelvis no longer spends up
    to three of its slots on ``Hips``' helpers. A lower ``heat`` spreads each joint's
    weight over a wider band (a bend is shared by more edges), which pays only with more
    influences kept (BENCHMARKS.md). Computed once per template (1-3 s at 10k vertices).
    """
    heat = BINDING_HEAT if heat is None else float(heat)
    influences = BINDING_INFLUENCES if influences is None else int(influences)
    key = id(template)
    hit = _PELVIS_HEAT.get(key)
    if hit is not None and hit[0] is template and hit[1] == (heat, influences):
        return hit[2]
    from dataclasses import replace

    from usdanim.template.model import bones
    from usdanim.template.weights import heat_weights

    segs = bones(template)
    owner = helper_owner(template.joint_positions(), template.skeleton.parents)
    segs = replace(segs, joint=owner[segs.joint])
    n_joints = template.skeleton.n_joints
    out = heat_weights(template.points, template.faces, segs, n_joints=n_joints,
                       max_influences=influences, heat=heat)  # fmt: skip
    _PELVIS_HEAT.clear()
    _PELVIS_HEAT[key] = (template, (heat, influences), out)
    return out


def binding_weights(character, template) -> tuple[np.ndarray, np.ndarray] | None:
    """The weights a character fitted with the template's weights is bound with, or None
    for the posed template's own.

    ``template`` is the unposed template the fit started from. For the built-in template
    (bone heat, ``template.source == "builtin"``): :func:`pelvis_heat`, the heat with
    the helpers' bones given to ``Hips``. The pose step keeps the template's own weights
    (the helpers turn the pelvis to the drawn thigh tops; weighing them for ``Hips``
    there moved the fitted hips and cost family037/047 their IoU), so only the output
    binding changes. Any other template (its weights may be an artist's): the template's
    weights with the helpers merged (:func:`merge_helpers`). Measured on the family with
    ``tools/eval_fit.py`` (BENCHMARKS.md, "Stretch: skinning and weights").
    """
    n = len(np.asarray(character.template.points))
    if getattr(template, "source", None) == "builtin" and len(np.asarray(template.points)) == n:
        return pelvis_heat(template)
    return merge_helpers(character)
