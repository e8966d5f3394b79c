"""``usdanim render``: every output read back by an independent reader, and bad input.

PNG/EXR/GIF are read with OpenImageIO, MP4 with OpenCV's VideoCapture; the
transparent-frame silhouette is compared with UsdSkel.BakeSkinning's points
drawn by the reference ray caster.
"""

from __future__ import annotations

import numpy as np
import pytest
from raster_reference import ray_cast
from render_stages import (
    PICTURE_SIZE,
    column,
    picture_matrix,
    quads_to_triangles,
    save_with_plate,
)
from test_render_usd import baked_world_points

from usdanim import names


def read_oiio(path, subimage=0):
    import OpenImageIO as oiio  # noqa: N813

    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        assert inp.seek_subimage(subimage, 0)
        spec = inp.spec()
        return inp.read_image("float"), spec
    finally:
        inp.close()


def count_subimages(path) -> int:
    import OpenImageIO as oiio  # noqa: N813

    inp = oiio.ImageInput.open(str(path))
    n = 0
    while inp.seek_subimage(n, 0):
        n += 1
    inp.close()
    return n


@pytest.fixture
def stage_file(tmp_path):
    return save_with_plate(tmp_path)


def test_transparent_png_frames_folder(stage_file, tmp_path, run_cli):
    out = tmp_path / "frames"
    r = run_cli("render", stage_file, "-o", f"{out}/", "--no-plate", "--samples", "1")
    assert r.code == 0, r.err
    files = sorted(p.name for p in out.iterdir())
    assert files == ["walk.0000.png", "walk.0001.png"]
    pixels, spec = read_oiio(out / "walk.0001.png")
    assert (spec.width, spec.height, spec.nchannels) == (*PICTURE_SIZE, 4)
    alpha = pixels[..., 3]
    _, quads = column()
    w, h = PICTURE_SIZE
    tri, _, _, _ = ray_cast(
        baked_world_points(1.0), quads_to_triangles(quads), picture_matrix(), w, h
    )
    assert np.all(alpha[tri < 0] == 0.0)  # alpha 0 outside the character
    assert (alpha[tri >= 0] == 1.0).mean() >= 0.99
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # no temporary left


def test_exr_frames_are_linear_half_rgba(stage_file, tmp_path, run_cli):
    out = tmp_path / "exr"
    r = run_cli("render", stage_file, "-o", out, "--frame-format", "exr", "--frames", "1")
    assert r.code == 0, r.err
    pixels, spec = read_oiio(out / "walk.0001.exr")
    assert (spec.width, spec.height, spec.nchannels) == (*PICTURE_SIZE, 4)
    assert str(spec.format) == "half"
    assert np.all(pixels[..., 3] == 1.0)  # opaque: the plate is behind everything


def test_mp4_has_every_frame(stage_file, tmp_path, run_cli):
    import cv2

    out = tmp_path / "walk.mp4"
    r = run_cli("render", stage_file, "-o", out, "--frames", "0:1:0.25", "--size", "64x48")
    assert r.code == 0, r.err
    cap = cv2.VideoCapture(str(out))
    assert cap.isOpened()
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 5
    assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (64, 48)
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(96.0)  # 24 tcps / step 0.25
    fourcc = int(cap.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode().lower()
    assert fourcc in ("avc1", "h264"), fourcc  # H.264, what every player reads
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    assert len(frames) == 5
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0  # it moves


def test_gif_has_one_subimage_per_frame(stage_file, tmp_path, run_cli):
    out = tmp_path / "walk.gif"
    r = run_cli("render", stage_file, "-o", out, "--frames", "0:1:0.5", "--view", "orbit")
    assert r.code == 0, r.err
    assert count_subimages(out) == 3
    first, spec = read_oiio(out, 0)
    last, _ = read_oiio(out, 2)
    assert (spec.width, spec.height) == (512, 512)
    assert np.abs(first - last).mean() > 0.005


def test_contact_sheet_size(stage_file, tmp_path, run_cli):
    out = tmp_path / "sheet.png"
    r = run_cli(
        "render", stage_file, "-o", out, "--contact-sheet", "4", "--frames", "0:1:0.1",
        "--size", "64x48", "--shadow", "--view", "three-quarter",
    )  # fmt: skip
    assert r.code == 0, r.err
    _, spec = read_oiio(out)
    # 4 tiles of 64x48 in a 2x2 grid with 4-pixel gaps.
    assert (spec.width, spec.height) == (2 * 64 + 3 * 4, 2 * 48 + 3 * 4)
    assert "contact sheet of 4 frames" in r.out


def test_single_frame_and_default_camera(stage_file, tmp_path, run_cli):
    out = tmp_path / "still.png"
    r = run_cli("render", stage_file, "-o", out)
    assert r.code == 0, r.err
    assert f"{names.PICTURE_PATH}/Camera" in r.out
    pixels, spec = read_oiio(out)
    assert (spec.width, spec.height, spec.nchannels) == (*PICTURE_SIZE, 3)  # opaque plate


@pytest.mark.parametrize("view", ["front", "side", "back", "three-quarter"])
def test_free_views_frame_the_character(stage_file, tmp_path, run_cli, view):
    out = tmp_path / f"{view}.png"
    r = run_cli("render", stage_file, "-o", out, "--view", view, "--size", "64x64", "-q")
    assert r.code == 0 and r.out == "", r.err
    pixels, spec = read_oiio(out)
    alpha = pixels[..., 3]
    ys, xs = np.nonzero(alpha > 0)
    assert spec.nchannels == 4 and len(ys) > 100
    # Framed: the character fills most of the height with a margin on every side.
    assert ys.min() >= 1 and ys.max() <= 62 and ys.max() - ys.min() > 40


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["-o", "{tmp}/x.avi"], "unknown output type '.avi'"),
        (["-o", "{tmp}/x.png", "--frames", "0:1"], "holds one"),
        (["-o", "{tmp}/x.png", "--camera", "/Nope"], "no camera at /Nope"),
        (["-o", "{tmp}/x.gif", "--contact-sheet", "3"], "--contact-sheet writes one .png"),
        (
            ["-o", "{tmp}/x.png", "--camera", f"{names.PICTURE_PATH}/Camera", "--view", "side"],
            "not both",
        ),
    ],
)
def test_bad_input_is_one_clear_error(stage_file, tmp_path, run_cli, argv, message):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    r = run_cli("render", stage_file, *argv)
    assert r.code == 1, r.err
    assert message in r.err and r.err.count("\n") == 1 and "Traceback" not in r.err
    leftovers = [p.name for p in tmp_path.iterdir() if p.name not in ("walk.usda", "plate.png")]
    assert leftovers == []  # no partial output


def test_missing_stage_usage_errors_and_input_protection(stage_file, tmp_path, run_cli):
    r = run_cli("render", tmp_path / "missing.usda", "-o", tmp_path / "x.png")
    assert r.code == 1 and "not found" in r.err
    assert run_cli("render", stage_file, "-o", tmp_path / "x.png", "--size", "big").code == 2
    assert run_cli("render", stage_file, "-o", tmp_path / "x.png", "--frames", "2:1").code == 2
    before = (stage_file.parent / "plate.png").read_bytes()
    r = run_cli("render", stage_file, "-o", stage_file.parent / "plate.png")  # its texture
    assert r.code == 1 and "overwrite an input" in r.err
    assert (stage_file.parent / "plate.png").read_bytes() == before
    r = run_cli("render", stage_file, "-o", stage_file)
    assert r.code == 1 and "unknown output type" in r.err


def test_outputs_are_deterministic(stage_file, tmp_path, run_cli):
    for name in ("a.png", "a.exr", "a.mp4", "a.gif"):
        digests = []
        for run in ("1", "2"):
            (tmp_path / run).mkdir(exist_ok=True)
            out = tmp_path / run / name
            frames = ["--frames", "0:1:0.5"] if name.endswith(("mp4", "gif")) else []
            assert run_cli("render", stage_file, "-o", out, "--shadow", *frames).code == 0
            digests.append(out.read_bytes())
        assert digests[0] == digests[1], name
