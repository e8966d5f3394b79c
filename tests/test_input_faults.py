"""Corrupt or absurd input: refused with one line naming the file, nothing written.

Each case asserts the exit status, exactly one stderr line naming the file
and the output folder left as it was.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, one_error
from pxr import Sdf, Usd, UsdGeom

from usdanim import names

SAMPLES = REPO / "samples"


def _files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_truncated_jpeg_is_refused(tmp_path, run_cli):
    import OpenImageIO as oiio  # noqa: N813

    whole = tmp_path / "whole.jpg"
    assert oiio.ImageBuf(str(SAMPLES / "picture.png")).write(str(whole))
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    before = _files(tmp_path)
    r = run_cli("cutout", cut, "--mask", SAMPLES / "picture_mask.png", "-o", tmp_path / "c.usda")
    one_error(r, "cutout", f"{cut}: ", "truncated or corrupt")
    assert _files(tmp_path) == before
    r = run_cli("cutout", whole, "--mask", SAMPLES / "picture_mask.png", "-o", tmp_path / "c.usda")
    assert r.code == 0, r.err  # the complete file is fine


def test_huge_picture_is_refused_from_its_header(tmp_path, run_cli, monkeypatch):
    """The memory estimate comes from the header, before any pixel is decoded: with the
    limit lowered to 1 MiB the 512x768 sample (4.5 MiB as float RGB), which is smaller
    than the working resolution and so cannot be read in strips at a smaller one, is
    refused, and the decoder is never called."""
    import OpenImageIO as oiio  # noqa: N813

    import usdanim.image.io as io

    monkeypatch.setattr(io, "MAX_PICTURE_BYTES", 1 << 20)
    decoded = []
    real_read = oiio.ImageBuf.read
    monkeypatch.setattr(
        oiio.ImageBuf, "read", lambda *a, **k: decoded.append(1) or real_read(*a, **k)
    )
    pic = SAMPLES / "picture.png"
    r = run_cli("cutout", pic, "--rect", "10,10,100,100", "-o", tmp_path / "c.usda")
    one_error(r, "cutout", f"{pic}: ", "512x768", "GiB", "scale it down")
    assert decoded == [] and _files(tmp_path) == []


def test_truncated_glb_is_refused(tmp_path, run_cli, shared_data):
    glb = shared_data / "templates" / "RobotExpressive.glb"
    half = tmp_path / "half.glb"
    half.write_bytes(glb.read_bytes()[: glb.stat().st_size // 2])
    r = run_cli("template", half, "-o", tmp_path / "t.usda")
    one_error(r, "template", f"{half}: ", "truncated")
    assert _files(tmp_path) == ["half.glb"]


def test_obj_face_index_out_of_range(tmp_path, run_cli):
    obj = tmp_path / "bad.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n")
    skel = tmp_path / "j.json"
    skel.write_text('{"joints": {"Hips": {"position": [0, 0, 0]}}}')
    r = run_cli("template", obj, "--skeleton", skel, "-o", tmp_path / "t.usda")
    one_error(r, "template", f"{obj}:5: ", "vertex 9", "only 3 vertices")
    assert _files(tmp_path) == ["bad.obj", "j.json"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["cutout", SAMPLES / "picture.png", "-o", "{tmp}/c.usda", "--rect", "inf,0,10,10"],
         "finite"),
        (["cutout", SAMPLES / "picture.png", "-o", "{tmp}/c.usda", "--rect", "nan,0,10,10"],
         "finite"),
        (["cutout", SAMPLES / "picture.png", "-o", "{tmp}/c.usda", "--rect", "0,0,1e300,10"],
         "finite"),
    ],
)  # fmt: skip
def test_absurd_rectangles(tmp_path, run_cli, argv, message):
    r = run_cli(*[str(a).replace("{tmp}", str(tmp_path)) for a in argv])
    assert r.code == 2 and "Traceback" not in r.err  # a usage error (tests/test_cli_contract.py)
    line = r.err.strip().splitlines()[-1]
    assert line.startswith(f"usdanim {argv[0]}: error: argument --rect: ") and message in line
    assert _files(tmp_path) == []


@pytest.mark.parametrize(
    "argv",
    [
        ["bvh2usd", SAMPLES / "walk.bvh", "-o", "{tmp}/w.usda", "--scale", "1e300"],
        ["bvh2usd", SAMPLES / "walk.bvh", "-o", "{tmp}/w.usda", "--scale", "inf"],
        ["animate", SAMPLES / "template.usda", "--bvh", SAMPLES / "walk.bvh", "-o",
         "{tmp}/w.usda", "--ground", "1e300"],
        ["animate", SAMPLES / "template.usda", "--bvh", SAMPLES / "walk.bvh", "-o",
         "{tmp}/w.usda", "--ground", "nan"],
        ["bvh2usd", SAMPLES / "walk.bvh", "-o", "{tmp}/w.usda", "--end", "99999999999"],
    ],
)  # fmt: skip
def test_absurd_numbers_are_usage_errors(tmp_path, run_cli, argv):
    r = run_cli(*[str(a).replace("{tmp}", str(tmp_path)) for a in argv])
    assert r.code == 2, r.err
    assert r.err.strip().splitlines()[-1].startswith(f"usdanim {argv[0]}: error: argument")
    assert _files(tmp_path) == []


def test_all_joints_at_one_pixel(tmp_path, run_cli):
    data = json.loads((SAMPLES / "picture_joints.json").read_text())
    data["joints"] = {k: [100, 100.5] for k in data["joints"]}
    joints = tmp_path / "j.json"
    joints.write_text(json.dumps(data))
    r = run_cli("fit", "--image", SAMPLES / "picture.png", "--mask", SAMPLES / "picture_mask.png",
                "--joints", joints, "-o", tmp_path / "c.usda")  # fmt: skip
    one_error(r, "fit", f"{joints}: ", "within 2 pixels")
    assert _files(tmp_path) == ["j.json"]


@pytest.fixture
def nan_anchor_stage(fitted_stage, tmp_path):
    """The fitted sample with its side files, one anchor point made NaN."""
    folder = tmp_path / "in"
    shutil.copytree(fitted_stage.parent, folder)
    path = folder / fitted_stage.name
    layer = Sdf.Layer.FindOrOpen(str(path))
    stage = Usd.Stage.Open(layer)
    attr = stage.GetPrimAtPath(names.FIT_PATH).GetAttribute(names.ATTR_ANCHOR_POINTS)
    pts = np.array(attr.Get(), dtype=np.float32)
    pts[0, 0] = np.nan
    attr.Set(pts.tolist())
    layer.Save()
    return path


def test_nan_anchor_in_fit_from_is_refused(nan_anchor_stage, tmp_path, run_cli):
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("fit", "--from", nan_anchor_stage, "-o", out / "refit.usda")
    one_error(r, "fit", f"{nan_anchor_stage}: ", names.ATTR_ANCHOR_POINTS, "NaN")
    assert _files(out) == []


def test_validate_reports_nan_anchors_and_points(nan_anchor_stage, tmp_path, run_cli):
    r = run_cli("validate", nan_anchor_stage)
    assert r.code == 1
    assert names.ATTR_ANCHOR_POINTS in r.out and "must be finite" in r.out, r.out
    stage = Usd.Stage.CreateNew(str(tmp_path / "nan.usda"))
    mesh = UsdGeom.Mesh.Define(stage, "/M")
    mesh.CreatePointsAttr([(0, 0, 0), (float("nan"), 0, 0), (0, 1, 0)])
    mesh.CreateFaceVertexCountsAttr([3])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
    xf = UsdGeom.Xform.Define(stage, "/X")
    xf.AddTranslateOp().Set((float("inf"), 0, 0), 2)
    stage.SetDefaultPrim(stage.GetPrimAtPath("/M"))
    stage.Save()
    r = run_cli("validate", tmp_path / "nan.usda")
    assert r.code == 1
    lines = [ln for ln in r.out.splitlines() if "usdanim:finiteValues" in ln]
    assert any("/M: points: 1 NaN" in ln and "at default" in ln for ln in lines), r.out
    assert any("/X: xformOp:translate: 1 NaN" in ln and "time 2" in ln for ln in lines), r.out


def test_render_of_a_very_long_stage_asks_for_frames(tmp_path, run_cli):
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from render_stages import save_with_plate

    path = save_with_plate(tmp_path)
    layer = Sdf.Layer.FindOrOpen(str(path))
    layer.endTimeCode = 50000
    layer.Save()
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("render", path, "-o", out / "x.mp4")
    one_error(r, "render", f"{path}: ", "50001 frames", "--frames")
    assert _files(out) == []
    r = run_cli("render", path, "-o", out / "x.mp4", "--frames", "0:1:0.5")
    assert r.code == 0, r.err


# Every error names its file: errors raised where only pixels or names are seen
# (the cut-out, a joint map's contents) carry the file they are about.


def _flat_png(path: Path, size=(160, 120), colour=(0.8, 0.8, 0.8)) -> Path:
    import OpenImageIO as oiio  # noqa: N813

    buf = oiio.ImageBuf(oiio.ImageSpec(size[0], size[1], 3, oiio.UINT8))
    oiio.ImageBufAlgo.fill(buf, list(colour))
    assert buf.write(str(path))
    return path


def test_cutout_with_no_foreground_names_the_picture(tmp_path, run_cli):
    pic = _flat_png(tmp_path / "flat.png")
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("cutout", pic, "-o", out / "c.usda")
    one_error(r, "cutout", f"{pic}: ", "no foreground")
    assert _files(out) == []


def test_cutout_failing_inside_a_rect_names_the_picture(tmp_path, run_cli):
    pic = _flat_png(tmp_path / "flat.png")
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("cutout", pic, "--rect", "20,20,100,80", "-o", out / "c.usda")
    one_error(r, "cutout", f"{pic}: ")
    assert _files(out) == []


def test_fit_cutout_failure_names_the_picture(tmp_path, run_cli):
    pic = _flat_png(tmp_path / "flat.png")
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("fit", "--image", pic, "-o", out / "c.usda")
    one_error(r, "fit", f"{pic}: ", "no foreground")
    assert _files(out) == []


@pytest.mark.parametrize("mapping", [{"LeftWing": None}, {"LeftArm": "LeftWing"}])
def test_a_joint_maps_unknown_joint_names_the_map(mapping, builtin_small, tmp_path, run_cli):
    from usdanim.usd.template_io import write_template_stage

    character = tmp_path / "t.usda"
    write_template_stage(builtin_small, character)
    path = tmp_path / "map.json"
    path.write_text(json.dumps(mapping))
    out = tmp_path / "out"
    out.mkdir()
    argv = ("animate", character, "--bvh", SAMPLES / "walk.bvh", "--map", path)
    r = run_cli(*argv, "-o", out / "a.usda", "--end", "3")
    one_error(r, "animate", f"{path}: LeftWing: ", "not a ")
    assert _files(out) == []


# Huge pictures: above MAX_PICTURE_BYTES a picture is read in strips of scanlines at the
# working resolution; above MAX_HUGE_PICTURE_BYTES it is still refused from its header.


def _figure_png(path: Path, w: int, h: int, alpha: bool = False) -> Path:
    """Flat blue-grey with a drawn orange figure (a box body, a disc head), made by OIIO."""
    import OpenImageIO as oiio  # noqa: N813

    nch = 4 if alpha else 3
    buf = oiio.ImageBuf(oiio.ImageSpec(w, h, nch, oiio.UINT8))
    oiio.ImageBufAlgo.fill(buf, [0.4, 0.5, 0.6, 1.0][:nch])
    body = oiio.ROI(w * 2 // 5, w * 3 // 5, h * 3 // 10, h * 9 // 10)
    oiio.ImageBufAlgo.fill(buf, [0.9, 0.5, 0.1, 1.0][:nch], roi=body)
    oiio.ImageBufAlgo.render_box(
        buf, w // 3, h // 20, w * 2 // 3, h // 4, [0.9, 0.5, 0.1, 0.5][:nch], fill=True
    )
    assert buf.write(str(path)), buf.geterror()
    return path


def _srgb_decode(v):
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _srgb_encode(v):
    return np.where(v <= 0.0031308, v * 12.92, 1.055 * np.power(v, 1 / 2.4) - 0.055)


@pytest.mark.parametrize(
    ("name", "alpha"), [("big.png", False), ("big.png", True), ("big.exr", True)]
)
def test_huge_picture_is_read_in_strips_like_a_direct_downsample(
    tmp_path, monkeypatch, name, alpha
):
    """With the limits lowered, a 1500x1100 picture takes the strip path (strips of a few
    dozen rows, not aligned with the output rows); the result equals the whole picture
    area-averaged in linear light by cv2.resize INTER_AREA (8-bit sRGB PNG: the byte
    table; half-float EXR: linear values)."""
    import cv2
    import OpenImageIO as oiio  # noqa: N813

    import usdanim.image.io as io

    pic = _figure_png(tmp_path / name, 1500, 1100, alpha)
    raw = oiio.ImageBuf(str(pic)).get_pixels(oiio.FLOAT)  # independent full decode
    monkeypatch.setattr(io, "MAX_PICTURE_BYTES", 1 << 20)
    monkeypatch.setattr(io, "STRIP_BYTES", 37 * 1500 * raw.shape[2] * 4)  # 37 rows a strip
    got = io.read_picture(pic, max_side=400)
    assert got.original_size == (1500, 1100) and got.size == (400, 293)
    assert got.scale == pytest.approx(400 / 1500)
    lin = raw[..., :3].astype(np.float64)
    lin = (_srgb_decode(lin) if name.endswith(".png") else lin).astype(np.float32)
    want = _srgb_encode(cv2.resize(lin, (400, 293), interpolation=cv2.INTER_AREA))
    np.testing.assert_allclose(got.rgb, want, atol=2e-4)
    if alpha:
        want_a = cv2.resize(raw[..., 3], (400, 293), interpolation=cv2.INTER_AREA)
        np.testing.assert_allclose(got.alpha, want_a, atol=2e-4)
    else:
        assert got.alpha is None


def test_huge_picture_above_the_hard_limit_is_refused(tmp_path, run_cli, monkeypatch):
    import usdanim.image.io as io

    pic = _figure_png(tmp_path / "big.png", 1500, 1100)
    monkeypatch.setattr(io, "MAX_PICTURE_BYTES", 1 << 20)
    monkeypatch.setattr(io, "MAX_HUGE_PICTURE_BYTES", 8 << 20)  # the picture needs 18.9 MiB
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("cutout", pic, "-o", out / "c.usda")
    one_error(r, "cutout", f"{pic}: ", "1500x1100", "scale it down")
    assert _files(out) == []
    # below the hard limit the same picture is cut out at the working resolution
    monkeypatch.setattr(io, "MAX_HUGE_PICTURE_BYTES", 32 << 20)
    r = run_cli("cutout", pic, "--max-side", "500", "-o", out / "c.usda")
    assert r.code == 0, r.err


@pytest.mark.slow
def test_a_12000x9000_picture_is_read_at_the_working_resolution(tmp_path):
    """A real picture over the default 1 GiB limit (1.2 GiB as float RGB): read in strips,
    the flat background and the box body keep their exact colours at 2048x1536. (Slow:
    writing the 108-megapixel PNG alone takes ~20 s on a loaded machine.)"""
    import usdanim.image.io as io

    pic = _figure_png(tmp_path / "huge.png", 12000, 9000)
    assert io.MAX_PICTURE_BYTES < 12000 * 9000 * 3 * 4
    got = io.read_picture(pic)
    assert got.original_size == (12000, 9000) and got.size == (2048, 1536)
    q = lambda v: round(v * 255) / 255  # noqa: E731 (the 8-bit values OIIO wrote)
    np.testing.assert_allclose(got.rgb[5, 5], [q(0.4), q(0.5), q(0.6)], atol=1e-4)
    np.testing.assert_allclose(got.rgb[1000, 1024], [q(0.9), q(0.5), q(0.1)], atol=1e-4)


def test_mask_of_a_huge_picture_is_read_at_the_working_resolution(tmp_path, run_cli, monkeypatch):
    """cutout --mask on a picture over the limit: the mask (as big) is read in strips too,
    and --mask-out is written at the picture file's size."""
    import OpenImageIO as oiio  # noqa: N813

    import usdanim.image.io as io

    pic = _figure_png(tmp_path / "big.png", 1500, 1100)
    mask = oiio.ImageBuf(oiio.ImageSpec(1500, 1100, 1, oiio.UINT8))
    oiio.ImageBufAlgo.fill(mask, [1.0], roi=oiio.ROI(600, 900, 330, 990))
    assert mask.write(str(tmp_path / "mask.png"))
    monkeypatch.setattr(io, "MAX_PICTURE_BYTES", 1 << 20)
    out = tmp_path / "out"
    out.mkdir()
    argv = ("cutout", pic, "--mask", tmp_path / "mask.png", "--max-side", "500")
    r = run_cli(*argv, "--mask-out", out / "m.png", "-o", out / "c.usda")
    assert r.code == 0, r.err
    written = oiio.ImageBuf(str(out / "m.png"))
    assert (written.spec().width, written.spec().height) == (1500, 1100)
    got = written.get_pixels(oiio.FLOAT)[..., 0] >= 0.5
    want = np.zeros((1100, 1500), bool)
    want[330:990, 600:900] = True
    assert (got != want).mean() < 0.005  # the edge is resampled through 500 px
