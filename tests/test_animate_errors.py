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


def test_a_fit_with_collapsed_triangles_keeps_its_picture_and_record(fitted_stage, tmp_path,
                                                                     run_cli, caplog):  # fmt: skip
    """A fit can squeeze triangles to nothing (a stick figure's limbs): a copy of the
    fitted stage with one vertex's whole fan collapsed onto it (6 zero-area faces; a
    repair would drop them and the vertex) animates as written: the take keeps the
    picture, its cameras, the plate and the record, the Body keeps every vertex, and no
    repair or re-authoring is reported."""
    import logging
    import shutil
    from pathlib import Path

    import numpy as np

    from usdanim import names

    folder = tmp_path / "fit"
    shutil.copytree(fitted_stage.parent, folder)
    path = folder / fitted_stage.name
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(f"{names.CHARACTER_PATH}/{names.BODY_NAME}"))
    points = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64)
    faces = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
    v = int(faces[len(faces) // 2, 0])
    ring = np.unique(faces[(faces == v).any(axis=1)])
    points[ring] = points[v]  # every face around v has no area
    mesh.GetPointsAttr().Set(points.astype(np.float32).tolist())
    stage.Save()
    n_collapsed = int((faces == v).any(axis=1).sum())
    assert n_collapsed >= 3
    out = tmp_path / "take.usda"
    with caplog.at_level(logging.INFO, logger="usdanim"):
        walk = Path(__file__).resolve().parent.parent / "samples" / "walk.bvh"
        r = run_cli("animate", path, "--bvh", walk, "-o", out, "--end", "20", "-v")
    assert r.code == 0, r.err
    said = r.err + caplog.text
    assert "repaired" not in said and "re-authoring" not in said, said
    take = Usd.Stage.Open(str(out))
    for prim in (names.PICTURE_PATH, f"{names.PICTURE_PATH}/Camera", names.FIT_PATH):
        assert take.GetPrimAtPath(prim), prim
    body = UsdGeom.Mesh(take.GetPrimAtPath(f"{names.CHARACTER_PATH}/{names.BODY_NAME}"))
    assert len(body.GetPointsAttr().Get()) == len(points)
