"""MP4 of odd-sized pictures: padded to even, repeating the last column / row (docs/COMMANDS.md)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def anim_stage(tmp_path_factory):
    sys.path.insert(0, str(TESTS))
    from render_stages import save_with_plate

    return save_with_plate(tmp_path_factory.mktemp("stage"))


def _decode(path: Path) -> tuple[tuple[int, int], list[np.ndarray]]:
    """The movie's frames (RGB uint8) through OpenCV's own decoder (not our writer)."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        frames.append(bgr[..., ::-1])
    cap.release()
    assert frames, f"OpenCV decoded no frame of {path}"
    h, w = frames[0].shape[:2]
    return (w, h), frames


def test_pad_even_repeats_the_last_row_and_column():
    from usdanim.render.output import pad_even

    a = np.arange(3 * 5 * 3, dtype=np.uint8).reshape(3, 5, 3)
    b = pad_even(a)
    assert b.shape == (4, 6, 3)
    assert (b[:3, :5] == a).all() and (b[3, :5] == a[2]).all() and (b[:3, 5] == a[:, 4]).all()
    assert (pad_even(b) == b).all()


@pytest.mark.parametrize(("w", "h"), [(127, 95), (128, 95), (127, 96)])
def test_odd_frames_encode_unscaled_with_the_edge_repeated(tmp_path, w, h):
    """Smooth synthetic frames of odd size: the decoded movie is (w + w%2, h + h%2), its
    first w x h pixels are the frames given (not rescaled), the extra column/row repeats
    the last one."""
    from usdanim.render.output import MovieWriter, to_srgb8

    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    frames = []
    for k in range(3):
        rgba = np.ones((h, w, 4), np.float32)
        rgba[..., 0] = 0.1 + 0.8 * x / w
        rgba[..., 1] = 0.1 + 0.8 * y / h
        rgba[..., 2] = 0.5 + 0.3 * np.sin((x + 10 * k) / 15.0)
        frames.append(rgba)
    with MovieWriter(tmp_path / "odd.mp4", 24) as movie:
        for rgba in frames:
            movie.write(rgba)
    (pw, ph), decoded = _decode(tmp_path / "odd.mp4")
    assert (pw, ph) == (w + w % 2, h + h % 2) and len(decoded) == 3
    for rgba, got in zip(frames, decoded, strict=True):
        want = to_srgb8(rgba).astype(int)
        got = got.astype(int)
        err = np.abs(got[:h, :w] - want).mean()
        assert err < 2.0, err  # H.264 CRF 18 on smooth content; a rescale would be far off
        if w % 2:
            assert np.abs(got[:h, w] - want[:, w - 1]).mean() < 2.0
        if h % 2:
            assert np.abs(got[h, :w] - want[h - 1]).mean() < 2.0


def test_odd_size_render_cli(anim_stage, tmp_path, run_cli):
    r = run_cli("render", anim_stage, "-o", tmp_path / "x.mp4", "--frames", "0:1:0.5",
                "--size", "63x47")  # fmt: skip
    assert r.code == 0 and r.err == "", r.err
    assert "63x47" in r.out
    (pw, ph), frames = _decode(tmp_path / "x.mp4")
    assert (pw, ph) == (64, 48) and len(frames) == 3
