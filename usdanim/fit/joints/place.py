"""Placement (the fit's step ``place``): the template in front of the picture camera.

:func:`place` is the step: the picture camera under which the template covers
the contour (from the contour's bounds), or, with given 2D joints, the camera
by least squares on them and the template posed to them
(:func:`usdanim.fit.joints.pose2d.pose_template`). :func:`placed_as` is the
same result for a re-run: a stored camera and the template as it was posed.
Both shapes (the inflated body and the flat one) start from a :class:`Placement`.

Below it, the similarities it is made of:

Both point sets are 2D in frames with the same handedness: typically the
template's projected world ``(x, y)`` (metres, y up) and the picture's pixels
flipped to y up, ``(u, -v)``. The similarity maps the first onto the second:
``dst ≈ scale · R(angle) · src + translation``. Whoever owns the camera turns it
into camera parameters (the template keeps its metric size; the camera absorbs
the scale, see docs/DESIGN.md).

- :func:`similarity_from_bounds`: no rotation; the scale is the ratio of
  heights (``fit="height"``, the most reliable extent of a standing figure),
  of widths, or the least-squares ratio over both sides (``fit="box"``); the
  bounding-box centres coincide.
- :func:`similarity_from_points`: least squares over corresponding points
  (e.g. template joints and the picture's 2D joints); rotation only when asked
  (Umeyama's closed form restricted to proper rotations).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from usdanim.camera import PictureCamera
from usdanim.errors import InputError
from usdanim.fit.polyline import as_loop, signed_area

if TYPE_CHECKING:
    from usdanim.template.model import Template

__all__ = [
    "Placement",
    "place",
    "placed_as",
    "Similarity2D",
    "similarity_from_bounds",
    "similarity_from_points",
]


@dataclass(frozen=True)
class Similarity2D:
    """``p ↦ scale · R(angle) · p + translation`` (angle in radians, counter-clockwise)."""

    scale: float
    angle: float = 0.0
    translation: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"scale must be > 0, got {self.scale}")
        t = tuple(float(v) for v in self.translation)
        if len(t) != 2 or not all(math.isfinite(v) for v in t):
            raise ValueError("translation must be two finite numbers")
        object.__setattr__(self, "translation", t)
        object.__setattr__(self, "scale", float(self.scale))
        object.__setattr__(self, "angle", float(self.angle))

    @property
    def matrix(self) -> np.ndarray:
        """2x2 linear part (column-vector convention)."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        return self.scale * np.array([[c, -s], [s, c]])

    def apply(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) mapped points."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return p @ self.matrix.T + np.asarray(self.translation)

    def inverse(self) -> Similarity2D:
        inv = Similarity2D(1.0 / self.scale, -self.angle)
        t = -inv.apply(np.asarray(self.translation)[None])[0]
        return Similarity2D(inv.scale, inv.angle, (t[0], t[1]))


def _points(p: np.ndarray, what: str) -> np.ndarray:
    q = np.asarray(p, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 2 or len(q) < 2:
        raise ValueError(f"{what} must have shape (N >= 2, 2), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{what} must be finite")
    return q


def similarity_from_bounds(
    src: np.ndarray, dst: np.ndarray, *, fit: str = "height"
) -> Similarity2D:
    """Similarity (no rotation) mapping the bounding box of ``src`` onto that of ``dst``.

    ``fit`` picks the scale: ``"height"`` (ratio of y extents), ``"width"`` (x
    extents) or ``"box"`` (least squares over both extents). The centres of the
    two boxes coincide. Raises ValueError when the chosen extents are zero.
    """
    s, d = _points(src, "src"), _points(dst, "dst")
    es, ed = np.ptp(s, axis=0), np.ptp(d, axis=0)
    if fit == "height":
        num, den = ed[1], es[1]
    elif fit == "width":
        num, den = ed[0], es[0]
    elif fit == "box":
        num, den = float(es @ ed), float(es @ es)
    else:
        raise ValueError(f'fit must be "height", "width" or "box", got {fit!r}')
    if not (den > 0 and num > 0):
        raise ValueError("the point sets have no extent to compare")
    scale = num / den
    cs = (s.min(axis=0) + s.max(axis=0)) / 2
    cd = (d.min(axis=0) + d.max(axis=0)) / 2
    t = cd - scale * cs
    return Similarity2D(scale, 0.0, (t[0], t[1]))


def similarity_from_points(
    src: np.ndarray,
    dst: np.ndarray,
    *,
    rotation: bool = False,
    weights: np.ndarray | None = None,
) -> Similarity2D:
    """Least-squares similarity ``dst ≈ sim(src)`` over corresponding points (N >= 2).

    Minimises ``Σ w_i |s R src_i + t - dst_i|²``; ``R`` is the identity unless
    ``rotation`` is true.
    """
    s, d = _points(src, "src"), _points(dst, "dst")
    if s.shape != d.shape:
        raise ValueError("src and dst must have the same shape")
    w = np.ones(len(s)) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (len(s),) or np.any(w < 0) or not w.sum() > 0:
        raise ValueError("weights must be (N,) non-negative and not all zero")
    w = w / w.sum()
    ms, md = w @ s, w @ d
    a, b = s - ms, d - md
    var = float(w @ np.sum(a * a, axis=1))
    if not var > 0:
        raise ValueError("the source points coincide")
    if rotation:
        # complex form: b ≈ z a with z = s e^{iθ}; the weighted LS solution is exact
        za = a[:, 0] + 1j * a[:, 1]
        zb = b[:, 0] + 1j * b[:, 1]
        z = complex(np.sum(w * np.conj(za) * zb)) / var
        scale, angle = abs(z), math.atan2(z.imag, z.real)
    else:
        scale, angle = float(w @ np.sum(a * b, axis=1)) / var, 0.0
    if not scale > 0:
        raise ValueError("the points are not in a consistent arrangement (negative scale)")
    sim = Similarity2D(scale, angle)
    t = md - sim.apply(ms[None])[0]
    return Similarity2D(scale, angle, (t[0], t[1]))


@dataclass(frozen=True, eq=False)
class Placement:
    """The result of the step ``place``: the template in front of the picture camera.

    Attributes
    ----------
    camera
        The picture camera (orthographic, looking down -z; world metres, y up).
    template
        The template as the fit starts from: posed to the given joints, else the
        template itself (world metres, bind pose facing +z).
    contour : (N, 2)
        The contour loop, picture pixels, clockwise on screen (the silhouette's sense).
    contour_world : (N, 2)
        The same loop in world x, y through ``camera``.
    given
        The given 2D joints ``{name: (x, y) picture pixels}`` that the fit obeys
        (``{}`` without); names not in the template are ignored.
    goals
        ``{joint index: (2,) world x, y}``: ``given`` through ``camera``, the template's
        joints only.
    plane_z
        World z of the template's root joint: the picture plane's depth.
    posed
        Whether ``template`` was posed here (a fresh fit with joints) or came as stored.
    """

    camera: PictureCamera
    template: Template
    contour: np.ndarray
    contour_world: np.ndarray
    given: Mapping[str, tuple[float, float]]
    goals: Mapping[int, np.ndarray]
    plane_z: float
    posed: bool = False

    @property
    def size(self) -> tuple[int, int]:
        """The picture's ``(width, height)`` in pixels."""
        return self.camera.width, self.camera.height


def oriented_contour(contour: np.ndarray, source: str | None = None) -> np.ndarray:
    """(N, 2) the contour loop, picture pixels, clockwise on screen (counter-clockwise
    in the world, y up); InputError naming ``source`` when it is too small to fit."""
    c_px = as_loop(contour, "contour")
    if signed_area(c_px) > 0:  # picture pixels: counter-clockwise on screen is negative
        c_px = c_px[::-1].copy()
    extent = np.ptp(c_px, axis=0)
    if min(extent) < 8:
        raise InputError(
            f"the character's contour is too small to fit ({extent[0]:.0f} x {extent[1]:.0f} "
            "pixels, at least 8 x 8 needed); use a bigger picture, or a mask or --rect that "
            "covers the whole character",
            path=source,
            element="contour",
        )
    return c_px


def joint_goals(
    camera: PictureCamera, names: Sequence[str], joints2d: Mapping[str, Sequence[float]]
) -> dict[int, np.ndarray]:
    """``{joint index: (2,) world x, y}`` of the 2D joints (picture pixels) named in
    ``names`` (the template's joints), through ``camera``."""
    index = {n: k for k, n in enumerate(names)}
    return {index[n]: camera.pixel_to_world(np.array([xy], dtype=float))[0]
            for n, xy in joints2d.items() if n in index}  # fmt: skip


def _plane_z(template: Template) -> float:
    parents = template.skeleton.parents
    root = int(np.flatnonzero(parents < 0)[0])
    return float(template.joint_positions()[root, 2])


def place(
    template: Template,
    contour: np.ndarray,
    size: tuple[int, int],
    *,
    joints2d: Mapping[str, Sequence[float]] | None = None,
    stretch: bool = False,
    max_free_turn: float = 2 * np.pi / 3,
    contour_source: str | None = None,
) -> Placement:
    """The step ``place`` of a fresh fit.

    Without ``joints2d`` the camera maps the template's projected bounds onto the
    contour's (:meth:`PictureCamera.fit_to_pixels`). With ``joints2d`` (``{name:
    (x, y) picture pixels}``, at least two of the template's joints) the camera is
    least squares on them and the template is posed to them, twice (the pose
    changes where the joints are, and so the best placement); ``stretch`` and
    ``max_free_turn`` go to :func:`usdanim.fit.joints.pose2d.pose_template`.
    ``contour`` is (N, 2) picture pixels, either orientation; ``size`` the
    picture's ``(width, height)``.
    """
    width, height = int(size[0]), int(size[1])
    c_px = oriented_contour(contour, contour_source)
    plane_z = _plane_z(template)
    given = {n: (float(u), float(v)) for n, (u, v) in (joints2d or {}).items()}
    for name, (u, v) in given.items():
        if not (0 <= u <= width and 0 <= v <= height):
            raise InputError(f"joint at ({u:g}, {v:g}) is outside the "
                             f"{width}x{height} picture", element=name)  # fmt: skip
    names = list(template.skeleton.names)
    if given:
        from usdanim.fit.joints.pose2d import pose_template

        camera = _camera_from_joints(template, joints2d or {}, width, height, plane_z)
        posed = template
        for _ in range(2):
            goal = {names[j]: xy for j, xy in joint_goals(camera, names, given).items()}
            posed = pose_template(template, goal, stretch=stretch, max_free_turn=max_free_turn)
            camera = _camera_from_joints(posed, joints2d or {}, width, height, plane_z)
        goal = {names[j]: xy for j, xy in joint_goals(camera, names, given).items()}
        template = pose_template(template, goal, stretch=stretch, max_free_turn=max_free_turn)
    else:
        pts = np.asarray(template.points, dtype=np.float64)
        camera = PictureCamera.fit_to_pixels(width, height, c_px, pts[:, :2], plane_z=plane_z)
    return Placement(camera, template, c_px, camera.pixel_to_world(c_px), given,
                     joint_goals(camera, names, given), plane_z, posed=bool(given))  # fmt: skip


def placed_as(
    template: Template,
    contour: np.ndarray,
    camera: PictureCamera,
    *,
    given: Mapping[str, Sequence[float]] | None = None,
    contour_source: str | None = None,
) -> Placement:
    """The step ``place`` of a re-run: the stored ``camera`` and ``template`` as it was
    posed (``usdanim fit --from``), with the given joints it obeys (``{name: (x, y)
    picture pixels}``; none are placed or posed from)."""
    c_px = oriented_contour(contour, contour_source)
    names = list(template.skeleton.names)
    g = {n: (float(u), float(v)) for n, (u, v) in (given or {}).items()}
    return Placement(camera, template, c_px, camera.pixel_to_world(c_px), g,
                     joint_goals(camera, names, g), _plane_z(template))  # fmt: skip


def _camera_from_joints(template: Template, joints2d: Mapping[str, Sequence[float]],
                        width: int, height: int, plane_z: float) -> PictureCamera:  # fmt: skip
    names = list(template.skeleton.names)
    pos = template.joint_positions()
    src, dst = [], []
    for name, (u, v) in joints2d.items():
        if name not in names:
            raise InputError(f"joint {name!r} is not in the template", element=name)
        src.append(pos[names.index(name), :2])
        dst.append((float(u), -float(v)))
    if len(src) < 2:
        raise InputError("at least two 2D joints are needed to place the template")
    sim = similarity_from_points(np.array(src), np.array(dst))
    s = 1.0 / sim.scale
    tx, ty = sim.translation
    return PictureCamera(width, height, s, ((width / 2 - tx) * s, -(ty + height / 2) * s), plane_z)
