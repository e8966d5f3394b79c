"""The fit's own quality figures, given joints obeyed, the gate, and the weights choice.

Analytic cases for the measures; the generated family (tests/fit_family.py)
for the fit: its stage read back through OpenUSD (UsdSkel's joints seen
through /Picture/Camera, the stage rendered through that camera) against the
case's exact joints and mask; a generated four-legged figure for the refusal.
The whole family runs in tools/eval_fit.py (BENCHMARKS.md).
"""

from __future__ import annotations

import numpy as np
import pytest
from fit_cases import TEMPLATE, iou, seen_through_camera, stage_joint_pixels
from fit_family import family_case, quadruped_case

from usdanim.fit.body.skeleton_fit import obey_joints, settle_free_joints
from usdanim.fit.joints.pose2d import stretch_bones
from usdanim.fit.quality import count_legs, edge_stretch, fit_distortion, gate, mesh_edges

# -- measures on analytic cases ------------------------------------------------------------


def test_edge_stretch_counts_edges_past_twice_or_under_half():
    bind = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    edges = mesh_edges(np.array([[0, 1, 2]]))
    posed = bind.copy()
    posed[1, 0] = 2.5  # edge 0-1 x2.5, edge 1-2 from sqrt2 to ~2.69 (x1.9), 0-2 kept
    assert edge_stretch(bind, posed, edges) == pytest.approx(1 / 3)
    frames = np.stack([bind, posed, bind * 0.4])
    assert np.allclose(edge_stretch(bind, frames, edges), [0, 1 / 3, 1])


def test_fit_distortion_is_zero_for_similarities_and_one_for_a_3_to_1_squash():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 1, (30, 2))
    from scipy.spatial import Delaunay

    faces = Delaunay(pts).simplices
    rot = np.array([[0.6, 0.8], [-0.8, 0.6]]) * 1.7
    assert fit_distortion(pts, pts @ rot + 3, faces) == 0.0
    assert fit_distortion(pts, pts * [3.0, 1.0], faces) == 1.0


def test_obey_joints_places_given_joints_and_interpolates_along_the_chain():
    # a chain 0-1-2-3 along x plus a leaf 4 under 3; joints 0 and 2 given
    xy = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [3, -1]], float)
    parents = np.array([-1, 0, 1, 2, 3])
    out = obey_joints(xy, parents, {0: np.array([0.0, 1.0]), 2: np.array([2.0, 3.0])})
    assert np.allclose(out[0], [0, 1]) and np.allclose(out[2], [2, 3])
    assert np.allclose(out[1], [1, 2])  # halfway between corrections (0, 1) and (0, 3)
    assert np.allclose(out[3], [3, 3]) and np.allclose(out[4], [3, 2])  # follow joint 2


def test_settle_free_joints_poses_no_joint_the_drawing_did_not():
    # hips 0 -> chest 1 -> neck 2 -> neck1 6 -> head 7; chest -> clavicle 3 -> arm 4 -> hand 5
    parents = np.array([-1, 0, 1, 1, 3, 4, 2, 6])
    rest = np.array([[0, 0, 0], [0, 1, 0], [0, 2, 0], [0.1, 1.9, 0], [0.4, 1.9, 0],
                     [0.7, 1.9, 0], [0, 2.1, 0], [0, 2.2, 0]], float)  # fmt: skip
    local = np.tile(np.eye(4), (8, 1, 1))
    local[:, 3, :3] = rest - np.where(parents[:, None] >= 0, rest[parents], 0)
    world = np.tile(np.eye(4), (8, 1, 1))
    world[:, 3, :3] = rest
    after = rest.copy()
    after[1] = [0.0, 1.0, 0.1]  # the chest leans out of the picture: its bone had no slope
    after[4] = [0.4, 1.2, 0]  # the arm drawn 0.7 lower; the clavicle stayed at the neck
    after[5] = [0.6, 1.0, 0.05]  # wherever the hand's barycentric transfer put it
    after[6], after[7] = [0.001, 2.0, 0.03], [0, 2.0, 0.05]  # no neck drawn: head on neck
    given = {0, 2, 4, 7}
    joints, rot = settle_free_joints(world, rest, after, parents, local, given)
    assert np.allclose(joints[list(given), :2], after[list(given), :2])  # given x, y kept
    assert np.isclose(joints[1, 2], 0.0)  # no slope out of the picture plane
    assert np.allclose(joints[3], [0.1, 1.2, 0])  # the clavicle moved down, not turned
    assert np.allclose(rot[3], np.eye(3)) and np.allclose(rot[4], np.eye(3))
    assert np.allclose(joints[5], [0.7, 1.2, 0])  # the hand carried rigidly by the arm
    assert np.allclose(joints[6], joints[2]) and np.allclose(joints[7], [0, 2.0, 0])


def test_stretch_bones_puts_the_child_on_its_target():
    world = np.tile(np.eye(4), (3, 1, 1))
    world[1, 3, :3] = [0, 1, 0]
    world[2, 3, :3] = [0, 2, 0.5]
    parents = np.array([-1, 0, 1])
    out, scale = stretch_bones(world, parents, {2: np.array([0.0, 2.6])})
    assert np.allclose(out[2, 3, :2], [0, 2.6])
    assert np.allclose(out[2, 3, 2], 0.5 * 1.6)  # the 3D bone is scaled along itself
    assert np.allclose(scale[0], np.eye(3)) and not np.allclose(scale[1], np.eye(3))


def test_count_legs_tells_two_legged_from_four_legged_figures():
    assert count_legs(quadruped_case(0).mask) >= 4
    for k in range(4):
        assert count_legs(family_case(k).mask) in (1, 2), family_case(k).params


def test_gate_names_the_cause_and_the_fix():
    from usdanim.fit.quality import FitQuality

    good = FitQuality(iou=0.97, joint_residual=0.0, distortion=0.4, stretch=0.01)
    assert gate(good, n_legs=2) is None
    why = gate(good, n_legs=4)
    assert "4 legs" in why and "--template" in why and "--force" in why
    assert "IoU 0.50" in gate(FitQuality(0.5, 0.0, 0.0, 0.0), n_legs=2)


# -- the fit on generated characters, read back through OpenUSD -------------------------------


@pytest.mark.parametrize("k", [0, 3])
def test_family_fit_obeys_given_joints_through_the_stage_camera(run_cli, tmp_path, k):
    case = family_case(k)
    files = case.save(tmp_path)
    out = tmp_path / "c.usda"
    r = run_cli("fit", "--image", files["picture"], "--mask", files["mask"], "--joints",
                files["joints"], "--template", TEMPLATE, "-o", out)  # fmt: skip
    assert r.code == 0, r.err
    seen = stage_joint_pixels(out)
    err = max(np.linalg.norm(seen[n] - np.asarray(xy)) for n, xy in case.joints.items())
    score = iou(seen_through_camera(out), case.mask)
    print(f"\n{case.name} {case.params}: joints within {err:.3f} px, IoU {score:.4f}")
    assert err <= 1.0
    assert score >= 0.95
    from pxr import Usd

    from usdanim import names

    stage = Usd.Stage.Open(str(out))
    fit = stage.GetPrimAtPath(names.FIT_PATH)
    assert fit.GetAttribute(names.ATTR_QUALITY_IOU).Get() >= 0.95
    assert fit.GetAttribute(names.ATTR_QUALITY_JOINT_RESIDUAL).Get() <= 1.0
    assert fit.GetAttribute(names.ATTR_WEIGHTS_SOURCE).Get() == "template"


def test_four_legged_figure_is_refused_with_one_line_and_nothing_written(run_cli, tmp_path):
    case = quadruped_case(0)
    files = case.save(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    out = tmp_path / "animal.usda"
    r = run_cli("fit", "--image", files["picture"], "--mask", files["mask"], "--template",
                TEMPLATE, "-o", out)  # fmt: skip
    assert r.code == 1
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert len(lines) == 1, r.err
    assert lines[0].startswith("usdanim fit: error:") and "4 legs" in lines[0]
    assert "--template" in lines[0] and "--force" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    r = run_cli("fit", "--image", files["picture"], "--mask", files["mask"], "--template",
                TEMPLATE, "-o", out, "--force")  # fmt: skip
    assert r.code == 0, r.err
    assert "4 legs" in r.err and out.exists()
    from pxr import Usd

    from usdanim import names

    stage = Usd.Stage.Open(str(out))
    fit = stage.GetPrimAtPath(names.FIT_PATH)
    assert "4 legs" in fit.GetAttribute(names.ATTR_QUALITY_FORCED).Get()


def test_fitted_weights_bind_the_mesh_and_refit_keeps_the_template_weights(run_cli, tmp_path):
    from pxr import Usd, UsdSkel

    from usdanim import names
    from usdanim.app.template import load_template
    from usdanim.usd.fit_stage import read_fit_record

    case = family_case(1)
    files = case.save(tmp_path)
    out = tmp_path / "c.usda"
    r = run_cli("fit", "--image", files["picture"], "--mask", files["mask"], "--joints",
                files["joints"], "--template", TEMPLATE, "-o", out, "--weights", "fitted",
                "--force")  # fmt: skip
    assert r.code == 0, r.err
    stage = Usd.Stage.Open(str(out))
    assert stage.GetPrimAtPath(names.FIT_PATH).GetAttribute(names.ATTR_WEIGHTS_SOURCE).Get() == (
        "fitted"
    )
    body = stage.GetPrimAtPath(f"{names.CHARACTER_PATH}/{names.BODY_NAME}")
    pv = UsdSkel.BindingAPI(body).GetJointWeightsPrimvar()
    w = np.asarray(pv.Get()).reshape(-1, pv.GetElementSize())
    assert np.allclose(w.sum(axis=1), 1.0, atol=1e-5)
    tpl = load_template(TEMPLATE)
    k = tpl.joint_weights.shape[1]
    stored = read_fit_record(out).template
    assert np.allclose(stored.joint_weights[:, :k], tpl.joint_weights, atol=1e-6)
    assert not np.allclose(w[:, :k], tpl.joint_weights, atol=1e-3)  # the Body's are new


def test_stretch_measure_agrees_with_usdskel_bakeskinning(run_cli, tmp_path, shared_data):
    """The torn-edge share of our skinning (what tools/eval_fit.py reports) against the same
    share on the points OpenUSD's UsdSkel.BakeSkinning computes for the animated stage: LBS
    as written, and DQS with the Body's ``primvars:skel:skinningMethod`` set to
    ``dualQuaternion`` (``tools/eval_fit.py --skinning dq``)."""
    from pxr import Gf, Usd, UsdGeom, UsdSkel

    from usdanim import names
    from usdanim.app.animate import AnimateOptions, animate
    from usdanim.bvh import read_bvh
    from usdanim.fit.quality import motion_stretch
    from usdanim.motion.blend import with_blend_rows
    from usdanim.skeleton import Motion
    from usdanim.usd.fit_stage import read_fit_record
    from usdanim.usd.template_io import read_template

    case = family_case(3)
    files = case.save(tmp_path)
    out = tmp_path / "c.usda"
    r = run_cli("fit", "--image", files["picture"], "--mask", files["mask"], "--joints",
                files["joints"], "--template", TEMPLATE, "-o", out)  # fmt: skip
    assert r.code == 0, r.err
    bvh = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    anim = tmp_path / "walk.usdc"
    animate(out, [bvh], anim, AnimateOptions(end=80))
    fitted = read_template(out)
    edges = mesh_edges(fitted.faces)
    motion = read_bvh(bvh).to_motion()
    body_path = f"{names.CHARACTER_PATH}/{names.BODY_NAME}"
    baked_by = {}
    for method in ("lbs", "dq"):
        # an in-memory copy, so the LBS bake does not leave points in the file's layer
        stage = Usd.Stage.Open(Usd.Stage.Open(str(anim)).Flatten())
        body_prim = stage.GetPrimAtPath(body_path)
        if method == "dq":
            UsdSkel.BindingAPI(body_prim).CreateSkinningMethodAttr(UsdSkel.Tokens.dualQuaternion)
        times = np.arange(stage.GetStartTimeCode(), stage.GetEndTimeCode() + 0.5)
        root = UsdSkel.Root(stage.GetPrimAtPath(names.CHARACTER_PATH))
        assert UsdSkel.BakeSkinning(root, Gf.Interval(float(times[0]), float(times[-1])))
        body = UsdGeom.Mesh(body_prim)
        baked = np.array([np.array(body.GetPointsAttr().Get(float(t))) for t in times])
        theirs = edge_stretch(fitted.points, baked, edges)
        frames = times.astype(np.int64)  # time code N is BVH frame N (calibration frame 0 dropped)
        clip = Motion(motion.skeleton, motion.rotations[frames],
                      motion.translations[frames], motion.frame_time)  # fmt: skip
        # the record's rest is the template's joints', the blend joints filled from their
        # drivers as usd.animated_stage does
        rest = with_blend_rows(fitted.skeleton, read_fit_record(out).template_rest)
        ours = motion_stretch(fitted, rest, clip, edges, method=method)
        print(f"\n{method} worst frame: ours {ours.max():.4%}, BakeSkinning {theirs.max():.4%}")
        assert len(ours) == len(theirs)
        assert np.abs(ours - theirs).max() <= 2e-4  # a few edges at the 2x line, of ~30k
        baked_by[method] = baked
    # the method was honoured: dual quaternions keep a bent limb's volume, LBS does not
    height = float(np.ptp(fitted.points[:, 1]))
    assert np.abs(baked_by["lbs"] - baked_by["dq"]).max() > 1e-3 * height


def test_family_subset_meets_the_iou_and_joint_bars():
    """Six more family cases fitted in memory (the whole family, with the 90 % bar, runs
    in tools/eval_fit.py; BENCHMARKS.md): IoU >= 0.95 and every given joint within 1 px
    for all of them, and each case's IoU within 0.01 of what it measured (family022, a
    thin blob with an arm over the body, was 0.897 before the gaps between parts were
    closed: usdanim.fit.body.holes)."""
    from fit_family import fit_case

    from usdanim.app.fit_run import builtin

    measured = {20: 0.9948, 21: 0.9943, 22: 0.9954, 23: 0.9956, 24: 0.9952,
                25: 0.9943}  # fmt: skip
    tpl = builtin()
    rows = []
    for k in range(20, 26):
        case = family_case(k)
        ch = fit_case(tpl, case.mask, case.joints, "template")
        rows.append((k, case.name, ch.quality.iou, ch.quality.joint_residual, ch.refusal))
    print("\n" + "\n".join(f"{n}: IoU {i:.4f}, joints within {j:.2e} px" for _, n, i, j, _ in rows))
    assert all(i >= 0.95 and j <= 1.0 for _, _, i, j, _ in rows)
    assert all(i >= measured[k] - 0.01 for k, _, i, _, _ in rows)
    assert all(r is None for *_, r in rows)  # no humanoid is refused


# -- stretch under the three captures of the stretch bar ---------------------------------------


def _captures(shared_data, every: int = 10):
    from fit_family import capture_motions

    return capture_motions(shared_data / "bvh", every)


def test_builtin_template_itself_tears_little_under_the_captures(shared_data):
    """The unfitted built-in template (bind = rest) under the three captures, every 10th
    frame: 0.48 %, 0.50 %, 0.24 % of its edges torn in the worst frame - the floor every
    fit starts from (its pelvis belongs to the three helpers on Hips, which the walk turns
    21 degrees apart; weighing them for Hips gives 0.36 %, 0.44 %, 0.21 % but moves the
    pose step's hips and costs two family cases their IoU: BENCHMARKS.md)."""
    from usdanim.app.fit_run import builtin
    from usdanim.fit.quality import motion_stretch

    tpl = builtin()
    edges = mesh_edges(tpl.faces)
    worst = [float(motion_stretch(tpl, tpl.skeleton.rest_local, m, edges).max())
             for m in _captures(shared_data)]  # fmt: skip
    print("\nbuilt-in template, worst frame: " + ", ".join(f"{w:.3%}" for w in worst))
    assert worst[0] <= 0.0052 and worst[1] <= 0.0054 and worst[2] <= 0.0026


def test_builtin_output_binding_tears_less_than_the_template_weights(shared_data):
    """The unfitted built-in template bound as a fitted character is (fit.bind.output_binding:
    Hips owns its helpers' bones, heat 1.5, 8 influences, smoothed over the mesh, here the
    template's own) under the three captures, every 10th frame: 0.43 %, 0.42 %, 0.08 % of
    its edges torn in the worst frame (its own weights 0.48 %, 0.50 %, 0.24 %; session 5's
    first binding, heat 1.0 unsmoothed, 0.47 %, 0.39 %, 0.09 %); dual-quaternion skinning
    of it 0.25 %, 0.21 %, 0.05 %; with the blend joints of the shoulders, elbows, hips
    and knees (fit.bind.bind) 0.04 %, 0.04 %, 0.00 %. Bars: the measured values + about
    0.03 %."""
    from dataclasses import replace

    from usdanim.app.fit_run import builtin
    from usdanim.fit.bind import BindingOptions, blend_weights, output_binding, pelvis_heat
    from usdanim.fit.quality import motion_stretch
    from usdanim.motion.blend import add_blend_joints

    tpl = builtin()
    o = BindingOptions()
    idx, w = output_binding(tpl.faces, tpl.points, pelvis_heat(tpl, o.heat, o.influences),
                            tpl.skeleton.n_joints, o.smooth)  # fmt: skip
    bound = replace(tpl, joint_indices=idx, joint_weights=w)
    skel, bind = add_blend_joints(tpl.skeleton, tpl.bind_world, o.blend_drivers,
                                  o.blend_fractions)  # fmt: skip
    bi, bw = blend_weights(tpl.points, tpl.faces, (idx, w), skel,
                           o.blend_smooth * float(np.ptp(tpl.points[:, 1])))  # fmt: skip
    blended = replace(tpl, skeleton=skel, bind_world=bind, joint_indices=bi, joint_weights=bw,
                      bone_tails=None)  # fmt: skip
    edges = mesh_edges(tpl.faces)
    rows = {}
    captures = _captures(shared_data)
    for label, t, how in (("own", tpl, "lbs"), ("binding", bound, "lbs"), ("dq", bound, "dq"),
                          ("blend", blended, "lbs")):  # fmt: skip
        rest = t.skeleton.rest_local
        rows[label] = [float(motion_stretch(t, rest, m, edges, method=how).max())
                       for m in captures]  # fmt: skip
        print(f"\n{label}: " + ", ".join(f"{x:.3%}" for x in rows[label]))
    assert all(b <= o for b, o in zip(rows["binding"], rows["own"], strict=True))
    assert rows["binding"][0] <= 0.0046 and rows["binding"][1] <= 0.0045
    assert rows["binding"][2] <= 0.0010 and max(rows["dq"]) <= 0.0030
    assert all(b <= o for b, o in zip(rows["blend"], rows["binding"], strict=True))
    assert rows["blend"][0] <= 0.0008 and rows["blend"][1] <= 0.0007 and rows["blend"][2] <= 0.0003


@pytest.mark.parametrize(("k", "bar"), [(4, 0.0016), (19, 0.0015)])
def test_family_fit_tears_little_under_the_captures(shared_data, k, bar):
    """Worst-frame torn-edge share over the three captures (every 10th frame) of two family
    fits with their given joints, bound with the built-in template's output binding
    (fit.bind.output_binding, smoothed over the fitted mesh, with the blend joints of
    fit.bind.bind): family004 (a neckless cone, arms out of its middle) 0.12 %
    (0.38 % without the blend joints; 0.45 % unsmoothed at heat 1.0; 0.69 % with the
    template's weights merged; 2.60 % before settle_free_joints: the clavicles aimed down
    the cone and the zero-length neck along the view axis turned 72-90 degrees in every
    frame), family019 (a box) 0.12 % (0.42 %; 0.44 %; 0.73 %); bars: these + 0.03 %. The
    issue's bar (0.6 % on 90 % of the family) is tests/test_fit_bars.py's."""
    from fit_family import fit_case

    from usdanim.app.fit_run import builtin
    from usdanim.fit.quality import motion_stretch

    case = family_case(k)
    ch = fit_case(builtin(), case.mask, case.joints, "template")
    fitted = ch.rig.as_template()
    edges = mesh_edges(fitted.faces)
    worst = [float(motion_stretch(fitted, ch.rig.rest_transforms, m, edges).max())
             for m in _captures(shared_data)]  # fmt: skip
    print(f"\n{case.name} {case.params}: worst frame " + ", ".join(f"{w:.3%}" for w in worst))
    assert max(worst) <= bar


def test_eval_fit_gives_its_fit_options_to_every_fit(monkeypatch):
    """``tools/eval_fit.py --option NAME=VALUE`` reaches the fit in the stretch mode too
    (not only with ``--iou-only``): the family's fits, the real pictures' and the
    quadrupeds' all get the FitOptions the command line set."""
    import importlib.util
    from pathlib import Path

    import fit_family

    spec = importlib.util.spec_from_file_location(
        "eval_fit_tool", Path(__file__).resolve().parent.parent / "tools" / "eval_fit.py"
    )
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    seen = []

    class StopError(Exception):
        pass

    def fake_fit_case(template, mask, joints2d, weights, options=None, binding=None, heat=None):
        seen.append(options)
        raise StopError

    monkeypatch.setattr(fit_family, "fit_case", fake_fit_case)
    monkeypatch.setattr(fit_family, "capture_motions", lambda *a, **k: [])
    runs = [["--list", "3"], ["--cases", "0", "--no-real", "--quadrupeds", "1"]]
    if tool.DATA.is_dir():  # the real pictures (../shared/data)
        runs.append(["--cases", "0", "--quadrupeds", "0"])
    import logging

    try:
        for argv in runs:  # the family, the quadrupeds, the real pictures
            with pytest.raises(StopError):
                tool.main([*argv, "--weights", "template", "--option", "notch_skip_cost=0.25"])
    finally:
        logging.disable(logging.NOTSET)  # the tool silences warnings for the whole process
    assert len(seen) == len(runs)
    assert all(o is not None and o.notch_skip_cost == 0.25 for o in seen)
