"""``animate --arkit``: .usdz packages that pass OpenUSD's ARKit compliance rules.

OpenUSD's ``UsdUtils.ComplianceChecker(arkit=True)`` left usd-core in 26.x (the rules
moved to ``pxr.UsdValidation``, which has no ARKit ones), so it runs from usd-core 24.8 in
its own environment (``.venv-arkit``, made by ``.ci/run``; or USDANIM_ARKIT_PYTHON) on
the files made here: the fitted sample animated, and the template animated with
variants, each as a ``.usdz`` with ``--arkit``. Without ``--arkit`` the same fitted
package fails (its guide BasisCurves are no ARKit prim type): the check can fail.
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
