"""The plate drawn once (StaticLayer): every frame equals drawing everything every frame.

The reference is the plain per-frame path of :func:`usdanim.render.shade.render`
(everything z-buffered and shaded together); the layer must give the same
RGBA, alpha and z-buffer keys bit for bit, for a character moving over, across
the edge of and partly behind a textured card, under orthographic and
perspective cameras, with and without light, antialiasing and shadow.
"""

from __future__ import annotations

import numpy as np
import pytest
from render_stages import save_with_plate

from usdanim import names
from usdanim.render.camera_views import look_at, orthographic, perspective
from usdanim.render.shade import GroundShadow, Light, RasterMesh, StaticLayer, render


def _card(rng) -> RasterMesh:
    """A 2 x 1.5 m card at z = -0.2 (slightly tilted), textured with noise, unlit."""
    pts = np.array([[-1, -0.5, -0.2], [1, -0.5, -0.3], [1, 1.0, -0.2], [-1, 1.0, -0.1]], float)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    tex = rng.random((37, 53, 3)).astype(np.float32)
    return RasterMesh(pts, [[0, 1, 2], [0, 2, 3]], uv=uv, texture=tex, lit=False,
                      casts_shadow=False, name="card")  # fmt: skip


def _blob(centre, rng, textured: bool) -> RasterMesh:
    """A lumpy closed ball of radius ~0.35 around ``centre`` (a 16 x 24 latitude grid)."""
    lat, lon = np.meshgrid(np.linspace(0, np.pi, 17)[1:-1], np.linspace(0, 2 * np.pi, 25)[:-1],
                           indexing="ij")  # fmt: skip
    ring = np.stack([np.sin(lat) * np.cos(lon), np.cos(lat), np.sin(lat) * np.sin(lon)], -1)
    v = np.vstack([[0, 1, 0], ring.reshape(-1, 3), [0, -1, 0]])
    n_lat, n_lon = ring.shape[:2]
    k = 1 + np.arange(n_lat)[:, None] * n_lon + np.arange(n_lon)[None, :]  # grid vertex ids
    right = np.roll(k, -1, axis=1)
    f = [[0, right[0, j], k[0, j]] for j in range(n_lon)]
    f += [[len(v) - 1, k[-1, j], right[-1, j]] for j in range(n_lon)]
    for i in range(n_lat - 1):
        for j in range(n_lon):
            f += [[k[i, j], right[i, j], right[i + 1, j]], [k[i, j], right[i + 1, j], k[i + 1, j]]]
    v = v * 0.35 * (1 + 0.1 * rng.standard_normal((len(v), 1)))
    if textured:
        uv = (v[:, :2] / 0.7 + 0.5).astype(np.float32)
        tex = rng.random((16, 16, 3)).astype(np.float32)
        return RasterMesh(v + centre, f, uv=uv, texture=tex, name="blob")
    colour = rng.random((len(v), 3)).astype(np.float32)
    return RasterMesh(v + centre, f, color=colour, name="blob")


CAMERAS = {
    "orthographic": look_at((0, 0.25, 5), (0, 0.25, 0))
    @ orthographic(-1.2, 1.2, -0.65, 1.15, 0.1, 20),
    "perspective": look_at((1.5, 0.8, 4), (0, 0.25, 0)) @ perspective(35.0, 4 / 3, 0.1, 20),
}


@pytest.mark.parametrize("camera", sorted(CAMERAS))
@pytest.mark.parametrize("samples", [1, 2, 3])
@pytest.mark.parametrize("textured", [False, True])
def test_static_layer_equals_drawing_everything(camera, samples, textured):
    rng = np.random.default_rng(samples * 7 + textured)
    card = _card(rng)
    light = Light(direction=(-1.0, 1.0, 0.8))
    shadow = GroundShadow(ground=-0.5)
    layer = StaticLayer([0])
    # across the card, over its left edge, behind it (z < -0.2) and in front
    centres = [(-1.05, 0.2, 0.0), (-0.3, 0.4, 0.3), (0.4, 0.1, -0.25), (0.9, 0.9, 0.1)]
    for centre in centres:
        blob = _blob(np.array(centre), rng, textured)
        for lit, shade in ((light, None), (light, shadow), (None, None)):
            kw = dict(light=lit, samples=samples, shadow=shade)
            full = render([card, blob], CAMERAS[camera], 64, 48, **kw)
            fast = render([card, blob], CAMERAS[camera], 64, 48, static=layer, **kw)
            assert np.array_equal(fast.rgba, full.rgba), (centre, lit, shade)
            assert np.array_equal(fast.alpha, full.alpha)
            assert np.array_equal(fast.zbuffer, full.zbuffer)
    # drawn again only when the light changes (lit -> unlit -> lit per centre), not per frame
    assert layer.builds == 2 * len(centres)


def test_static_layer_is_reused_while_the_camera_and_light_stay():
    rng = np.random.default_rng(3)
    card = _card(rng)
    layer = StaticLayer([0])
    for x in np.linspace(-1.2, 1.2, 7):
        blob = _blob(np.array([x, 0.2, 0.1]), rng, textured=True)
        full = render([card, blob], CAMERAS["orthographic"], 80, 60)
        fast = render([card, blob], CAMERAS["orthographic"], 80, 60, static=layer)
        assert np.array_equal(fast.rgba, full.rgba)
    assert layer.builds == 1
    # the mesh order does not matter: the card last
    blob = _blob(np.array([0.2, 0.2, 0.1]), rng, textured=False)
    layer = StaticLayer([1])
    full = render([blob, card], CAMERAS["perspective"], 80, 60)
    fast = render([blob, card], CAMERAS["perspective"], 80, 60, static=layer)
    assert np.array_equal(fast.rgba, full.rgba) and np.array_equal(fast.zbuffer, full.zbuffer)
    # another camera: drawn again, still equal
    fast = render([blob, card], CAMERAS["orthographic"], 80, 60, static=layer)
    full = render([blob, card], CAMERAS["orthographic"], 80, 60)
    assert np.array_equal(fast.rgba, full.rgba) and layer.builds == 2


def test_render_session_draws_a_still_plate_once(tmp_path):
    """A stage whose plate card does not fill the view (another aspect): the card is drawn
    as a mesh, once, and each frame equals the session drawing it every frame."""
    from usdanim.usd.render_stage import RenderSession
    from usdanim.usd.stage import open_stage

    stage = open_stage(save_with_plate(tmp_path))
    times = [0.0, 0.5, 1.0]
    fast = RenderSession(stage, times, size=(80, 48), transparent=False, shadow=True)
    assert fast.background is None and f"{names.PICTURE_PATH}/Plate" not in fast.skip
    assert fast.still == {f"{names.PICTURE_PATH}/Plate"}
    slow = RenderSession(stage, times, size=(80, 48), transparent=False, shadow=True)
    slow.still = frozenset()
    for t in times:
        a, b = fast.render(t), slow.render(t)
        assert np.array_equal(a, b), t
        assert (a[..., 3] == 1).mean() > 0.7  # the card is there (the view is wider)
    (layer,) = fast._static_layers.values()
    assert layer.builds == 1
    # a free view leaves /Picture out: nothing still to draw
    assert RenderSession(stage, times, view="orbit").still == frozenset()
