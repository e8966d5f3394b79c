"""The render works on the window of samples its triangles reach; parts checked against the
whole-grid forms they replace (bit for bit), and drawing frames on two threads.

- ``zbuffer_window`` gives the same keys as ``zbuffer`` inside its window and nothing
  reaches outside it (random triangle soups, clipped by the image, with culling);
- ``_box_window`` (dense sums) equals ``_box`` (``np.bincount``, the static layer's);
- ``sample_texture`` (np.mod skipped when in range, interior samples through a fast
  border mode) equals one ``cv2.remap`` of every sample with the wrap mode's border;
- ``RenderSession.frames`` on two threads gives the frames of ``render`` one by one.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from usdanim.render.raster import EMPTY, zbuffer, zbuffer_window
from usdanim.render.shade import _WRAP_BORDER, _box, _box_window, sample_texture


def _soup(rng, n, size):
    pts = rng.normal(0, 0.5, (3 * n, 3))
    xy = (pts[:, :2] * 0.5 + 0.5) * np.array(size, float)
    return xy, pts[:, 2] * 1.5, np.arange(3 * n).reshape(n, 3)


@pytest.mark.parametrize("seed", range(6))
def test_window_keys_are_the_whole_grids(seed):
    rng = np.random.default_rng(seed)
    size = (int(rng.integers(8, 90)), int(rng.integers(8, 90)))
    xy, z, faces = _soup(rng, 40, size)
    if seed % 2:
        xy = np.round(xy)  # horizontal and vertical edges
    cull = rng.random(len(faces)) < 0.5
    full = zbuffer(xy, z, faces, *size, cull_back=cull).reshape(size[1], size[0])
    for align in (1, 2, 3):
        keys, (x0, y0, x1, y1) = zbuffer_window(
            xy, z, faces, *size, cull_back=cull, crop=True, align=align
        )
        assert 0 <= x0 <= x1 <= size[0] and 0 <= y0 <= y1 <= size[1]
        assert x0 % align == 0 and y0 % align == 0
        np.testing.assert_array_equal(keys.reshape(y1 - y0, x1 - x0), full[y0:y1, x0:x1])
        outside = np.ones(full.shape, bool)
        outside[y0:y1, x0:x1] = False
        assert (full[outside] == EMPTY).all()


@pytest.mark.parametrize("samples", [1, 2, 3])
def test_dense_box_filter_equals_bincount(samples):
    rng = np.random.default_rng(samples)
    ph, pw = 13, 17
    sh, sw = ph * samples, pw * samples
    hit = rng.random(sh * sw) < 0.6
    idx = np.flatnonzero(hit)
    rgb = rng.random((3, len(idx))).astype(np.float32) ** 3  # small values too
    np.testing.assert_array_equal(
        _box_window(hit, rgb, sw, sh, samples), _box(idx, rgb, sw, samples, sh)
    )


def _plain_remap(texture, s, t, wrap):
    """One cv2.remap of every sample with the wrap mode's own border (the plain form)."""
    h, w = texture.shape[:2]
    coords = []
    for c, size, mode in ((s, w, wrap[0]), (1.0 - t, h, wrap[1])):
        c = np.asarray(c, dtype=np.float32) * np.float32(size) - np.float32(0.5)
        if mode == "repeat":
            c = np.mod(c + 0.5, size) - 0.5
        elif mode == "clamp":
            c = np.clip(c, 0, size - 1)
        elif mode == "mirror":
            c = np.mod(c + 0.5, 2 * size)
            c = np.where(c >= size, 2 * size - c, c) - 0.5
        coords.append(c.astype(np.float32))
    border = getattr(cv2, "BORDER_" + _WRAP_BORDER[wrap[0] if wrap[0] == wrap[1] else "clamp"])
    n = len(coords[0])
    cols = 4096
    rows = max(1, -(-n // cols))
    maps = [np.zeros(rows * cols, np.float32) for _ in range(2)]
    for m, c in zip(maps, coords, strict=True):
        m[:n] = c
    x, y = maps[0].reshape(rows, cols), maps[1].reshape(rows, cols)
    out = cv2.remap(texture, x, y, cv2.INTER_LINEAR, borderMode=border, borderValue=(0, 0, 0, 0))
    return out.reshape(rows * cols, -1)[:n]


@pytest.mark.parametrize("wrap", [("repeat", "repeat"), ("clamp", "clamp"), ("mirror", "mirror"),
                                  ("black", "black"), ("repeat", "mirror")])  # fmt: skip
@pytest.mark.parametrize("spread", [(0.0, 1.0), (0.02, 0.98), (-0.4, 1.3), (-3.0, 4.0)])
def test_texture_look_up_equals_one_plain_remap(wrap, spread):
    rng = np.random.default_rng(len(wrap[0]) * 7 + int(spread[0] * 10))
    tex = rng.random((23, 31, 3)).astype(np.float32)
    n = 9000
    s = rng.uniform(*spread, n).astype(np.float32)
    t = rng.uniform(*spread, n)  # float64 in: the flip is computed before float32
    s[:4] = [0.0, 1.0, 0.5 / 31, 1 - 0.5 / 31]
    np.testing.assert_array_equal(sample_texture(tex, s, t, wrap), _plain_remap(tex, s, t, wrap))


def test_frames_on_two_threads_are_the_frames_one_by_one(tmp_path):
    from render_stages import save_with_plate

    from usdanim.usd.render_stage import RenderSession
    from usdanim.usd.stage import open_stage

    stage = open_stage(save_with_plate(tmp_path))
    times = [0.0, 0.25, 0.5, 0.75, 1.0]
    session = RenderSession(stage, times, size=(80, 48), transparent=False, shadow=True)
    drawn = list(session.frames(times, threads=2))
    assert [t for t, _ in drawn] == times
    for t, rgba in drawn:
        assert np.array_equal(rgba, session.render(t)), t
