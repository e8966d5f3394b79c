"""A fitted character: everything a fitted stage is written from (no USD objects).

Three parts, kept apart so that each shape writes only what it has: the rig both
shapes share (:class:`~usdanim.fit.rig.CharacterRig`), the picture it was fitted
to (:class:`FitPicture`), and the shape's own fit record (for the inflated body
:class:`~usdanim.fit.body.pipeline.BodyFit`, for the flat one
:class:`~usdanim.fit.flat.pipeline.FlatFit`). Made by :mod:`usdanim.app.fit_run`
(a fit, a refit), written by :mod:`usdanim.usd.fit_stage`, drawn by
:mod:`usdanim.fit.overlay`. Pictures in working pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from usdanim.camera import PictureCamera
from usdanim.fit.bind import FitBinding
from usdanim.fit.body.pipeline import BodyFit
from usdanim.fit.flat.pipeline import FlatFit, FlatTexture
from usdanim.fit.quality import FitQuality
from usdanim.fit.rig import CharacterRig
from usdanim.image.contour import ContourLoop

if TYPE_CHECKING:  # the atlas's module is not needed to hold one
    from usdanim.fit.body.texture import TextureAtlas

__all__ = ["FitPicture", "FittedCharacter"]


@dataclass(frozen=True, eq=False)
class FitPicture:
    """The picture a character was fitted to (working pixels).

    Attributes
    ----------
    rgb : (H, W, 3) float32
        The working picture, sRGB in [0, 1].
    mask : (H, W) bool
        The cut-out.
    plate : (H, W, 3) float32
        The inpainted background.
    loops
        Contour loops, working pixels; the first is the one fitted.
    source
        The picture file (absolute path).
    original_size, working_scale
        The picture file's size and working pixels per file pixel.
    kind, method, rect
        How the cut-out was made (see :class:`usdanim.usd.picture.PictureRecord`).
    """

    rgb: np.ndarray
    mask: np.ndarray
    plate: np.ndarray
    loops: tuple[ContourLoop, ...]
    source: str
    original_size: tuple[int, int]
    working_scale: float = 1.0
    kind: str = "photo"
    method: str = "mask"
    rect: tuple[int, int, int, int] | None = None


@dataclass(frozen=True, eq=False)
class FittedCharacter:
    """Everything a fitted stage is written from.

    Attributes
    ----------
    rig
        The skinned character (:class:`~usdanim.fit.rig.CharacterRig`).
    fit
        The shape's fit record: :class:`~usdanim.fit.body.pipeline.BodyFit` for the
        inflated body, :class:`~usdanim.fit.flat.pipeline.FlatFit` for the flat one
        (``fit.posed`` the template as the fit started, placed and posed).
    picture
        The picture side (:class:`FitPicture`).
    texture
        The texture step's :class:`~usdanim.fit.body.texture.TextureAtlas` (the flat
        shape's :class:`~usdanim.fit.flat.pipeline.FlatTexture`: the picture) or None.
    weights_source
        Which weights the rig is bound with: ``"template"`` (the template's, or the
        output binding made from the template) or ``"fitted"``
        (:mod:`usdanim.fit.bind`).
    binding
        What the stage records of the rig's binding (:class:`~usdanim.fit.bind.FitBinding`:
        the options it was bound with, whether against the built-in template), None when
        it was not bound here.
    template_source
        The template file (absolute path), None for the built-in template.
    quality
        The fit's :class:`~usdanim.fit.quality.FitQuality`, when measured.
    refusal
        Why the quality gate refuses this fit (:func:`usdanim.fit.quality.gate`),
        None when it passes or was not measured.
    timings
        ``(step, seconds)`` of the steps run.
    """

    rig: CharacterRig
    fit: BodyFit | FlatFit
    picture: FitPicture
    texture: TextureAtlas | FlatTexture | None = None
    weights_source: str = "template"
    binding: FitBinding | None = None
    template_source: str | None = None
    quality: FitQuality | None = None
    refusal: str | None = None
    timings: tuple[tuple[str, float], ...] = field(default=())

    @property
    def shape(self) -> str:
        """``"inflated"`` or ``"flat"`` (:data:`usdanim.fit.flat.pipeline.SHAPES`)."""
        return "flat" if isinstance(self.fit, FlatFit) else "inflated"

    @property
    def camera(self) -> PictureCamera:
        """The picture camera the character was fitted under."""
        return self.fit.camera
