"""``usdanim fit`` on the command line: outputs, ``--from`` re-runs, every bad input.

A small sample picture (256 x 384, exact mask and joints) and the built-in
template at 3000 vertices keep each run well under a second. Bad input must
end in exit code 1, one line on stderr naming what is wrong, and no file
written.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import one_error
from fit_cases import iou, seen_through_camera, write_sample
from pxr import Sdf, Vt

from usdanim import names


@pytest.fixture(scope="module")
def small_template(builtin_stage):
    """The small built-in template's stage (conftest, written once per run)."""
    return builtin_stage


@pytest.fixture(scope="module")
def picture(tmp_path_factory):
    return write_sample(tmp_path_factory.mktemp("pic"), width=256, height=384)


@pytest.fixture(scope="module")
def fitted(picture, small_template, tmp_path_factory):
    """A first fit, for the tests that read its record (vertex ids, anchors)."""
    from usdanim.cli import main

    out = tmp_path_factory.mktemp("first") / "character.usda"
    argv = ["fit", "--image", picture["picture"], "--mask", picture["mask"], "--joints",
            picture["joints"], "--template", small_template, "-o", out, "-q"]  # fmt: skip
    assert main([str(a) for a in argv]) == 0
    return out


def _files(folder):
    return sorted(p.name for p in folder.iterdir())


def test_fit_writes_the_stage_and_its_files(run_cli, picture, small_template, tmp_path):
    out = tmp_path / "hero.usda"
    r = run_cli("fit", "--image", picture["picture"], "--mask", picture["mask"], "--joints",
                picture["joints"], "--template", small_template, "-o", out, "-v")  # fmt: skip
    assert r.code == 0, r.err
    assert _files(tmp_path) == ["hero.usda", "hero_fit.png", "hero_mask.png", "hero_plate.png",
                                "hero_skeleton.png", "hero_texture.png"]  # fmt: skip
    for name in _files(tmp_path):
        assert f"wrote {tmp_path / name}" in r.out
    assert "time: " in r.out and "fit (place to thickness)" in r.out
    v = run_cli("validate", out)
    assert v.code == 0, v.out + v.err
    score = iou(seen_through_camera(out), picture["sample"].mask)
    print(f"small sample, 3000-vertex template: IoU {score:.4f}")
    assert score >= 0.95


def test_overlays_draw_the_loops_in_their_colours(fitted):
    """Figure 2: contour pixels are yellow, anchor dots red; Figure 4 is two panels."""
    from usdanim.fit.overlay import RED, YELLOW
    from usdanim.image.io import read_picture
    from usdanim.usd.fit_stage import read_fit_record

    stored = read_fit_record(fitted)
    fig2 = np.round(read_picture(fitted.with_name("character_fit.png")).rgb * 255)
    contour = np.floor(stored.picture.loops[0].points).astype(int)
    near = lambda c, px: np.all(np.abs(fig2[px[:, 1], px[:, 0]] - c) < 60, axis=1)  # noqa: E731
    anchors = np.floor(stored.anchor_points).astype(int)
    print(
        f"figure 2: {near(YELLOW, contour).mean():.3f} of the contour pixels yellow, "
        f"{near(RED, anchors).mean():.3f} of the anchors red"
    )
    assert near(YELLOW, contour).mean() >= 0.65  # measured 0.698 (dots hide the rest)
    assert near(RED, anchors).mean() >= 0.99  # measured 1.000
    fig4 = read_picture(fitted.with_name("character_skeleton.png"))
    assert fig4.size == (2 * stored.picture.camera.width, stored.picture.camera.height)


def test_built_in_template_by_default(run_cli, picture, tmp_path):
    out = tmp_path / "c.usda"
    r = run_cli("fit", "--image", picture["picture"], "--mask", picture["mask"], "-o", out)
    assert r.code == 0, r.err
    assert "9996 vertices" in r.out or "vertices" in r.out
    from usdanim.usd.fit_stage import read_fit_record

    stored = read_fit_record(out)
    assert stored.template_path is None  # no file: the built-in template
    assert len(stored.template.points) > 9000


def test_usdz_packages_the_assets(run_cli, picture, small_template, tmp_path):
    import zipfile

    out = tmp_path / "c.usda"
    r = run_cli("fit", "--image", picture["picture"], "--mask", picture["mask"], "--template",
                small_template, "-o", out, "--usdz", "-q")  # fmt: skip
    assert r.code == 0 and r.err == "", r.err
    members = zipfile.ZipFile(tmp_path / "c.usdz").namelist()
    assert {m.rsplit("/", 1)[-1] for m in members} >= {"c_texture.png", "c_plate.png", "c_mask.png"}
    assert run_cli("validate", tmp_path / "c.usdz").code == 0


def test_from_without_edits_reproduces_the_fit(run_cli, fitted, tmp_path):
    from usdanim.usd.fit_stage import read_fit_record

    out = tmp_path / "again.usda"
    r = run_cli("fit", "--from", fitted, "-o", out)
    assert r.code == 0, r.err
    a, b = read_fit_record(fitted), read_fit_record(out)
    move = np.abs(a.fitted_points - b.fitted_points).max() / a.picture.camera.meters_per_pixel
    print(f"--from without edits: max difference {move:.2e} px")
    assert move < 1e-2
    np.testing.assert_array_equal(a.anchor_vertices, b.anchor_vertices)
    assert b.source_path == a.source_path and b.template_path == a.template_path


def _edited(stage_path, folder, edit):
    """A copy of ``stage_path`` (and its assets) in ``folder`` with /Fit edited by ``edit``."""
    import shutil

    for f in stage_path.parent.iterdir():
        shutil.copy(f, folder / f.name)
    layer = Sdf.Layer.FindOrOpen(str(folder / stage_path.name))
    edit(layer.GetAttributeAtPath(f"{names.FIT_PATH}.{names.ATTR_ANCHOR_POINTS}"))
    layer.Save()
    return folder / stage_path.name


def test_from_an_edited_correspondence_takes_effect(run_cli, fitted, tmp_path):
    """Move one anchor 12 px along the contour in the stage's attribute and re-run."""
    from usdanim.fit.polyline import cumulative_length, points_at
    from usdanim.usd.fit_stage import read_fit_record

    before = read_fit_record(fitted)
    contour = before.picture.loops[0].points
    k = int(np.argmin(before.anchor_points[:, 1]))  # the topmost anchor (head)
    cum, _ = cumulative_length(contour)
    d = np.linalg.norm(contour - before.anchor_points[k], axis=1)
    moved = points_at(contour, np.array([cum[int(np.argmin(d))] + 12.0]))[0]

    def edit(attr):
        pts = np.array(attr.default, dtype=np.float32)
        pts[k] = moved
        attr.default = Vt.Vec2fArray.FromNumpy(pts)

    source = _edited(fitted, tmp_path, edit)  # same depth: its relative paths still resolve
    out = tmp_path / "refit.usda"
    r = run_cli("fit", "--from", source, "-o", out)
    assert r.code == 0, r.err
    after = read_fit_record(out)
    np.testing.assert_allclose(after.anchor_points[k], moved, atol=0.05)
    cam = after.picture.camera
    v = int(after.anchor_vertices[k])
    was = before.picture.camera.world_to_pixel(before.fitted_points[[v]])[0]
    now = cam.world_to_pixel(after.fitted_points[[v]])[0]
    print(f"edited anchor {before.anchor_names[k]}: vertex {v} moved "
          f"{np.linalg.norm(now - was):.2f} px, lands {np.linalg.norm(now - moved):.3f} px "
          "from its new point")  # fmt: skip
    assert np.linalg.norm(now - moved) < 0.5
    assert np.linalg.norm(was - before.anchor_points[k]) < 0.5
    assert np.linalg.norm(now - was) > 10


def test_from_a_correspondence_moved_off_the_contour_is_refused(run_cli, fitted, tmp_path,
                                                                 picture):  # fmt: skip
    middle = np.argwhere(picture["sample"].mask).mean(axis=0)[::-1] + 0.5  # the belly

    def edit(attr):
        pts = np.array(attr.default, dtype=np.float32)
        pts[0] = middle
        attr.default = Vt.Vec2fArray.FromNumpy(pts)

    source = _edited(fitted, tmp_path, edit)
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("fit", "--from", source, "-o", out / "refit.usda")
    one_error(r, "fit", "from the contour", "usdanim:fit:anchors entry 0", str(source))
    assert _files(out) == []


# -- bad input: exit 1, one line, nothing written -----------------------------------------


def _run_bad(run_cli, tmp_path, picture, small_template, *extra, template=None):
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("fit", "--image", picture["picture"], "--mask", picture["mask"], "--template",
                template or small_template, *extra, "-o", out / "c.usda")  # fmt: skip
    assert _files(out) == []
    return r


def _correspondences(tmp_path, items):
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"correspondences": items}))
    return path


def test_correspondence_off_the_loop(run_cli, tmp_path, picture, small_template, fitted):
    from usdanim.usd.fit_stage import read_fit_record

    stored = read_fit_record(fitted)
    off = int(np.setdiff1d(np.arange(len(stored.fitted_points)), stored.silhouette)[0])
    c = _correspondences(tmp_path, [{"name": "headTop", "vertex": off, "point": [128, 40]}])
    r = _run_bad(run_cli, tmp_path, picture, small_template, "--correspondences", c)
    one_error(r, "fit", str(c), "headTop", "not on the silhouette loop")


def test_correspondences_out_of_order(run_cli, tmp_path, picture, small_template, fitted):
    from usdanim.usd.fit_stage import read_fit_record

    stored = read_fit_record(fitted)
    picks = [0, len(stored.anchor_vertices) // 3, 2 * len(stored.anchor_vertices) // 3]
    points = [stored.anchor_points[k].tolist() for k in (picks[0], picks[2], picks[1])]
    items = [{"name": f"a{i}", "vertex": int(stored.anchor_vertices[k]), "point": xy}
             for i, (k, xy) in enumerate(zip(picks, points, strict=True))]  # fmt: skip
    # the second and third vertices swapped their places: the orders no longer match
    c = _correspondences(tmp_path, items)
    r = _run_bad(run_cli, tmp_path, picture, small_template, "--correspondences", c,
                 "--joints", picture["joints"])  # fmt: skip
    one_error(r, "fit", str(c), "out of cyclic order")


def test_correspondences_not_json(run_cli, tmp_path, picture, small_template):
    c = tmp_path / "c.json"
    c.write_text('{"correspondences": [\n  {"vertex": 1, "point": [1, 2]},\n  oops\n]}')
    r = _run_bad(run_cli, tmp_path, picture, small_template, "--correspondences", c)
    one_error(r, "fit", f"{c}:3", "not valid JSON")


def test_joints_outside_the_picture(run_cli, tmp_path, picture, small_template):
    j = tmp_path / "j.json"
    j.write_text(json.dumps({"joints": {"Head": [128, 60], "Hips": [130, 500]}}))
    r = _run_bad(run_cli, tmp_path, picture, small_template, "--joints", j)
    one_error(r, "fit", str(j), "Hips", "outside the picture")


def test_joints_file_for_another_picture_size(run_cli, tmp_path, picture, small_template):
    """An AnimatedDrawings char_cfg.yaml declaring another picture size is refused."""
    cfg = tmp_path / "char_cfg.yaml"
    cfg.write_text(
        "width: 999\nheight: 999\nskeleton:\n"
        "- {loc: [100, 300], name: root, parent: null}\n"
        "- {loc: [100, 100], name: torso, parent: root}\n"
    )
    r = _run_bad(run_cli, tmp_path, picture, small_template, "--joints", cfg)
    one_error(r, "fit", str(cfg), "999x999 picture")


def test_joints_unknown(run_cli, tmp_path, picture, small_template):
    j = tmp_path / "j.json"
    j.write_text(json.dumps({"joints": {"Head": [128, 60], "Tail": [130, 200]}}))
    r = _run_bad(run_cli, tmp_path, picture, small_template, "--joints", j)
    one_error(r, "fit", str(j), "'Tail' is not in the template")


def test_template_with_no_front_facing_silhouette(run_cli, tmp_path, picture, small_template):
    """A sheet whose triangles all face away from the picture camera."""
    from usdanim.skeleton import Skeleton
    from usdanim.template.model import Template
    from usdanim.usd.template_io import write_template_stage

    n = 12
    gx, gy = np.meshgrid(np.linspace(-0.3, 0.3, n), np.linspace(0.0, 1.7, 3 * n))
    pts = np.c_[gx.ravel(), gy.ravel(), np.zeros(gx.size)]
    idx = np.arange(gx.size).reshape(gx.shape)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[:-1, 1:].ravel(),
        idx[1:, 1:].ravel(),
        idx[1:, :-1].ravel(),
    )
    faces = np.r_[np.c_[a, c, b], np.c_[a, d, c]]  # clockwise seen from +z: facing -z
    rest = np.tile(np.eye(4), (2, 1, 1))
    rest[0, 3, :3] = (0, 0.9, 0)
    rest[1, 3, :3] = (0, 0.6, 0)
    sk = Skeleton(("Hips", "Spine"), np.array([-1, 0]), rest)
    tpl = Template(pts, faces, sk, sk.rest_world(), np.zeros((len(pts), 1), np.int64),
                   np.ones((len(pts), 1)))  # fmt: skip
    path = tmp_path / "away.usda"
    write_template_stage(tpl, path)
    r = _run_bad(run_cli, tmp_path, picture, small_template, template=path)
    one_error(r, "fit", "no front-facing triangle")


def test_contour_too_small_to_fit(run_cli, tmp_path, picture, small_template):
    from usdanim.image.io import write_image

    tiny = np.zeros((384, 256), bool)
    tiny[200:205, 100:104] = True
    write_image(tmp_path / "tiny.png", tiny)
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("fit", "--image", picture["picture"], "--mask", tmp_path / "tiny.png",
                "--template", small_template, "-o", out / "c.usda")  # fmt: skip
    one_error(r, "fit", "too small", f"error: {tmp_path / 'tiny.png'}: contour: ")
    assert _files(out) == []
    # without a mask the contour comes from the picture (here its alpha): the picture is named
    rgba = np.zeros((384, 256, 4), np.float32)
    rgba[200:205, 100:104] = (0.2, 0.1, 0.1, 1.0)
    write_image(tmp_path / "speck.png", rgba)
    r = run_cli("fit", "--image", tmp_path / "speck.png", "--template", small_template,
                "-o", out / "c.usda")  # fmt: skip
    one_error(r, "fit", "too small", f"error: {tmp_path / 'speck.png'}: contour: ")
    assert _files(out) == []


def test_from_a_contour_too_small_to_fit_names_the_stage(run_cli, fitted, tmp_path):
    import shutil

    for f in fitted.parent.iterdir():
        shutil.copy(f, tmp_path / f.name)
    source = tmp_path / fitted.name
    layer = Sdf.Layer.FindOrOpen(str(source))
    attr = layer.GetAttributeAtPath(f"{names.FIT_PATH}.{names.ATTR_CONTOUR_POINTS}")
    pts = np.array(attr.default, dtype=np.float32)
    attr.default = Vt.Vec2fArray.FromNumpy((pts[0] + 0.01 * (pts - pts[0])).astype(np.float32))
    layer.Save()
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("fit", "--from", source, "-o", out / "refit.usda")
    one_error(r, "fit", "too small", f"error: {source}: contour: ")
    assert _files(out) == []


def test_from_needs_a_fitted_stage_and_no_picture_options(run_cli, tmp_path, picture, fitted):
    from usdanim.app.cutout import prepare_picture, write_outputs

    cut = tmp_path / "cut.usda"
    write_outputs(prepare_picture(picture["picture"], mask=picture["mask"]), cut,
                  source=picture["picture"])  # fmt: skip
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("fit", "--from", cut, "-o", out / "c.usda")
    one_error(r, "fit", str(cut), "UsdanimFitAPI")
    r = run_cli("fit", "--from", fitted, "--mask", picture["mask"], "-o", out / "c.usda")
    one_error(r, "fit", "--mask cannot be used with --from")
    r = run_cli("fit", "--from", fitted, "-o", fitted)
    assert r.code == 1
    assert _files(out) == []


def test_missing_output_folder_is_refused_before_fitting(run_cli, tmp_path, picture):
    r = run_cli("fit", "--image", picture["picture"], "-o", tmp_path / "nope" / "c.usda")
    one_error(r, "fit", "output folder does not exist")
    assert _files(tmp_path) == []
