"""``--arkit`` (animate, fit, bvh2usd, template): .usdz packages that pass OpenUSD's
ARKit compliance rules.

OpenUSD's ``UsdUtils.ComplianceChecker(arkit=True)`` left usd-core in 26.x (the rules
moved to ``pxr.UsdValidation``, which has no ARKit ones), so it runs from usd-core 24.8 in
its own environment (``.venv-arkit``, made by ``.ci/run``; or USDANIM_ARKIT_PYTHON) on
the files made here: the fitted sample animated, and the template animated with
variants, each as a ``.usdz`` with ``--arkit``. Without ``--arkit`` the same fitted
package fails (its guide BasisCurves are no ARKit prim type): the check can fail.
The same for ``fit`` (on the small built-in template); ``bvh2usd`` and ``template``
packages hold no guides and pass without it, so their tests also check what --arkit
changes there (a usdc root layer instead of the .usda one).
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CI = os.environ.get("CI") == "true"
#: usd-core's wheels lack usdHydra's shaderDefs.usda, so this base (non-ARKit) rule cannot
#: look UsdPreviewSurface up; tests/arkit_check.py reports it, it is not counted here.
NOT_RUNNABLE = "ShaderPropertyTypeConformanceChecker"


def _checker() -> str:
    python = os.environ.get("USDANIM_ARKIT_PYTHON") or str(REPO / ".venv-arkit" / "bin" / "python")
    if not Path(python).exists():
        why = "no usd-core 24.8 environment for the ARKit rules (see .ci/run: .venv-arkit)"
        if CI:
            pytest.fail(why)
        pytest.skip(why)
    return python


def _failures(path: Path) -> list[str]:
    run = subprocess.run(
        [_checker(), str(REPO / "tests" / "arkit_check.py"), str(path)],
        capture_output=True,
        text=True,
        check=True,
    )
    report = json.loads(run.stdout)
    return report["errors"] + [f for f in report["failed"] if NOT_RUNNABLE not in f]


def test_arkit_packages_pass_and_plain_ones_do_not(fitted_stage, builtin_stage, shared_data,
                                                   tmp_path, run_cli):  # fmt: skip
    _checker()
    walk = REPO / "samples" / "walk.bvh"
    plain = tmp_path / "plain.usdz"
    r = run_cli("animate", fitted_stage, "--bvh", walk, "--end", "12", "-o", plain, "-q")
    assert r.code == 0, r.err
    assert any("ARKitPrimTypeChecker" in f for f in _failures(plain))

    ar = tmp_path / "ar.usda"
    r = run_cli("animate", fitted_stage, "--bvh", walk, "--end", "12", "-o", ar, "--usdz",
                "--arkit", "-q")  # fmt: skip
    assert r.code == 0, r.err
    assert _failures(ar.with_suffix(".usdz")) == []
    assert ar.exists()  # the .usda beside it is untouched by --arkit

    both = tmp_path / "both.usdz"
    cmu = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    r = run_cli("animate", builtin_stage, "--bvh", walk, "--bvh", cmu, "--end", "10",
                "--variants", "-o", both, "--arkit", "-q")  # fmt: skip
    assert r.code == 0, r.err
    assert _failures(both) == []

    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(ar.with_suffix(".usdz")))
    import zipfile

    members = zipfile.ZipFile(ar.with_suffix(".usdz")).namelist()
    assert members[0].endswith(".usdc") and all(
        m.endswith((".usdc", ".png", ".jpg")) for m in members
    ), members
    kinds = {p.GetTypeName() for p in stage.Traverse()}
    assert "BasisCurves" not in kinds and "SkelAnimation" in kinds
    assert not [
        p for p in stage.Traverse() if UsdGeom.Imageable(p).GetPurposeAttr().Get() == "guide"
    ]


def test_flat_arkit_package_passes(flat_stage, tmp_path, run_cli):
    """A flat character animated into an ARKit package passes the rules too."""
    _checker()
    ar = tmp_path / "flat.usdz"
    r = run_cli("animate", flat_stage, "--bvh", REPO / "samples" / "walk.bvh", "--end", "12",
                "-o", ar, "--arkit", "-q")  # fmt: skip
    assert r.code == 0, r.err
    assert _failures(ar) == []


def _root_member(package: Path) -> str:
    import zipfile

    return zipfile.ZipFile(package).namelist()[0]


def _fit_args(template: Path) -> list:
    samples = REPO / "samples"
    return ["fit", "--image", samples / "picture.png", "--mask", samples / "picture_mask.png",
            "--joints", samples / "picture_joints.json", "--template", template, "-q"]  # fmt: skip


def test_fit_arkit(builtin_stage, tmp_path, run_cli):
    """``fit --arkit``: the .usdz of -o x.usdz and of --usdz pass; the plain one fails."""
    _checker()
    plain = tmp_path / "plain.usdz"
    r = run_cli(*_fit_args(builtin_stage), "-o", plain)
    assert r.code == 0, r.err
    assert any("ARKitPrimTypeChecker" in f for f in _failures(plain))

    ar = tmp_path / "ar.usdz"
    r = run_cli(*_fit_args(builtin_stage), "-o", ar, "--arkit")
    assert r.code == 0, r.err
    assert _failures(ar) == []
    beside = tmp_path / "beside.usda"
    r = run_cli(*_fit_args(builtin_stage), "-o", beside, "--usdz", "--arkit")
    assert r.code == 0, r.err
    assert _failures(beside.with_suffix(".usdz")) == []
    from pxr import Usd

    stage = Usd.Stage.Open(str(beside))  # the .usda beside it keeps its guides and record
    assert "BasisCurves" in {p.GetTypeName() for p in stage.Traverse()}
    assert not list(tmp_path.glob(".usdanim.*"))  # no staging left behind


def test_fit_folder_arkit(builtin_stage, tmp_path, run_cli):
    """``fit --image DIR --format usdz --arkit``: each character's package passes."""
    _checker()
    import shutil

    samples, pictures = REPO / "samples", tmp_path / "pictures"
    pictures.mkdir()
    shutil.copy(samples / "picture.png", pictures / "pic.png")
    shutil.copy(samples / "picture_mask.png", pictures / "pic_mask.png")
    shutil.copy(samples / "picture_joints.json", pictures / "pic_joints.json")
    out = tmp_path / "out"
    r = run_cli("fit", "--image", pictures, "-o", out, "--template", builtin_stage,
                "--format", "usdz", "--arkit", "-q")  # fmt: skip
    assert r.code == 0, r.err
    assert _failures(out / "pic.usdz") == []


def test_bvh2usd_arkit(tmp_path, run_cli, shared_data):
    """``bvh2usd --arkit``: one file with --usdz, and a folder with --format usdz."""
    _checker()
    walk = REPO / "samples" / "walk.bvh"
    plain = tmp_path / "plain.usda"
    r = run_cli("bvh2usd", walk, "-o", plain, "--usdz", "--end", "10", "-q")
    assert r.code == 0, r.err
    # a skeleton alone already passes the rules; --arkit still makes the root layer usdc
    assert _root_member(plain.with_suffix(".usdz")) == "plain.usda"
    ar = tmp_path / "ar.usda"
    r = run_cli("bvh2usd", walk, "-o", ar, "--usdz", "--arkit", "--end", "10", "-q")
    assert r.code == 0, r.err
    assert _failures(ar.with_suffix(".usdz")) == []
    assert _root_member(ar.with_suffix(".usdz")) == "ar.usdc"

    cmu = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    out = tmp_path / "folder"
    r = run_cli("bvh2usd", walk, cmu, "-o", out, "--format", "usdz", "--arkit", "--end", "10",
                "-q")  # fmt: skip
    assert r.code == 0, r.err
    packages = sorted(out.glob("*.usdz"))
    assert [p.stem for p in packages] == ["cmu_12_01_walk", "walk"]
    for package in packages:
        assert _failures(package) == [], package
        assert _root_member(package) == f"{package.stem}.usdc"


def test_template_arkit(tmp_path, run_cli):
    """``template --arkit``: OUT.usdz and --usdz beside a .usda pass, with a usdc root."""
    _checker()
    plain = tmp_path / "plain.usda"
    r = run_cli("template", "-o", plain, "--vertices", "3000", "--usdz", "-q")
    assert r.code == 0, r.err
    # the template has no guides, so it already passes; --arkit makes the root layer usdc
    assert _root_member(plain.with_suffix(".usdz")) == "plain.usda"
    ar = tmp_path / "ar.usda"
    r = run_cli("template", "-o", ar, "--vertices", "3000", "--usdz", "--arkit", "-q")
    assert r.code == 0, r.err
    assert _failures(ar.with_suffix(".usdz")) == []
    assert _root_member(ar.with_suffix(".usdz")) == "ar.usdc"
    direct = tmp_path / "direct.usdz"
    r = run_cli("template", "-o", direct, "--vertices", "3000", "--arkit", "-q")
    assert r.code == 0, r.err
    assert _failures(direct) == []


def test_arkit_without_a_usdz_is_one_error(tmp_path, run_cli):
    """``--arkit`` on a run that writes no .usdz: one error line, nothing written."""
    from conftest import one_error

    walk = REPO / "samples" / "walk.bvh"
    r = run_cli("bvh2usd", walk, "-o", tmp_path / "w.usda", "--arkit")
    one_error(r, "bvh2usd", "--arkit", "add --usdz")
    r = run_cli("template", "-o", tmp_path / "t.usdc", "--vertices", "3000", "--arkit")
    one_error(r, "template", "--arkit", "add --usdz")
    r = run_cli("animate", tmp_path / "absent.usda", "--bvh", walk, "-o", tmp_path / "a.usda",
                "--arkit")  # fmt: skip
    one_error(r, "animate", "--arkit", "add --usdz")
    r = run_cli("fit", "--image", REPO / "samples" / "picture.png", "-o", tmp_path / "f.usda",
                "--arkit")  # fmt: skip
    one_error(r, "fit", "--arkit", "add --usdz")
    assert list(tmp_path.iterdir()) == []
