"""Binding options chosen from the template's content (usdanim.app.binding), stored in the
fit record (``usdanim:fit:binding:*``) and re-used by ``usdanim fit --from``: a user's
``--template`` gets the blend joints and the output binding wherever they apply."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest
from conftest import REPO
from pxr import Usd, UsdSkel

from usdanim import names
from usdanim.cli import main
from usdanim.fit.bind import BindingOptions

SAMPLES = REPO / "samples"
PICTURE = ["--image", SAMPLES / "picture.png", "--mask", SAMPLES / "picture_mask.png"]
CMU_DRIVERS = ("LeftArm", "RightArm", "LeftForeArm", "RightForeArm",
               "LeftUpLeg", "RightUpLeg", "LeftLeg", "RightLeg")  # fmt: skip


def _run(*argv) -> None:
    assert main([str(a) for a in argv] + ["-q"]) == 0


def _body(stage_path):
    """Joint names (usdanim:originalJointNames), the Body's dense (V, J) weights and its
    influences per point, as OpenUSD reads them (UsdSkel.BindingAPI)."""
    stage = Usd.Stage.Open(str(stage_path))
    binding = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Character/Body"))
    idx_pv, w_pv = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
    k = idx_pv.GetElementSize()
    idx = np.asarray(idx_pv.Get(), dtype=np.int64).reshape(-1, k)
    w = np.asarray(w_pv.Get(), dtype=np.float64).reshape(-1, k)
    skel = binding.GetInheritedSkeleton().GetPrim()
    joint_names = [str(n) for n in skel.GetAttribute(names.ATTR_ORIGINAL_JOINT_NAMES).Get()]
    dense = np.zeros((len(idx), len(joint_names)))
    np.add.at(dense, (np.repeat(np.arange(len(idx)), k), idx.ravel()), w.ravel())
    return joint_names, dense, k


@pytest.fixture(scope="module")
def fits(tmp_path_factory):
    """The sample picture fitted with the built-in template (no --template) and with
    ``usdanim template -o tpl.usda`` (the built-in template as a file), in one folder."""
    folder = tmp_path_factory.mktemp("binding_rules")
    tpl = folder / "tpl.usda"
    _run("template", "-o", tpl)
    joints = ["--joints", SAMPLES / "picture_joints.json"]
    _run("fit", *PICTURE, *joints, "-o", folder / "builtin.usda")
    _run("fit", *PICTURE, *joints, "--template", tpl, "-o", folder / "file.usda")
    return folder


def test_the_builtin_template_as_a_file_is_bound_as_the_builtin(fits):
    """Same skeleton (31 joints + 2 blend joints for each of the 8 drivers, 47, by name)
    and binding (8 influences; the weights within 0.01: the file stores the points as
    float32, which moves the fit's mesh up to 0.6 mm and the weights by 0.004, measured),
    where before only the built-in template got them (a file: 31 joints, 4 influences)."""
    from usdanim.usd.fit_stage import read_fit_record

    a_names, a, a_k = _body(fits / "builtin.usda")
    b_names, b, b_k = _body(fits / "file.usda")
    blends = [f"{d}_blend{p}" for d in CMU_DRIVERS for p in ("33", "67")]
    assert len(a_names) == 47 and a_names[31:] == blends
    assert b_names == a_names
    assert a_k == b_k == 8
    print(f"weights differ by {np.abs(a - b).max():.4f}")
    assert np.abs(a - b).max() < 0.01
    builtin, file = read_fit_record(fits / "builtin.usda"), read_fit_record(fits / "file.usda")
    assert builtin.binding == file.binding == BindingOptions()  # the measured defaults
    assert builtin.builtin_template and builtin.template_path is None
    assert not file.builtin_template and file.template_path == str((fits / "tpl.usda").resolve())


def test_fit_from_rebinds_with_the_recorded_options(fits, tmp_path):
    """``fit --from`` binds as the record says: unchanged, as the fresh fit; with the record's
    options edited (one driver at 1/2, 6 influences), with those; on a stage written
    before the options were recorded, by the rule of then (a template file: the
    template's weights merged, 4 influences, no blend joints; the built-in: as now)."""
    from usdanim.usd.fit_stage import read_fit_record

    fresh = fits / "file.usda"
    _run("fit", "--from", fresh, "-o", tmp_path / "again.usda")
    assert read_fit_record(tmp_path / "again.usda").binding == read_fit_record(fresh).binding
    f_names, f, _ = _body(fresh)
    g_names, g, _ = _body(tmp_path / "again.usda")
    assert g_names == f_names and np.abs(f - g).max() < 1e-6

    edited = fits / "edited.usda"  # beside the fit's files, which it names relatively
    shutil.copy(fresh, edited)
    stage = Usd.Stage.Open(str(edited))
    rec = stage.GetPrimAtPath(names.FIT_PATH)
    rec.GetAttribute(names.ATTR_BINDING_BLEND_DRIVERS).Set(["LeftArm"])
    rec.GetAttribute(names.ATTR_BINDING_BLEND_FRACTIONS).Set([0.5])
    rec.GetAttribute(names.ATTR_BINDING_INFLUENCES).Set(6)
    stage.Save()
    _run("fit", "--from", edited, "-o", tmp_path / "edited_again.usda")
    e_names, _, e_k = _body(tmp_path / "edited_again.usda")
    assert e_names == f_names[:31] + ["LeftArm_blend50"] and e_k == 6
    got = read_fit_record(tmp_path / "edited_again.usda").binding
    assert got == BindingOptions(blend_drivers=("LeftArm",), blend_fractions=(0.5,), influences=6)

    for which, joints, k in (("file", 31, 4), ("builtin", 47, 8)):
        old = fits / f"old_{which}.usda"
        shutil.copy(fits / f"{which}.usda", old)
        stage = Usd.Stage.Open(str(old))
        rec = stage.GetPrimAtPath(names.FIT_PATH)
        for prop in rec.GetAuthoredPropertyNames():
            if prop.startswith("usdanim:fit:binding:"):
                rec.RemoveProperty(prop)
        stage.Save()
        assert read_fit_record(old).binding is None
        _run("fit", "--from", old, "-o", tmp_path / f"old_{which}_again.usda")
        o_names, _, o_k = _body(tmp_path / f"old_{which}_again.usda")
        assert (len(o_names), o_k) == (joints, k), which


def test_an_imported_template_gets_what_its_content_allows(shared_data, makehuman_stage, tmp_path):
    """MakeHuman's hm08 with its CMU rig: one welded surface and CMU roles, so the output
    binding and the 8 drivers, and a fit of the sample picture has them (47 joints, 8
    influences). RiggedFigure (limbs named arm_joint_L_1.., no hand or foot to find roles
    from; 55 pieces) and RobotExpressive (UpperArmL.. but no hand, its feet hang off the
    root; 1988 pieces): neither."""
    from usdanim.app.binding import binding_options
    from usdanim.app.template import load_template

    d = shared_data / "templates"
    assert binding_options(load_template(makehuman_stage)) == BindingOptions()
    for name in ("RiggedFigure.usdz", "RobotExpressive.glb"):
        got = binding_options(load_template(d / name))
        assert got == BindingOptions(output=False, blend_drivers=()), name
    out = tmp_path / "mh.usda"
    _run("fit", *PICTURE, "--joints", SAMPLES / "picture_joints.json", "--template",
         makehuman_stage, "-o", out)  # fmt: skip
    mh_names, _, k = _body(out)
    assert len(mh_names) == 47 and "RightLeg_blend67" in mh_names and k == 8


def test_heat_applies_to_one_welded_surface_only(builtin_small):
    """The built-in mesh (one closed surface) takes bone heat; the same mesh with one
    vertex split in two along a seam (same place, half its triangles each), or with a
    second, separate copy of a triangle, does not."""
    from usdanim.app.binding import heat_applies

    tpl = builtin_small
    assert heat_applies(tpl)
    v = int(tpl.faces[0, 0])
    ring = np.flatnonzero((tpl.faces == v).any(axis=1))
    faces = tpl.faces.copy()
    half = ring[: len(ring) // 2]
    faces[half] = np.where(faces[half] == v, tpl.n_points, faces[half])

    def grown(points, faces, rows):
        return replace(tpl, points=np.r_[tpl.points, points], faces=faces,
                       joint_indices=np.r_[tpl.joint_indices, tpl.joint_indices[rows]],
                       joint_weights=np.r_[tpl.joint_weights, tpl.joint_weights[rows]],
                       uv=None)  # fmt: skip

    assert not heat_applies(grown(tpl.points[[v]], faces, [v]))
    tri = tpl.faces[0]
    moved = tpl.points[tri] + [0.0, 0.0, 1.0]
    apart = np.r_[tpl.faces, [tpl.n_points + np.arange(3)]]
    assert not heat_applies(grown(moved, apart, tri))


def test_openusd_plays_a_renamed_templates_blend_joints_as_ours(builtin_small, shared_data,
                                                                tmp_path):  # fmt: skip
    """The small built-in template with every joint renamed ``mixamorig:<name>`` gets its
    blend joints by role (``mixamorig:LeftArm`` ..); animated with the CMU walk, UsdSkel
    turns each blend joint by its share of its driver's turn (scipy's rotation power as
    the reference) and skins the mesh as usdanim does."""
    from blend_checks import check_blend_playback

    from usdanim.app.animate import AnimateOptions, animate
    from usdanim.app.binding import binding_options
    from usdanim.skeleton import Skeleton
    from usdanim.usd.template_io import write_template_stage

    sk = builtin_small.skeleton
    renamed = replace(builtin_small, skeleton=Skeleton(tuple(f"mixamorig:{n}" for n in sk.names),
                                                       sk.parents, sk.rest_local))  # fmt: skip
    drivers = tuple(f"mixamorig:{n}" for n in CMU_DRIVERS)
    assert binding_options(renamed).blend_drivers == drivers
    tpl = tmp_path / "renamed.usda"
    write_template_stage(renamed, tpl)
    given = json.loads((SAMPLES / "picture_joints.json").read_text())
    given["joints"] = {f"mixamorig:{n}": p for n, p in given["joints"].items()}
    (tmp_path / "joints.json").write_text(json.dumps(given))
    fitted = tmp_path / "fitted.usda"
    _run("fit", *PICTURE, "--joints", tmp_path / "joints.json", "--template", tpl, "-o", fitted)
    out = tmp_path / "walk.usdc"
    (clip,) = animate(fitted, [shared_data / "bvh" / "cmu_12_01_walk.bvh"], out,
                      AnimateOptions(end=60)).clips  # fmt: skip
    stage = Usd.Stage.Open(str(out))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    prim = skel.GetPrim()
    rec_drivers = [str(d) for d in prim.GetAttribute("usdanim:blend:drivers").Get()]
    fractions = np.array(prim.GetAttribute("usdanim:blend:fractions").Get(), dtype=np.float64)
    joint_names = [str(n) for n in prim.GetAttribute(names.ATTR_ORIGINAL_JOINT_NAMES).Get()]
    assert sorted(set(rec_drivers) - {""}) == sorted(drivers)
    assert check_blend_playback(stage, fitted, clip, rec_drivers, fractions, joint_names) > 50


@pytest.mark.parametrize(
    ("attr", "value", "says"),
    [
        (names.ATTR_BINDING_BLEND_FRACTIONS, [0.7, 0.2], "blend_fractions must increase"),
        (names.ATTR_BINDING_BLEND_DRIVERS, ["Tail"], "blend driver 'Tail' is not a joint"),
        (names.ATTR_BINDING_HEAT, -1.0, "heat must be > 0"),
    ],
)
def test_a_broken_recorded_binding_is_one_error_line(fits, tmp_path, run_cli, attr, value, says):
    """``fit --from`` of a record whose binding options cannot be used: exit 1, one line
    naming the stage and what is wrong, nothing written; ``usdanim validate`` flags a
    non-positive heat."""
    from usdanim.usd.validate import errors_only, validate_file

    broken = fits / "broken.usda"
    shutil.copy(fits / "file.usda", broken)
    stage = Usd.Stage.Open(str(broken))
    stage.GetPrimAtPath(names.FIT_PATH).GetAttribute(attr).Set(value)
    stage.Save()
    r = run_cli("fit", "--from", broken, "-o", tmp_path / "out.usda")
    assert r.code == 1 and "Traceback" not in r.err
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and str(broken) in lines[0] and says in lines[0], r.err
    assert not list(tmp_path.iterdir())
    if attr == names.ATTR_BINDING_HEAT:
        found = [f.format() for f in errors_only(validate_file(broken))]
        assert any(attr in f and "positive" in f for f in found), found
