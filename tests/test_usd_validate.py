"""Validation: OpenUSD's validators find no errors in our output; our UsdSkel checks bite."""

from __future__ import annotations

import numpy as np
import pytest
from bvh_reference import synthetic_bvh
from pxr import Gf, Sdf, Usd, UsdSkel, UsdValidation, Vt

from usdanim.app.convert import ConvertOptions, bvh_to_usd
from usdanim.usd.validate import check_skeletons, errors_only, validate_file, validate_stage


def _pxr_errors(stage: Usd.Stage) -> list[str]:
    """Every registered UsdValidation validator, run directly (no usdanim code)."""
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) >= 25  # core, geom, skel, shade, usdz, physics ...
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    return [
        e.GetErrorAsString()
        for e in errors
        if e.GetType() == UsdValidation.ValidationErrorType.Error
    ]


@pytest.mark.parametrize("suffix", [".usda", ".usdc", ".usdz"])
def test_our_output_passes_openusd_validators(shared_data, tmp_path, suffix):
    for name, options in [
        ("cmu_12_01_walk.bvh", ConvertOptions(units="cmu")),
        ("bandai1_bow_masculinity_001.bvh", ConvertOptions(units="cm", fps=24)),
    ]:
        dst = tmp_path / (name + suffix)
        bvh_to_usd(shared_data / "bvh" / name, dst, options)
        stage = Usd.Stage.Open(str(dst))
        assert _pxr_errors(stage) == []
        assert validate_file(dst) == []  # no findings at all, ours included


def test_synthetic_multi_root_output_passes(tmp_path):
    src = tmp_path / "a.bvh"
    src.write_text(synthetic_bvh(frames=10, roots=3, prefix="mixamorig:", six_channel_joints=True))
    dst = tmp_path / "a.usdz"
    bvh_to_usd(src, dst, ConvertOptions(units="cm"))
    assert _pxr_errors(Usd.Stage.Open(str(dst))) == []
    assert validate_file(dst) == []
    stage = Usd.Stage.Open(str(dst))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    for token in skel.GetJointsAttr().Get():
        assert Sdf.Path.IsValidPathString(token) and Sdf.Path(token).IsPrimPath(), token


def test_validate_stage_reports_what_openusd_finds():
    stage = Usd.Stage.CreateInMemory()
    stage.DefinePrim("/A", "Xform")
    findings = validate_stage(stage)
    checks = {f.check for f in errors_only(findings)}
    assert {
        "usdGeomValidators:StageMetadataChecker.MissingUpAxisMetadata",
        "usdGeomValidators:StageMetadataChecker.MissingMetersPerUnitMetadata",
        "usdValidation:StageMetadataChecker.MissingDefaultPrim",
    } <= checks
    assert len(errors_only(findings)) == len(_pxr_errors(stage))
    assert all(f.sites for f in findings)


def _skel_stage(joints, *, scales=True, sizes_ok=True, same_times=True):
    stage = Usd.Stage.CreateInMemory()
    UsdSkel.Root.Define(stage, "/R")
    skel = UsdSkel.Skeleton.Define(stage, "/R/S")
    skel.CreateJointsAttr(joints)
    rest = [Gf.Matrix4d(1)] * (len(joints) if sizes_ok else len(joints) + 1)
    skel.CreateRestTransformsAttr(rest)
    anim = UsdSkel.Animation.Define(stage, "/R/S/A")
    anim.CreateJointsAttr(joints)
    n = len(joints)
    for t in (0, 1):
        anim.CreateTranslationsAttr().Set(Vt.Vec3fArray.FromNumpy(np.zeros((n, 3), np.float32)), t)
        quats = np.tile(np.array([0, 0, 0, 1], np.float32), (n if sizes_ok else n - 1, 1))
        anim.CreateRotationsAttr().Set(Vt.QuatfArray.FromNumpy(quats), t)
        if scales and (same_times or t == 0):
            ones = np.ones((n, 3), np.float16)
            anim.CreateScalesAttr().Set(Vt.Vec3hArray.FromNumpy(ones), t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets(["/R/S/A"])
    return stage


def test_check_skeletons_clean_case():
    assert check_skeletons(_skel_stage(["Hips", "Hips/Spine"])) == []


@pytest.mark.parametrize(
    ("kwargs", "check", "severity"),
    [
        (
            dict(joints=["mixamorig:Hips", "mixamorig:Hips/Spine"]),
            "usdanim:SkeletonJoints",
            "error",
        ),
        (dict(joints=["Hips/Spine", "Hips"]), "usdanim:SkeletonTopology", "error"),
        (dict(joints=["Hips", "Hips/Spine"], scales=False), "usdanim:AnimationComponents", "error"),
        (
            dict(joints=["Hips", "Hips/Spine"], sizes_ok=False),
            "usdanim:SkeletonTransforms",
            "error",
        ),
        (
            dict(joints=["Hips", "Hips/Spine"], sizes_ok=False),
            "usdanim:AnimationArraySize",
            "error",
        ),
        (
            dict(joints=["Hips", "Hips/Spine"], same_times=False),
            "usdanim:AnimationTimeSamples",
            "warning",
        ),
    ],
)
def test_check_skeletons_finds_problems(kwargs, check, severity):
    findings = check_skeletons(_skel_stage(**kwargs))
    assert (check, severity) in {(f.check, f.severity) for f in findings}, findings


def test_topology_accepts_names_our_check_rejects():
    """The pitfall docs/DESIGN.md names: UsdSkel.Topology alone lets 'mixamorig:Hips' through."""
    assert UsdSkel.Topology(["mixamorig:Hips", "mixamorig:Hips/End Site"]).Validate()[0]
    stage = _skel_stage(["mixamorig:Hips", "mixamorig:Hips/End Site"])
    assert any(f.check == "usdanim:SkeletonJoints" for f in check_skeletons(stage))


def test_validate_file_on_foreign_file(shared_data):
    path = shared_data / "templates" / "RiggedFigure.usdz"
    assert errors_only(validate_file(path)) == []
    assert _pxr_errors(Usd.Stage.Open(str(path))) == []


def test_binding_without_the_api_schema_is_an_error():
    """Negative control: the pre-23.08 way (no SkelBindingAPI applied) fails validation."""
    stage = _skel_stage(["Hips"])
    prim = stage.GetPrimAtPath("/R/S")
    prim.RemoveAPI(UsdSkel.BindingAPI)
    assert UsdSkel.BindingAPI(prim).GetAnimationSourceRel().GetTargets()
    checks = {f.check for f in errors_only(validate_stage(stage))}
    assert "usdSkelValidators:SkelBindingApiAppliedValidator.MissingSkelBindingAPI" in checks
