"""``usdanim template``: built-in and imported templates, errors, the committed sample."""

from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel
from template_helpers import validation_errors

REPO = Path(__file__).resolve().parent.parent


def test_builtin_small(run_cli, tmp_path):
    out = tmp_path / "t.usdc"
    r = run_cli("template", "-o", out, "--vertices", "3000")
    assert r.code == 0, r.err
    stage = Usd.Stage.Open(str(out))
    assert validation_errors(stage) == []
    assert UsdGeom.GetStageUpAxis(stage) == "Y" and UsdGeom.GetStageMetersPerUnit(stage) == 1
    body = stage.GetPrimAtPath("/Character/Body")
    assert body.HasAPI(UsdSkel.BindingAPI)
    pts = np.array(UsdGeom.Mesh(body).GetPointsAttr().Get())
    assert abs(len(pts) - 3000) <= 150
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    assert len(skel.GetJointsAttr().Get()) == 31


def test_committed_sample_is_what_the_command_writes(run_cli, tmp_path):
    sample = REPO / "samples" / "template.usda"
    out = tmp_path / "template.usda"
    r = run_cli("template", "-o", out)
    assert r.code == 0, r.err
    assert out.read_bytes() == sample.read_bytes()


def test_bad_arguments(run_cli, tmp_path):
    r = run_cli("template", "-o", tmp_path / "t.txt")
    assert r.code == 1 and "unsupported output format" in r.err
    assert r.err.count("\n") == 1
    r = run_cli("template", "-o", tmp_path / "t.usda", "--vertices", "10")
    assert r.code == 2
    r = run_cli("template", "-o", tmp_path / "t.usda", "--skeleton", "rig.json")
    assert r.code == 1 and "need a mesh SRC" in r.err
    r = run_cli("template", tmp_path / "missing.glb", "-o", tmp_path / "t.usda")
    assert r.code == 1 and "not found" in r.err
    assert not list(tmp_path.iterdir())


def test_import_each_shared_template(run_cli, shared_data, tmp_path):
    d = shared_data / "templates"
    mh = d / "makehuman_hm08"
    cases = [
        ([d / "RiggedFigure.usdz"], 19),
        ([d / "RobotExpressive.glb"], 43),
        (
            [
                mh / "base.obj",
                "--skeleton",
                mh / "rig.cmu_mb.json",
                "--weights",
                mh / "weights.cmu_mb.json",
            ],
            31,
        ),
    ]
    for i, (args, joints) in enumerate(cases):
        out = tmp_path / f"t{i}.usdz"
        r = run_cli("template", *args, "-o", out)
        assert r.code == 0, r.err
        stage = Usd.Stage.Open(str(out))
        assert validation_errors(stage) == []
        skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
        assert len(skel.GetJointsAttr().Get()) == joints


def test_import_errors(run_cli, shared_data, tmp_path):
    d = shared_data / "templates"
    mh = d / "makehuman_hm08"
    out = tmp_path / "o.usda"
    r = run_cli("template", mh / "base.obj", "-o", out)
    assert r.code == 1 and "needs a skeleton" in r.err
    r = run_cli(
        "template", d / "RobotExpressive.glb", "--skeleton", mh / "rig.cmu_mb.json", "-o", out
    )
    assert r.code == 1 and "only apply to bare meshes" in r.err
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    r = run_cli("template", mh / "base.obj", "--skeleton", bad, "-o", out)
    assert r.code == 1 and "bad.json: cannot read as JSON" in r.err
    weights = tmp_path / "w.json"
    weights.write_text('{"weights": {"Tail": [[0, 1.0]]}}')
    r = run_cli(
        "template",
        mh / "base.obj",
        "--skeleton",
        mh / "rig.cmu_mb.json",
        "--weights",
        weights,
        "-o",
        out,
    )
    assert r.code == 1 and "w.json: Tail: bone not in the skeleton" in r.err
    r = run_cli("template", tmp_path / "bad.json", "-o", out)
    assert r.code == 1 and "unsupported template format" in r.err
    r = run_cli(
        "template", "-o", tmp_path / "t.usda", "--vertices", "3000", d / "RiggedFigure.usdz"
    )
    assert r.code == 1 and "--vertices applies to the built-in" in r.err
    assert r.err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json", "w.json"]
