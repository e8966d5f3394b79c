"""Step 8 texture (paper 4.5): a synthetic body + head projected onto a known picture.

The scene: an ellipsoid body and a sphere head (pymeshlab icospheres, see
fit_shapes.py), seen through a known PictureCamera. The picture is drawn in the
test from the same analytic shapes: a smooth colour pattern on the body, a
"face" colour inside the head disc and a "hair" ring around it, an
anti-aliased outline (4x4 supersampled coverage) over a green background.
The atlas is read back with the raster's own texture look-up
(``usdanim.render.shade.sample_texture``, USD's st convention) and through
the raster itself (front and back views), never with the code under test.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from fit_shapes import ellipsoid

from usdanim.camera import PictureCamera
from usdanim.fit.body.texture import (
    BACK,
    FRONT,
    HEAD_BACK,
    HIDDEN,
    TextureOptions,
    build_texture,
    face_front,
    head_vertex_mask,
    interior_core,
)
from usdanim.render.camera_views import look_at, orthographic
from usdanim.render.shade import RasterMesh, render, sample_texture
from usdanim.skeleton import Skeleton

W, H = 200, 240
CAMERA = PictureCamera(W, H, 0.01, center=(0.0, 0.0))
BODY_C, BODY_AXES = np.array([0.0, -0.3, 0.0]), (0.5, 0.7, 0.3)
HEAD_C, HEAD_R = np.array([0.0, 0.62, 0.0]), 0.3
BG = np.array([0.1, 0.9, 0.1], np.float32)
FACE = np.array([1.0, 0.8, 0.6], np.float32)
HAIR = np.array([0.35, 0.15, 0.05], np.float32)
HAIR_FROM = 0.7  # the hair ring is the outer 30 % of the head disc's radius
BAND = 2.0


def _scene():
    """Points, faces, head vertex mask of body + head (one mesh, two closed parts)."""
    bp, bf = ellipsoid(BODY_AXES, (0.0, 0.0, 0.0), 5)
    hp, hf = ellipsoid((HEAD_R,) * 3, (0.0, 0.0, 0.0), 4)
    points = np.concatenate([bp + BODY_C, hp + HEAD_C])
    faces = np.concatenate([bf, hf + len(bp)])
    head = np.zeros(len(points), bool)
    head[len(bp) :] = True
    return points, faces, head


def _shade(x: np.ndarray, y: np.ndarray):
    """Colour and coverage of world points (x, y) (arrays): head over body over nothing."""
    body_col = np.stack(
        [0.5 + 0.4 * np.sin(x * 14.0), 0.1 + 0.05 * np.cos(y * 11.0), 0.5 + 0.4 * np.cos(y * 20.0)],
        axis=-1,
    ).astype(np.float32)
    rb = ((x - BODY_C[0]) / BODY_AXES[0]) ** 2 + ((y - BODY_C[1]) / BODY_AXES[1]) ** 2
    rh = np.hypot(x - HEAD_C[0], y - HEAD_C[1]) / HEAD_R
    col = np.where((rh <= HAIR_FROM)[..., None], FACE, HAIR)
    col = np.where((rh <= 1.0)[..., None], col, body_col)
    inside = (rb <= 1.0) | (rh <= 1.0)
    return col, inside


def _picture(shade=_shade):
    """(H, W, 3) anti-aliased picture of ``shade`` and its mask (coverage >= 1/2)."""
    n = 4
    offs = (np.arange(n) + 0.5) / n
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    col_acc = np.zeros((H, W, 3), np.float32)
    cover = np.zeros((H, W), np.float32)
    centre = CAMERA.pixel_to_world(np.column_stack([u.ravel() + 0.5, v.ravel() + 0.5]))
    centre_col, _ = shade(centre[:, 0].reshape(H, W), centre[:, 1].reshape(H, W))
    for oy in offs:
        for ox in offs:
            w = CAMERA.pixel_to_world(np.column_stack([u.ravel() + ox, v.ravel() + oy]))
            _, inside = shade(w[:, 0].reshape(H, W), w[:, 1].reshape(H, W))
            cover += inside / (n * n)
    col_acc = centre_col * cover[..., None] + BG * (1.0 - cover[..., None])
    return col_acc.astype(np.float32), cover >= 0.5


@pytest.fixture(scope="module")
def case():
    points, faces, head = _scene()
    picture, mask = _picture()
    atlas = build_texture(
        points, faces, picture, mask, camera=CAMERA, head=head, options=TextureOptions(band=BAND)
    )
    return points, faces, head, picture, mask, atlas


def _picture_at(picture: np.ndarray, px: np.ndarray) -> np.ndarray:
    """Bilinear look-up of the picture at pixel positions (N, 2) (centres at +0.5)."""
    n = len(px)
    rows = -(-n // 1024)
    maps = [np.zeros(rows * 1024, np.float32) for _ in range(2)]
    maps[0][:n], maps[1][:n] = px[:, 0] - 0.5, px[:, 1] - 0.5
    mx, my = (m.reshape(rows, 1024) for m in maps)
    out = cv2.remap(picture, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(-1, 3)[:n]


def _atlas_at(atlas, uv: np.ndarray) -> np.ndarray:
    return sample_texture(atlas.image, uv[:, 0], uv[:, 1], ("clamp", "clamp"))


def _core_footprint(mask: np.ndarray, px: np.ndarray, band: float) -> np.ndarray:
    """(N,) bool: all four pixels of the bilinear footprint lie > band px inside the outline."""
    d = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    ok = np.ones(len(px), bool)
    i0 = np.floor(px - 0.5).astype(int)
    for dx in (0, 1):
        for dy in (0, 1):
            x = np.clip(i0[:, 0] + dx, 0, W - 1)
            y = np.clip(i0[:, 1] + dy, 0, H - 1)
            ok &= d[y, x] > band + 0.5
    return ok


def _in_head_disc(px: np.ndarray, margin: float) -> np.ndarray:
    """(N,) bool: pixel positions within ``margin`` pixels of the drawn head's disc."""
    r = np.hypot(*(CAMERA.pixel_to_world(px) - HEAD_C[:2]).T)
    return r <= HEAD_R + margin * CAMERA.meters_per_pixel


def _outline_distance(mask: np.ndarray, px: np.ndarray) -> np.ndarray:
    """(N,) approximate distance of pixel positions to the mask's outline."""
    inside = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    outside = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    d = np.where(mask, inside, outside) - 0.5
    x = np.clip(np.floor(px[:, 0]).astype(int), 0, W - 1)
    y = np.clip(np.floor(px[:, 1]).astype(int), 0, H - 1)
    return d[y, x]


def _side(points, faces, side_cos=0.34):
    """(F,) bool: faces more than acos(side_cos) from the view axis (world normals)."""
    n = np.cross(
        points[faces[:, 1]] - points[faces[:, 0]], points[faces[:, 2]] - points[faces[:, 0]]
    )
    return np.abs(n[:, 2]) < side_cos * np.linalg.norm(n, axis=1)


def _corners(atlas, faces, points, which):
    """Pixel positions and UVs of the corners of faces with ``face_panel == which``
    (side faces left out: they read their nearest front vertex, see test_side_faces...)."""
    side = _side(points, faces) & (atlas.face_panel != HEAD_BACK)
    sel = np.flatnonzero((atlas.face_panel == which) & ~side)
    uv = atlas.corner_uv()[sel].reshape(-1, 2)
    px = CAMERA.world_to_pixel(points[faces[sel].ravel()])
    return sel, px, uv


def test_layout_and_classification(case):
    points, faces, head, picture, mask, atlas = case
    names = [p.name for p in atlas.panels]
    # the top of the body lies behind the head's disc in the picture: a hidden panel
    assert names == ["front", "back", "head_back", "hidden"]
    # front / back from the world normals' z (independent of the projection's sign flip)
    normal_z = np.cross(points[faces[:, 1]] - points[faces[:, 0]],
                        points[faces[:, 2]] - points[faces[:, 0]])[:, 2]  # fmt: skip
    clear = np.abs(normal_z) > 1e-9
    front = np.isin(atlas.face_panel, (FRONT, HIDDEN))
    assert np.array_equal(front[clear], normal_z[clear] > 0)
    hidden = np.flatnonzero(atlas.face_panel == HIDDEN)
    body_hidden = hidden[~head[faces[hidden]].all(axis=1)]
    assert len(body_hidden) > 0.9 * len(hidden) > 0  # mostly body faces, under the head
    centroid = points[faces[body_hidden]].mean(axis=1)
    # (side faces there follow their nearest front vertex: within the fill's grown rim)
    assert np.hypot(*(centroid[:, :2] - HEAD_C[:2]).T).max() < HEAD_R + (2 * BAND + 3) * 0.01
    assert np.array_equal(face_front(points, faces)[clear], normal_z[clear] > 0)
    head_face = head[faces].all(axis=1)
    assert np.all(atlas.face_panel[~front & head_face] == HEAD_BACK)
    assert np.all(atlas.face_panel[~front & ~head_face] == BACK)
    # every UV inside its own panel, at least `pad` texels from its edges
    aw, ah = atlas.size
    pad = int(np.ceil(BAND)) + 2
    for k, panel in enumerate(atlas.panels):
        sel = np.flatnonzero(atlas.face_panel == k)
        uv = atlas.corner_uv()[sel].reshape(-1, 2)
        tx, ty = uv[:, 0] * aw, (1 - uv[:, 1]) * ah
        x, y, w, h = panel.rect
        assert tx.min() >= x + pad - 1e-6 and tx.max() <= x + w - pad + 1e-6, panel.name
        assert ty.min() >= y + pad - 1e-6 and ty.max() <= y + h - pad + 1e-6, panel.name
    assert atlas.image.dtype == np.float32 and atlas.image.shape == (ah, aw, 3)


def test_front_samples_the_picture_at_the_projection(case):
    points, faces, head, picture, mask, atlas = case
    _, px, uv = _corners(atlas, faces, points, FRONT)
    core = _core_footprint(mask, px, BAND)
    assert core.sum() > 1000
    got = _atlas_at(atlas, uv[core])
    want = _picture_at(picture, px[core])
    err = np.abs(got - want).max()
    print(f"front: {core.sum()} corners, max |atlas - picture| = {err:.2e}")
    assert err < 1e-4


def test_back_is_the_front_at_the_same_projection(case):
    points, faces, head, picture, mask, atlas = case
    _, px, uv = _corners(atlas, faces, points, BACK)
    # the whole drawn head's back is hair (the back of the head), not the mirror
    core = _core_footprint(mask, px, BAND) & ~_in_head_disc(px, 2.0)
    assert core.sum() > 1000
    err = np.abs(_atlas_at(atlas, uv[core]) - _picture_at(picture, px[core])).max()
    print(f"back: {core.sum()} corners, max |atlas - picture| = {err:.2e}")
    assert err < 1e-4


def _bary_samples(atlas, faces, points, sel):
    """UVs and pixels at corners, edge midpoints and centroid of the faces ``sel``."""
    bary = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0], [0, 0.5, 0.5],
                     [0.5, 0, 0.5], [1 / 3, 1 / 3, 1 / 3]])  # fmt: skip
    cuv = atlas.corner_uv()[sel]  # (n, 3, 2)
    cpx = CAMERA.world_to_pixel(points[faces[sel].ravel()]).reshape(-1, 3, 2)
    uv = np.einsum("kc,ncd->nkd", bary, cuv).reshape(-1, 2)
    px = np.einsum("kc,ncd->nkd", bary, cpx).reshape(-1, 2)
    return uv, px


def test_back_of_head_is_hair_not_face(case):
    points, faces, head, picture, mask, atlas = case
    sel = np.flatnonzero(atlas.face_panel == HEAD_BACK)
    assert len(sel) > 100
    uv, _ = _bary_samples(atlas, faces, points, sel)
    col = _atlas_at(atlas, uv)
    to_hair = np.linalg.norm(col - HAIR, axis=1)
    to_face = np.linalg.norm(col - FACE, axis=1)
    print(f"back of head: max distance to hair {to_hair.max():.3f}, "
          f"min distance to face {to_face.min():.3f}")  # fmt: skip
    assert to_hair.max() < 0.05
    assert to_face.min() > 0.8
    # the front of the head still shows the face in its middle
    front_head = np.flatnonzero((atlas.face_panel == FRONT) & head[faces].all(axis=1))
    uv_f, px_f = _bary_samples(atlas, faces, points, front_head)
    centre = np.linalg.norm(CAMERA.pixel_to_world(px_f) - HEAD_C[:2], axis=1) < 0.5 * HEAD_R
    assert centre.sum() > 50
    assert np.linalg.norm(_atlas_at(atlas, uv_f[centre]) - FACE, axis=1).max() < 1e-4


def test_silhouette_band_reads_no_background(case):
    points, faces, head, picture, mask, atlas = case
    px_all = CAMERA.world_to_pixel(points)
    near = (np.abs(_outline_distance(mask, px_all))[faces] <= 2.0).any(axis=1)
    sel = np.flatnonzero(near)
    assert len(sel) > 200
    uv, px = _bary_samples(atlas, faces, points, sel)
    ours = np.linalg.norm(_atlas_at(atlas, uv) - BG, axis=1)
    naive = np.linalg.norm(_picture_at(picture, px) - BG, axis=1)
    fg_min = 0.75  # every foreground colour of the picture is at least this far from BG
    print(
        f"silhouette band ({len(sel)} faces, {len(uv)} samples): min distance to the "
        f"background colour: ours {ours.min():.3f}, naive {naive.min():.3f}; samples "
        f"closer than {fg_min}: ours {np.mean(ours < fg_min):.1%}, "
        f"naive {np.mean(naive < fg_min):.1%}"
    )
    assert ours.min() >= fg_min - 1e-3
    assert naive.min() < 0.45  # the naive projection reads half background there
    assert np.mean(naive < fg_min) > 0.05


def test_band_zero_keeps_the_cutout_pixels():
    points, faces, head = _scene()
    picture, mask = _picture()
    atlas = build_texture(points, faces, picture, mask, camera=CAMERA,
                          options=TextureOptions(band=0.0))  # fmt: skip
    assert [p.name for p in atlas.panels] == ["front", "back", "hidden"]
    x0, y0, w, h = atlas.crop
    front = atlas.image[:, :w][max(0, -y0) : H - y0, max(0, -x0) : W - x0]
    assert np.array_equal(front[mask[y0 : y0 + h, x0 : x0 + w]], picture[mask])
    # outside the cut-out: nearest cut-out colours, never the background (the cut-out's
    # edge pixels are at least half foreground: coverage >= 1/2)
    assert np.linalg.norm(atlas.image - BG, axis=2).min() > 0.35


def _view(back: bool):
    """Row-vector world -> clip of the picture camera's orthographic view, or its mirror
    from behind (eye at -z looking +z)."""
    cx, cy = CAMERA.center
    eye = (cx, cy, -10.0 if back else 10.0)
    hw, hh = CAMERA.world_size[0] / 2, CAMERA.world_size[1] / 2
    return look_at(eye, (cx, cy, 0.0)) @ orthographic(-hw, hw, -hh, hh, 0.1, 20.0)


def test_raster_front_view_is_the_picture_and_back_view_its_mirror(case):
    points, faces, head, picture, mask, atlas = case
    mesh = RasterMesh(points, faces, uv=atlas.corner_uv(), texture=atlas.image,
                      wrap=("clamp", "clamp"))  # fmt: skip
    front = render([mesh], _view(False), W, H, light=None, samples=1).rgba
    seen = render([mesh], _view(True), W, H, light=None, samples=1)
    back, visible = seen.rgba, seen.fragments.triangle  # the raster's own visibility
    core = interior_core(mask, BAND + 1)
    err_front = np.abs(front[..., :3] - picture)[core].max()
    # seen from behind, pixel column i shows world column W-1-i
    core_b = np.fliplr(core)
    head_px = (visible >= 0) & head[faces].all(axis=1)[np.maximum(visible, 0)]
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    disc = np.fliplr(_in_head_disc(np.column_stack([u.ravel(), v.ravel()]), 2.0).reshape(H, W))
    body = core_b & ~head_px & ~disc
    err_back = np.abs(back[..., :3] - np.fliplr(picture))[body].max()
    hair = np.linalg.norm(back[..., :3] - HAIR, axis=2)[core_b & head_px]
    print(f"raster: front max err {err_front:.2e}, back (body) max err {err_back:.2e}, "
          f"back of head max distance to hair {hair.max():.3f} ({hair.size} px)")  # fmt: skip
    assert body.sum() > 3000 and hair.size > 1000
    assert err_front < 2e-3
    assert err_back < 2e-3
    assert hair.max() < 0.05
    # and the back view is not the unflipped picture (the pattern is not symmetric)
    assert np.abs(back[..., :3] - picture)[body].max() > 0.2


def test_deterministic(case):
    points, faces, head, picture, mask, atlas = case
    again = build_texture(points, faces, picture, mask, camera=CAMERA, head=head,
                          options=TextureOptions(band=BAND))  # fmt: skip
    for name in ("image", "uv", "uv_indices", "face_panel"):
        assert getattr(atlas, name).tobytes() == getattr(again, name).tobytes(), name
    assert atlas.panels == again.panels and atlas.crop == again.crop


def test_thin_parts_keep_their_colour():
    """A 3-px line (a stick figure's arm) survives the band erosion with its own colour."""
    picture = np.full((40, 60, 3), BG, np.float32)
    mask = np.zeros((40, 60), bool)
    mask[10:30, 5:25] = True  # a body
    picture[10:30, 5:25] = (0.9, 0.1, 0.1)
    mask[19:22, 25:55] = True  # a 3-px arm
    picture[19:22, 25:55] = (0.1, 0.1, 0.9)
    core = interior_core(mask, 2.0)
    assert core[20, 30:52].all()  # its centre line is interior
    # a square mesh over the arm's far end reads the arm's colour
    pts = np.array([[48.0, 18.5], [54.0, 18.5], [54.0, 22.5], [48.0, 22.5]])
    cam = PictureCamera(60, 40, 1.0)
    world = np.column_stack([cam.pixel_to_world(pts), np.zeros(4)])
    tri = np.array([[0, 2, 1], [0, 3, 2]])  # counter-clockwise in world (y up)
    atlas = build_texture(world, tri, picture, mask, camera=cam, options=TextureOptions(band=2))
    col = _atlas_at(atlas, atlas.corner_uv().reshape(-1, 2))
    assert np.abs(col - (0.1, 0.1, 0.9)).max() < 1e-6


def test_head_vertex_mask_follows_weights_and_descendants():
    names = ("Hips", "Neck", "Head", "HeadTop_End")
    sk = Skeleton(names, np.array([-1, 0, 1, 2]), np.tile(np.eye(4), (4, 1, 1)))
    idx = np.array([[2, 1], [3, 0], [1, 2], [0, 1]])
    wts = np.array([[0.6, 0.4], [1.0, 0.0], [0.7, 0.3], [1.0, 0.0]])
    assert head_vertex_mask(sk, idx, wts, head="Head").tolist() == [True, True, False, False]
    assert head_vertex_mask(sk, idx, wts).tolist() == [True, True, False, False]  # no Neck1
    assert head_vertex_mask(sk, idx, wts, head=("Head", "Neck")).tolist() == [True] * 3 + [False]
    with pytest.raises(ValueError, match="no joint named"):
        head_vertex_mask(sk, idx, wts, head="Kopf")


def test_bad_arguments():
    points, faces, head = _scene()
    picture, mask = _picture()
    with pytest.raises(ValueError, match="mask is empty"):
        build_texture(points, faces, picture, np.zeros_like(mask), camera=CAMERA)
    with pytest.raises(ValueError, match="camera or the projected pixels"):
        build_texture(points, faces, picture, mask)
    with pytest.raises(ValueError, match="mask must be"):
        build_texture(points, faces, picture, mask[:-1], camera=CAMERA)
    with pytest.raises(ValueError, match="band"):
        TextureOptions(band=-1)


def test_usd_reads_the_face_varying_uvs(case, tmp_path):
    """The UVs authored through the character mesh writer come back from OpenUSD's
    own primvar evaluation as the same per-corner values, and the texture file
    written as PNG holds the atlas to 8-bit precision."""
    from pxr import UsdGeom

    from usdanim.image.io import read_picture, write_image
    from usdanim.usd.skel import define_skel_root, define_skeleton
    from usdanim.usd.stage import new_stage
    from usdanim.usd.template_io import define_character_mesh

    points, faces, head, picture, mask, atlas = case
    stage = new_stage()
    define_skel_root(stage, "/Character")
    sk = define_skeleton(stage, "/Character/Skeleton",
                         Skeleton(("Root",), np.array([-1]), np.eye(4)[None]))  # fmt: skip
    one = np.zeros((len(points), 1))
    mesh = define_character_mesh(stage, "/Character/Body", points, faces, one.astype(int),
                                 one + 1, sk, uv=atlas.uv, uv_indices=atlas.uv_indices)  # fmt: skip
    st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    assert st.GetInterpolation() == UsdGeom.Tokens.faceVarying
    flat = np.asarray(st.ComputeFlattened(), dtype=np.float64)
    assert np.abs(flat - atlas.corner_uv().reshape(-1, 2)).max() < 1e-6
    png = write_image(tmp_path / "tex.png", atlas.image)
    back = read_picture(png).rgb
    assert back.shape == atlas.image.shape
    assert np.abs(back - atlas.image).max() <= 0.5 / 255 + 1e-6


def test_side_faces_read_their_nearest_front_vertex(case):
    """A side face's corner shows the front panel at the projection of a vertex of a face turned
    to (or from) the camera close to it on the surface: within twice its straight-line
    distance to the nearest such vertex plus the longest edge (geodesic >= straight line)."""
    from scipy.spatial import cKDTree

    points, faces, head, picture, mask, atlas = case
    side = _side(points, faces) & (atlas.face_panel != HEAD_BACK)
    assert side.sum() > 100
    anchors = np.unique(faces[~side].ravel())
    tree = cKDTree(points[anchors])
    corners = faces[side].ravel()
    colours = _atlas_at(atlas, atlas.corner_uv()[side].reshape(-1, 2))
    near, _ = tree.query(points[corners])
    edge = max(np.linalg.norm(points[faces[:, a]] - points[faces[:, b]], axis=1).max()
               for a, b in ((0, 1), (1, 2), (2, 0)))  # fmt: skip
    # the front, back or hidden panel (copies of the front but over the drawn head, where
    # the back is hair, and behind other parts, see the tests below) at the anchors'
    # projections
    aw, ah = atlas.size
    apx = CAMERA.world_to_pixel(points[anchors])
    looks = []
    for name in ("front", "back", "hidden"):
        panel = atlas.panel(name)
        s = (panel.rect[0] + apx[:, 0] - panel.origin[0]) / aw
        t = 1.0 - (panel.rect[1] + apx[:, 1] - panel.origin[1]) / ah
        looks.append(_atlas_at(atlas, np.column_stack([s, t])))
    anchor_colours = np.concatenate(looks)
    bad = 0
    for v, colour, d in zip(corners, colours, near, strict=True):
        around = np.asarray(tree.query_ball_point(points[v], 2 * d + edge), dtype=int)
        around = np.concatenate([around + k * len(anchors) for k in range(len(looks))])
        if np.abs(anchor_colours[around] - colour).max(axis=1).min() > 1e-3:
            bad += 1
    print(f"side faces: {side.sum()}, corners not from a nearby front vertex: {bad}")
    assert bad == 0


EYE = np.array([0.1, 0.2, 0.95], np.float32)
MOUTH = np.array([0.95, 0.05, 0.1], np.float32)
EYES_AT = ((-0.1, 0.7), (0.1, 0.7))
MOUTH_AT, MOUTH_AXES = (0.0, 0.46), (0.12, 0.035)


def _shade_features(x: np.ndarray, y: np.ndarray):
    """:func:`_shade` with two eyes and a mouth drawn inside the face (the mouth low on
    the face, where a fit's neck faces lie on a drawing)."""
    col, inside = _shade(x, y)
    eye = np.zeros(x.shape, bool)
    for ex, ey in EYES_AT:
        eye |= np.hypot(x - ex, y - ey) <= 0.045
    mouth = ((x - MOUTH_AT[0]) / MOUTH_AXES[0]) ** 2 + ((y - MOUTH_AT[1]) / MOUTH_AXES[1]) ** 2
    col = np.where(eye[..., None], EYE, col)
    col = np.where((mouth <= 1.0)[..., None], MOUTH, col)
    return col, inside


def test_back_of_head_shows_no_face_features():
    """A drawn face with eyes and a mouth; the head's skin weights stop short of the chin
    (as ``Head``/``Neck1`` do on a fit: neck faces cover the lower face). Seen from behind,
    no pixel of the head sphere shows a feature colour, and the front still shows them."""
    points, faces, sphere_v = _scene()
    head = sphere_v & (points[:, 1] > MOUTH_AT[1] + 0.06)  # the chin is "neck"
    picture, mask = _picture(_shade_features)
    atlas = build_texture(points, faces, picture, mask, camera=CAMERA, head=head,
                          options=TextureOptions(band=BAND))  # fmt: skip
    mesh = RasterMesh(points, faces, uv=atlas.corner_uv(), texture=atlas.image,
                      wrap=("clamp", "clamp"))  # fmt: skip
    sphere = sphere_v[faces].all(axis=1)  # the head sphere's faces
    dist = {}
    for view, back in (("front", False), ("back", True)):
        seen = render([mesh], _view(back), W, H, light=None, samples=1)
        tri = seen.fragments.triangle
        on = (tri >= 0) & sphere[np.maximum(tri, 0)]
        col = seen.rgba[..., :3][on]
        dist[view] = min(np.linalg.norm(col - c, axis=1).min() for c in (EYE, MOUTH))
        assert on.sum() > 1000
    print(f"head sphere: min distance to a feature colour: front {dist['front']:.3f}, "
          f"back {dist['back']:.3f}")  # fmt: skip
    assert dist["front"] < 0.05  # the features are drawn and seen from the front
    assert dist["back"] > 0.5  # and none of them from behind


def test_part_behind_a_limb_does_not_take_its_colour():
    """An arm (thin ellipsoid) lies in front of a torso and is drawn over it. The torso's
    front faces under the arm read no arm colour (the naive projection reads it all), and
    they are filled from the torso around the arm."""
    arm_c, arm_axes = np.array([0.1, 0.0, 0.32]), (0.6, 0.08, 0.08)
    tp, tf = ellipsoid((0.4, 0.6, 0.2), (0.0, 0.0, 0.0), 5)
    ap, af = ellipsoid(arm_axes, (0.0, 0.0, 0.0), 4)
    points = np.concatenate([tp, ap + arm_c])
    faces = np.concatenate([tf, af + len(tp)])
    arm_col = np.array([0.1, 0.2, 0.95], np.float32)

    def shade(x, y):
        torso = np.stack([0.75 + 0.2 * np.sin(x * 9.0), 0.2 + 0.1 * np.cos(y * 7.0),
                          0.15 + 0.1 * np.sin(y * 5.0)], axis=-1).astype(np.float32)  # fmt: skip
        ra = ((x - arm_c[0]) / arm_axes[0]) ** 2 + ((y - arm_c[1]) / arm_axes[1]) ** 2
        rt = (x / 0.4) ** 2 + (y / 0.6) ** 2
        col = np.where((ra <= 1.0)[..., None], arm_col, torso)
        return col, (ra <= 1.0) | (rt <= 1.0)

    picture, mask = _picture(shade)
    atlas = build_texture(points, faces, picture, mask, camera=CAMERA,
                          options=TextureOptions(band=BAND))  # fmt: skip
    torso_front = np.zeros(len(faces), bool)
    torso_front[: len(tf)] = (
        np.cross(tp[tf[:, 1]] - tp[tf[:, 0]], tp[tf[:, 2]] - tp[tf[:, 0]])[:, 2] > 0
    )
    # torso front faces whose every corner lies under the drawn arm (1 px inside its outline)
    xy = points[faces][..., :2]
    shrink = 1.0 - CAMERA.meters_per_pixel / arm_axes[1]
    ra = ((xy[..., 0] - arm_c[0]) / arm_axes[0]) ** 2 + ((xy[..., 1] - arm_c[1]) / arm_axes[1]) ** 2
    under = torso_front & (ra <= shrink**2).all(axis=1)
    sel = np.flatnonzero(under)
    assert len(sel) > 50
    uv, px = _bary_samples(atlas, faces, points, sel)
    ours = np.linalg.norm(_atlas_at(atlas, uv) - arm_col, axis=1)
    naive = np.linalg.norm(_picture_at(picture, px) - arm_col, axis=1)
    hidden = np.mean(atlas.face_panel[sel] == HIDDEN)
    print(
        f"torso under the arm: {len(sel)} faces, {hidden:.0%} in the hidden panel; min "
        f"distance to the arm colour: ours {ours.min():.3f}, naive (max) {naive.max():.3f}"
    )
    assert naive.max() < 1e-3  # the picture there is the arm
    assert hidden == 1.0
    assert ours.min() > 0.8  # every torso colour is > 0.9 from the arm's
    # the fill is the torso's own colour (red, little blue), not a blend with the arm
    assert _atlas_at(atlas, uv)[:, 2].max() < 0.3 and _atlas_at(atlas, uv)[:, 0].min() > 0.5
    # the arm's own front still shows the arm
    arm_front = np.flatnonzero(atlas.face_panel[len(tf) :] == FRONT) + len(tf)
    uv_a, px_a = _bary_samples(atlas, faces, points, arm_front)
    wa = CAMERA.pixel_to_world(px_a)
    ra_s = ((wa[:, 0] - arm_c[0]) / arm_axes[0]) ** 2 + ((wa[:, 1] - arm_c[1]) / arm_axes[1]) ** 2
    core = ra_s <= (1.0 - 3 * CAMERA.meters_per_pixel / arm_axes[1]) ** 2  # 3 px inside the arm
    assert core.sum() > 100
    assert np.linalg.norm(_atlas_at(atlas, uv_a[core]) - arm_col, axis=1).max() < 1e-3
