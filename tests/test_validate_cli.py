"""``usdanim validate``: finds each kind of broken stage, passes our own outputs.

Every broken stage is a copy of one clean stage (which must validate with no
finding at all: the negative control) with exactly one thing broken, written
with pxr directly so that the breakage does not go through usdanim's writers.
"""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from usdanim import names
from usdanim.usd import schema
from usdanim.usd.validate import errors_only, validate_file

schema.register()  # before this file's first stage, or the registry misses our schemas


def _png(path) -> None:
    import cv2

    assert cv2.imwrite(str(path), np.full((4, 4, 3), 200, np.uint8))


def _clean_stage(folder, name="clean.usda", *, skin=None, anim_scales=True, bind_count=None):
    """SkelRoot > Skeleton (2 joints) > Motion, a skinned textured triangle pair."""
    _png(folder / "skin.png")
    path = folder / name
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(24)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(1)
    root = UsdSkel.Root.Define(stage, "/Character")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, "/Character/Skeleton")
    skel.CreateJointsAttr(["Hips", "Hips/Spine"])
    rest = [Gf.Matrix4d(1), Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 1, 0))]
    skel.CreateRestTransformsAttr(rest)
    bind = [Gf.Matrix4d(1), Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 1, 0))]
    skel.CreateBindTransformsAttr((bind + bind)[: bind_count or 2])
    anim = UsdSkel.Animation.Define(stage, "/Character/Skeleton/Motion")
    anim.CreateJointsAttr(["Hips", "Hips/Spine"])
    for t in (0.0, 1.0):
        anim.CreateTranslationsAttr().Set([Gf.Vec3f(0, t, 0), Gf.Vec3f(0, 1, 0)], t)
        anim.CreateRotationsAttr().Set([Gf.Quatf(1), Gf.Quatf(1)], t)
        if anim_scales:
            anim.CreateScalesAttr().Set([Gf.Vec3h(1, 1, 1)] * 2, t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    mesh = UsdGeom.Mesh.Define(stage, "/Character/Body")
    mesh.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (1, 2, 0), (0, 2, 0)])
    mesh.CreateFaceVertexCountsAttr([3, 3])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 0, 2, 3])
    mesh.CreateExtentAttr([(0, 0, 0), (1, 2, 0)])
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex
    )
    st.Set([(0, 0), (1, 0), (1, 1), (0, 1)])
    skin = dict(skin or {})
    binding = (
        UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        if skin.get("apply", True)
        else UsdSkel.BindingAPI(mesh.GetPrim())
    )
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    k = skin.get("element_size", 2)
    indices = skin.get("indices", [0, 1] * 4)
    weights = skin.get("weights", [0.75, 0.25] * 4)
    binding.CreateJointIndicesPrimvar(False, k).Set(Vt.IntArray(indices))
    binding.CreateJointWeightsPrimvar(False, k).Set(Vt.FloatArray(weights))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1))
    material = UsdShade.Material.Define(stage, "/Character/Looks/Skin")
    surface = UsdShade.Shader.Define(stage, "/Character/Looks/Skin/Surface")
    surface.CreateIdAttr("UsdPreviewSurface")
    reader = UsdShade.Shader.Define(stage, "/Character/Looks/Skin/St")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    tex = UsdShade.Shader.Define(stage, "/Character/Looks/Skin/Texture")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(skin.get("texture", "skin.png"))
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
        reader.ConnectableAPI(), "result"
    )
    tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        tex.ConnectableAPI(), "rgb"
    )
    material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    stage.Save()
    return path


def test_the_clean_stage_has_no_finding_at_all(tmp_path, run_cli):
    path = _clean_stage(tmp_path)
    assert validate_file(path) == []
    r = run_cli("validate", path, "--strict")
    assert r.code == 0, r.out + r.err
    assert r.out == ""


BROKEN = {
    "missing SkelBindingAPI": (
        dict(skin=dict(apply=False)),
        "usdSkelValidators:SkelBindingApiAppliedValidator.MissingSkelBindingAPI",
        "/Character/Body",
    ),
    "unnormalised weights": (
        dict(skin=dict(weights=[0.75, 0.25] * 3 + [0.5, 0.25])),
        "usdanim:SkinningWeights",
        "/Character/Body",
    ),
    "missing scales": (
        dict(anim_scales=False),
        "usdanim:AnimationComponents",
        "/Character/Skeleton/Motion",
    ),
    "wrong bindTransforms count": (
        dict(bind_count=3),
        "usdanim:SkeletonTransforms",
        "/Character/Skeleton",
    ),
    "dangling texture path": (
        dict(skin=dict(texture="textures/gone.png")),
        "usdanim:AssetPath",
        "/Character/Looks/Skin/Texture",
    ),
    "joint index out of range": (
        dict(skin=dict(indices=[0, 1] * 3 + [0, 2])),
        "usdanim:SkinningJointIndices",
        "/Character/Body",
    ),
    "too few influences": (
        dict(skin=dict(indices=[0, 1] * 3, weights=[0.75, 0.25] * 3)),
        "usdanim:SkinningArraySize",
        "/Character/Body",
    ),
    "negative weight": (
        dict(skin=dict(weights=[0.75, 0.25] * 3 + [1.25, -0.25])),
        "usdanim:SkinningWeights",
        "/Character/Body",
    ),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_finds_each_broken_stage(tmp_path, run_cli, case):
    kwargs, check, prim = BROKEN[case]
    path = _clean_stage(tmp_path, "broken.usda", **kwargs)
    findings = errors_only(validate_file(path))
    assert check in {f.check for f in findings}, [f.format() for f in findings]
    r = run_cli("validate", path)
    assert r.code == 1
    lines = [ln for ln in r.out.splitlines() if ln.endswith(f"[{check}]")]
    assert lines, r.out
    assert lines[0].startswith(f"{path}: error: {prim}: "), lines[0]
    assert "Traceback" not in r.err


def test_dangling_texture_is_also_what_openusd_reports(tmp_path):
    """Our asset check names the prim; OpenUSD's MissingReferenceValidator agrees on the path."""
    path = _clean_stage(tmp_path, "broken.usda", skin=dict(texture="gone.png"))
    findings = errors_only(validate_file(path))
    openusd = [f for f in findings if f.check.startswith("usdUtilsValidators:MissingReference")]
    ours = [f for f in findings if f.check == "usdanim:AssetPath"]
    assert len(openusd) == 1 and "gone.png" in openusd[0].message
    assert len(ours) == 1 and "gone.png" in ours[0].message


def test_weights_of_another_element_size_are_checked_per_point(tmp_path):
    """elementSize 1: each point's single weight must be 1."""
    ok = _clean_stage(
        tmp_path, "k1.usda", skin=dict(element_size=1, indices=[0] * 4, weights=[1] * 4)
    )
    assert validate_file(ok) == []
    bad = _clean_stage(
        tmp_path, "k1bad.usda", skin=dict(element_size=1, indices=[0] * 4, weights=[1, 1, 1, 0.5])
    )
    assert "usdanim:SkinningWeights" in {f.check for f in validate_file(bad)}


def test_strict_fails_on_warnings_only(tmp_path, run_cli):
    path = _clean_stage(tmp_path, "w.usda")
    stage = Usd.Stage.Open(str(path))
    # Scales sampled at one time only: a warning (components on different samples).
    scales = UsdSkel.Animation(stage.GetPrimAtPath("/Character/Skeleton/Motion")).GetScalesAttr()
    scales.ClearAtTime(1.0)
    stage.Save()
    findings = validate_file(path)
    assert errors_only(findings) == []
    assert {f.check for f in findings} == {"usdanim:AnimationTimeSamples"}
    assert run_cli("validate", path).code == 0
    r = run_cli("validate", path, "--strict")
    assert r.code == 1
    assert f"{path}: warning: /Character/Skeleton/Motion: " in r.out


def test_usage_and_unreadable_files(tmp_path, run_cli):
    assert run_cli("validate").code == 2
    assert run_cli("validate", "--no-such-option", "a.usda").code == 2
    junk = tmp_path / "junk.usda"
    junk.write_text("this is not usd\n")
    clean = _clean_stage(tmp_path)
    r = run_cli("validate", junk, tmp_path / "missing.usda", clean)
    assert r.code == 1
    lines = r.out.splitlines()
    assert len(lines) == 2, r.out  # one line per bad file; the clean one says nothing
    assert lines[0].startswith(f"{junk}: error: /: cannot open as USD")
    assert lines[1].startswith(f"{tmp_path / 'missing.usda'}: error: /: ")
    assert "Traceback" not in r.err


# -- the fitting record -------------------------------------------------------


def _record_stage(tmp_path, **breaks):
    """A clean character stage plus a /Fit record with both our API schemas."""
    path = _clean_stage(tmp_path, "fit.usda")
    _png(tmp_path / "pic.png")
    stage = Usd.Stage.Open(str(path))
    cam = UsdGeom.Camera.Define(stage, f"{names.PICTURE_PATH}/Camera")
    cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    fit = stage.DefinePrim(names.FIT_PATH, "Scope")
    fit.AddAppliedSchema(names.PICTURE_API)
    fit.AddAppliedSchema(names.FIT_API)
    t = Sdf.ValueTypeNames
    values = {
        names.ATTR_PICTURE_SOURCE: (t.Asset, Sdf.AssetPath("pic.png")),
        names.ATTR_PICTURE_WORKING_SIZE: (t.Int2, Gf.Vec2i(100, 80)),
        names.ATTR_CAMERA_METERS_PER_PIXEL: (t.Double, 0.01),
        names.ATTR_CAMERA_CENTER: (t.Double2, Gf.Vec2d(0, 1)),
        names.ATTR_CONTOUR_POINTS: (
            t.Float2Array,
            Vt.Vec2fArray([(10, 10), (50, 10), (50, 70), (10, 70), (60, 5), (90, 5), (90, 30)]),
        ),
        names.ATTR_CONTOUR_COUNTS: (t.IntArray, Vt.IntArray([4, 3])),
        names.ATTR_CONTOUR_PARTS: (t.TokenArray, Vt.TokenArray(["body", "arm"])),
        names.ATTR_PICTURE_KIND: (t.Token, "drawing"),
        names.ATTR_FIT_TEMPLATE_REST: (t.Matrix4dArray, Vt.Matrix4dArray([Gf.Matrix4d(1)] * 2)),
        names.ATTR_SILHOUETTE_INDICES: (t.IntArray, Vt.IntArray([0, 1, 2, 3])),
        names.ATTR_SILHOUETTE_COUNTS: (t.IntArray, Vt.IntArray([4])),
        names.ATTR_SILHOUETTE_PARTS: (t.TokenArray, Vt.TokenArray(["body"])),
        names.ATTR_SILHOUETTE_TARGETS: (
            t.Float2Array,
            Vt.Vec2fArray([(10, 10), (50, 10), (50, 70), (10, 70)]),
        ),
        names.ATTR_ANCHOR_VERTICES: (t.IntArray, Vt.IntArray([2])),
        names.ATTR_ANCHOR_POINTS: (t.Float2Array, Vt.Vec2fArray([(50, 70)])),
        names.ATTR_ANCHOR_NAMES: (t.TokenArray, Vt.TokenArray(["headTop"])),
        names.ATTR_JOINT_TRIANGLES: (t.Int3Array, Vt.Vec3iArray([(0, 1, 2), (0, 2, 3)])),
        names.ATTR_JOINT_BARYCENTRICS: (
            t.Float3Array,
            Vt.Vec3fArray([(0.2, 0.3, 0.5), (1, 0, 0)]),
        ),
        names.ATTR_BONE_NAMES: (t.TokenArray, Vt.TokenArray(["Hips", "Spine"])),
        names.ATTR_BONE_DISTANCE_BEFORE: (t.FloatArray, Vt.FloatArray([0.1, 0.2])),
        names.ATTR_BONE_DISTANCE_AFTER: (t.FloatArray, Vt.FloatArray([0.15, 0.1])),
        names.ATTR_BONE_RATIO: (t.FloatArray, Vt.FloatArray([1.5, 0.5])),
        names.ATTR_VERTEX_THICKNESS_RATIO: (t.FloatArray, Vt.FloatArray([1, 1.2, 1, 0.9])),
    }
    for name, value in breaks.items():
        if value is None:
            values.pop(name)
        else:
            values[name] = (values[name][0], value)
    for name, (type_name, value) in values.items():
        fit.CreateAttribute(name, type_name, custom=False).Set(value)
    fit.CreateRelationship(names.REL_CAMERA, custom=False).SetTargets([cam.GetPath()])
    fit.CreateRelationship(names.REL_FIT_SKELETON, custom=False).SetTargets(["/Character/Skeleton"])
    fit.CreateRelationship(names.REL_FIT_MESH, custom=False).SetTargets(["/Character/Body"])
    stage.Save()
    return path


def test_a_consistent_fit_record_passes(tmp_path):
    assert validate_file(_record_stage(tmp_path)) == []


RECORD_BREAKS = {
    "contour counts do not sum": ({names.ATTR_CONTOUR_COUNTS: Vt.IntArray([4, 4])}, "loops"),
    "one part name too few": ({names.ATTR_CONTOUR_PARTS: Vt.TokenArray(["body"])}, "loops"),
    "targets shorter than indices": (
        {names.ATTR_SILHOUETTE_TARGETS: Vt.Vec2fArray([(1, 1)])},
        "parallel",
    ),
    "vertex index past the mesh": ({names.ATTR_ANCHOR_VERTICES: Vt.IntArray([4])}, "vertex_index"),
    "one rest transform per joint": (
        {names.ATTR_FIT_TEMPLATE_REST: Vt.Matrix4dArray([Gf.Matrix4d(1)] * 3)},
        "per_joint",
    ),
    "barycentrics not summing to 1": (
        {names.ATTR_JOINT_BARYCENTRICS: Vt.Vec3fArray([(0.2, 0.3, 0.4), (1, 0, 0)])},
        "barycentric",
    ),
    "ratio not D'/D": ({names.ATTR_BONE_RATIO: Vt.FloatArray([1.5, 2.0])}, "ratio"),
    "bone that is no joint": (
        {names.ATTR_BONE_NAMES: Vt.TokenArray(["Hips", "Tail"])},
        "joint_names",
    ),
    "thickness ratio per vertex": (
        {names.ATTR_VERTEX_THICKNESS_RATIO: Vt.FloatArray([1, 1])},
        "per_vertex",
    ),
    "token outside allowedTokens": ({names.ATTR_PICTURE_KIND: "painting"}, "allowedTokens"),
    "silhouette part with no contour": (
        {names.ATTR_SILHOUETTE_PARTS: Vt.TokenArray(["tail"])},
        "subset",
    ),
    "metres per pixel zero": ({names.ATTR_CAMERA_METERS_PER_PIXEL: 0.0}, "positive"),
}


@pytest.mark.parametrize("case", list(RECORD_BREAKS))
def test_finds_each_inconsistent_record(tmp_path, case):
    breaks, kind = RECORD_BREAKS[case]
    findings = errors_only(validate_file(_record_stage(tmp_path, **breaks)))
    assert f"usdanim:Record.{kind}" in {f.check for f in findings}, [f.format() for f in findings]


def test_incomplete_record(tmp_path):
    findings = validate_file(_record_stage(tmp_path, **{names.ATTR_CONTOUR_COUNTS: None}))
    messages = [f.message for f in errors_only(findings) if f.check == "usdanim:RecordIncomplete"]
    assert any(names.ATTR_CONTOUR_COUNTS in m for m in messages), messages
    findings = validate_file(_record_stage(tmp_path, **{names.ATTR_ANCHOR_NAMES: None}))
    messages = [f.message for f in errors_only(findings) if f.check == "usdanim:RecordIncomplete"]
    assert any(names.ATTR_ANCHOR_NAMES in m for m in messages), messages


def test_record_properties_without_the_schema_warn(tmp_path):
    path = _clean_stage(tmp_path, "stray.usda")
    stage = Usd.Stage.Open(str(path))
    prim = stage.DefinePrim("/Fit", "Scope")
    prim.CreateAttribute(names.ATTR_CONTOUR_COUNTS, Sdf.ValueTypeNames.IntArray).Set([3])
    stage.Save()
    assert {(f.severity, f.check) for f in validate_file(path)} == {
        ("warning", "usdanim:RecordSchemaNotApplied")
    }


# -- our own outputs pass -----------------------------------------------------


def test_bvh2usd_outputs_pass(shared_data, tmp_path, run_cli):
    outputs = []
    for src in sorted((shared_data / "bvh").glob("*.bvh")):
        outputs.append(tmp_path / (src.stem + ".usda"))
        assert run_cli("bvh2usd", src, "-o", outputs[-1], "--end", "20").code == 0
    outputs.append(tmp_path / "walk.usdz")
    assert (
        run_cli("bvh2usd", shared_data / "bvh" / "cmu_12_01_walk.bvh", "-o", outputs[-1]).code == 0
    )
    r = run_cli("validate", *outputs, "--strict")
    assert r.code == 0, r.out
    assert r.out == ""


def test_template_outputs_pass(shared_data, tmp_path, run_cli):
    builtin = tmp_path / "template.usda"
    figure = tmp_path / "figure.usdz"
    assert run_cli("template", "-o", builtin, "--vertices", "1000").code == 0
    assert (
        run_cli("template", shared_data / "templates" / "RiggedFigure.usdz", "-o", figure).code == 0
    )
    r = run_cli("validate", builtin, figure, "--strict")
    assert r.code == 0, r.out
    assert r.out == ""


def test_the_shipped_sample_template_passes(run_cli):
    from conftest import REPO

    r = run_cli("validate", REPO / "samples" / "template.usda", "--strict")
    assert r.code == 0, r.out


def test_every_variant_is_checked(tmp_path, run_cli):
    """A broken animation in a variant that is not selected is still found."""
    path = _clean_stage(tmp_path, "variants.usda")
    stage = Usd.Stage.Open(str(path))
    root = stage.GetPrimAtPath("/Character")
    vset = root.GetVariantSets().AddVariantSet("motion")
    for name, scales in (("good", True), ("bad", False)):
        vset.AddVariant(name)
        vset.SetVariantSelection(name)
        with vset.GetVariantEditContext():
            anim = UsdSkel.Animation.Define(stage, f"/Character/Skeleton/{name}")
            anim.CreateJointsAttr(["Hips", "Hips/Spine"])
            anim.CreateTranslationsAttr().Set([Gf.Vec3f(0), Gf.Vec3f(0, 1, 0)], 0.0)
            anim.CreateRotationsAttr().Set([Gf.Quatf(1), Gf.Quatf(1)], 0.0)
            if scales:
                anim.CreateScalesAttr().Set([Gf.Vec3h(1, 1, 1)] * 2, 0.0)
            UsdSkel.BindingAPI(
                stage.GetPrimAtPath("/Character/Skeleton")
            ).GetAnimationSourceRel().SetTargets([anim.GetPath()])
    vset.SetVariantSelection("good")
    stage.Save()
    findings = errors_only(validate_file(path))
    assert [(f.check, "variant motion=bad" in f.message) for f in findings] == [
        ("usdanim:AnimationComponents", True)
    ]
    assert (
        Usd.Stage.Open(str(path))
        .GetPrimAtPath("/Character")
        .GetVariantSet("motion")
        .GetVariantSelection()
        == "good"
    )  # the file is untouched
    r = run_cli("validate", path)
    assert r.code == 1 and "motion=bad" in r.out
