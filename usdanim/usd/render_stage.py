"""Rendering a USD stage: camera choice, plate compositing, framing, light and shadow.

:class:`RenderSession` is what ``usdanim render`` runs, usable from Python::

    from usdanim.usd.stage import open_stage
    from usdanim.usd.render_stage import RenderSession

    stage = open_stage("walk.usda")
    session = RenderSession(stage, times=[0, 1, 2], view="three-quarter", shadow=True)
    rgba = session.render(1.0)  # (H, W, 4) linear premultiplied float32

Choices (documented in ``usdanim render --help``):

- **Camera**: ``camera`` (a prim path), else (``frame="take"``, the default)
  ``/Character/Picture/ShotCamera`` when the stage has it (``usdanim animate`` authors
  it: the picture's camera framing the whole take, :mod:`usdanim.framing`),
  else ``/Character/Picture/Camera`` when the stage has it (``frame="picture"``: the
  picture's own frame), else its first camera, else the free ``front`` view.
  Through the shot camera the default size keeps the picture's pixel scale
  and the plate is the extended ``ShotPlate`` card (mirrored beyond the
  picture); through any other camera that card is left out. Free
  views (:mod:`usdanim.render.camera_views`) frame the meshes' points over
  (up to 60 of) the ``times`` and leave everything under ``/Character/Picture`` out.
- **Plate**: through a stage camera, the plate is the textured mesh under
  ``/Character/Picture``. When that card exactly fills the view (its corners project
  within half a pixel of the image corners, its ``st`` running from (0, 0)
  at the bottom-left to (1, 1) at the top-right) the card is left out and its
  texture is resized to the image and composited directly behind everything,
  pixel for pixel; otherwise the card is drawn as an unlit mesh. ``plate=False``
  leaves it out. Under a camera that does not move, the meshes under
  ``/Character/Picture`` whose points and transforms are not animated are drawn once
  (:class:`~usdanim.render.shade.StaticLayer`) and only the character is drawn
  per frame: the same pixels as drawing everything every frame.
- **Up axis**: a Z-up stage is turned to y up (``(x, y, z) → (x, z, -y)``)
  for the free views, the light and the shadow; stage cameras see it as authored.
- **Light**: from the upper front-left of the first frame's camera, fixed in
  the world for the whole session (so an orbit shows the shading turn);
  ambient 0.35.
- **Shadow**: on the ground at the lowest point of the (non-plate) meshes
  over ``times``.
"""

from __future__ import annotations

import itertools
import logging
import os
import threading
from collections import deque
from collections.abc import Iterator, Sequence

import numpy as np
from pxr import Usd, UsdGeom

from usdanim.errors import InputError
from usdanim.names import PICTURE_PATH, PLATE_NAME, SHOT_CAMERA_NAME, SHOT_PLATE_NAME
from usdanim.render.camera_views import camera_relative_light, view_camera
from usdanim.render.shade import GroundShadow, Light, StaticLayer, render
from usdanim.usd.evaluate import StageScene, list_cameras, read_camera, time_range, y_up_matrix

__all__ = ["RenderSession", "DEFAULT_LONG_SIDE", "PICTURE_CAMERA", "SHOT_CAMERA", "FRAMES"]

log = logging.getLogger(__name__)

DEFAULT_LONG_SIDE = 512
PICTURE_CAMERA = PICTURE_PATH + "/Camera"
SHOT_CAMERA = f"{PICTURE_PATH}/{SHOT_CAMERA_NAME}"
_SHOT_PLATE = f"{PICTURE_PATH}/{SHOT_PLATE_NAME}"
_PLATE = f"{PICTURE_PATH}/{PLATE_NAME}"
#: ``frame`` choices: the whole take (the shot camera) or the picture's own frame.
FRAMES = ("take", "picture")
_MAX_SIDE = 4096
_BOUNDS_FRAMES = 60  # frames sampled for the bounds of free views and the ground


def _ancestors(prim: Usd.Prim):
    parent = prim.GetParent()
    while parent and not parent.IsPseudoRoot():
        yield parent
        parent = parent.GetParent()


class RenderSession:
    """Everything fixed for a run of frames; :meth:`render` draws one time code.

    Parameters
    ----------
    stage
        An open stage.
    times
        The time codes that will be rendered (for framing, the ground and orbits).
    camera
        Camera prim path; None: see the module notes.
    view
        A free view name instead of a stage camera.
    size
        (width, height) in pixels; None: the plate's size, else 512 on the
        longer side with the camera's aspect ratio.
    plate, shadow, lit, samples
        Plate compositing, ground shadow, lighting, supersampling factor.
    transparent
        Nothing behind the character is transparent (else the caller flattens).
    frame
        Without ``camera``/``view``: ``"take"`` (the shot camera, when the
        stage has one) or ``"picture"`` (the picture's camera); see the notes.
    source
        The stage's file, for messages.
    """

    def __init__(
        self,
        stage: Usd.Stage,
        times: Sequence[float] | None = None,
        *,
        camera: str | None = None,
        view: str | None = None,
        size: tuple[int, int] | None = None,
        plate: bool = True,
        shadow: bool = False,
        lit: bool = True,
        samples: int = 2,
        transparent: bool = True,
        frame: str = "take",
        source: str | None = None,
    ) -> None:
        self.stage = stage
        start, end, self.fps = time_range(stage)
        self.times = list(times) if times is not None else [start]
        if not self.times:
            raise ValueError("no time codes to render")
        self.samples = samples
        self.transparent = transparent
        self._source = source or stage.GetRootLayer().identifier
        # Everything is seen in usdanim's y-up world; stage cameras are converted to match.
        self.to_y_up = y_up_matrix(stage)
        self.scene = StageScene(stage, world=self.to_y_up)
        #: Files the render reads (the stage's layers and textures): never to be overwritten.
        self.inputs = [
            layer.realPath for layer in stage.GetUsedLayers() if layer.realPath
        ] + sorted({m.surface.texture_path for m in self.scene.meshes if m.surface.texture_path})
        picture = [m for m in self.scene.meshes if m.in_picture]
        self.skip: set[str] = set()

        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
        if view is None and camera is None:
            cams = list_cameras(stage)
            ordered = ([SHOT_CAMERA] if frame == "take" else []) + [PICTURE_CAMERA]
            ordered += [c for c in cams if c != SHOT_CAMERA]
            camera = next((c for c in ordered if c in cams), None)
            if camera is None:
                view = "front"
                log.info("the stage has no camera: using the free front view")
        self.view, self.camera_path = view, camera
        self.background: np.ndarray | None = None
        # The extended plate belongs to the shot camera; the picture's own card to the others.
        if _has_mesh(picture, _SHOT_PLATE):
            self.skip.add(_PLATE if camera == SHOT_CAMERA else _SHOT_PLATE)
        plate_mesh = next(
            (m for m in picture if m.surface.texture is not None and m.path not in self.skip), None
        )

        if view is not None:
            self.skip |= {m.path for m in picture}
            self.size = size or (DEFAULT_LONG_SIDE, DEFAULT_LONG_SIDE)
        else:
            assert camera is not None  # without a free view there is a stage camera
            cam0 = read_camera(stage, camera, self.times[0])
            if size is None:
                if plate_mesh is not None:  # the picture's size, with or without the plate
                    texture = plate_mesh.surface.texture
                    assert texture is not None  # plate_mesh was picked for its texture
                    th, tw = texture.shape[:2]
                    size = _shot_size(stage, camera, (tw, th))
                else:
                    a = cam0.aperture_aspect
                    long = DEFAULT_LONG_SIDE
                    size = (long, max(1, round(long / a))) if a >= 1 else (round(long * a), long)
            self.size = size
            if not plate:
                self.skip |= {m.path for m in picture}
            elif plate_mesh is not None and self._fills_view(plate_mesh):
                self.skip.add(plate_mesh.path)
                self.background = self._plate_image(plate_mesh)
        width, height = self.size
        self.aspect = width / height

        self._bounds()
        first = self.matrix(0)
        self.light = Light(direction=camera_relative_light(first)) if lit else None
        self.shadow = (
            GroundShadow(ground=self.ground) if shadow and self.ground is not None else None
        )
        #: Names (RasterMesh.name) of the still meshes drawn once, when the camera is still too.
        self.still = self._still_meshes(picture)
        self._static_layers: dict[tuple[int, ...], StaticLayer] = {}
        self._usd_lock = threading.Lock()

    # -- set-up -----------------------------------------------------------------
    def _fills_view(self, plate_mesh) -> bool:
        """Whether the plate card covers exactly the camera's view with upright st."""
        pts = self.scene.points(self.times[0])[self.scene.meshes.index(plate_mesh)]
        if pts is None or plate_mesh.uv is None:
            return False
        width, height = self.size
        m = self._stage_camera(self.times[0], width / height)
        clip = pts @ m[:3] + m[3]
        ndc = clip[:, :2] / clip[:, 3:4]
        lo, hi = ndc.min(0), ndc.max(0)
        tol = np.array([1.0 / width, 1.0 / height])  # half a pixel in NDC units
        if not (np.abs(lo + 1) <= tol).all() or not (np.abs(hi - 1) <= tol).all():
            return False
        # st must be an affine image of NDC, upright: s = a x + b, t = c y + d (a, c > 0);
        # the picture's own card has s = (x + 1) / 2, t = (y + 1) / 2 (the shot's runs past).
        used = ndc[plate_mesh.faces].reshape(-1, 2)
        st = plate_mesh.uv.reshape(-1, 2)
        fits = []
        for k in range(2):
            design = np.stack([used[:, k], np.ones(len(used))], axis=1)
            coef, *_ = np.linalg.lstsq(design, st[:, k], rcond=None)
            if coef[0] <= 0 or not np.allclose(design @ coef, st[:, k], atol=0.01 * coef[0]):
                return False
            fits.append(coef)
        self._plate_st = np.array(fits)  # (2, 2): st = scale * ndc + offset per axis
        return True

    def _plate_image(self, plate_mesh) -> np.ndarray:
        import cv2

        from usdanim.render.shade import sample_texture

        tex = plate_mesh.surface.texture
        width, height = self.size
        fit = getattr(self, "_plate_st", np.array([[0.5, 0.5], [0.5, 0.5]]))
        if not np.allclose(fit, 0.5, atol=1e-6):  # a card running past its image (the shot's)
            x = (np.arange(width) + 0.5) / width * 2 - 1
            y = 1 - (np.arange(height) + 0.5) / height * 2
            xx, yy = np.meshgrid(x, y)
            s_, t_ = fit[0, 0] * xx + fit[0, 1], fit[1, 0] * yy + fit[1, 1]
            rgb = sample_texture(tex, s_.ravel(), t_.ravel(), plate_mesh.surface.wrap)
            return rgb.reshape(height, width, -1).astype(tex.dtype)
        if tex.shape[1] == width and tex.shape[0] == height:
            return tex
        shrink = width < tex.shape[1] or height < tex.shape[0]
        interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
        return cv2.resize(tex, (width, height), interpolation=interp)

    def _bounds(self) -> None:
        """Bounding box and ground height of the drawn, non-picture meshes over the times."""
        picks = np.unique(np.round(np.linspace(0, len(self.times) - 1, _BOUNDS_FRAMES)))
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        cloud = []
        for i in picks.astype(int):
            for src, pts in zip(
                self.scene.meshes, self.scene.points(self.times[i], skip=self.skip), strict=True
            ):
                if pts is None or src.in_picture or not len(pts):
                    continue
                lo, hi = np.minimum(lo, pts.min(0)), np.maximum(hi, pts.max(0))
                cloud.append(pts[:: max(1, len(pts) // 2000)])  # framing needs no more
        self.framing_points = np.concatenate(cloud) if cloud else None
        self.bbox: tuple[np.ndarray, np.ndarray] | None
        if not np.isfinite(lo).all():
            if self.view is not None:
                raise InputError(
                    "nothing to frame: the stage has no visible mesh", path=self._source
                )
            self.bbox, self.ground = None, None
            return
        self.bbox = (lo, hi)
        self.ground = float(lo[1])

    def _still_meshes(self, picture) -> frozenset[str]:
        """The drawn picture meshes that cannot move, if the camera cannot either."""
        drawn = [m for m in picture if m.path not in self.skip]
        if not drawn or self.view is not None:
            return frozenset()
        first = self.matrix(0)
        if any(not np.array_equal(self.matrix(i), first) for i in range(1, len(self.times))):
            return frozenset()
        still = set()
        for source in drawn:
            prim = self.stage.GetPrimAtPath(source.path)
            attr = UsdGeom.PointBased(prim).GetPointsAttr() if prim else None
            chain = [prim, *_ancestors(prim)] if prim else []
            if (
                attr is None
                or attr.ValueMightBeTimeVarying()
                or any(
                    UsdGeom.Xformable(p).TransformMightBeTimeVarying()
                    for p in chain
                    if p.IsA(UsdGeom.Xformable)
                )
            ):
                continue
            still.add(source.subset or source.path)
        return frozenset(still)

    # -- per frame ------------------------------------------------------------------
    @property
    def camera_label(self) -> str:
        return f"view {self.view}" if self.view else str(self.camera_path)

    def matrix(self, index: int) -> np.ndarray:
        """World → clip matrix for the ``index``-th time code."""
        if self.view is not None:
            assert self.bbox is not None  # _bounds raises when a free view has nothing to frame
            lo, hi = self.bbox
            phase = index / len(self.times)
            return view_camera(
                self.view, lo, hi, self.aspect, phase=phase, points=self.framing_points
            )
        return self._stage_camera(self.times[index], self.aspect)

    def _stage_camera(self, time: float, aspect: float) -> np.ndarray:
        m = read_camera(self.stage, self.camera_path, time, aspect).world_to_clip
        return np.linalg.inv(self.to_y_up) @ m  # points arrive already turned to y up

    def render(self, time: float) -> np.ndarray:
        """(H, W, 4) linear premultiplied RGBA of ``time`` (one of ``times`` for orbits).

        Safe to call from several threads at once: the stage is read under a lock."""
        index = self.times.index(time) if time in self.times else 0
        with self._usd_lock:  # OpenUSD's skinning and camera reads, one thread at a time
            meshes = self.scene.raster_meshes(time, skip=self.skip)
            matrix = self.matrix(index)
            width, height = self.size
            still = tuple(i for i, m in enumerate(meshes) if m.name in self.still)
            layer = self._static_layers.setdefault(still, StaticLayer(still)) if still else None
        result = render(
            meshes,
            matrix,
            width,
            height,
            light=self.light,
            samples=self.samples,
            background=self.background,
            shadow=self.shadow,
            static=layer,
        )
        return result.rgba

    def frames(
        self, times: Sequence[float] | None = None, *, threads: int | None = None
    ) -> Iterator[tuple[float, np.ndarray]]:
        """``(time, rgba)`` of :meth:`render` for each of ``times`` (default: the session's),
        in order, drawn ``threads`` at a time (default: one per core, at most 2).

        numpy and OpenCV release the GIL while they work, so two frames drawn at once
        use two cores; every frame is computed alone, so the pixels do not depend on it.
        Asks glibc to keep freed blocks for the loop's temporaries
        (:func:`usdanim.render.memory.keep_freed_memory`, process-wide).
        """
        from usdanim.render.memory import keep_freed_memory

        keep_freed_memory()
        times = list(self.times if times is None else times)
        if threads is None:
            threads = min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                          else (os.cpu_count() or 1))  # fmt: skip
        if threads < 2 or len(times) < 2:
            for t in times:
                yield t, self.render(t)
            return
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(threads, thread_name_prefix="usdanim-render") as pool:
            pending: deque = deque()
            ahead = iter(times)
            try:
                for t in itertools.islice(ahead, threads):
                    pending.append((t, pool.submit(self.render, t)))
                while pending:
                    t, job = pending.popleft()
                    rgba = job.result()
                    for nxt in itertools.islice(ahead, 1):
                        pending.append((nxt, pool.submit(self.render, nxt)))
                    yield t, rgba
            finally:
                for _, job in pending:
                    job.cancel()


def _has_mesh(meshes, path: str) -> bool:
    return any(m.path == path for m in meshes)


def _shot_size(stage: Usd.Stage, camera: str, picture_size: tuple[int, int]) -> tuple[int, int]:
    """The image size through ``camera`` at the picture's pixel scale.

    ``picture_size`` is the plate's (the picture's) size, seen whole by
    ``/Character/Picture/Camera``; the shot camera's apertures are scaled from it (its
    long side at most 4096 pixels). Other cameras: ``picture_size``.
    """
    from pxr import UsdGeom

    pic, cam = stage.GetPrimAtPath(PICTURE_CAMERA), stage.GetPrimAtPath(camera)
    if camera != SHOT_CAMERA or not pic or not cam:
        return picture_size
    a, b = UsdGeom.Camera(pic), UsdGeom.Camera(cam)
    ph, pv = a.GetHorizontalApertureAttr().Get(), a.GetVerticalApertureAttr().Get()
    sh, sv = b.GetHorizontalApertureAttr().Get(), b.GetVerticalApertureAttr().Get()
    if not (ph and pv and sh and sv):
        return picture_size
    w, h = picture_size[0] * sh / ph, picture_size[1] * sv / pv
    shrink = min(1.0, _MAX_SIDE / max(w, h))
    return max(1, round(w * shrink)), max(1, round(h * shrink))
