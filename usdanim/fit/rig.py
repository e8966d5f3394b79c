"""The rig both shapes share: the skinned character a fitted stage's SkelRoot holds.

A :class:`CharacterRig` is what every client plays: the mesh in its bind pose (the
picture pose), the skeleton (rest = bind = the picture pose, blend joints appended
after the template's joints), the skin weights, the material, and the transforms
motions are retargeted from. The inflated body (:mod:`usdanim.fit.body`) and the
flat shape make one each; their fit records are their own. Transforms are
(J, 4, 4) row-major (``p' = p @ M``), metres, y up.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from usdanim.motion.blend import add_blend_joints, driver_rows, with_blend_rows
from usdanim.skeleton import Skeleton
from usdanim.template.model import Material, Template

__all__ = ["CharacterRig", "make_rig", "bind_local", "fitted_rest_transforms"]


@dataclass(frozen=True, eq=False)
class CharacterRig:
    """A skinned character in its bind pose.

    Attributes
    ----------
    points : (V, 3)
        The mesh, world metres.
    faces : (F, 3) int64
        Its triangles.
    skeleton
        Rest = bind = the picture pose (local transforms); blend joints
        (:mod:`usdanim.motion.blend`) after the template's joints.
    bind_world : (J, 4, 4)
        World bind transforms of ``skeleton``'s joints (a blend joint's is its driver's).
    joint_indices, joint_weights : (V, K)
        The skin weights the stage binds the mesh with (rows summing to 1).
    material
        The template's first material (its colour is used without a texture).
    rest_transforms : (J, 4, 4)
        What motions are retargeted from: the template's rest pose with the fitted
        bone offsets (:func:`fitted_rest_transforms`), blend joints filled from their
        drivers.
    """

    points: np.ndarray
    faces: np.ndarray
    skeleton: Skeleton
    bind_world: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    material: Material
    rest_transforms: np.ndarray

    @property
    def n_core_joints(self) -> int:
        """How many of the joints are the template's (the blend joints come after)."""
        return self.skeleton.n_joints - len(self.skeleton.blends)

    def as_template(self) -> Template:
        """The rig as a :class:`~usdanim.template.Template` (bind = picture pose; no UVs,
        no bone tails): what motions are retargeted onto and skinned with."""
        return Template(points=self.points, faces=self.faces, skeleton=self.skeleton,
                        bind_world=self.bind_world, joint_indices=self.joint_indices,
                        joint_weights=self.joint_weights, materials=(self.material,))  # fmt: skip


def make_rig(
    posed: Template,
    points: np.ndarray,
    bind_world: np.ndarray,
    *,
    weights: tuple[np.ndarray, np.ndarray] | None = None,
    blend_drivers: Sequence[str] = (),
    blend_fractions: Sequence[float] = (),
    material: Material | None = None,
    faces: np.ndarray | None = None,
) -> CharacterRig:
    """The rig of a fit: ``posed`` the template as the fit started (its faces, skeleton
    topology, rest rotations and weights), ``points`` (V, 3) and ``bind_world``
    (J, 4, 4) the fitted mesh and joints, ``weights`` ``(joint_indices,
    joint_weights)`` replacing the template's, and blend joints for ``blend_drivers``
    at ``blend_fractions`` (the weights then weigh them); ``faces`` the mesh's triangles
    when they are not the template's (the flat shape's sheet)."""
    sk = posed.skeleton
    world = np.asarray(bind_world, dtype=np.float64)
    core = Skeleton(sk.names, sk.parents, bind_local(world, sk.parents))
    rest = fitted_rest_transforms(world, sk.parents, sk.rest_local)
    skeleton, bind = core, world
    if blend_drivers:
        skeleton = add_blend_joints(core, world, tuple(blend_drivers), tuple(blend_fractions))[0]
        bind = driver_rows(skeleton, world)
        rest = with_blend_rows(skeleton, rest)
    idx, wts = weights if weights is not None else (posed.joint_indices, posed.joint_weights)
    return CharacterRig(
        points=np.asarray(points, dtype=np.float64),
        faces=np.asarray(posed.faces if faces is None else faces),
        skeleton=skeleton,
        bind_world=bind,
        joint_indices=np.asarray(idx),
        joint_weights=np.asarray(wts),
        material=material if material is not None else posed.materials[0],
        rest_transforms=rest,
    )


def bind_local(bind_world: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(J, 4, 4) local transforms of world transforms: ``W_j @ inv(W_parent)``."""
    world = np.asarray(bind_world, dtype=np.float64)
    local = world.copy()
    for j, p in enumerate(np.asarray(parents)):
        if p >= 0:
            local[j] = world[j] @ np.linalg.inv(world[p])
    return local


def fitted_rest_transforms(
    bind_world: np.ndarray, parents: np.ndarray, template_rest: np.ndarray
) -> np.ndarray:
    """The fitted character in the template's rest pose, as (J, 4, 4) local transforms.

    Rotations (the upper 3x3) are the template's rest rotations; translations
    are the fitted skeleton's own local bone offsets (from ``bind_world``, the
    picture pose). Posing the fitted character to the picture (step ``place``) only
    turned its bones, so this is the same character standing in the template's
    rest pose (T or A), with its fitted bone lengths - what retargeting starts
    from (docs/DESIGN.md, "Frames and units", poses).
    """
    out = np.array(template_rest, dtype=np.float64)
    out[:, 3, :3] = bind_local(bind_world, parents)[:, 3, :3]
    return out
