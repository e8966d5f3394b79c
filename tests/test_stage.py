"""Stage metadata, atomic saving and usdz packaging (usdanim.usd.stage)."""

import zipfile

import pytest
from pxr import Sdf, Usd, UsdGeom

from usdanim.errors import InputError
from usdanim.usd.stage import new_stage, open_stage, save_stage


def test_new_stage_metadata():
    stage = new_stage(up_axis="Z", meters_per_unit=0.01, time_codes_per_second=24, start=1, end=9)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    assert stage.GetTimeCodesPerSecond() == stage.GetFramesPerSecond() == 24
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1, 9)


def _stage_with_assets(assets=(("beside", "tex.png"), ("above", "../up.png"))):
    stage = new_stage()
    prim = stage.DefinePrim("/A")
    stage.SetDefaultPrim(prim)
    for name, path in assets:
        prim.CreateAttribute(name, Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(path))
    return stage


def test_usdz_packages_relative_assets_including_parent_folders(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "tex.png").write_bytes(b"beside")
    (tmp_path / "up.png").write_bytes(b"above")
    target = save_stage(_stage_with_assets(), out / "a.usdz")
    assert sorted(p.name for p in out.iterdir()) == ["a.usdz", "tex.png"]  # nothing left over
    names = zipfile.ZipFile(target).namelist()
    assert names[0] == "a.usdc" and len(names) == 3
    stage = Usd.Stage.Open(str(target))
    prim = stage.GetPrimAtPath("/A")
    for attr, content in (("beside", b"beside"), ("above", b"above")):
        resolved = prim.GetAttribute(attr).Get().resolvedPath
        assert resolved, attr
        inner = resolved.split("[", 1)[1].rstrip("]")
        assert zipfile.ZipFile(target).read(inner) == content


def test_usdz_bytes_are_deterministic(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "tex.png").write_bytes(b"x")
    (tmp_path / "up.png").write_bytes(b"y")
    a = save_stage(_stage_with_assets(), out / "a.usdz").read_bytes()
    b = save_stage(_stage_with_assets(), out / "a.usdz").read_bytes()
    assert a == b


def test_unknown_suffix_and_unreadable_file(tmp_path):
    with pytest.raises(InputError, match="unsupported output format"):
        save_stage(new_stage(), tmp_path / "a.abc")
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\n(\n")
    with pytest.raises(InputError, match="cannot open as USD"):
        open_stage(bad)
    assert list(tmp_path.iterdir()) == [bad]


def test_a_broken_layer_is_reported_by_its_cause_not_by_openusds_internals(tmp_path):
    bad = tmp_path / "bad.usda"
    bad.write_text('#usda 1.0\ndef Xform "A" {\n  float x = \n}\n')
    with pytest.raises(InputError) as info:
        open_stage(bad)
    text = str(info.value)
    assert f"{bad}:3:3: Expected }}" in text  # the parser's file:line:column
    assert "pxrInternal" not in text and "\n" not in text and "\t" not in text
    crate = tmp_path / "bad.usdc"
    crate.write_bytes(b"PXR-USDC" + bytes(range(8)))  # a truncated crate file
    with pytest.raises(InputError, match="bad.usdc: cannot open as USD: File too small"):
        open_stage(crate)


def test_usdz_with_a_missing_asset_names_it_and_writes_nothing(tmp_path):
    stage = _stage_with_assets((("missing", "nope.png"),))
    with pytest.raises(InputError, match="referenced files not found: nope.png"):
        save_stage(stage, tmp_path / "a.usdz")
    assert list(tmp_path.iterdir()) == []
