"""Step 8 (paper section 4.5, "Lost Texture Completion"): the fitted character's texture.

The picture is the only source of colour. Every vertex's texture coordinate
is its fitted projection: the pixel of the picture it lies on, seen through
the picture camera (orthographic, so depth plays no part).

The atlas
---------
One RGB image, at the picture's working resolution (one texel = one picture
pixel), made of up to three panels side by side, each the picture crop
``crop = (x0, y0, w, h)`` (the character's bounding box, grown to hold every
projected vertex, plus a margin of ``pad`` pixels) or a part of it:

====== ============================ =================================================
panel  atlas texels                 content
====== ============================ =================================================
front  ``[0, w) x [0, h)``          the picture, with the silhouette band re-coloured
back   ``[w, 2w) x [0, h)``         a copy of the front panel (the mirror, see below)
head   ``[2w, 2w+hw) x [0, hh)``    the back of the head: the head's outline colours
                                    (hair) extended over the head's whole projection
hidden the next ``w`` columns       the front panel, but where a part lies behind
                                    another in the picture, filled from that part's
                                    own visible pixels (see below)
====== ============================ =================================================

The back panel is the front panel except over the *drawn head* (the head
faces' projection plus the cut-out inside its smallest enclosing circle: the
chin and jaw that the fit covers with neck faces): there it holds the back of
the head too, so no back face shows the drawn face.

Parts behind parts
------------------
Where one part lies in front of another in the picture (an arm over the
torso), the picture's pixels are the front part's. The front faces are
z-buffered in the picture camera (:func:`hidden_faces`, our raster); a front
face more than ``occlusion`` (a fraction of the mesh's size) behind the visible
surface reads the *hidden* panel, in which the pixels under the parts in front
(grown by ``hidden_grow`` over their outline's ink) take the colour of the
nearest visible interior pixel of the hidden face's own body part (the
``parts`` labels, the fit's dominant skin joints; else connected components).
A side face whose nearest front vertex lies there is hidden with it. A hidden
part with no visible pixel of its own keeps the picture.

The head panel covers the picture rectangle of the head's projection (plus
``pad``); the texels below it in its column repeat its last row. Without a
head mask there is no head panel.

UVs are **face-varying** (one per face corner, ``primvars:st`` with
``faceVarying`` interpolation and indices): a vertex on the edge between a
front and a back face, the usual case on the silhouette, has one texture
coordinate in the front panel and another in the back (or head) panel. Each
face reads one panel, chosen by :attr:`TextureAtlas.face_panel`:

- *front* (0): faces facing the camera (projected normal ``z >= 0``, or the
  ``front`` array given);
- *head* (2): faces facing away whose corners are mostly (2 of 3) head
  vertices;
- *back* (1): the other faces facing away;
- *hidden* (3): front faces behind another part in the picture.

What "mirrored" means
---------------------
The back of the character carries the front picture *at the same projection*:
a back face at world ``(x, y)`` shows the picture's colour at the pixel
``(x, y)`` projects to, exactly like the front face in front of it. Seen from
behind (a camera at -z looking +z, world +x on its left), the back therefore
shows the front picture flipped left to right -- the drawing as seen through
the paper. It is *not* mirrored about the body's centre line: the character's
right side stays on its right. ``tests/test_fit_texture.py`` renders the back
view with our raster and compares it with ``numpy.fliplr(picture)``.

The back of the head (paper: "the backside of head part is usually hair, so
we complete it by extend the boundary of the front side of head part")
-----------------------------------------------------------------------------
The head's region ``Hd`` is the projection of the head faces (rasterised). Its
*outline ring* is the part of ``Hd`` inside the cut-out within ``band +
ring`` pixels of the character's outline (``ring = hair_ring * sqrt(area of
Hd)``): at the top and sides of a head seen from the front, that is hair. Every
texel of the head panel takes the colour of its nearest ring pixel (a
Euclidean distance transform with labels), the result is blurred lightly
(Gaussian, ``sigma = hair_blur * sqrt(area)``), and the ring's own texels are
put back unblurred. If the head does not touch the outline (a figure with its
hands over its head), the ring is the head region's own boundary instead.

Sides: colour from the nearest front texels along the surface
-------------------------------------------------------------
A face nearly edge-on to the picture camera (a limb's side, a foot's sole or
top, the rim of the head) covers a sliver of the picture, so its own
projection stretches that sliver (the outline's ink, the band's fill) along
the depth: stripes and slabs as soon as it turns to the viewer. Such *side*
faces (|n_z| of the world normal below ``side_cos``) keep their panel, but
each corner reads the picture at the projection of its nearest vertex along
the surface (Dijkstra over the mesh edges, metres) that belongs to a face
turned clearly towards or away from the camera: the colour of the front just
inside the outline, continued around the side.

Reducing the stretching at the silhouette (the paper's limitation)
------------------------------------------------------------------
Near the outline the fitted mesh turns edge-on: a thin sliver of picture
pixels is spread over the whole side of a limb, and those pixels are the
worst of the picture (anti-aliased or mis-cut edge pixels mixed with the
background; vertices a fraction of a pixel outside the cut-out read the
background itself). So the front panel is the picture with every texel
closer than ``band`` pixels to the outline (and every texel outside the
cut-out, up to the panel's edge) replaced by the colour of its nearest
*interior* pixel -- one more than ``band`` pixels inside the outline. The
edge-on triangles then show the colour of the character just inside its
outline, constant across the band, and no triangle (nor its bilinear
footprint, nor the seam between panels: each panel is filled to its edges and
every UV lies at least ``pad`` texels inside it) can read the background.
Parts thinner than ``2 * band`` (the lines of a stick figure) would vanish
under that erosion, so their centre line (the ridge of the distance to the
background) counts as interior too.

Conventions: picture pixels x right, y down, origin at the top-left corner,
pixel centres at +0.5; texture coordinates are USD's ``st``: ``s`` right,
``t`` *up*, texel ``(i, j)`` (column, row from the top) centred at
``((i + 0.5) / W, 1 - (j + 0.5) / H)`` -- what UsdUVTexture and our raster read.
Colours stay in the picture's working space (sRGB-encoded float32 in [0, 1]);
the material reads the file with ``sourceColorSpace = sRGB``.

Hand-written rather than a library call: the atlas layout and the choice of
which pixels count as interior are ours; the filling itself is OpenCV's
distance transform and Gaussian blur.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from usdanim.camera import PictureCamera
from usdanim.fit.raster import triangle_mask
from usdanim.skeleton import Skeleton

if TYPE_CHECKING:
    from usdanim.template.model import Template

__all__ = [
    "body_texture",
    "FRONT",
    "BACK",
    "HEAD_BACK",
    "HIDDEN",
    "PANEL_NAMES",
    "TextureOptions",
    "Panel",
    "TextureAtlas",
    "default_band",
    "face_front",
    "hidden_faces",
    "head_vertex_mask",
    "interior_core",
    "extend_interior",
    "build_texture",
]

#: Panel indices of :attr:`TextureAtlas.face_panel`.
FRONT, BACK, HEAD_BACK, HIDDEN = 0, 1, 2, 3
PANEL_NAMES = ("front", "back", "head_back", "hidden")


def default_band(size: tuple[int, int]) -> float:
    """Default silhouette band (pixels) for a picture of ``size`` = (width, height).

    2 px up to an 800-px picture, then 0.25 % of the longer side (5 px at 2048):
    the width over which a cut-out's edge pixels mix character and background.
    """
    return max(2.0, 0.0025 * max(size))


@dataclass(frozen=True)
class TextureOptions:
    """Options of :func:`build_texture` (lengths in picture pixels).

    Attributes
    ----------
    band
        Width of the silhouette band whose texels are replaced by interior
        colours; None: :func:`default_band` of the picture size. 0 keeps the
        picture as is inside the cut-out (only the outside is filled).
    pad
        Margin around the crop and the head panel, texels; None: ``ceil(band) + 2``.
    hair_ring
        Width of the head's outline ring, as a fraction of the square root of
        the head region's area (0.1: about a fifth of a round head's radius).
    hair_blur
        Sigma of the blur of the back of the head, same unit.
    side_cos
        A face whose world normal is more than ``acos(side_cos)`` from the
        view axis (|n_z| below it: about 70 degrees) is a *side* face: its
        corners read the picture at their nearest (along the surface) vertex
        of a face turned towards or away from the camera, not at their own
        projection (see the module notes). 0: no side faces.
    occlusion
        Depth gap, as a fraction of the mesh's longest bounding-box side, by
        which another surface must lie nearer the camera than a front face for
        that face to count as hidden behind it in the picture (see
        :func:`hidden_faces`). 0: no hidden panel.
    hidden_grow
        Pixels by which the picture area of the parts in front is grown before
        the hidden panel is filled from around it (their outline's ink);
        None: ``2 * band + 2``.
    """

    band: float | None = None
    pad: int | None = None
    hair_ring: float = 0.1
    hair_blur: float = 0.03
    side_cos: float = 0.34
    occlusion: float = 0.01
    hidden_grow: float | None = None

    def __post_init__(self) -> None:
        if self.band is not None and not (math.isfinite(self.band) and self.band >= 0):
            raise ValueError(f"band must be >= 0 pixels, got {self.band}")
        if self.pad is not None and (int(self.pad) != self.pad or self.pad < 1):
            raise ValueError(f"pad must be a whole number >= 1, got {self.pad}")
        if not (self.hair_ring > 0 and self.hair_blur >= 0):
            raise ValueError("hair_ring must be > 0 and hair_blur >= 0")
        if not 0 <= self.side_cos < 1:
            raise ValueError(f"side_cos must be in [0, 1), got {self.side_cos}")
        if not (math.isfinite(self.occlusion) and self.occlusion >= 0):
            raise ValueError(f"occlusion must be >= 0, got {self.occlusion}")
        if self.hidden_grow is not None and not (
            math.isfinite(self.hidden_grow) and self.hidden_grow >= 0
        ):
            raise ValueError(f"hidden_grow must be >= 0 pixels, got {self.hidden_grow}")


@dataclass(frozen=True)
class Panel:
    """One panel of the atlas.

    Attributes
    ----------
    name
        ``"front"``, ``"back"`` or ``"head_back"``.
    rect
        ``(x, y, w, h)`` in atlas texels (x right, y down from the top-left corner).
    origin
        Picture pixel ``(x, y)`` of the panel's top-left corner: picture pixel
        ``(u, v)`` is atlas texel position ``(x + u - origin_x, y + v - origin_y)``.
    """

    name: str
    rect: tuple[int, int, int, int]
    origin: tuple[int, int]


@dataclass(frozen=True, eq=False)
class TextureAtlas:
    """The character's texture and face-varying texture coordinates.

    Attributes
    ----------
    image : (Ha, Wa, 3) float32
        sRGB-encoded colours in [0, 1] (write it with
        :func:`usdanim.image.io.write_image`; PNG stores 8 bits).
    uv : (U, 2) float64
        USD ``st`` values (s right, t up, [0, 1]).
    uv_indices : (F, 3) int64
        Index into ``uv`` of each face corner (``primvars:st:indices``).
    face_panel : (F,) int8
        :data:`FRONT`, :data:`BACK` or :data:`HEAD_BACK` per face.
    panels : tuple of Panel
        Front, back and (when there is a head) head panels, in that order.
    crop : (x0, y0, w, h)
        The picture rectangle of the front and back panels, pixels (may reach
        outside the picture when vertices project outside it).
    band : float
        The silhouette band used, pixels.
    """

    image: np.ndarray
    uv: np.ndarray
    uv_indices: np.ndarray
    face_panel: np.ndarray
    panels: tuple[Panel, ...]
    crop: tuple[int, int, int, int]
    band: float

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the atlas image, texels."""
        return int(self.image.shape[1]), int(self.image.shape[0])

    def corner_uv(self) -> np.ndarray:
        """(F, 3, 2) ``st`` per face corner (what the raster's ``RasterMesh.uv`` takes)."""
        return self.uv[self.uv_indices]

    def panel(self, name: str) -> Panel | None:
        """The panel called ``name``, or None."""
        return next((p for p in self.panels if p.name == name), None)


# -- classification ------------------------------------------------------------


def face_front(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: True where a counter-clockwise triangle faces the camera (+z).

    ``points`` (V, 3) world (or (V, 2) projected x, y with y up), ``faces``
    (F, 3). Triangles seen exactly edge-on (zero projected area) count as front.
    """
    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    a, b, c = p[f[:, 0], :2], p[f[:, 1], :2], p[f[:, 2], :2]
    e1, e2 = b - a, c - a
    return (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) >= 0.0


def head_vertex_mask(
    skeleton: Skeleton,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    *,
    head: str | Sequence[str] = ("Head", "Neck1"),
    threshold: float = 0.5,
) -> np.ndarray:
    """(V,) bool: vertices whose skin weight on the head joint(s) and their
    descendants (a jaw, eyes, a head-top end joint) is at least ``threshold``.

    ``joint_indices``/``joint_weights`` are (V, K) as in :class:`Template`.
    The default includes CMU's upper neck (``Neck1``): seen from behind, hair
    covers the nape, and on a drawing with a big head the fit stretches the
    upper neck over the lower half of the drawn face (measured on ad_char1:
    with ``Head`` alone its mouth showed on the back). Names the skeleton
    lacks are ignored; ValueError if it has none of them.
    """
    names = [head] if isinstance(head, str) else list(head)
    index = {n: i for i, n in enumerate(skeleton.names)}
    roots = [index[n] for n in names if n in index]
    if not roots:
        raise ValueError(f"the skeleton has no joint named {' or '.join(names)}")
    inside = np.zeros(skeleton.n_joints, dtype=bool)
    inside[roots] = True
    parents = np.asarray(skeleton.parents)
    for j in range(skeleton.n_joints):  # parents come first (Skeleton's invariant)
        if parents[j] >= 0 and inside[parents[j]]:
            inside[j] = True
    idx = np.asarray(joint_indices, dtype=np.int64)
    w = np.asarray(joint_weights, dtype=np.float64)
    return (w * inside[idx]).sum(axis=1) >= threshold


def _side_faces(points: np.ndarray, faces: np.ndarray, side_cos: float) -> np.ndarray:
    """(F,) bool: faces whose unit world normal has |z| below ``side_cos``."""
    n = np.cross(
        points[faces[:, 1]] - points[faces[:, 0]], points[faces[:, 2]] - points[faces[:, 0]]
    )
    length = np.linalg.norm(n, axis=1)
    nz = np.abs(n[:, 2]) / np.where(length > 0, length, 1.0)
    return (nz < side_cos) & (length > 0)


def hidden_faces(
    points: np.ndarray,
    faces: np.ndarray,
    pixels: np.ndarray,
    front: np.ndarray,
    size: tuple[int, int],
    *,
    gap: float,
    test: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Which front faces lie behind another part of the mesh in the picture.

    ``points`` (V, 3) world metres (the picture camera looks down -z, so a
    larger z is nearer), ``pixels`` (V, 2) their projections on a grid of
    ``size`` = (width, height) pixels (x right, y down, centres at +0.5),
    ``front`` (F,) the faces turned to the camera. The front faces are
    z-buffered with :func:`usdanim.render.raster.rasterize` (orthographic: the
    depth is z); a front face is *hidden* when at the pixel of its centroid or
    of a point half-way from it to a corner the visible surface is more than
    ``gap`` metres nearer than the face's own plane there. Only the faces
    ``test`` (F,) bool (default all) are tested: faces nearly edge-on to the
    camera change depth by more than ``gap`` within a pixel, so the caller
    leaves them out.

    Returns ``hidden`` (F,) bool, ``covered`` (height, width) bool: the pixels
    where a hidden face lies more than ``gap`` behind the visible one, and two
    (height, width) int64 maps of face indices (-1: none): the visible front
    face and the nearest hidden face of each pixel.
    """
    from usdanim.render.raster import rasterize

    w, h = size
    hidden = np.zeros(len(faces), dtype=bool)
    covered = np.zeros((h, w), dtype=bool)
    front_tri = np.full((h, w), -1, dtype=np.int64)
    hidden_tri = np.full((h, w), -1, dtype=np.int64)
    sel = np.flatnonzero(front)
    if not len(sel):
        return hidden, covered, front_tri, hidden_tri
    test = np.ones(len(faces), dtype=bool) if test is None else np.asarray(test, dtype=bool)
    z = points[:, 2]
    span = max(float(z.max() - z.min()), 1e-12)
    zn = (float(z.max()) - z) / span * 1.8 - 0.9  # NDC depth: the nearest point at -0.9
    gap_n = gap / span * 1.8
    frag = rasterize(pixels, zn, faces[sel], w, h)
    first = frag.depth
    front_tri = np.where(frag.triangle >= 0, sel[np.maximum(frag.triangle, 0)], -1)
    bary = np.array([[2, 2, 2], [4, 1, 1], [1, 4, 1], [1, 1, 4]], dtype=np.float64) / 6.0
    corner = pixels[faces[sel]]  # (n, 3, 2)
    where = np.einsum("kc,fcd->fkd", bary, corner)
    ix = np.floor(where[..., 0]).astype(np.int64)
    iy = np.floor(where[..., 1]).astype(np.int64)
    # the face's own depth at that pixel's centre (its plane), where the raster's depth is
    e1, e2 = corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    det = np.where(np.abs(det) > 1e-12, det, 1e-12)
    q = np.stack([ix + 0.5, iy + 0.5], axis=-1) - corner[:, None, 0]
    b1 = (q[..., 0] * e2[:, None, 1] - q[..., 1] * e2[:, None, 0]) / det[:, None]
    b2 = (e1[:, None, 0] * q[..., 1] - e1[:, None, 1] * q[..., 0]) / det[:, None]
    zf = zn[faces[sel]]
    own = (
        zf[:, None, 0]
        + b1 * (zf[:, None, 1] - zf[:, None, 0])
        + b2 * (zf[:, None, 2] - zf[:, None, 0])
    )
    ok = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h) & test[sel][:, None]
    seen = np.full(ix.shape, np.inf)
    seen[ok] = first[iy[ok], ix[ok]]
    hid = (seen < own - gap_n).any(axis=1)
    hidden[sel[hid]] = True
    if hid.any():
        back = rasterize(pixels, zn, faces[sel[hid]], w, h)
        layer = back.depth
        covered = np.isfinite(layer) & (first < layer - gap_n)
        hidden_tri = np.where(back.triangle >= 0, sel[hid][np.maximum(back.triangle, 0)], -1)
    return hidden, covered, front_tri, hidden_tri


def _nearest_front_pixels(
    points: np.ndarray, faces: np.ndarray, side: np.ndarray, px: np.ndarray
) -> np.ndarray:
    """(V, 2) the projection of each vertex's nearest (along the mesh edges) non-side vertex.

    A non-side vertex is a corner of a face that is not a side face; vertices
    that reach none keep their own projection.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    out = px.copy()
    if not side.any():
        return out
    anchors = np.zeros(len(points), dtype=bool)
    anchors[faces[~side].ravel()] = True
    if not anchors.any():
        return out
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    length = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1) + 1e-12
    graph = coo_matrix((length, (edges[:, 0], edges[:, 1])), shape=(len(points),) * 2).tocsr()
    _, _, source = dijkstra(graph, directed=False, indices=np.flatnonzero(anchors),
                            min_only=True, return_predecessors=True)  # fmt: skip
    reached = source >= 0
    out[reached] = px[source[reached]]
    return out


# -- image operations -----------------------------------------------------------


def _distance_to_background(mask: np.ndarray) -> np.ndarray:
    """(h, w) float32 Euclidean distance of each mask pixel's centre to the nearest
    background pixel's centre (0 on the background, 1 on the boundary pixels)."""
    import cv2

    return cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def interior_core(mask: np.ndarray, band: float) -> np.ndarray:
    """(h, w) bool: the pixels of ``mask`` that count as interior for a ``band``.

    Pixels whose centre is more than ``band`` pixels inside the outline (the
    outline runs half a pixel outside the boundary pixels' centres), plus the
    centre line of parts too thin to have such pixels (see the module notes).
    With ``band = 0`` this is the mask itself.
    """
    import cv2

    m = np.asarray(mask, dtype=bool)
    if band <= 0:
        return m.copy()
    d = _distance_to_background(m)
    core = d > band + 0.5
    if core.any():
        to_core = cv2.distanceTransform((~core).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5)
        thin = m & (to_core > band + 1.5)
    else:
        thin = m
    if thin.any():
        ridge = d >= cv2.dilate(d, np.ones((3, 3), np.uint8))
        core |= thin & ridge
    return core


def _nearest_fill(image: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Every pixel takes the value of its nearest ``known`` pixel (``known`` non-empty)."""
    import cv2

    src = np.where(known, 0, 1).astype(np.uint8)  # the transform measures distance to zeros
    _, labels = cv2.distanceTransformWithLabels(
        src, cv2.DIST_L2, cv2.DIST_MASK_5, labelType=cv2.DIST_LABEL_PIXEL
    )
    lut = np.zeros((int(labels.max()) + 1, image.shape[2]), dtype=image.dtype)
    lut[labels[known]] = image[known]
    return lut[labels]


def extend_interior(rgb: np.ndarray, mask: np.ndarray, band: float) -> np.ndarray:
    """The picture with every non-interior pixel given its nearest interior colour.

    ``rgb`` (h, w, 3) float32, ``mask`` (h, w) bool (the cut-out); the interior
    is :func:`interior_core` of ``mask`` for ``band`` pixels. Pixels outside
    the cut-out are filled too, so the result holds no background colour.
    """
    core = interior_core(mask, band)
    if not core.any():
        raise ValueError("the cut-out mask is empty")
    out = _nearest_fill(np.asarray(rgb, dtype=np.float32), core)
    out[core] = rgb[core]
    return out


def _face_parts(faces: np.ndarray, n_vert: int, parts: np.ndarray | None) -> np.ndarray:
    """(F,) int part of each face: its first corner's entry of ``parts`` (V,), or
    without it the mesh's connected component (scipy)."""
    if parts is None:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
        graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vert, n_vert))
        _, parts = connected_components(graph, directed=False)
    return np.asarray(parts, dtype=np.int64)[faces[:, 0]]


def _drawn_head(region: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(h, w) bool: the drawn head, ``region`` (the head faces' projection) plus the
    cut-out inside its smallest enclosing circle (heads are round: the chin and jaw
    that the fit covers with neck faces)."""
    import cv2

    ys, xs = np.nonzero(region)
    (cx, cy), r = cv2.minEnclosingCircle(np.column_stack([xs, ys]).astype(np.float32))
    v, u = np.mgrid[0 : region.shape[0], 0 : region.shape[1]]
    return region | (mask & ((u - cx) ** 2 + (v - cy) ** 2 <= r * r))


def _head_panel(
    front: np.ndarray,
    depth: np.ndarray,
    head_region: np.ndarray,
    band: float,
    options: TextureOptions,
) -> np.ndarray:
    """The back of the head over the whole of ``front``'s area (see the module notes).

    ``depth`` is the distance of each pixel to the background (0 outside the cut-out).
    """
    import cv2

    area = float(head_region.sum())
    scale = math.sqrt(max(area, 1.0))
    ring_width = max(2.0, options.hair_ring * scale)
    # The rasteriser's fill includes every pixel an edge touches; one pixel less keeps
    # the ring off the neighbouring parts (the neck, a shoulder).
    region = cv2.erode(head_region.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    if not region.any():
        region = head_region
    ring = region & (depth > 0) & (depth <= band + 0.5 + ring_width)
    if not ring.any():  # the head does not touch the outline: use its own boundary
        inner = cv2.distanceTransform(region.astype(np.uint8), cv2.DIST_L2, 5)
        ring = region & (inner <= ring_width)
    filled = _nearest_fill(front, ring)
    sigma = options.hair_blur * scale
    if sigma >= 0.3:
        filled = cv2.GaussianBlur(filled, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    filled[ring] = front[ring]
    return filled


# -- the atlas ------------------------------------------------------------------


def _bbox(mask: np.ndarray) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) half-open pixel bounds of a non-empty mask."""
    ys = np.flatnonzero(mask.any(axis=1))
    xs = np.flatnonzero(mask.any(axis=0))
    return int(xs[0]), int(ys[0]), int(xs[-1]) + 1, int(ys[-1]) + 1


def _canvas(image: np.ndarray, rect: tuple[int, int, int, int], fill=0) -> np.ndarray:
    """The ``rect`` = (x0, y0, w, h) part of ``image``; where it lies outside, ``fill``."""
    x0, y0, w, h = rect
    out = np.full((h, w) + image.shape[2:], fill, dtype=image.dtype)
    ih, iw = image.shape[:2]
    sx0, sy0, sx1, sy1 = max(x0, 0), max(y0, 0), min(x0 + w, iw), min(y0 + h, ih)
    if sx1 > sx0 and sy1 > sy0:
        out[sy0 - y0 : sy1 - y0, sx0 - x0 : sx1 - x0] = image[sy0:sy1, sx0:sx1]
    return out


def build_texture(
    points: np.ndarray,
    faces: np.ndarray,
    picture: np.ndarray,
    mask: np.ndarray,
    *,
    camera: PictureCamera | None = None,
    pixels: np.ndarray | None = None,
    front: np.ndarray | None = None,
    head: np.ndarray | None = None,
    parts: np.ndarray | None = None,
    options: TextureOptions | None = None,
) -> TextureAtlas:
    """The texture atlas and UVs of a fitted character (paper 4.5; see the module notes).

    Parameters
    ----------
    points : (V, 3) float
        Fitted mesh vertices, world metres (the picture pose).
    faces : (F, 3) int
        Counter-clockwise triangles.
    picture : (H, W, 3) float
        The picture at its working resolution, sRGB in [0, 1] (``Picture.rgb``).
    mask : (H, W) bool
        The cut-out (True = character).
    camera
        The picture camera; used to project ``points`` when ``pixels`` is None.
    pixels : (V, 2) float, optional
        Each vertex's projection in picture pixels (x right, y down, centres at +0.5).
    front : (F,) bool, optional
        Which faces face the camera; default :func:`face_front` of the projection.
    head : (V,) bool, optional
        Head vertices (e.g. :func:`head_vertex_mask`); None: no head panel, the
        back of the head is mirrored like the rest.
    parts : (V,) int, optional
        A body-part label per vertex (e.g. its dominant skin joint): a front
        face hidden behind another part in the picture is filled from the
        visible pixels of its own part. None: the mesh's connected components.
    options
        :class:`TextureOptions`.

    Returns
    -------
    TextureAtlas
        Deterministic: the same inputs give the same arrays.
    """
    import cv2

    opts = options or TextureOptions()
    pts = np.asarray(points, dtype=np.float64)
    tri = np.asarray(faces, dtype=np.int64)
    rgb = np.asarray(picture, dtype=np.float32)
    cut = np.asarray(mask, dtype=bool)
    if pts.ndim != 2 or pts.shape[1] != 3 or tri.ndim != 2 or tri.shape[1] != 3 or not len(tri):
        raise ValueError("points must be (V, 3) and faces a non-empty (F, 3)")
    if tri.min() < 0 or tri.max() >= len(pts):
        raise ValueError("faces index points that do not exist")
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"picture must be (H, W, 3), got {rgb.shape}")
    if cut.shape != rgb.shape[:2]:
        raise ValueError(f"mask must be {rgb.shape[:2]} like the picture, got {cut.shape}")
    if not cut.any():
        raise ValueError("the cut-out mask is empty")
    if pixels is None:
        if camera is None:
            raise ValueError("give the camera or the projected pixels")
        px = camera.world_to_pixel(pts)
    else:
        px = np.asarray(pixels, dtype=np.float64)
        if px.shape != (len(pts), 2):
            raise ValueError(f"pixels must be ({len(pts)}, 2), got {px.shape}")
    if not np.all(np.isfinite(px)):
        raise ValueError("projected vertices must be finite")
    if front is None:
        is_front = face_front(np.column_stack([px[:, 0], -px[:, 1]]), tri)
    else:
        is_front = np.asarray(front, dtype=bool)
        if is_front.shape != (len(tri),):
            raise ValueError(f"front must be ({len(tri)},), got {is_front.shape}")
    is_head = None
    if head is not None:
        is_head = np.asarray(head, dtype=bool)
        if is_head.shape != (len(pts),):
            raise ValueError(f"head must be ({len(pts)},), got {is_head.shape}")

    h_pic, w_pic = rgb.shape[:2]
    band = default_band((w_pic, h_pic)) if opts.band is None else float(opts.band)
    pad = int(math.ceil(band)) + 2 if opts.pad is None else int(opts.pad)

    # The crop: the cut-out's box and every projected vertex, plus the margin.
    mx0, my0, mx1, my1 = _bbox(cut)
    x0 = min(mx0, math.floor(px[:, 0].min())) - pad
    y0 = min(my0, math.floor(px[:, 1].min())) - pad
    x1 = max(mx1, math.ceil(px[:, 0].max())) + pad
    y1 = max(my1, math.ceil(px[:, 1].max())) + pad
    crop = (int(x0), int(y0), int(x1 - x0), int(y1 - y0))
    cw, ch = crop[2], crop[3]
    crop_mask = _canvas(cut, crop, False)
    front_img = extend_interior(_canvas(rgb, crop, 0.0), crop_mask, band)

    panel_of_face = np.where(is_front, FRONT, BACK).astype(np.int8)
    panels = [
        Panel("front", (0, 0, cw, ch), (crop[0], crop[1])),
        Panel("back", (cw, 0, cw, ch), (crop[0], crop[1])),
    ]
    values = [FRONT, BACK]
    back_img = front_img
    columns = [front_img, back_img]
    local = px - np.array([crop[0], crop[1]], dtype=np.float64)
    if is_head is not None:
        head_faces = is_head[tri].sum(axis=1) >= 2
        if head_faces.any():
            region = triangle_mask(local, tri[head_faces], (ch, cw), touched=True)
            if region.any():
                area = _drawn_head(region, crop_mask)
                hx0, hy0, hx1, hy1 = _bbox(area)
                hx0, hy0 = max(hx0 - pad, 0), max(hy0 - pad, 0)
                hx1, hy1 = min(hx1 + pad, cw), min(hy1 + pad, ch)
                back_head = _head_panel(
                    front_img[hy0:hy1, hx0:hx1],
                    _distance_to_background(crop_mask)[hy0:hy1, hx0:hx1],
                    region[hy0:hy1, hx0:hx1],
                    band,
                    opts,
                )
                # The back panel shows the back of the head over the whole drawn head:
                # faces of the neck or chin stretched over the drawn face read hair too.
                back_img = front_img.copy()
                inside = area[hy0:hy1, hx0:hx1]
                back_img[hy0:hy1, hx0:hx1][inside] = back_head[inside]
                columns[1] = back_img
                column = cv2.copyMakeBorder(
                    back_head, 0, ch - (hy1 - hy0), 0, 0, cv2.BORDER_REPLICATE
                )
                columns.append(column)
                panels.append(
                    Panel(
                        "head_back",
                        (2 * cw, 0, hx1 - hx0, hy1 - hy0),
                        (crop[0] + hx0, crop[1] + hy0),
                    )
                )
                values.append(HEAD_BACK)
                panel_of_face[~is_front & head_faces] = HEAD_BACK
    side = _side_faces(pts, tri, opts.side_cos) & (panel_of_face != HEAD_BACK)
    px_side = _nearest_front_pixels(pts, tri, side, px)
    if opts.occlusion > 0:
        extent = float(np.ptp(pts, axis=0).max())
        hidden, covered, front_tri, hidden_tri = hidden_faces(
            pts, tri, local, is_front, (cw, ch), gap=opts.occlusion * extent, test=~side
        )
        if hidden.any():
            grow = 2.0 * band + 2.0 if opts.hidden_grow is None else float(opts.hidden_grow)
            near = cv2.distanceTransform((~covered).astype(np.uint8), cv2.DIST_L2, 5)
            part_of_face = _face_parts(tri, len(pts), parts)
            seen_part = np.where(front_tri >= 0, part_of_face[np.maximum(front_tri, 0)], -1)
            under_part = np.where(hidden_tri >= 0, part_of_face[np.maximum(hidden_tri, 0)], -1)
            core = interior_core(crop_mask, band) & (near > grow)
            # which part lies under each pixel near them: the nearest covered pixel's (an
            # anchor of a side face may sit on the rim, outside the hidden faces' projection)
            under_near = _nearest_fill(under_part[..., None], covered)[..., 0]
            hidden_img = front_img.copy()
            for k in np.unique(under_part[covered]):
                # the part's own visible pixels, away from what lies in front of it
                known = core & (seen_part == k)
                if known.any():
                    spot = (under_near == k) & (near <= grow)
                    hidden_img[spot] = _nearest_fill(front_img, known)[spot]
            # a front side face reads its nearest front vertex: hidden when that one is
            at = np.clip(np.floor(px_side[tri] - [crop[0], crop[1]]).astype(np.int64), 0, None)
            ix, iy = np.minimum(at[..., 0], cw - 1), np.minimum(at[..., 1], ch - 1)
            own = part_of_face[:, None]
            hidden |= (
                side & is_front & ((near[iy, ix] <= grow) & (under_near[iy, ix] == own)).any(1)
            )
            x_at = sum(c.shape[1] for c in columns)
            columns.append(hidden_img)
            panels.append(Panel("hidden", (x_at, 0, cw, ch), (crop[0], crop[1])))
            values.append(HIDDEN)
            panel_of_face[hidden] = HIDDEN
    image = np.ascontiguousarray(np.concatenate(columns, axis=1), dtype=np.float32)
    aw, ah = image.shape[1], image.shape[0]

    # Face-varying UVs: one entry per (panel, vertex, side or not) that some corner uses.
    n_vert = len(pts)
    position = np.zeros(len(PANEL_NAMES), dtype=np.int64)
    position[values] = np.arange(len(values))
    slot = position[panel_of_face] + np.where(side, len(panels), 0)
    keys = slot[:, None] * n_vert + tri
    used, inverse = np.unique(keys.ravel(), return_inverse=True)
    slot_idx, vert = np.divmod(used, n_vert)
    panel_idx = slot_idx % len(panels)
    where = np.where((slot_idx >= len(panels))[:, None], px_side[vert], px[vert])
    ax = np.array([p.rect[0] for p in panels], dtype=np.float64)[panel_idx]
    ay = np.array([p.rect[1] for p in panels], dtype=np.float64)[panel_idx]
    ox = np.array([p.origin[0] for p in panels], dtype=np.float64)[panel_idx]
    oy = np.array([p.origin[1] for p in panels], dtype=np.float64)[panel_idx]
    s = (ax + where[:, 0] - ox) / aw
    t = 1.0 - (ay + where[:, 1] - oy) / ah
    uv = np.column_stack([s, t])
    uv_indices = inverse.reshape(tri.shape).astype(np.int64)
    for arr in (image, uv, uv_indices, panel_of_face):
        arr.setflags(write=False)
    return TextureAtlas(
        image=image,
        uv=uv,
        uv_indices=uv_indices,
        face_panel=panel_of_face,
        panels=tuple(panels),
        crop=crop,
        band=band,
    )


def body_texture(
    posed: Template,
    points: np.ndarray,
    camera: PictureCamera,
    picture: np.ndarray,
    mask: np.ndarray,
) -> TextureAtlas:
    """The step ``texture`` (paper 4.5) for a body's fit: :func:`build_texture` of the
    fitted ``points`` (V, 3) on ``posed``'s faces, with the head panel (the vertices
    weighted to the head) and each vertex's dominant skin joint as its part (a face
    hidden behind another part in the picture is filled from its own part)."""
    try:
        head = head_vertex_mask(posed.skeleton, posed.joint_indices, posed.joint_weights)
    except ValueError:  # no head joint: the back of the head is mirrored like the rest
        head = None
    rows = np.arange(len(posed.joint_indices))
    dominant = np.argmax(np.asarray(posed.joint_weights), axis=1)
    parts = np.asarray(posed.joint_indices)[rows, dominant]
    return build_texture(points, posed.faces, picture, mask, camera=camera, head=head, parts=parts)
