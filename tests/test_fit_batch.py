"""``usdanim fit --image DIR -o OUTDIR/``: planning, outputs, failures, --jobs, bad options.

The folder holds the two AnimatedDrawings characters of the shared data (their
own layout), the repository's sample picture with ``_mask``/``_joints``
sidecars, a corrupt picture, a picture with a corrupt joints sidecar, a
picture with two joints sidecars and a folder that is not a character. The
3000-vertex built-in template keeps each fit near a second. Outputs must be
the bytes a single ``usdanim fit`` writes with the same files given
explicitly, and the same with ``--jobs 2``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from conftest import one_error

from usdanim.app.fit_batch import find_characters, plan_fit_batch
from usdanim.usd.validate import errors_only, validate_file

pytestmark = pytest.mark.slow  # whole commands end to end (pyproject markers)

REPO = Path(__file__).resolve().parent.parent
SAMPLES = REPO / "samples"
SIDE = ("_fit.png", "_mask.png", "_plate.png", "_skeleton.png", "_texture.png")
FITTED = ("ad_char1", "ad_char2", "picture")


def _files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _expected(names, suffix=".usda", side=SIDE):
    return sorted([n + suffix for n in names] + [n + s for n in names for s in side])


@pytest.fixture(scope="module")
def pictures(shared_data, tmp_path_factory):
    root = tmp_path_factory.mktemp("batch")
    folder = root / "pictures"
    folder.mkdir()
    for name in ("ad_char1", "ad_char2"):
        shutil.copytree(shared_data / "pictures" / name, folder / name)
    shutil.copy(SAMPLES / "picture.png", folder / "picture.png")
    shutil.copy(SAMPLES / "picture_mask.png", folder / "picture_mask.png")
    shutil.copy(SAMPLES / "picture_joints.json", folder / "picture_joints.json")
    (folder / "bad.png").write_text("not a picture\n")
    shutil.copy(SAMPLES / "picture.png", folder / "broken.png")
    (folder / "broken_joints.json").write_text('{"joints": {"Hips": [1, \n')
    shutil.copy(SAMPLES / "picture.png", folder / "twice.png")
    (folder / "twice_joints.json").write_text('{"joints": {}}\n')
    (folder / "twice_joints.yaml").write_text("skeleton: []\n")
    (folder / "notes").mkdir()
    (folder / "notes" / "readme.txt").write_text("not a character\n")
    (folder / "list.txt").write_text("not a picture\n")
    return folder


@pytest.fixture(scope="module")
def template(builtin_stage):
    return builtin_stage


@pytest.fixture(scope="module")
def batch_runs(pictures, template):
    """The folder fitted with --jobs 1 (-v) and --jobs 2 (-q): (code, out, err, OUTDIR)."""
    import contextlib
    import io

    from usdanim.cli import main

    runs = {}
    for jobs, verbosity in ((1, "-v"), (2, "-q")):
        out_dir = pictures.parent / f"out_jobs{jobs}"  # not created: the command creates it
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            argv = ["fit", "--image", pictures, "-o", f"{out_dir}/", "--template", template,
                    "--jobs", str(jobs), verbosity]  # fmt: skip
            code = main([str(a) for a in argv])
        runs[jobs] = (code, out.getvalue(), err.getvalue(), out_dir)
    return runs


def test_the_plan_finds_both_layouts_in_name_order(pictures, tmp_path):
    plan = plan_fit_batch(pictures, tmp_path / "out", ".usdc")
    assert [p.name for p in plan] == [
        "ad_char1", "ad_char2", "bad", "broken", "picture", "twice"]  # fmt: skip
    assert [p.index for p in plan] == list(range(6))
    by = {p.name: p for p in plan}
    ad = by["ad_char1"]
    assert ad.layout == "animated-drawings"
    assert (ad.image, ad.mask, ad.joints) == (
        pictures / "ad_char1" / "texture.png",
        pictures / "ad_char1" / "mask.png",
        pictures / "ad_char1" / "char_cfg.yaml",
    )
    assert ad.output == tmp_path / "out" / "ad_char1.usdc"
    pic = by["picture"]
    assert pic.layout == "picture"
    assert pic.mask == pictures / "picture_mask.png"
    assert pic.joints == pictures / "picture_joints.json"
    assert (by["bad"].mask, by["bad"].joints) == (None, None)
    assert by["twice"].problem is not None and "twice_joints.yaml" in by["twice"].problem
    assert not (tmp_path / "out").exists()  # planning creates nothing


def test_duplicate_names_and_empty_folders_are_refused(tmp_path):
    (tmp_path / "hero").mkdir()
    for name in ("texture.png", "mask.png", "char_cfg.yaml"):
        (tmp_path / "hero" / name).write_text("x")
    (tmp_path / "hero.png").write_text("x")
    with pytest.raises(ValueError, match="would both be written as 'hero'"):
        find_characters(tmp_path)
    empty = tmp_path / "empty"
    (empty / "sub").mkdir(parents=True)
    (empty / "only_mask.png").write_text("x")  # a mask is not a picture
    with pytest.raises(ValueError, match="folder holds no character"):
        plan_fit_batch(empty, tmp_path / "out")


def test_every_character_is_written_and_valid(batch_runs):
    code, out, err, out_dir = batch_runs[1]
    assert code == 1, err  # three characters failed
    assert _files(out_dir) == _expected(FITTED)
    for name in FITTED:
        stage = out_dir / f"{name}.usda"
        assert errors_only(validate_file(stage)) == [], name
        assert f"wrote {stage}:" in err  # -v logs each character
    assert out.strip().splitlines() == [f"fitted 3 of 6 characters -> {out_dir}"]
    assert "notes: skipped (not an AnimatedDrawings character folder" in err


def test_log_lines_name_their_character_once(batch_runs):
    """The fit's own log lines are tagged with the character (usdanim.logtag.tagged_log)."""
    err = batch_runs[1][2]
    for name in FITTED:
        assert f"usdanim: INFO: {name}: fitting {name} (" in err
        assert f"usdanim: INFO: {name}: fit: " in err  # a line of the fit itself
        assert f"{name}: {name}: " not in err
    assert "usdanim: INFO: bad: fitting bad (" in err


def test_failed_characters_get_one_line_each_in_plan_order(batch_runs, pictures):
    code, _, err, out_dir = batch_runs[1]
    lines = [ln for ln in err.splitlines() if ln.startswith("usdanim fit: error: ")]
    assert len(lines) == 3, err
    bad = pictures / "bad.png"
    assert lines[0].startswith(f"usdanim fit: error: {bad}: cannot read the picture")
    assert lines[1].startswith(f"usdanim fit: error: {pictures / 'broken_joints.json'}")
    assert "not valid JSON" in lines[1], lines[1]
    assert lines[2].startswith(f"usdanim fit: error: {pictures / 'twice.png'}: two joints")
    for name in ("bad", "broken", "twice"):  # nothing partial, not even a temporary file
        assert not [p for p in out_dir.iterdir() if name in p.name]
    assert not [p for p in out_dir.iterdir() if p.name.startswith(".")]


def test_jobs_2_writes_the_same_bytes_and_reports_the_same(batch_runs):
    code1, _, err1, one = batch_runs[1]
    code2, out2, err2, two = batch_runs[2]
    assert code2 == code1 == 1
    assert out2 == ""  # -q: no summary
    assert _files(two) == _files(one)
    for name in _files(one):
        assert (two / name).read_bytes() == (one / name).read_bytes(), name
    errors1 = [ln for ln in err1.splitlines() if ln.startswith("usdanim fit: error: ")]
    assert err2.strip().splitlines() == errors1


@pytest.mark.parametrize("name", ["ad_char1", "picture"])
def test_a_character_is_the_bytes_of_a_single_fit(run_cli, batch_runs, pictures, template, name):
    """The batch's sidecars mean exactly --mask/--joints of a single fit."""
    out_dir = batch_runs[1][3]
    if name == "ad_char1":
        src = pictures / name
        given = ["--image", src / "texture.png", "--mask", src / "mask.png",
                 "--joints", src / "char_cfg.yaml"]  # fmt: skip
    else:
        given = ["--image", pictures / "picture.png", "--mask", pictures / "picture_mask.png",
                 "--joints", pictures / "picture_joints.json"]  # fmt: skip
    single = pictures.parent / f"single_{name}"  # a sibling: the same relative asset paths
    single.mkdir()
    r = run_cli("fit", *given, "--template", template, "-o", single / f"{name}.usda", "-q")
    assert r.code == 0, r.err
    assert _files(single) == _expected([name])
    for file in _files(single):
        assert (single / file).read_bytes() == (out_dir / file).read_bytes(), file


def test_weights_apply_to_every_character(run_cli, template, tmp_path):
    """--weights with a folder binds each character as a single ``fit --weights`` does."""
    from pxr import Sdf

    from usdanim import names

    folder = tmp_path / "in"
    folder.mkdir()
    for name in ("picture.png", "picture_mask.png", "picture_joints.json"):
        shutil.copy(SAMPLES / name, folder / name)
    out = tmp_path / "out"
    r = run_cli("fit", "--image", folder, "-o", f"{out}/", "--template", template,
                "--weights", "fitted", "-q")  # fmt: skip
    assert r.code == 0, r.err
    layer = Sdf.Layer.FindOrOpen(str(out / "picture.usda"))
    attr = layer.GetAttributeAtPath(f"{names.FIT_PATH}.{names.ATTR_WEIGHTS_SOURCE}")
    assert attr is not None and attr.default == "fitted"
    single = tmp_path / "single"  # a sibling: the same relative asset paths
    single.mkdir()
    r = run_cli("fit", "--image", folder / "picture.png", "--mask", folder / "picture_mask.png",
                "--joints", folder / "picture_joints.json", "--template", template,
                "--weights", "fitted", "-o", single / "picture.usda", "-q")  # fmt: skip
    assert r.code == 0, r.err
    assert _files(single) == _files(out)
    for file in _files(single):
        assert (single / file).read_bytes() == (out / file).read_bytes(), file


def test_format_and_usdz_apply_to_every_character(run_cli, shared_data, template, tmp_path):
    folder = tmp_path / "in"
    shutil.copytree(shared_data / "pictures" / "ad_char2", folder / "ad_char2")
    r = run_cli("fit", "--image", folder, "-o", tmp_path / "a" / "b", "--template", template,
                "--format", "usdz")  # fmt: skip
    assert r.code == 0, r.err
    out = tmp_path / "a" / "b"
    assert _files(out) == ["ad_char2.usdz", "ad_char2_fit.png", "ad_char2_skeleton.png"]
    assert errors_only(validate_file(out / "ad_char2.usdz")) == []
    assert r.out.strip() == f"fitted 1 of 1 characters -> {out}"


def test_an_internal_error_is_that_characters_line(run_cli, pictures, template, tmp_path,
                                                    monkeypatch):  # fmt: skip
    """A bug in one fit (here injected) is reported like a bad file, traceback at debug."""
    import usdanim.app.fit_run as run

    folder = tmp_path / "in"
    folder.mkdir()
    for name in ("bad.png", "list.txt"):
        shutil.copy(pictures / name, folder / name)

    def broken(*args, **kwargs):
        raise RuntimeError("injected")

    monkeypatch.setattr(run, "fit_picture", broken)
    shutil.copy(SAMPLES / "picture.png", folder / "ok.png")
    r = run_cli("fit", "--image", folder, "-o", tmp_path / "out", "--template", template, "-vv")
    assert r.code == 1
    lines = [ln for ln in r.err.splitlines() if ln.startswith("usdanim fit: error: ")]
    assert lines == [
        f"usdanim fit: error: {folder / 'bad.png'}: internal error: RuntimeError('injected')",
        f"usdanim fit: error: {folder / 'ok.png'}: internal error: RuntimeError('injected')",
    ]
    assert "Traceback (most recent call last)" in r.err
    assert r.out.strip() == f"fitted 0 of 2 characters -> {tmp_path / 'out'}"


@pytest.mark.parametrize(
    ("extra", "fragments"),
    [
        (["--mask", "m.png"], ("--mask describe one picture", "<stem>_mask.png")),
        (["--rect", "1,2,3,4"], ("--rect describe one picture",)),
        (["--joints", "j.json"], ("--joints", "<stem>_joints.json", "<stem>_joints.yaml")),
        (["--correspondences", "c.json"], ("--correspondences describe one picture",)),
    ],
)
def test_per_picture_options_are_refused_with_a_folder(run_cli, pictures, tmp_path, extra,
                                                       fragments):  # fmt: skip
    out = tmp_path / "out"
    r = run_cli("fit", "--image", pictures, "-o", out, *extra)
    one_error(r, "fit", *fragments)
    assert not out.exists()


def test_bad_folder_mode_outputs_are_refused(run_cli, pictures, tmp_path):
    existing = tmp_path / "file.usda"
    existing.write_text("#usda 1.0\n")
    cases = [
        (["--image", pictures, "-o", tmp_path / "c.usda"], ("-o must be a folder",)),
        (["--image", pictures, "-o", existing], ("-o must be a folder, not a file",)),
        (["--image", pictures, "-o", pictures], ("another folder than the pictures",)),
        (["--image", tmp_path / "none", "-o", tmp_path / "o"], ()),
        (["--from", pictures, "-o", tmp_path / "o"], ("--from re-runs one stage",)),
        (
            ["--image", SAMPLES / "picture.png", "-o", tmp_path / "p.usda", "--format", "usdc"],
            ("--format is for a folder",),
        ),  # fmt: skip
    ]
    empty = tmp_path / "empty"
    empty.mkdir()
    cases.append((["--image", empty, "-o", tmp_path / "o"], ("folder holds no character",)))
    for argv, fragments in cases:
        r = run_cli("fit", *argv)
        one_error(r, "fit", *fragments)
    assert _files(tmp_path) == ["empty", "file.usda"]
    assert existing.read_text() == "#usda 1.0\n"
