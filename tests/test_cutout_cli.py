"""``usdanim cutout`` end to end: outputs checked through OpenUSD, and every bad input."""

import subprocess
import sys

import numpy as np
import pytest

from usdanim import names
from usdanim.image.contour import rasterize_loop
from usdanim.image.io import read_mask, read_picture, write_image
from usdanim.image.sample import SampleParams, render_sample
from usdanim.usd.picture import read_picture_record
from usdanim.usd.stage import open_stage


def _iou(a, b):
    return float((a & b).sum() / (a | b).sum())


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sample")
    s = render_sample(SampleParams(width=256, height=384))
    s.save(folder / "pic.png", folder / "truth.png")
    ys, xs = np.nonzero(s.mask)
    rect = f"{xs.min() - 8},{ys.min() - 8},{xs.max() - xs.min() + 17},{ys.max() - ys.min() + 17}"
    return folder, s, rect


def _files(folder):
    return sorted(p.name for p in folder.iterdir())


def test_cutout_from_a_rectangle(run_cli, sample, tmp_path):
    folder, s, rect = sample
    out = tmp_path / "cut.usda"
    r = run_cli("cutout", folder / "pic.png", "-o", out, "--rect", rect, "--mask-out",
                tmp_path / "matte.png")  # fmt: skip
    assert r.code == 0, r.err
    assert _files(tmp_path) == ["cut.usda", "cut_overlay.png", "cut_plate.png", "matte.png"]
    record = read_picture_record(open_stage(out))
    assert record.method == "grabcut" and record.kind == "photo"
    assert record.plate == "cut_plate.png" and record.mask == "matte.png"
    assert record.source.endswith("pic.png") and not record.source.startswith("/")
    loop = record.loops[0]
    assert loop.part == "body" and len(loop) == 512
    assert _iou(rasterize_loop(loop.points, (256, 384)), s.mask) > 0.97
    matte = read_mask(tmp_path / "matte.png", (256, 384))
    assert _iou(matte, s.mask) > 0.98
    plate = read_picture(tmp_path / "cut_plate.png")
    assert plate.size == (256, 384)
    # the plate no longer shows the shirt: its red channel no longer dominates there
    torso = s.mask & (np.arange(384)[:, None] > s.joints["Neck"][1] + 20)
    torso &= np.arange(384)[:, None] < s.joints["Hips"][1] - 10
    assert (plate.rgb[torso][:, 0] - plate.rgb[torso][:, 2]).mean() < 0.05
    overlay = read_picture(tmp_path / "cut_overlay.png")
    assert overlay.size == (256, 384)
    # the camera stands the figure on y = 0, 1.75 m tall
    world = record.camera.pixel_to_world(loop.points)
    assert world[:, 1].min() == pytest.approx(0.0, abs=1e-6)
    assert np.ptp(world[:, 1]) == pytest.approx(1.75, rel=1e-6)


def test_cutout_is_deterministic(run_cli, sample, tmp_path):
    folder, _, rect = sample
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        assert run_cli("cutout", folder / "pic.png", "-o", tmp_path / name / "c.usda",
                       "--rect", rect, "-q").code == 0  # fmt: skip
    for name in ("c.usda", "c_plate.png", "c_overlay.png"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_cutout_from_a_mask_with_parts(run_cli, sample, tmp_path):
    folder, s, _ = sample
    arm = np.zeros_like(s.mask)
    x, y = s.joints["LeftForeArm"]
    arm[int(y) - 40 : int(y) + 40, int(x) - 30 : int(x) + 30] = True
    write_image(tmp_path / "arm.png", arm & s.mask)
    out = tmp_path / "parts.usda"
    r = run_cli("cutout", folder / "pic.png", "-o", out, "--mask", folder / "truth.png",
                "--parts", f"leftArm={tmp_path / 'arm.png'}", "--count", "100")  # fmt: skip
    assert r.code == 0, r.err
    record = read_picture_record(open_stage(out))
    assert [lp.part for lp in record.loops] == ["body", "leftArm"]
    assert [len(lp) for lp in record.loops] == [100, 100]
    assert record.method == "mask"
    stage = open_stage(out)
    assert stage.GetPrimAtPath(f"{names.FIT_PATH}/Contours/leftArm")


def test_cutout_of_a_real_drawing_by_the_drawing_path(run_cli, shared_data, tmp_path):
    folder = shared_data / "pictures" / "ad_char5"
    r = run_cli("cutout", folder / "texture.png", "-o", tmp_path / "bug.usda",
                "--rect", "0,0,257,279", "--mask-out", tmp_path / "m.png")  # fmt: skip
    assert r.code == 0, r.err
    truth = read_mask(folder / "mask.png", (257, 279))
    iou = _iou(read_mask(tmp_path / "m.png", (257, 279)), truth)
    print(f"ad_char5 via the CLI: IoU {iou:.4f}")
    assert iou >= 0.9
    assert read_picture_record(open_stage(tmp_path / "bug.usda")).kind == "drawing"


def _expect_error(run_cli, tmp_path, before, *argv, match):
    r = run_cli("cutout", *argv)
    assert r.code == 1, (r.out, r.err)
    lines = r.err.strip().splitlines()
    assert len(lines) == 1, r.err
    assert lines[0].startswith("usdanim cutout: error: ") and match in lines[0], lines[0]
    assert _files(tmp_path) == before, "something was written"


@pytest.fixture
def pic(sample, tmp_path):
    """The sample picture copied into the test's own folder (so we can see what is written)."""
    folder, s, rect = sample
    (tmp_path / "pic.png").write_bytes((folder / "pic.png").read_bytes())
    return tmp_path / "pic.png", s, rect


def test_unreadable_image(run_cli, tmp_path):
    (tmp_path / "junk.png").write_bytes(b"this is not a picture")
    _expect_error(run_cli, tmp_path, ["junk.png"], tmp_path / "junk.png", "-o",
                  tmp_path / "c.usda", match="cannot read the picture")  # fmt: skip


def test_truncated_image(run_cli, pic, tmp_path):
    path, _, rect = pic
    data = path.read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 3])
    _expect_error(run_cli, tmp_path, ["cut.png", "pic.png"], tmp_path / "cut.png", "-o",
                  tmp_path / "c.usda", "--rect", rect, match="cannot read the picture")  # fmt: skip


def test_truncated_image_prints_one_line_from_a_real_process(pic, tmp_path):
    path, _, rect = pic
    data = path.read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 3])
    r = subprocess.run(
        [sys.executable, "-m", "usdanim", "cutout", str(tmp_path / "cut.png"), "-o",
         str(tmp_path / "c.usda"), "--rect", rect],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 1
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr  # libpng's own messages silenced
    assert _files(tmp_path) == ["cut.png", "pic.png"]


def test_mask_of_another_size(run_cli, pic, tmp_path):
    path, _, _ = pic
    write_image(tmp_path / "small.png", np.ones((10, 10), bool))
    _expect_error(run_cli, tmp_path, ["pic.png", "small.png"], path, "-o", tmp_path / "c.usda",
                  "--mask", tmp_path / "small.png",
                  match="10x10 pixels but the picture is 256x384")  # fmt: skip


@pytest.mark.parametrize("fill,match", [(False, "is empty"), (True, "covers the whole picture")])
def test_empty_or_full_mask(run_cli, pic, tmp_path, fill, match):
    path, _, _ = pic
    write_image(tmp_path / "m.png", np.full((384, 256), fill))
    _expect_error(run_cli, tmp_path, ["m.png", "pic.png"], path, "-o", tmp_path / "c.usda",
                  "--mask", tmp_path / "m.png", match=match)  # fmt: skip


@pytest.mark.parametrize("rect", ["300,10,50,50", "-100,-100,50,50"])
def test_rectangle_outside_the_picture(run_cli, pic, tmp_path, rect):
    path, _, _ = pic
    _expect_error(run_cli, tmp_path, ["pic.png"], path, "-o", tmp_path / "c.usda", f"--rect={rect}",
                  match="--rect")  # fmt: skip


@pytest.mark.parametrize("extra", [[], ["--rect", "20,20,60,80"], ["--kind", "drawing"]])
def test_no_separable_foreground(run_cli, tmp_path, extra):
    write_image(tmp_path / "flat.png", np.full((120, 100, 3), 0.6, np.float32))
    _expect_error(run_cli, tmp_path, ["flat.png"], tmp_path / "flat.png", "-o",
                  tmp_path / "c.usda", *extra, match="no foreground")  # fmt: skip


def test_missing_picture_and_overwriting_an_input(run_cli, pic, tmp_path):
    path, _, rect = pic
    _expect_error(run_cli, tmp_path, ["pic.png"], tmp_path / "nope.png", "-o",
                  tmp_path / "c.usda", match="not found")  # fmt: skip
    _expect_error(run_cli, tmp_path, ["pic.png"], path, "-o", tmp_path / "c.usda", "--rect",
                  rect, "--mask-out", path, match="overwrite an input")  # fmt: skip
    _expect_error(run_cli, tmp_path, ["pic.png"], path, "-o", tmp_path / "c.png",
                  match="unsupported output format")  # fmt: skip
