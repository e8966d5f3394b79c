"""The output binding of the built-in template (usdanim.fit.rebind.binding_weights)."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest


def _dense(idx, w, n_joints):
    out = np.zeros((len(idx), n_joints))
    np.add.at(out, (np.repeat(np.arange(len(idx)), idx.shape[1]), idx.ravel()), w.ravel())
    return out


def test_pelvis_heat_is_the_template_heat_merged_before_truncation(builtin_small):
    """Heat is linear in the bones' owners: the heat with the helpers' bones given to Hips
    equals the heat with the template's own bones, kept for every joint, with each
    helper's weight added to Hips and only then cut to the strongest K."""
    from usdanim.fit.rebind import BINDING_HEAT, BINDING_INFLUENCES, helper_owner, pelvis_heat
    from usdanim.template.model import bones
    from usdanim.template.weights import heat_weights, limit_influences

    tpl = builtin_small
    n = tpl.skeleton.n_joints
    names = list(tpl.skeleton.names)
    helpers = [names.index(h) for h in ("LHipJoint", "RHipJoint", "LowerBack")]
    owner = helper_owner(tpl.joint_positions(), tpl.skeleton.parents)
    assert set(np.flatnonzero(owner != np.arange(n))) == set(helpers)
    for heat, k in ((BINDING_HEAT, BINDING_INFLUENCES), (4.0, 4)):
        idx, w = pelvis_heat(tpl, heat=heat, influences=k)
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
    # weights merged after their cut to 4 (fit.rebind.merge_helpers).
    hips = names.index("Hips")
    after = _dense(tpl.joint_indices, tpl.joint_weights, n)
    after[:, hips] += after[:, helpers].sum(axis=1)
    after[:, helpers] = 0
    pelvis = after[:, hips] > 0.5
    assert (dense[pelvis] > 0).sum(axis=1).mean() > (after[pelvis] > 0).sum(axis=1).mean()


def test_binding_weights_are_pelvis_heat_for_the_builtin_and_merged_for_other_templates(
    builtin_small,
):
    from usdanim.fit.rebind import binding_weights, merge_helpers, pelvis_heat

    tpl = builtin_small
    character = SimpleNamespace(template=tpl, result=SimpleNamespace(joints=tpl.joint_positions()))
    idx, w = binding_weights(character, tpl)
    want = pelvis_heat(tpl)
    assert np.array_equal(idx, want[0]) and np.array_equal(w, want[1])
    other = replace(tpl, source="artist.usda")
    got = binding_weights(SimpleNamespace(template=other, result=character.result), other)
    merged = merge_helpers(SimpleNamespace(template=other, result=character.result))
    assert merged is not None
    assert np.array_equal(got[0], merged[0]) and np.array_equal(got[1], merged[1])
    assert not np.allclose(
        _dense(*got, tpl.skeleton.n_joints), _dense(idx, w, tpl.skeleton.n_joints)
    )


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
    re-runs: the built-in template's output binding (``binding_weights``: bone heat with
    the helpers' bones for Hips, 8 influences), a template file's weights with the helpers
    merged, or ``--weights fitted``; not the template's raw weights."""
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
    if which == "builtin":  # the output binding, not the shipped 4-influence weights
        assert (a > 0).sum(axis=1).max() > 4
