"""The fit's quality gate in every mode: a folder of pictures and a refit (``--from``)
refuse what the single-picture fit refuses (tests/test_fit_quality.py), with the same
line, and ``--force`` writes it with the warning. The refused character is the generated
four-legged figure (tests/fit_family.py) on the two-legged template; beside it in the
folder, a generated humanoid with its exact mask and joints, which the gate passes."""

from __future__ import annotations

import pytest
from fit_cases import TEMPLATE
from fit_family import family_case, quadruped_case

pytestmark = pytest.mark.slow  # whole commands end to end (pyproject markers)

SIDE = ("_fit.png", "_mask.png", "_plate.png", "_skeleton.png", "_texture.png")


def _forced_reason(stage) -> str:
    from pxr import Usd

    from usdanim import names

    opened = Usd.Stage.Open(str(stage))  # kept open while its prim is read
    fit = opened.GetPrimAtPath(names.FIT_PATH)
    assert fit.IsValid()
    return fit.GetAttribute(names.ATTR_QUALITY_FORCED).Get() or ""


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Two characters: quadruped00 (mask, no joints) and family000 (mask and joints)."""
    folder = tmp_path_factory.mktemp("gate") / "pictures"
    folder.mkdir()
    animal = quadruped_case(0).save(folder)
    animal["joints"].unlink()  # as tests/test_fit_quality.py fits it: mask only
    family_case(0).save(folder)
    return folder


def test_a_folder_refuses_the_four_legged_figure_and_fits_the_other(run_cli, folder, tmp_path):
    out = tmp_path / "out"
    r = run_cli("fit", "--image", folder, "-o", f"{out}/", "--template", TEMPLATE)
    assert r.code == 1
    lines = [ln for ln in r.err.splitlines() if ln.startswith("usdanim fit: error:")]
    assert len(lines) == 1, r.err  # (the fits' own warnings may come before it)
    head = f"usdanim fit: error: {folder / 'quadruped00.png'}: the character stands on 4 legs"
    assert lines[0].startswith(head), lines[0]
    assert "--template" in lines[0] and "--force" in lines[0]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["family000.usda"] + [f"family000{s}" for s in SIDE]
    )  # nothing of the refused one
    assert r.out.strip() == f"fitted 1 of 2 characters -> {out}"
    assert _forced_reason(out / "family000.usda") == ""


def test_a_folder_with_force_writes_it_with_the_warning(run_cli, folder, tmp_path):
    out = tmp_path / "out"
    r = run_cli("fit", "--image", folder, "-o", f"{out}/", "--template", TEMPLATE, "--force")
    assert r.code == 0, r.err
    warned = [ln for ln in r.err.splitlines() if "written anyway (--force)" in ln]
    assert len(warned) == 1 and "4 legs" in warned[0], r.err
    assert r.out.strip() == f"fitted 2 of 2 characters -> {out}"
    assert "4 legs" in _forced_reason(out / "quadruped00.usda")
    assert _forced_reason(out / "family000.usda") == ""


def test_a_refit_applies_the_gate(run_cli, tmp_path):
    case = quadruped_case(0)
    files = case.save(tmp_path)
    forced = tmp_path / "animal.usda"
    r = run_cli("fit", "--image", files["picture"], "--mask", files["mask"], "--template",
                TEMPLATE, "-o", forced, "--force")  # fmt: skip
    assert r.code == 0, r.err
    before = sorted(p.name for p in tmp_path.iterdir())
    out = tmp_path / "refit.usda"
    r = run_cli("fit", "--from", forced, "-o", out)
    assert r.code == 1
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert len(lines) == 1, r.err
    assert lines[0].startswith(f"usdanim fit: error: {forced}: the character stands on 4 legs")
    assert "--force" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
    r = run_cli("fit", "--from", forced, "-o", out, "--force")
    assert r.code == 0, r.err
    assert "written anyway (--force)" in r.err and "4 legs" in r.err
    assert "4 legs" in _forced_reason(out)
