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
    limit lowered to 1 MiB the 512x768 sample (4.5 MiB as float RGB) is refused, and the
    decoder is never called. (A real 10000x10000 PNG is refused the same way at the
    default 1 GiB limit; it takes ~10 s to make, so it is not made here.)"""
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
    one_error(r, argv[0], "--rect", message)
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
