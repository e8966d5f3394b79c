"""A fitted character: everything a fitted stage is written from (no USD objects).

Made by :mod:`usdanim.app.fit_run` (a fit, a refit), written by
:mod:`usdanim.usd.fit_stage`, measured by :mod:`usdanim.fit.quality`, drawn by
:mod:`usdanim.fit.overlay`. Transforms are (J, 4, 4) row-major, metres, y up;
pictures in working pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from usdanim.fit.body.pipeline import FitResult
from usdanim.fit.body.thickness import vertex_ratios
from usdanim.image.contour import ContourLoop
from usdanim.motion.blend import add_blend_joints, driver_rows, with_blend_rows
from usdanim.skeleton import Skeleton
from usdanim.template.model import Material, Template

if TYPE_CHECKING:  # fit/quality.py and fit/body/texture.py need no FittedCharacter at run time
    from usdanim.fit.body.texture import TextureAtlas
    from usdanim.fit.quality import FitQuality

__all__ = ["FittedCharacter", "bind_local", "fitted_rest_transforms"]


@dataclass(frozen=True, eq=False)
class FittedCharacter:
    """Everything a fitted stage is written from (no USD objects).

    Attributes
    ----------
    result
        The fit (steps 1-7); ``result.posed`` is the template as the fit started.
    template_rest : (J, 4, 4)
        The template's own rest pose, local transforms (only its rotations are
        kept: see :func:`fitted_rest_transforms`).
    material
        The template's first material (its colour is used without a texture).
    loops
        Contour loops, working pixels; the first is the one fitted.
    picture : (H, W, 3) float32
        The working picture, sRGB in [0, 1].
    mask : (H, W) bool
        The cut-out.
    plate : (H, W, 3) float32
        The inpainted background.
    source
        The picture file (absolute path).
    original_size, working_scale
        The picture file's size and working pixels per file pixel.
    kind, method, rect
        How the cut-out was made (see :class:`usdanim.usd.picture.PictureRecord`).
    texture
        The step 8 :class:`~usdanim.fit.body.texture.TextureAtlas` or None.
    anchor_names, anchor_source
        A name per anchor and ``"auto"`` or ``"user"``.
    template_source
        The template file (absolute path), None for the built-in template.
    timings
        ``(step, seconds)`` of the steps run.
    weights
        ``(joint_indices, joint_weights)`` (V, K) the stage binds the fitted mesh
        with, None for the template's (``weights_source`` says which:
        ``"template"`` or ``"fitted"``, :mod:`usdanim.fit.bind`).
    blend_drivers, blend_fractions
        The joints given blend joints (:mod:`usdanim.motion.blend`) and the shares of
        their turn those take (the same for every driver); ``weights`` then weigh them.
    quality
        The fit's :class:`~usdanim.fit.quality.FitQuality`, when measured.
    refusal
        Why the quality gate refuses this fit (:func:`usdanim.fit.quality.gate`),
        None when it passes or was not measured.
    """

    result: FitResult
    template_rest: np.ndarray
    material: Material
    loops: tuple[ContourLoop, ...]
    picture: np.ndarray
    mask: np.ndarray
    plate: np.ndarray
    source: str
    original_size: tuple[int, int]
    working_scale: float = 1.0
    kind: str = "photo"
    method: str = "mask"
    rect: tuple[int, int, int, int] | None = None
    texture: TextureAtlas | None = None
    anchor_names: tuple[str, ...] = ()
    anchor_source: str = "auto"
    template_source: str | None = None
    timings: tuple[tuple[str, float], ...] = field(default=())
    weights: tuple[np.ndarray, np.ndarray] | None = None
    weights_source: str = "template"
    blend_drivers: tuple[str, ...] = ()
    blend_fractions: tuple[float, ...] = ()
    quality: FitQuality | None = None
    refusal: str | None = None
    given_joints: dict | None = None

    @property
    def template(self) -> Template:
        """The template as the fit started from (placed and posed)."""
        return self.result.posed

    @property
    def skeleton(self) -> Skeleton:
        """The fitted skeleton: rest = bind = the picture pose (local transforms), with the
        blend joints (appended after the template's joints) when there are any."""
        sk = self.template.skeleton
        core = Skeleton(sk.names, sk.parents, bind_local(self.result.bind_world, sk.parents))
        if not self.blend_drivers:
            return core
        return add_blend_joints(
            core, self.result.bind_world, self.blend_drivers, self.blend_fractions
        )[0]

    @property
    def bind_world(self) -> np.ndarray:
        """(J, 4, 4) world bind transforms of :attr:`skeleton`'s joints (a blend joint's
        is its driver's)."""
        if not self.blend_drivers:
            return self.result.bind_world
        return driver_rows(self.skeleton, self.result.bind_world)

    @property
    def core_rest_transforms(self) -> np.ndarray:
        """(J_template, 4, 4) ``usdanim:fit:templateRestTransforms``: the template's joints
        in its rest pose with the fitted bone offsets (:func:`fitted_rest_transforms`)."""
        return fitted_rest_transforms(
            self.result.bind_world, self.template.skeleton.parents, self.template_rest
        )

    @property
    def rest_transforms(self) -> np.ndarray:
        """(J, 4, 4) what motions are retargeted from, for :attr:`skeleton`'s joints: the
        record's, the blend joints filled from their drivers."""
        core = self.core_rest_transforms
        return with_blend_rows(self.skeleton, core) if self.blend_drivers else core

    @property
    def vertex_ratio(self) -> np.ndarray:
        """(V,) R per vertex (equation 3): what scaled each vertex's depth offset."""
        t = self.template
        return vertex_ratios(t.joint_indices, t.joint_weights, self.result.thickness.ratio)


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
    picture pose). Posing the fitted character to the picture (step 2) only
    turned its bones, so this is the same character standing in the template's
    rest pose (T or A), with its fitted bone lengths - what retargeting starts
    from (docs/DESIGN.md, "Frames and units", poses).
    """
    out = np.array(template_rest, dtype=np.float64)
    out[:, 3, :3] = bind_local(bind_world, parents)[:, 3, :3]
    return out
