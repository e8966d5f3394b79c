"""``usdanim animate`` on bad input: exit code 1, one clear line, nothing written."""

from __future__ import annotations

import json

import pytest
from pxr import Usd, UsdGeom

from usdanim.usd.template_io import write_template_stage


@pytest.fixture(scope="module")
def builtin_stage(builtin_small, tmp_path_factory):
    path = tmp_path_factory.mktemp("builtin") / "template.usda"
    write_template_stage(builtin_small, path)
    return path


def _one_line_and_nothing(r, out, *words):
    assert r.code == 1
    lines = r.err.strip().splitlines()
    assert len(lines) == 1, r.err
    assert lines[0].startswith("usdanim animate: error: ")
    for word in words:
        assert word in lines[0], lines[0]
    assert not out.exists()
    assert not list(out.parent.glob(f".{out.stem}*"))  # no temporary file left


def test_a_bvh_with_no_joint_that_maps(builtin_stage, tmp_path, run_cli):
    bvh = tmp_path / "gears.bvh"
    bvh.write_text(
        "HIERARCHY\nROOT Crank\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Xrotation Yrotation\n JOINT Gear\n {\n  OFFSET 0 10 0\n  CHANNELS 3 "
        "Zrotation Xrotation Yrotation\n  End Site\n  {\n   OFFSET 0 5 0\n  }\n }\n}\n"
        "MOTION\nFrames: 2\nFrame Time: 0.0333333\n0 0 0 0 0 0 0 0 0\n0 0 0 10 0 0 5 0 0\n"
    )
    out = tmp_path / "out.usda"
    r = run_cli("animate", builtin_stage, "--bvh", bvh, "-o", out)
    _one_line_and_nothing(r, out, str(bvh), "no joint")


def test_a_map_naming_unknown_joints(builtin_stage, shared_data, tmp_path, run_cli):
    mapping = tmp_path / "map.json"
    mapping.write_text(json.dumps({"LeftArm": "LeftWing"}))
    out = tmp_path / "out.usda"
    r = run_cli(
        "animate",
        builtin_stage,
        "--bvh",
        shared_data / "bvh" / "cmu_12_01_walk.bvh",
        "-o",
        out,
        "--map",
        mapping,
    )
    _one_line_and_nothing(r, out, "LeftWing")
    mapping.write_text("{not json")
    r = run_cli(
        "animate",
        builtin_stage,
        "--bvh",
        shared_data / "bvh" / "cmu_12_01_walk.bvh",
        "-o",
        out,
        "--map",
        mapping,
    )
    _one_line_and_nothing(r, out, str(mapping))


def test_a_stage_with_no_skeleton(shared_data, tmp_path, run_cli):
    stage = Usd.Stage.CreateNew(str(tmp_path / "mesh.usda"))
    UsdGeom.Mesh.Define(stage, "/Thing").CreatePointsAttr([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
    stage.Save()
    out = tmp_path / "out.usda"
    r = run_cli(
        "animate",
        tmp_path / "mesh.usda",
        "--bvh",
        shared_data / "bvh" / "cmu_12_01_walk.bvh",
        "-o",
        out,
    )
    _one_line_and_nothing(r, out, "no Skeleton")


def test_other_bad_arguments(builtin_stage, shared_data, tmp_path, run_cli):
    bvh = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    out = tmp_path / "out.usda"
    _one_line_and_nothing(
        run_cli("animate", builtin_stage, "--bvh", tmp_path / "none.bvh", "-o", out),
        out,
        "none.bvh",
    )
    _one_line_and_nothing(
        run_cli("animate", builtin_stage, "--bvh", bvh, "-o", tmp_path / "out.txt"),
        tmp_path / "out.txt",
        "format",
    )
    _one_line_and_nothing(
        run_cli("animate", builtin_stage, "--bvh", bvh, "--bvh", bvh, "-o", out), out, "folder"
    )
    _one_line_and_nothing(
        run_cli("animate", builtin_stage, "--bvh", bvh, "-o", out, "--start", "9999"),
        out,
        "start frame",
    )
    before = builtin_stage.read_bytes()
    r = run_cli("animate", builtin_stage, "--bvh", bvh, "-o", builtin_stage)
    assert r.code == 1 and "overwrite" in r.err and builtin_stage.read_bytes() == before
    assert run_cli("animate", builtin_stage, "-o", out).code == 2  # --bvh is required
    assert run_cli("animate", builtin_stage, "--bvh", bvh, "-o", out, "--up", "w").code == 2
