"""The bvh2usd / usd2bvh commands: bad input, batch, jobs, determinism, no partial output."""

from __future__ import annotations

import os

import pytest
from bvh_cases import BAD_CASES
from bvh_reference import synthetic_bvh
from pxr import Usd, UsdSkel

from usdanim.usd.validate import errors_only, validate_file


def _files(folder) -> list[str]:
    """Every file below ``folder`` (hidden temporaries included), relative, sorted."""
    return sorted(
        os.path.relpath(os.path.join(d, f), folder) for d, _, fs in os.walk(folder) for f in fs
    )


def _error_lines(result) -> list[str]:
    return [line for line in result.err.splitlines() if ": error: " in line]


def _one_error_line(result, *needles: str) -> str:
    assert result.code == 1, result.err
    lines = result.err.strip().splitlines()
    assert len(lines) == 1, result.err
    assert "Traceback" not in result.err
    line = lines[0]
    assert line.startswith("usdanim ")
    for needle in needles:
        assert needle.lower() in line.lower(), (needle, line)
    return line


@pytest.mark.parametrize("case", BAD_CASES, ids=[c.name for c in BAD_CASES])
def test_bad_bvh_gives_one_line_and_no_output(run_cli, tmp_path, case):
    src = tmp_path / "bad.bvh"
    src.write_bytes(case.data)
    result = run_cli("bvh2usd", src, "-o", tmp_path / "out.usdz")
    where = f"{src}:{case.line}:" if case.line is not None else str(src)
    _one_error_line(result, where, case.fragment)
    assert _files(tmp_path) == ["bad.bvh"]


def test_good_file_converts_and_validates(run_cli, tmp_path):
    src = tmp_path / "walk.bvh"
    src.write_text(synthetic_bvh(frames=20, seed=11))
    for suffix in (".usda", ".usdc", ".usdz"):
        dst = tmp_path / f"walk{suffix}"
        result = run_cli("bvh2usd", src, "-o", dst, "--units", "cm")
        assert result.code == 0, result.err
        assert errors_only(validate_file(dst)) == []
    assert _files(tmp_path) == ["walk.bvh", "walk.usda", "walk.usdc", "walk.usdz"]


def test_missing_input(run_cli, tmp_path):
    result = run_cli("bvh2usd", tmp_path / "nope.bvh", "-o", tmp_path / "out.usda")
    _one_error_line(result, str(tmp_path / "nope.bvh"), "not found")
    assert _files(tmp_path) == []


def test_unknown_output_suffix(run_cli, tmp_path):
    src = tmp_path / "a.bvh"
    src.write_text(synthetic_bvh(frames=3))
    result = run_cli("bvh2usd", src, "-o", tmp_path / "a.fbx")
    _one_error_line(result, "a.fbx", "unsupported output format")
    assert _files(tmp_path) == ["a.bvh"]


def test_never_overwrites_the_input(run_cli, tmp_path):
    src = tmp_path / "take.usda"  # a BVH text with a misleading name
    text = synthetic_bvh(frames=3)
    src.write_text(text)
    result = run_cli("bvh2usd", src, "-o", src)
    _one_error_line(result, "overwrite an input")
    assert src.read_text() == text and _files(tmp_path) == ["take.usda"]


def test_bad_option_values(run_cli, tmp_path):
    src = tmp_path / "a.bvh"
    src.write_text(synthetic_bvh(frames=10))
    out = tmp_path / "a.usda"
    _one_error_line(run_cli("bvh2usd", src, "-o", out, "--start", "8", "--end", "3"), "before")
    _one_error_line(run_cli("bvh2usd", src, "-o", out, "--start", "50"), str(src), "past the last")
    assert run_cli("bvh2usd", src, "-o", out, "--fps", "0").code == 2
    assert run_cli("bvh2usd", src, "-o", out, "--units", "parsec").code == 2
    assert _files(tmp_path) == ["a.bvh"]


def _batch_folder(tmp_path):
    folder = tmp_path / "in"
    (folder / "sub").mkdir(parents=True)
    (folder / "a.bvh").write_text(synthetic_bvh(frames=15, seed=1))
    (folder / "sub" / "b.bvh").write_text(synthetic_bvh(frames=12, roots=2, seed=2))
    (folder / "c.bvh").write_bytes(BAD_CASES[-3].data)  # a malformed file
    return folder


def test_batch_continues_past_a_bad_file(run_cli, tmp_path):
    folder = _batch_folder(tmp_path)
    out = tmp_path / "out"
    result = run_cli("bvh2usd", folder, "-o", out, "--units", "cm")
    assert result.code == 1
    lines = _error_lines(result)
    assert len(lines) == 1 and str(folder / "c.bvh") in lines[0], result.err
    assert lines[0].startswith("usdanim bvh2usd: error: ")
    assert "converted 2 of 3 file(s)" in result.out
    assert "Traceback" not in result.err
    assert _files(out) == ["a.usdc", os.path.join("sub", "b.usdc")]
    for name in ("a.usdc", "sub/b.usdc"):
        stage = Usd.Stage.Open(str(out / name))
        assert stage.GetPrimAtPath("/Character/Skeleton/Motion").IsA(UsdSkel.Animation)


def test_batch_jobs_2_gives_the_same_bytes_as_jobs_1(run_cli, tmp_path):
    folder = _batch_folder(tmp_path)
    one, two = tmp_path / "one", tmp_path / "two"
    r1 = run_cli("bvh2usd", folder, "-o", one, "--format", "usda", "--jobs", "1")
    r2 = run_cli("bvh2usd", folder, "-o", two, "--format", "usda", "--jobs", "2")
    assert r1.code == r2.code == 1 and _error_lines(r1) == _error_lines(r2)
    assert _files(one) == _files(two) == ["a.usda", os.path.join("sub", "b.usda")]
    for name in _files(one):
        assert (one / name).read_bytes() == (two / name).read_bytes(), name


def test_batch_of_files_and_conflicting_names(run_cli, tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "y").mkdir()
    a, b = tmp_path / "x" / "take.bvh", tmp_path / "y" / "take.bvh"
    a.write_text(synthetic_bvh(frames=5))
    b.write_text(synthetic_bvh(frames=5))
    result = run_cli("bvh2usd", a, b, "-o", tmp_path / "out")
    _one_error_line(result, "would both be written")
    assert not (tmp_path / "out").exists()
    missing = tmp_path / "missing.bvh"
    result = run_cli("bvh2usd", a, missing, "-o", tmp_path / "out")
    assert result.code == 1
    assert [str(missing) in line and "not found" in line for line in _error_lines(result)] == [True]
    assert _files(tmp_path / "out") == ["take.usdc"]


def test_usd2bvh_cli(run_cli, tmp_path):
    src = tmp_path / "a.bvh"
    src.write_text(synthetic_bvh(frames=8, seed=3))
    usd = tmp_path / "a.usdc"
    assert run_cli("bvh2usd", src, "-o", usd).code == 0
    back = tmp_path / "back.bvh"
    result = run_cli("usd2bvh", usd, "-o", back, "--order", "XYZ")
    assert result.code == 0, result.err
    assert "CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation" in (
        back.read_text()
    )


def test_usd2bvh_errors(run_cli, tmp_path):
    out = tmp_path / "out.bvh"
    _one_error_line(run_cli("usd2bvh", tmp_path / "none.usda", "-o", out), "not found")
    garbage = tmp_path / "garbage.usda"
    garbage.write_text("#usda 1.0\n(\n this is not usd\n")
    _one_error_line(run_cli("usd2bvh", garbage, "-o", out), str(garbage), "cannot open")
    empty = tmp_path / "empty.usda"
    Usd.Stage.CreateNew(str(empty)).Save()
    _one_error_line(run_cli("usd2bvh", empty, "-o", out), str(empty), "no Skeleton")
    _one_error_line(run_cli("usd2bvh", empty, "-o", tmp_path / "out.txt"), "use .bvh")
    bad_order = run_cli("usd2bvh", empty, "-o", out, "--order", "XXY")  # a usage error
    assert bad_order.code == 2 and "argument --order: " in bad_order.err
    assert sorted(os.listdir(tmp_path)) == ["empty.usda", "garbage.usda"]


def test_single_file_into_a_folder(run_cli, tmp_path):
    src = tmp_path / "a.bvh"
    src.write_text(synthetic_bvh(frames=5))
    result = run_cli("bvh2usd", src, "-o", f"{tmp_path / 'new'}/", "--format", "usda", "-q")
    assert result.code == 0, result.err
    assert _files(tmp_path / "new") == ["a.usda"] and result.out == ""
