"""Binding a fitted character (usdanim.fit.bind): the output binding, its smoothing, --from."""

from dataclasses import replace

import numpy as np
import pytest
from template_helpers import dense_weights as _dense


def test_pelvis_heat_is_the_template_heat_merged_before_truncation(builtin_small):
    """Heat is linear in the bones' owners: the heat with the helpers' bones given to Hips
    equals the heat with the template's own bones, kept for every joint, with each
    helper's weight added to Hips and only then cut to the strongest K."""
    from usdanim.fit.bind import BindingOptions, helper_owner, pelvis_heat
    from usdanim.template.model import bones
    from usdanim.template.weights import heat_weights, limit_influences

    tpl = builtin_small
    n = tpl.skeleton.n_joints
    names = list(tpl.skeleton.names)
    helpers = [names.index(h) for h in ("LHipJoint", "RHipJoint", "LowerBack")]
    owner = helper_owner(tpl.joint_positions(), tpl.skeleton.parents)
    assert set(np.flatnonzero(owner != np.arange(n))) == set(helpers)
    for heat, k in ((BindingOptions.heat, BindingOptions.influences), (4.0, 4)):
        idx, w = pelvis_heat(tpl, heat, k)
        assert idx.shape == (tpl.n_points, k)
        dense = _dense(idx, w, n)
        assert np.all(dense[:, helpers] == 0)
        full_idx, full_w = heat_weights(tpl.points, tpl.faces, bones(tpl), n_joints=n,
                                        max_influences=n, heat=heat)  # fmt: skip
        full = _dense(full_idx, full_w, n)
        merged = np.zeros_like(full)
        np.add.at(merged.T, owner, full.T)
        assert np.abs(dense - _dense(*limit_influences(merged, k), n)).max() < 1e-6
    # At the template's own constants the pelvis keeps more joints than the template's
    # weights merged after their cut to 4 (fit.bind.merge_helpers).
    hips = names.index("Hips")
    after = _dense(tpl.joint_indices, tpl.joint_weights, n)
    after[:, hips] += after[:, helpers].sum(axis=1)
    after[:, helpers] = 0
    pelvis = after[:, hips] > 0.5
    assert (dense[pelvis] > 0).sum(axis=1).mean() > (after[pelvis] > 0).sum(axis=1).mean()


def test_the_output_binding_is_pelvis_heat_smoothed_and_without_it_the_weights_merged(
    builtin_small,
):
    """With ``output``: pelvis_heat smoothed over the fitted mesh (smooth_on_fitted), here
    a fitted mesh squeezed to half the template's width; without: the template's weights
    with the helpers' merged (merge_helpers). Whatever the template's ``source``."""
    from usdanim.fit.bind import BindingOptions, bind, merge_helpers, pelvis_heat, smooth_on_fitted

    tpl = replace(builtin_small, source="artist.usda")
    fitted = tpl.points * [0.5, 1.0, 1.0]
    joints = tpl.joint_positions()
    opts = BindingOptions(blend_drivers=())
    b = bind(tpl, tpl, fitted, tpl.bind_world, joints, opts)
    heat = pelvis_heat(tpl, opts.heat, opts.influences)
    height = float(fitted[:, 1].max() - fitted[:, 1].min())
    want = smooth_on_fitted(fitted, tpl.faces, heat, tpl.skeleton.n_joints,
                            opts.smooth * height)  # fmt: skip
    assert np.array_equal(b.joint_indices, want[0]) and np.array_equal(b.joint_weights, want[1])
    assert b.blend_drivers == () and b.options is opts
    given = bind(tpl, tpl, fitted, tpl.bind_world, joints, opts, heat=heat)
    assert np.array_equal(given.joint_weights, b.joint_weights)
    n = tpl.skeleton.n_joints
    assert np.abs(_dense(b.joint_indices, b.joint_weights, n) - _dense(*heat, n)).max() > 0.05
    got = bind(tpl, tpl, fitted, tpl.bind_world, joints, replace(opts, output=False))
    merged = merge_helpers(tpl, joints)
    assert merged is not None
    assert np.array_equal(got.joint_indices, merged[0])
    assert np.array_equal(got.joint_weights, merged[1])
    assert not np.allclose(_dense(got.joint_indices, got.joint_weights, n),
                           _dense(b.joint_indices, b.joint_weights, n))  # fmt: skip


def _body_weights(stage_path):
    """The fitted Body's (V, J) weights as OpenUSD reads them (UsdSkel.BindingAPI)."""
    from pxr import UsdSkel

    from usdanim import names
    from usdanim.usd.stage import open_stage

    stage = open_stage(stage_path)
    fit = stage.GetPrimAtPath(names.FIT_PATH)
    mesh = stage.GetPrimAtPath(fit.GetRelationship(names.REL_FIT_MESH).GetTargets()[0])
    binding = UsdSkel.BindingAPI(mesh)
    idx_pv, w_pv = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
    k = idx_pv.GetElementSize()
    idx = np.asarray(idx_pv.Get(), dtype=np.int64).reshape(-1, k)
    w = np.asarray(w_pv.Get(), dtype=np.float64).reshape(-1, k)
    skel = binding.GetInheritedSkeleton()
    return _dense(idx, w, len(skel.GetJointsAttr().Get()))


@pytest.mark.parametrize("which", ["builtin", "template file", "fitted weights"])
def test_a_refit_binds_as_the_fresh_fit(which, builtin_stage, tmp_path):
    """``usdanim fit --from`` of an unchanged record binds the Body exactly as the fit it
    re-runs: the output binding (bone heat with the helpers' bones for Hips, 8 influences)
    of the built-in template and of the built-in template written as a file, or
    ``--weights fitted``; not the template's raw weights."""
    from fit_cases import write_sample

    from usdanim.cli import main

    pic = write_sample(tmp_path, width=256, height=384)
    fresh, again = tmp_path / "fresh.usda", tmp_path / "again.usda"
    argv = ["fit", "--image", pic["picture"], "--mask", pic["mask"], "--joints", pic["joints"],
            "-o", fresh, "-q"]  # fmt: skip
    if which != "builtin":
        argv += ["--template", builtin_stage]
    if which == "fitted weights":
        argv += ["--weights", "fitted"]
    assert main([str(a) for a in argv]) == 0
    assert main([str(a) for a in ["fit", "--from", fresh, "-o", again, "-q"]]) == 0
    a, b = _body_weights(fresh), _body_weights(again)
    print(f"{which}: {(a > 0).sum(axis=1).max()} influences, refit differs by "
          f"{np.abs(a - b).max():.2e}")  # fmt: skip
    assert np.abs(a - b).max() < 1e-6
    if which != "fitted weights":  # the output binding, not the shipped 4-influence weights
        assert (a > 0).sum(axis=1).max() > 4


def _strip(nx=21, ny=9, squeeze=1.0):
    """A flat grid 1 m long (x, along a bone) and 0.4 m * ``squeeze`` wide (y), triangulated."""
    x, y = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 0.4, ny), indexing="ij")
    pts = np.c_[x.ravel(), y.ravel() * squeeze, np.zeros(x.size)]
    v = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = v[:-1, :-1].ravel(), v[1:, :-1].ravel(), v[1:, 1:].ravel(), v[:-1, 1:].ravel()
    faces = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return pts, faces


def test_smoothing_on_the_fitted_mesh_ties_the_ends_of_squeezed_edges():
    """A weight step *across* a strip (joint 1 on the far half of its width, joint 0 on the
    near half): smoothed over the strip as drawn (0.4 m wide) and over the strip squeezed
    to a tenth of that width, with the same length, the squeezed strip's cross edges end
    up with nearly equal weights at both ends (the coupling is (length / l_e)^2), the
    weights stay a partition of unity, and length 0 leaves them as they were."""
    from usdanim.fit.bind import smooth_on_fitted
    from usdanim.fit.quality import mesh_edges

    pts, faces = _strip()
    far = pts[:, 1] > 0.2
    idx = np.c_[np.where(far, 1, 0), np.where(far, 0, 1)]
    w = np.c_[np.ones(len(pts)), np.zeros(len(pts))]
    edges = mesh_edges(faces)
    jump = {}
    for squeeze in (1.0, 0.1):
        squeezed, _ = _strip(squeeze=squeeze)
        si, sw = smooth_on_fitted(squeezed, faces, (idx, w), 3, 0.05)
        dense = _dense(si, sw, 3)
        assert np.all(dense >= 0) and np.allclose(dense.sum(axis=1), 1.0)
        assert np.all(dense[:, 2] == 0)  # a joint with no weight gets none
        cross = edges[pts[edges[:, 0], 0] == pts[edges[:, 1], 0]]  # edges across the strip
        jump[squeeze] = float(np.abs(dense[cross[:, 0], 1] - dense[cross[:, 1], 1]).max())
        again = smooth_on_fitted(squeezed, faces, (idx, w), 3, 0.05)
        assert np.array_equal(again[0], si) and np.array_equal(again[1], sw)
    print(f"largest weight jump across an edge: drawn width {jump[1.0]:.3f}, "
          f"a tenth of it {jump[0.1]:.4f} (1 before smoothing)")  # fmt: skip
    assert jump[1.0] > 0.2  # 0.05 m against 0.05 m edges: the step is only softened
    assert jump[0.1] < 0.1 * jump[1.0]
    same = smooth_on_fitted(pts, faces, (idx, w), 3, 0.0)
    assert np.array_equal(_dense(*same, 3), _dense(idx, w, 3))
