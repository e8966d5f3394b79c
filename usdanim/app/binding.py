"""Which binding a template's fitted character gets, from the template's own content.

:func:`binding_options` chooses the :class:`~usdanim.fit.bind.BindingOptions` of a fit
(the stage records them, and ``usdanim fit --from`` re-binds with the record's): the
same rules for the built-in template, a file written from it and any imported one.
"""

from __future__ import annotations

import numpy as np

from usdanim.fit.bind import BindingOptions
from usdanim.template.model import Template

__all__ = ["binding_options", "blend_drivers", "heat_applies"]

#: The roles given blend joints, in the order their drivers are listed.
BLEND_ROLES = tuple(
    f"{part}.{side}" for part in ("upper_arm", "forearm", "thigh", "shin") for side in "LR"
)


def binding_options(template: Template, weights: str = "template") -> BindingOptions:
    """The binding options for a character fitted from the *unposed* ``template``.

    The output binding (:attr:`~usdanim.fit.bind.BindingOptions.output`) where bone heat
    applies to its mesh (:func:`heat_applies`), blend joints for its shoulders, elbows,
    hips and knees whatever they are named (:func:`blend_drivers`), the measured constants
    otherwise (:class:`~usdanim.fit.bind.BindingOptions`' defaults).
    """
    return BindingOptions(
        weights=weights, output=heat_applies(template), blend_drivers=blend_drivers(template)
    )


def blend_drivers(template: Template) -> tuple[str, ...]:
    """The joints whose role (:func:`usdanim.motion.joint_map.joint_roles`) is upper arm,
    forearm, thigh or shin, left then right, that have a child joint and a parent: the
    bends a limb's skin folds at (:mod:`usdanim.motion.blend`). The built-in template's
    are ``LeftArm``, ``RightArm``, ``LeftForeArm`` .. ``RightLeg``."""
    from usdanim.motion.blend import core_skeleton
    from usdanim.motion.joint_map import joint_roles

    sk = core_skeleton(template.skeleton)
    by_role = {role: name for name, role in joint_roles(sk).items()}
    out = []
    for role in BLEND_ROLES:
        name = by_role.get(role)
        if name is None:
            continue
        j = sk.index(name)
        if sk.parents[j] >= 0 and len(sk.children(j)):
            out.append(name)
    return tuple(out)


def heat_applies(template: Template) -> bool:
    """Whether bone heat (:func:`usdanim.fit.bind.pelvis_heat`, then the smoothing of
    :func:`usdanim.fit.bind.smooth_on_fitted`) can weigh ``template``'s mesh: it is one
    connected surface (every vertex on a triangle, joined by edges) with no two vertices
    at one place, and its skeleton has bones.

    Both solves couple vertices only along the mesh's edges, so pieces that touch without
    sharing vertices (a UV seam's split vertices, a robot's rigid parts) are weighed
    apart and open where they meet. Measured on the shared templates (max L1 gap between
    the weights of two vertices at one place): RiggedFigure (55 pieces, 240 split
    vertex pairs) 0 with its own weights, 1.65 with bone heat, 1.68 smoothed;
    RobotExpressive (1988 pieces, 5392 pairs; rigid parts) 2 either way. The built-in
    template and MakeHuman's hm08 base mesh are one closed surface without split
    vertices (no gap) and are weighed by heat in 0.2-0.3 s; fitted to samples/picture.png,
    MakeHuman's torn edges under the test walk (``FitQuality.stretch``) are 0.010 % bound
    so with its blend joints, 0.20 % with its artist's weights merged and the same blend
    joints, 0.27 % with neither.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from usdanim.template.model import bones

    p = np.asarray(template.points, dtype=np.float64)
    f = np.asarray(template.faces, dtype=np.int64)
    n = len(p)
    if not n or not len(f) or len(np.unique(f)) != n or not len(bones(template)):
        return False
    size = float(np.ptp(p, axis=0).max()) or 1.0
    if len(np.unique(np.round(p / (1e-6 * size)), axis=0)) != n:
        return False
    edges = coo_matrix((np.ones(f.size), (f.ravel(), np.roll(f, 1, axis=1).ravel())), (n, n))
    return connected_components(edges, directed=False)[0] == 1
