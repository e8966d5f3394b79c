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
