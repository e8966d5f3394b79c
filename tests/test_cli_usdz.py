"""``--usdz`` on every command that writes a stage: a package beside the output that
OpenUSD opens, that validates and that carries the files the stage references."""

import zipfile

import pytest
from conftest import REPO
from pxr import Usd

from usdanim.usd.validate import errors_only, validate_file

SAMPLES = REPO / "samples"


def _check_package(path, n_files):
    assert path.is_file()
    assert len(zipfile.ZipFile(path).namelist()) == n_files
    assert Usd.Stage.Open(str(path)).GetDefaultPrim()
    assert errors_only(validate_file(path)) == []


def test_bvh2usd_usdz(tmp_path, run_cli):
    r = run_cli("bvh2usd", SAMPLES / "walk.bvh", "-o", tmp_path / "walk.usda", "--usdz")
    assert r.code == 0 and "walk.usdz" in r.out
    _check_package(tmp_path / "walk.usdz", 1)


def test_template_usdz(tmp_path, run_cli):
    r = run_cli("template", "-o", tmp_path / "t.usdc", "--vertices", "2000", "--usdz")
    assert r.code == 0
    _check_package(tmp_path / "t.usdz", 1)


def test_cutout_usdz_holds_plate_and_picture(tmp_path, run_cli):
    pic = SAMPLES / "picture.png"
    r = run_cli("cutout", pic, "-o", tmp_path / "cut.usda", "--mask", SAMPLES / "picture_mask.png",
                "--usdz")  # fmt: skip
    assert r.code == 0
    _check_package(tmp_path / "cut.usdz", 3)  # the layer, the plate, the source picture


@pytest.mark.parametrize("cmd", ["template"])
def test_usdz_never_overwrites_an_input(tmp_path, run_cli, cmd):
    src = tmp_path / "t.usdz"
    assert run_cli("template", "-o", src, "--vertices", "2000").code == 0
    before = src.read_bytes()
    r = run_cli(cmd, src, "-o", tmp_path / "t.usda", "--usdz")
    assert r.code == 1 and "overwrite an input" in r.err
    assert src.read_bytes() == before


def test_render_reads_textures_inside_a_usdz(tmp_path, run_cli, fitted_stage):
    """A fitted character packaged as .usdz renders exactly like its .usda: the texture
    and the plate are read from inside the package (through Ar), not reported missing."""
    import numpy as np

    from usdanim.image.io import read_picture
    from usdanim.usd.stage import package_usdz

    package = package_usdz(fitted_stage, tmp_path / "character.usdz")
    images = []
    for src, name in ((fitted_stage, "a.png"), (package, "b.png")):
        r = run_cli("render", src, "-o", tmp_path / name, "--size", "96x144")
        assert r.code == 0 and "not found" not in r.err, r.err
        images.append(np.asarray(read_picture(tmp_path / name).rgb))
    assert images[0].std() > 0.05  # textured, not one flat colour
    assert np.array_equal(images[0], images[1])
