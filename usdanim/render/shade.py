"""Shading and compositing for the simple raster: texture, light, antialiasing, shadow.

Shading is deferred: :func:`usdanim.render.raster.zbuffer` finds the visible
triangle of every sample, then only visible samples are shaded, with
perspective-correct barycentrics, bilinear texture look-ups (``cv2.remap``)
and per-vertex Lambert + ambient light (Gouraud) from smooth vertex normals
computed on the posed points.

Antialiasing is supersampling: ``samples=s`` rasterises and shades an
``s·W × s·H`` grid (``s × s`` sample centres on a regular sub-grid of each
pixel) and averages each pixel's samples (a box filter) in linear light.

Colours are linear RGB (see :mod:`usdanim.render.color`) and results are
premultiplied RGBA. Texture coordinates are USD ``st``: (0, 0) is the
bottom-left corner of the image, (1, 1) the top-right; texel centres at +0.5.
Texture alpha is ignored (opaque surfaces only).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from usdanim.render.raster import (
    EMPTY,
    Fragments,
    decode_zbuffer,
    project,
    vertex_normals,
    zbuffer,
    zbuffer_window,
)

__all__ = [
    "Light",
    "DEFAULT_LIGHT",
    "GroundShadow",
    "RasterMesh",
    "RenderResult",
    "render",
    "StaticLayer",
    "shadow_mask",
    "sample_texture",
    "MAX_SAMPLES",
]

#: Largest number of samples per frame; supersampling is reduced above it (a 4096 x 4096
#: image is rendered with one sample per pixel).
MAX_SAMPLES = 1 << 24
_WRAP_BORDER = {"repeat": "WRAP", "clamp": "REPLICATE", "mirror": "REFLECT", "black": "CONSTANT"}


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    n = np.linalg.norm(v)
    if not np.isfinite(n) or n == 0:
        raise ValueError("a direction must be a non-zero finite 3-vector")
    return v / n


@dataclass(frozen=True)
class Light:
    """A directional light plus ambient: ``I = ambient + diffuse · max(0, n·l)``.

    Attributes
    ----------
    direction : (3,) float64
        World-space direction *towards* the light (normalised on construction).
    ambient : float
        Light every surface receives (0.35: the side away from the light keeps
        about a third of its colour).
    diffuse : float or None
        Scale of the Lambert term; None means ``1 - ambient``, so a surface
        facing the light shows its texture at full brightness.
    """

    direction: np.ndarray = field(default_factory=lambda: np.array([-1.0, 1.0, 1.0]))
    ambient: float = 0.35
    diffuse: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "direction", _unit(self.direction))
        if not 0.0 <= self.ambient <= 1.0:
            raise ValueError("ambient must be in [0, 1]")

    @property
    def diffuse_scale(self) -> float:
        return 1.0 - self.ambient if self.diffuse is None else float(self.diffuse)


# Upper front-left as seen from a camera on +z looking down -z (the picture's camera).
DEFAULT_LIGHT = Light()


@dataclass(frozen=True)
class GroundShadow:
    """A soft shadow of the shadow-casting meshes on the ground plane ``y = ground``.

    The meshes are projected onto the plane along the light direction,
    rasterised at half resolution and blurred (Gaussian, sigma = ``softness``
    × image height). A *level* camera sees the ground edge-on, so for cameras
    whose view direction is within 5 degrees of horizontal the ground is drawn
    folded towards the camera: distance behind the character becomes height
    on screen, times ``fold`` (the usual drop-shadow convention when
    compositing over a picture taken from eye level).

    Attributes
    ----------
    ground : float
        World y of the ground (metres), e.g. the lowest point of the character.
    strength : float
        Darkening at the centre of the shadow, in [0, 1].
    softness : float
        Blur sigma as a fraction of the image height.
    fold : float
        Screen height per unit of depth for level cameras (0: no fold).
    """

    ground: float
    strength: float = 0.45
    softness: float = 0.012
    fold: float = 0.25

    def __post_init__(self) -> None:
        if not 0.0 <= self.strength <= 1.0:
            raise ValueError("shadow strength must be in [0, 1]")
        if self.softness < 0:
            raise ValueError("shadow softness must be >= 0")


@dataclass(frozen=True, eq=False)
class RasterMesh:
    """One triangle mesh with its surface, in world space.

    Attributes
    ----------
    points : (V, 3) float64
        World-space points (metres).
    faces : (F, 3) int64
        Counter-clockwise (right-handed) triangles, indices into ``points``.
    uv : (V, 2) or (F, 3, 2) float32, optional
        Texture coordinates per vertex or per face corner (USD ``st``).
    texture : (H, W, 3) float32, optional
        Linear RGB texture (needs ``uv``); a 4th channel is dropped.
    color : (3,), (V, 3) or (F, 3, 3) float32
        Linear RGB colour (constant, per vertex or per face corner), used when
        there is no texture. Default: 18 % grey (USD's diffuseColor default).
    double_sided : bool
        False: back-facing triangles are culled (USD's ``doubleSided`` default).
    lit : bool
        False: the colour is shown as is (an emissive card such as a plate).
    wrap : (str, str)
        Texture wrap in s and t: ``repeat``, ``clamp``, ``mirror`` or ``black``.
    casts_shadow : bool
        Whether the mesh casts the ground shadow.
    name : str
        For messages (e.g. the prim path).
    normals : (V, 3) float64, optional
        Unit vertex normals for the light; default: smooth normals of
        ``faces`` (pass a whole mesh's when this is one of its material parts).
    """

    points: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    color: np.ndarray | None = None
    double_sided: bool = False
    lit: bool = True
    wrap: tuple[str, str] = ("repeat", "repeat")
    casts_shadow: bool = True
    name: str = ""
    normals: np.ndarray | None = None

    def __post_init__(self) -> None:
        what = self.name or "mesh"
        pts = np.ascontiguousarray(self.points, dtype=np.float64)
        faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"{what}: points must have shape (V, 3)")
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"{what}: faces must have shape (F, 3)")
        if faces.size and (faces.min() < 0 or faces.max() >= len(pts)):
            raise ValueError(f"{what}: a face index is out of range")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "faces", faces)
        nv, nf = len(pts), len(faces)
        if self.uv is not None:
            uv = np.ascontiguousarray(self.uv, dtype=np.float32)
            if uv.shape not in ((nv, 2), (nf, 3, 2)):
                raise ValueError(f"{what}: uv must be (V, 2) or (F, 3, 2), got {uv.shape}")
            object.__setattr__(self, "uv", uv)
        if self.texture is not None:
            tex = np.asarray(self.texture, dtype=np.float32)
            if tex.ndim != 3 or tex.shape[2] not in (3, 4) or self.uv is None:
                raise ValueError(f"{what}: a texture must be (H, W, 3) and needs uv")
            object.__setattr__(self, "texture", np.ascontiguousarray(tex[..., :3]))
        color = np.array([0.18, 0.18, 0.18]) if self.color is None else self.color
        color = np.ascontiguousarray(color, dtype=np.float32)
        if color.shape not in ((3,), (nv, 3), (nf, 3, 3)):
            raise ValueError(f"{what}: color must be (3,), (V, 3) or (F, 3, 3)")
        object.__setattr__(self, "color", color)
        if self.normals is not None:
            normals = np.ascontiguousarray(self.normals, dtype=np.float64)
            if normals.shape != pts.shape:
                raise ValueError(f"{what}: normals must be (V, 3) like points")
            object.__setattr__(self, "normals", normals)
        for w in self.wrap:
            if w not in _WRAP_BORDER:
                raise ValueError(f"unknown texture wrap {w!r}; use one of {sorted(_WRAP_BORDER)}")

    def corner_uv(self) -> np.ndarray:
        """(F, 3, 2) float32 texture coordinates per face corner (zeros without uv)."""
        if self.uv is None:
            return np.zeros((len(self.faces), 3, 2), np.float32)
        return self.uv if self.uv.ndim == 3 else self.uv[self.faces]

    def corner_color(self) -> np.ndarray:
        """(F, 3, 3) float32 linear colour per face corner."""
        c = self.color
        assert c is not None  # __post_init__ fills the default
        if c.ndim == 1:
            return np.broadcast_to(c, (len(self.faces), 3, 3))
        return c if c.ndim == 3 else c[self.faces]


@dataclass(frozen=True, eq=False)
class RenderResult:
    """A rendered frame.

    Attributes
    ----------
    rgba : (H, W, 4) float32
        Linear, premultiplied RGBA composited over the background (alpha 0
        where neither geometry, shadow nor background is).
    alpha : (H, W) float32
        Coverage of the geometry alone, in [0, 1] (antialiased).
    samples : int
        Supersampling factor per axis the frame was rendered with.
    triangle_mesh : (F_total,) int32
        Mesh index of each triangle of the concatenated triangle list that
        the z-buffer indexes (meshes in the order given).
    keys : (h · w,) int64
        The packed z-buffer keys (see :func:`usdanim.render.raster.zbuffer`)
        of the sample rectangle ``window``; every other sample is empty.
    window : (x0, y0, x1, y1)
        That rectangle, in samples (end exclusive).
    """

    rgba: np.ndarray
    alpha: np.ndarray
    samples: int
    triangle_mesh: np.ndarray
    keys: np.ndarray
    window: tuple[int, int, int, int]

    @property
    def zbuffer(self) -> np.ndarray:
        """(samples·H · samples·W,) int64: the packed z-buffer of the whole frame."""
        h, w = self.alpha.shape
        sw, sh = w * self.samples, h * self.samples
        x0, y0, x1, y1 = self.window
        if (x0, y0, x1, y1) == (0, 0, sw, sh):
            return self.keys
        full = np.full((sh, sw), EMPTY, dtype=np.int64)
        full[y0:y1, x0:x1] = self.keys.reshape(y1 - y0, x1 - x0)
        return full.reshape(-1)

    @property
    def fragments(self) -> Fragments:
        """Triangle index and depth per sample, ``(samples·H, samples·W)``."""
        h, w = self.alpha.shape
        return decode_zbuffer(self.zbuffer, w * self.samples, h * self.samples)


def sample_texture(
    texture: np.ndarray, s: np.ndarray, t: np.ndarray, wrap: tuple[str, str] = ("repeat", "repeat")
) -> np.ndarray:
    """Bilinear look-up of ``st`` coordinates (each (S,)) in an (H, W, C) texture → (S, C).

    Texel centres sit at ``((i + 0.5) / W, 1 - (j + 0.5) / H)``; outside [0, 1]
    the ``wrap`` modes of UsdUVTexture apply per axis.
    """
    import cv2

    h, w = texture.shape[:2]
    n = len(s)
    cols = 4096  # cv2 maps are images; keep them well inside its size limits
    rows = max(1, -(-n // cols))
    maps = [np.empty(rows * cols, np.float32) for _ in range(2)]
    inside = []  # per axis: samples whose 2 x 2 texels are inside
    for m, c, size, mode in ((maps[0], s, w, wrap[0]), (maps[1], 1.0 - np.asarray(t), h, wrap[1])):
        v = m[:n]
        np.multiply(np.asarray(c, dtype=np.float32), np.float32(size), out=v)
        v -= np.float32(0.5)
        if mode == "repeat":
            v += np.float32(0.5)
            if len(v) and not (v.min() >= 0 and v.max() < size):  # else np.mod is exact identity
                np.mod(v, size, out=v)
            v -= np.float32(0.5)
        elif mode == "clamp":
            np.clip(v, 0, size - 1, out=v)
        elif mode == "mirror":
            v += np.float32(0.5)
            np.mod(v, 2 * size, out=v)
            v[:] = np.where(v >= size, 2 * size - v, v)
            v -= np.float32(0.5)
        m[n:] = 0
        inside.append((v >= 1) & (v <= size - 2))  # a texel of margin around the 2 x 2 read
    interior = inside[0] & inside[1]  # samples any border mode reads alike
    border = getattr(cv2, "BORDER_" + _WRAP_BORDER[wrap[0] if wrap[0] == wrap[1] else "clamp"])
    image = np.ascontiguousarray(texture, dtype=np.float32)
    slow = border not in (cv2.BORDER_REPLICATE, cv2.BORDER_CONSTANT)
    if slow and n and interior.all():  # OpenCV's wrap/reflect borders are 4x slower
        border, slow = cv2.BORDER_REPLICATE, False
    out = cv2.remap(
        image,
        maps[0].reshape(rows, cols),
        maps[1].reshape(rows, cols),
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE if slow else border,
        borderValue=(0, 0, 0, 0),
    ).reshape(rows * cols, -1)[:n]
    if slow:  # the samples reading past the texture's edge again, with their border mode
        edge = np.flatnonzero(~interior)
        if len(edge):
            k = len(edge)
            er = max(1, -(-k // cols))
            em = [np.zeros(er * cols, np.float32) for _ in range(2)]
            for e, m in zip(em, maps, strict=True):
                e[:k] = m[edge]
            out[edge] = cv2.remap(
                image,
                em[0].reshape(er, cols),
                em[1].reshape(er, cols),
                interpolation=cv2.INTER_LINEAR,
                borderMode=border,
                borderValue=(0, 0, 0, 0),
            ).reshape(er * cols, -1)[:k]
    return out


def _view_direction(world_to_clip: np.ndarray) -> np.ndarray:
    """The camera's world-space view direction (towards increasing depth)."""
    inv = np.linalg.inv(world_to_clip)
    near = np.array([0.0, 0.0, -1.0, 1.0]) @ inv
    far = np.array([0.0, 0.0, 1.0, 1.0]) @ inv
    return _unit(far[:3] / far[3] - near[:3] / near[3])


def _ground_points(points, shadow: GroundShadow, light, world_to_clip) -> np.ndarray | None:
    """Points projected along the light onto ``y = ground`` (folded for level cameras)."""
    if light[1] <= 1e-3:  # light at or below the horizon: no ground shadow
        return None
    q = points - np.outer((points[:, 1] - shadow.ground) / light[1], light)
    q[:, 1] = shadow.ground
    view = _view_direction(world_to_clip)
    if abs(view[1]) < np.sin(np.radians(5.0)) and shadow.fold > 0:
        horizontal = _unit([view[0], 0.0, view[2]])
        depth = (q - np.median(points, axis=0)) @ horizontal  # > 0: behind the character
        q = q - np.outer(depth, horizontal)
        q[:, 1] += depth * shadow.fold
    return q


def shadow_mask(
    meshes: Sequence[RasterMesh],
    shadow: GroundShadow,
    light: Light,
    world_to_clip: np.ndarray,
    width: int,
    height: int,
) -> np.ndarray:
    """(H, W) float32 darkening in [0, strength] by the ground shadow (:class:`GroundShadow`)."""
    import cv2

    hw, hh = max(1, width // 2), max(1, height // 2)
    pts, faces, off = [], [], 0
    for m in meshes:
        if m.casts_shadow and len(m.faces):
            q = _ground_points(m.points, shadow, light.direction, world_to_clip)
            if q is not None:
                pts.append(q)
                faces.append(m.faces + off)
                off += len(q)
    if not pts:
        return np.zeros((height, width), np.float32)
    xy, z, w = project(np.concatenate(pts), world_to_clip, hw, hh)
    keys = zbuffer(xy, np.clip(z, -1, 1), np.concatenate(faces), hw, hh, w=w)
    mask = (keys != EMPTY).astype(np.float32).reshape(hh, hw)
    sigma = shadow.softness * hh
    if sigma > 0.3:
        mask = cv2.GaussianBlur(mask, (0, 0), sigma)
    mask = cv2.resize(mask, (width, height), interpolation=cv2.INTER_LINEAR)
    return np.clip(mask, 0, 1) * np.float32(shadow.strength)


def render(
    meshes: Sequence[RasterMesh],
    world_to_clip: np.ndarray,
    width: int,
    height: int,
    *,
    light: Light | None = DEFAULT_LIGHT,
    samples: int = 2,
    background: np.ndarray | None = None,
    shadow: GroundShadow | None = None,
    static: StaticLayer | None = None,
) -> RenderResult:
    """Render meshes through a camera into linear, premultiplied RGBA.

    Parameters
    ----------
    meshes
        World-space meshes; they share one z-buffer.
    world_to_clip : (4, 4) float
        Row-vector world → OpenGL clip matrix (orthographic or perspective).
    width, height : int
        Output size in pixels.
    light
        Directional + ambient light; None renders every mesh unlit.
    samples
        Supersampling factor per axis (1: no antialiasing; 2: 4 samples per
        pixel); lowered when the frame would exceed :data:`MAX_SAMPLES` samples.
    background : (H, W, 3) or (H, W, 4) float32, optional
        Linear RGB (opaque) or premultiplied RGBA image behind the geometry;
        None: transparent.
    shadow
        Ground shadow (needs a light): darkens an opaque background, or is
        black and partly transparent over a transparent one.
    static
        The meshes that do not move (by position in ``meshes``) and their cache:
        drawn once per camera, size and light, then only the others are drawn and
        the pixels they touch recomputed - the same pixels as without it.
    """
    if width < 1 or height < 1:
        raise ValueError("image size must be at least 1x1")
    if samples < 1:
        raise ValueError("samples must be >= 1")
    m = np.asarray(world_to_clip, dtype=np.float64)
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise ValueError("world_to_clip must be a finite 4x4 matrix")
    while samples > 1 and (width * samples) * (height * samples) > MAX_SAMPLES:
        samples -= 1  # bound the memory of the sample buffers (~40 bytes per sample)
    sw, sh = width * samples, height * samples
    offsets = np.cumsum([0] + [len(x.faces) for x in meshes]).astype(np.int64)
    voff = np.cumsum([0] + [len(x.points) for x in meshes])
    tri_mesh = np.repeat(np.arange(len(meshes), dtype=np.int32), np.diff(offsets))
    if offsets[-1]:
        points = np.concatenate([x.points for x in meshes])
        faces = np.concatenate([x.faces + voff[i] for i, x in enumerate(meshes)])
    else:
        points, faces = np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    xy, z, w = project(points, m, sw, sh)
    cull = np.repeat([not x.double_sided for x in meshes], np.diff(offsets)).astype(bool)
    perspective = not np.allclose(w, 1.0)
    args = (sw, samples, meshes, offsets, xy, w, faces, light, perspective)
    if static is not None and static.indices:
        keys, fg = static.frame(m, z, cull, sh, args)
        window = (0, 0, sw, sh)
    else:
        # Only the samples the triangles' boxes reach are z-buffered and shaded.
        keys, window = zbuffer_window(
            xy, z, faces, sw, sh, w=w, cull_back=cull, crop=True, align=samples
        )
        fg = _shade(keys, window, *args)
    px0, py0, px1, py1 = (v // samples for v in window)
    fg = fg.reshape(py1 - py0, px1 - px0, 4)

    bg_rgb: np.ndarray
    bg_a: np.ndarray
    if background is None:
        bg_rgb = np.zeros((height, width, 3), np.float32)
        bg_a = np.zeros((height, width), np.float32)
        opaque_rgb = False
    else:
        bg = np.asarray(background, dtype=np.float32)
        if bg.ndim != 3 or bg.shape[:2] != (height, width) or bg.shape[2] not in (3, 4):
            raise ValueError(f"background must be ({height}, {width}, 3 or 4), got {bg.shape}")
        bg_rgb = bg[..., :3]
        bg_a = np.ones((height, width), np.float32) if bg.shape[2] == 3 else bg[..., 3]
        opaque_rgb = bg.shape[2] == 3  # bg_rgb is bg, bg_a is 1
    if shadow is not None and light is not None and offsets[-1]:
        opaque_rgb = False
        # The shadow is a black layer of alpha s laid over the background ("over").
        s = shadow_mask(meshes, shadow, light, m, width, height)
        bg_rgb = bg_rgb * (1.0 - s)[..., None]
        bg_a = s + (1.0 - s) * bg_a
    # Outside the window nothing is drawn: the background as it is.
    rgba = np.empty((height, width, 4), np.float32)
    if opaque_rgb:
        import cv2

        cv2.cvtColor(np.ascontiguousarray(bg_rgb), cv2.COLOR_RGB2RGBA, dst=rgba)  # alpha 1
    else:
        rgba[..., :3] = bg_rgb
        rgba[..., 3] = bg_a
    alpha = np.zeros((height, width), np.float32)
    if fg.size:
        inside = (slice(py0, py1), slice(px0, px1))
        a = fg[..., 3]
        alpha[inside] = a
        rest = 1.0 - a
        rgba[inside + (slice(0, 3),)] = fg[..., :3] + rest[..., None] * bg_rgb[inside]
        rgba[inside + (3,)] = a + rest * bg_a[inside]
    return RenderResult(rgba, alpha, samples, tri_mesh, keys, window)


class StaticLayer:
    """The part of a frame made by meshes that do not move, computed once (a cache).

    ``indices`` are the static meshes' positions in the ``meshes`` given to
    :func:`render`; the caller promises their points stay the same. The layer
    keeps their z-buffer keys and shaded samples for one camera matrix, size,
    sample count and light (recomputed when any of these or the mesh sizes
    change). A frame then z-buffers only the other meshes, takes the nearer key
    per sample, and recomputes just the pixels those meshes cover; every other
    pixel is the static frame's. Each sample's colour depends only on its own
    triangle and the z-buffer is a per-sample minimum, and a pixel sums its
    samples in the same order, so the frame equals a full render bit for bit.
    """

    def __init__(self, indices: Sequence[int]) -> None:
        self.indices = tuple(sorted(set(int(i) for i in indices)))
        self._state: tuple | None = None
        self._lock = threading.Lock()  # frames drawn in several threads share the cache
        self.builds = 0  # how often the static part was drawn (for tests and benchmarks)

    def frame(self, m, z, cull, sh, args) -> tuple[np.ndarray, np.ndarray]:
        """(keys, (H·W, 4) fg) of the whole frame, as zbuffer + :func:`_shade` would give."""
        sw, samples, meshes, offsets, xy, w, faces, light, perspective = args
        counts = np.diff(offsets)
        is_static = np.zeros(len(meshes), bool)
        is_static[[i for i in self.indices if i < len(meshes)]] = True
        tri_static = np.repeat(is_static, counts)
        lamp = None if light is None else (light.direction.tobytes(), light.ambient, light.diffuse)
        state = (m.tobytes(), sw, sh, lamp, tuple(counts), tuple(is_static), perspective)
        with self._lock:
            if state != self._state:
                self._build(m, z, cull, args, tri_static, sh)
                self._state = state
            static_keys, static_fg, static_rgb = self._keys, self._fg, self._rgb
        dyn = np.flatnonzero(~tri_static)
        dkeys = zbuffer(xy, z, faces[dyn], sw, sh, w=w, cull_back=cull[dyn])
        covered = np.flatnonzero(dkeys != EMPTY)
        keys = static_keys.copy()
        if not len(covered):
            return keys, static_fg.copy()
        dk = dkeys[covered]
        dk = (dk & ~np.int64(0xFFFFFF)) | dyn[dk & 0xFFFFFF]  # back to the triangle's index
        keys[covered] = np.minimum(dk, keys[covered])
        # Every sample of every pixel a moving triangle covers, in ascending order.
        width = sw // samples
        ys, xs = np.divmod(covered, sw)
        touched = np.unique((ys // samples) * width + xs // samples)
        py, px = np.divmod(touched, width)
        sub = np.arange(samples)
        rows = (py[:, None] * samples + sub[None, :]) * sw  # (P, s) sample rows
        cols = px[:, None] * samples + sub[None, :]  # (P, s) sample columns
        near = (rows[:, :, None] + cols[:, None, :]).reshape(-1)
        near.sort()
        idx = near[keys[near] != EMPTY]
        moving = ~tri_static[keys[idx] & 0xFFFFFF]
        rgb = static_rgb[:, idx]
        if moving.any():
            rgb[:, moving] = _sample_colors(keys, idx[moving], *args)
        fg = static_fg.copy()
        fg[touched] = _box(idx, rgb, sw, samples, sh)[touched]
        return keys, fg

    def _build(self, m, z, cull, args, tri_static, sh) -> None:
        sw, samples, meshes, offsets, xy, w, faces, light, perspective = args
        still = np.flatnonzero(tri_static)
        keys = zbuffer(xy, z, faces[still], sw, sh, w=w, cull_back=cull[still])
        hit = keys != EMPTY
        keys[hit] = (keys[hit] & ~np.int64(0xFFFFFF)) | still[keys[hit] & 0xFFFFFF]
        idx = np.flatnonzero(hit)
        rgb = _sample_colors(keys, idx, *args)
        self._rgb = np.zeros((3, len(keys)), np.float32)
        self._rgb[:, idx] = rgb
        self._keys = keys
        self._fg = _box(idx, rgb, sw, samples, sh)
        self.builds += 1


def _corner_intensity(mesh: RasterMesh, light: Light | None, front: np.ndarray) -> np.ndarray:
    """(F, 3) float32 Lambert + ambient light at each face corner (Gouraud)."""
    if light is None or not mesh.lit:
        return np.ones((len(mesh.faces), 3), np.float32)
    normals = mesh.normals if mesh.normals is not None else vertex_normals(mesh.points, mesh.faces)
    nl = normals @ light.direction
    amb, dif = light.ambient, light.diffuse_scale
    i_front = (amb + dif * np.maximum(nl, 0.0)).astype(np.float32)[mesh.faces]
    i_back = (amb + dif * np.maximum(-nl, 0.0)).astype(np.float32)[mesh.faces]
    return np.where(front[:, None], i_front, i_back)  # seen from behind: the other side's normal


# Rows of the per-triangle table gathered for every visible sample.
_X0, _Y0, _M, _IW, _ST, _LIGHT, _RGB = 0, 1, 2, 6, 9, 15, 18


def _shade(keys, window, sw, samples, meshes, offsets, xy, w, faces, light,
           perspective) -> np.ndarray:  # fmt: skip
    """(h·w, 4) premultiplied linear RGBA of the pixels of the sample ``window`` whose
    ``keys`` are given: visible samples shaded and box-filtered."""
    x0, y0, x1, y1 = window
    hit = keys != EMPTY
    idx = np.flatnonzero(hit)
    # rows and columns without an integer division: a row's hits are consecutive in idx
    counts = hit.reshape(y1 - y0, x1 - x0).sum(axis=1)
    ys = np.repeat(np.arange(y0, y1, dtype=np.int64), counts)
    xs = idx - (ys - y0) * (x1 - x0) + x0
    rgb = _sample_colors(keys, idx, (ys, xs), samples, meshes, offsets, xy, w, faces, light,
                         perspective)  # fmt: skip
    return _box_window(hit, rgb, x1 - x0, y1 - y0, samples)


def _box_window(hit, rgb, ww, wh, samples) -> np.ndarray:
    """(wh/s · ww/s, 4) pixels of a window of samples: each pixel the mean of its s x s
    samples (``rgb`` (3, n) of the ``hit`` ones, row-major), summed in float64 in sample
    order as :func:`_box` does, so both give the same float32 bits."""
    ph, pw = wh // samples, ww // samples
    out = np.empty((ph * pw, 4), np.float32)
    if not ph * pw:
        return out
    scale = 1.0 / (samples * samples)
    cover = hit.reshape(ph, samples, pw, samples)
    count = np.zeros((ph, pw), np.int16)
    for sy in range(samples):
        for sx in range(samples):
            count += cover[:, sy, :, sx]
    out[:, 3] = (count * np.float32(scale)).reshape(-1)  # small integers / s²: exact
    idx = np.flatnonzero(hit)
    dense = np.zeros(wh * ww, np.float32)
    cells = dense.reshape(ph, samples, pw, samples)
    acc = np.empty((ph, pw), np.float64)
    for c in range(3):
        dense[idx] = rgb[c]
        acc[:] = cells[:, 0, :, 0]  # 0 + the first sample, exactly
        for k in range(1, samples * samples):
            acc += cells[:, k // samples, :, k % samples]
        acc *= scale
        out[:, c] = acc.reshape(-1)
    return out


def _box(idx, rgb, sw, samples, sh) -> np.ndarray:
    """(H·W, 4): every sample ``idx`` (ascending) adds 1/s² of its colour to its pixel."""
    width, height = sw // samples, sh // samples
    out = np.zeros((height * width, 4), np.float32)
    if not len(idx):
        return out
    ys, xs = np.divmod(idx, sw)
    pixel = (ys // samples) * width + xs // samples
    scale = 1.0 / (samples * samples)
    for c in range(3):
        out[:, c] = np.bincount(pixel, weights=rgb[c], minlength=height * width) * scale
    out[:, 3] = np.bincount(pixel, minlength=height * width) * scale
    return out


def _sample_colors(keys, idx, grid, samples, meshes, offsets, xy, w, faces, light,
                   perspective) -> np.ndarray:  # fmt: skip
    """(3, len(idx)) float32 lit linear colour of the visible samples ``idx``; each sample's
    value depends only on its own triangle and position (the static cache relies on it).

    ``grid`` is the row length of the sample grid ``keys`` and ``idx`` index, or
    ``(ys, xs)``: the grid rows and columns of the samples ``idx``."""
    rgb = np.empty((3, len(idx)), np.float32)
    if not len(idx):
        return rgb
    t = (keys[idx] & 0xFFFFFF).astype(np.intp)
    # One column per triangle (rows: x0, y0, 4 inverse-edge coefficients, 1/w per corner,
    # st per corner, light per corner, colour per corner); a row gathered per sample.
    p = xy[faces]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    den = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    front = den < 0
    den = np.where(den == 0, 1.0, den)
    untextured = any(x.texture is None for x in meshes)
    table = np.empty((_RGB + (9 if untextured else 0), len(faces)), np.float32)
    table[_X0], table[_Y0] = p[:, 0, 0], p[:, 0, 1]
    table[_M : _M + 4] = [e2[:, 1] / den, -e2[:, 0] / den, -e1[:, 1] / den, e1[:, 0] / den]
    table[_IW : _IW + 3] = (1.0 / w[faces]).T
    for i, mesh in enumerate(meshes):
        cols = slice(offsets[i], offsets[i + 1])
        table[_ST : _ST + 6, cols] = mesh.corner_uv().reshape(-1, 6).T
        table[_LIGHT : _LIGHT + 3, cols] = _corner_intensity(mesh, light, front[cols]).T
        if untextured:
            table[_RGB : _RGB + 9, cols] = mesh.corner_color().reshape(-1, 9).T

    if isinstance(grid, tuple):
        ys, xs = grid
    else:
        ys, xs = np.divmod(idx, grid)
    # The arithmetic below is in float32, in place where that gives the same roundings.
    half = np.float32(0.5)
    px = xs.astype(np.float32)
    px += half
    px -= table[_X0][t]
    py = ys.astype(np.float32)
    py += half
    py -= table[_Y0][t]
    b1 = table[_M][t]
    b1 *= px
    b1 += table[_M + 1][t] * py
    b2 = table[_M + 2][t]
    b2 *= px
    b2 += table[_M + 3][t] * py
    del px, py
    b0 = np.float32(1.0) - b1
    b0 -= b2
    bary = (b0, b1, b2)
    if perspective:  # attributes are affine in 3D, weight by 1/w
        for k, b in enumerate(bary):
            b *= table[_IW + k][t]
        norm = b0 + b1
        norm += b2
        np.divide(np.float32(1.0), norm, out=norm)
        for b in bary:
            b *= norm
        del norm

    def interp(row: int, stride: int, sel) -> np.ndarray:
        """b0·a0 + b1·a1 + b2·a2 of the attribute ``row`` (corners ``stride`` apart)."""
        tt = t if sel is None else t[sel]
        out = table[row][tt]
        out *= bary[0] if sel is None else bary[0][sel]
        for k in (1, 2):
            term = table[row + k * stride][tt]
            term *= bary[k] if sel is None else bary[k][sel]
            out += term
        return out

    sample_mesh = np.searchsorted(offsets, t, side="right") - 1 if len(meshes) > 1 else None
    for i, mesh in enumerate(meshes):
        sel = None if sample_mesh is None else np.flatnonzero(sample_mesh == i)
        if sel is not None and not len(sel):
            continue
        if mesh.texture is not None:
            s_, t_ = interp(_ST, 2, sel), interp(_ST + 1, 2, sel)
            texel = sample_texture(mesh.texture, s_, t_, mesh.wrap).T
            if sel is None:
                rgb[:] = texel
            else:
                rgb[:, sel] = texel
        else:
            for c in range(3):
                if sel is None:
                    rgb[c] = interp(_RGB + c, 3, None)
                else:
                    rgb[c, sel] = interp(_RGB + c, 3, sel)
    rgb *= interp(_LIGHT, 1, None)
    return rgb
