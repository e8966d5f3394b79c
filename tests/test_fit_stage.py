"""The fitted stage (usdanim.usd.fit_stage) read back through OpenUSD.

One fit of the built-in sample picture (exact mask, 2D joints) with the
built-in template, written once; each test checks one promise of docs/DESIGN.md's
"USD layout" against OpenUSD's own evaluation (UsdSkel queries and skinning,
GfCamera, pxr.UsdValidation) or the picture itself.
"""

from __future__ import annotations

import numpy as np
import pytest
from fit_cases import (
    TEMPLATE,
    iou,
    project_with_stage_camera,
    seen_through_camera,
    stage_joint_pixels,
    write_sample,
)
from pxr import Usd, UsdGeom, UsdShade, UsdSkel
from usdskel_eval import skeleton_query

from usdanim import names


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    from usdanim.app.fit_run import fit_picture, write_fitted

    folder = tmp_path_factory.mktemp("fit_stage")
    files = write_sample(folder)
    character = fit_picture(files["picture"], template=TEMPLATE, mask=files["mask"],
                            joints=files["joints"])  # fmt: skip
    written = write_fitted(character, folder / "character.usda")
    return character, written, files


@pytest.fixture(scope="module")
def stage(case):
    from usdanim.usd.stage import open_stage

    return open_stage(case[1]["stage"])


def test_stage_passes_openusd_validators_and_ours(case):
    from usdanim.usd.validate import errors_only, validate_file

    findings = validate_file(case[1]["stage"])
    print(f"validation: {len(findings)} finding(s): {[f.check for f in findings]}")
    assert errors_only(findings) == []


def test_layout_metadata_and_files(case, stage):
    _, written, _ = case
    assert stage.GetDefaultPrim().GetPath() == "/Character"
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    root = stage.GetPrimAtPath("/Character")
    assert root.IsA(UsdSkel.Root) and Usd.ModelAPI(root).GetKind() == "component"
    fit = stage.GetPrimAtPath(names.FIT_PATH)
    assert {names.PICTURE_API, names.FIT_API} <= set(fit.GetAppliedSchemas())
    for child in ("Contours/body", "Silhouettes/body"):
        curves = UsdGeom.BasisCurves(fit.GetChild(child.split("/")[0]).GetChild("body"))
        assert curves and curves.GetPurposeAttr().Get() == UsdGeom.Tokens.guide, child
    anchors = UsdGeom.Points(fit.GetChild("Anchors"))
    n_anchor = len(fit.GetAttribute(names.ATTR_ANCHOR_VERTICES).Get())
    assert len(anchors.GetPointsAttr().Get()) == n_anchor >= 3
    assert sorted(written) == ["mask", "overlay", "plate", "skeleton", "stage", "texture"]


def test_rest_equals_bind_equals_the_fit_as_openusd_evaluates_it(case, stage):
    character = case[0]
    query = skeleton_query(stage)
    world = np.array(query.ComputeJointWorldTransforms(UsdGeom.XformCache()), np.float64)
    # the blend joints after the template's (a template file gets them too) at their drivers'
    np.testing.assert_allclose(world.reshape(-1, 4, 4), character.rig.bind_world, atol=1e-9)
    assert len(world) > character.rig.n_core_joints
    skel = UsdSkel.Skeleton(query.GetPrim())
    bind = np.array(skel.GetBindTransformsAttr().Get()).reshape(-1, 4, 4)
    np.testing.assert_allclose(bind, world.reshape(-1, 4, 4), atol=1e-9)
    rest_world = np.array(query.ComputeJointWorldTransforms(UsdGeom.XformCache(), True))
    np.testing.assert_allclose(rest_world.reshape(-1, 4, 4), bind, atol=1e-9)
    assert list(query.GetPrim().GetAttribute(names.ATTR_ORIGINAL_JOINT_NAMES).Get()) == list(
        character.rig.skeleton.names
    )


def test_openusd_skins_the_body_to_the_fitted_points(case, stage):
    """UsdSkel's own skinning at the bind pose reproduces the fitted mesh."""
    character = case[0]
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/Character"))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    query = skeleton_query(stage)
    body = stage.GetPrimAtPath("/Character/Body")
    skinning = cache.GetSkinningQuery(body)
    xforms = query.ComputeSkinningTransforms(Usd.TimeCode.Default())
    points = UsdGeom.Mesh(body).GetPointsAttr().Get()
    skinning.ComputeSkinnedPoints(xforms, points, Usd.TimeCode.Default())
    skinned = np.array(points, dtype=np.float64)
    np.testing.assert_allclose(skinned, character.fit.points, atol=1e-5)
    n_points = character.fit.posed.n_points
    idx = np.array(skinning.GetJointIndicesPrimvar().Get()).reshape(n_points, -1)
    # the template's weights, helpers' merged onto the joint they sit on (fit.bind.merge_helpers)
    want = character.rig.joint_indices
    np.testing.assert_array_equal(idx, want)


def test_the_camera_sees_the_character_on_its_picture_pixel_for_pixel(case, stage):
    from usdanim.fit.raster import template_mask

    character = case[0]
    cam = character.camera
    usd_cam = UsdGeom.Camera(stage.GetPrimAtPath(f"{names.PICTURE_PATH}/Camera"))
    assert usd_cam.GetProjectionAttr().Get() == UsdGeom.Tokens.orthographic
    assert usd_cam.GetHorizontalApertureAttr().Get() == pytest.approx(
        10 * cam.width * cam.meters_per_pixel
    )
    assert usd_cam.GetVerticalApertureAttr().Get() == pytest.approx(
        10 * cam.height * cam.meters_per_pixel
    )
    # vertices through OpenUSD's camera land where the fit put them, to 1e-3 px
    px = project_with_stage_camera(stage, character.fit.points)
    np.testing.assert_allclose(px, cam.world_to_pixel(character.fit.points), atol=1e-3)
    seen = seen_through_camera(case[1]["stage"])
    fitted = template_mask(character.fit.points, character.rig.faces, cam)
    differ = int(np.sum(seen != fitted))
    print(f"rendered through /Picture/Camera vs the fit's own raster: {differ} pixels differ")
    assert differ <= 0.001 * fitted.sum()
    mask = case[2]["sample"].mask
    print(f"sample picture: IoU {iou(seen, mask):.4f} against its exact mask")
    assert iou(seen, mask) >= 0.97


def test_textured_character_shows_the_picture(case, stage):
    """Rendered unlit through the camera over the plate, the character shows the picture's own
    colours where it covers the cut-out (away from the silhouette band step 8 re-colours)."""
    import cv2

    from usdanim.usd.render_stage import RenderSession

    character = case[0]
    mat, _ = UsdShade.MaterialBindingAPI(
        stage.GetPrimAtPath("/Character/Body")
    ).ComputeBoundMaterial()
    tex = next(UsdShade.Shader(c) for c in mat.GetPrim().GetChildren()
               if UsdShade.Shader(c).GetIdAttr().Get() == "UsdUVTexture")  # fmt: skip
    assert tex.GetInput("file").Get().resolvedPath.endswith("character_texture.png")
    st = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/Character/Body")).GetPrimvar("st")
    assert st.GetInterpolation() == UsdGeom.Tokens.faceVarying
    session = RenderSession(stage, [0.0], plate=True, samples=1, lit=False)
    rgba = session.render(0.0)
    from usdanim.color import linear_to_srgb

    rgb = linear_to_srgb(np.clip(rgba[..., :3], 0, 1))
    picture = character.picture.rgb
    inner = cv2.erode(character.picture.mask.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
    diff = np.abs(rgb - picture).mean(axis=2)
    print(f"textured render vs picture inside the cut-out: mean {diff[inner].mean():.4f}, "
          f"p95 {np.percentile(diff[inner], 95):.4f}")  # fmt: skip
    assert diff[inner].mean() < 0.02
    plate = character.picture.plate
    assert np.abs(plate - picture).mean(axis=2)[inner].mean() > 0.05  # not the plate
    outside = cv2.dilate(character.picture.mask.astype(np.uint8), np.ones((9, 9), np.uint8)) == 0
    assert np.abs(rgb - character.picture.plate).mean(axis=2)[outside].mean() < 0.02  # the plate


def test_record_round_trips_through_the_reader(case):
    from usdanim.usd.fit_stage import read_fit_record

    character, written, files = case
    r = character.fit
    stored = read_fit_record(written["stage"])
    np.testing.assert_array_equal(stored.template.points, r.posed.points)
    np.testing.assert_array_equal(stored.template.bind_world, r.posed.bind_world)
    np.testing.assert_array_equal(stored.template.faces, r.posed.faces)
    np.testing.assert_allclose(stored.template.joint_weights, r.posed.joint_weights, atol=1e-7)
    np.testing.assert_allclose(stored.fitted_points, r.points, atol=1e-5)
    np.testing.assert_array_equal(stored.silhouette, r.silhouette)
    np.testing.assert_allclose(stored.targets, r.targets_pixels, atol=1e-3)
    np.testing.assert_array_equal(stored.anchor_vertices, r.silhouette[r.anchors])
    np.testing.assert_allclose(stored.anchor_points, r.anchor_pixels, atol=1e-3)
    assert stored.anchor_names == r.anchor_names and stored.anchor_source == "auto"
    np.testing.assert_array_equal(stored.joint_triangles, r.welded_faces[r.binding.triangles])
    np.testing.assert_allclose(stored.joint_barycentrics, r.binding.barycentric, atol=1e-6)
    measured = np.flatnonzero(r.thickness.measured)
    assert stored.bone_names == tuple(character.fit.posed.skeleton.names[j] for j in measured)
    np.testing.assert_allclose(stored.bone_before, r.thickness.before[measured], rtol=1e-6)
    np.testing.assert_allclose(stored.bone_ratio * stored.bone_before, stored.bone_after, rtol=1e-5)
    # R: a vertex skinned to one bone only got that bone's ratio
    single = character.fit.posed.joint_weights[:, 0] > 1 - 1e-9
    bone = character.fit.posed.joint_indices[single, 0]
    np.testing.assert_allclose(stored.vertex_ratio[single], r.thickness.ratio[bone], rtol=1e-6)
    # the placement maps world to the picture's pixels (z kept)
    h = np.c_[r.joints, np.ones(len(r.joints))] @ stored.placement
    np.testing.assert_allclose(h[:, :2], r.camera.world_to_pixel(r.joints), atol=1e-9)
    assert stored.picture.camera == r.camera
    loop = character.picture.loops[0].points
    np.testing.assert_allclose(stored.picture.loops[0].points, loop, atol=1e-3)
    assert stored.source_path == str(files["picture"].resolve())
    assert stored.template_path == str(TEMPLATE.resolve())
    assert stored.mask_path.endswith("character_mask.png")


def test_template_rest_transforms_are_the_template_pose_with_fitted_bones(case, stage):
    """What retargeting reads: the template's rest rotations, the fitted bone lengths."""
    from usdanim.app.animate import rest_skeleton
    from usdanim.app.template import load_template
    from usdanim.skeleton import local_to_world
    from usdanim.usd.skel import vt_to_matrices

    tpl = load_template(TEMPLATE)
    rest = vt_to_matrices(
        stage.GetPrimAtPath(names.FIT_PATH).GetAttribute(names.ATTR_FIT_TEMPLATE_REST).Get()
    )
    np.testing.assert_allclose(rest[:, :3, :3], tpl.skeleton.rest_local[:, :3, :3], atol=1e-12)
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    own = vt_to_matrices(skel.GetRestTransformsAttr().Get())[: tpl.n_joints]  # no blend joints
    np.testing.assert_allclose(rest[:, 3, :3], own[:, 3, :3], atol=1e-12)  # fitted offsets
    # FK of it: every joint turned back to the template's rest orientation (the
    # built-in's T-pose has identity rotations), the fitted bones rigidly kept
    world = local_to_world(rest, tpl.skeleton.parents)
    np.testing.assert_allclose(world[:, :3, :3], tpl.skeleton.rest_world()[:, :3, :3], atol=1e-12)
    # how far the fitted bones point from the template's rest bones (the skeleton fit moves
    # joints in the picture; those offsets are the character's own and are kept)
    par = tpl.skeleton.parents
    kids = np.flatnonzero(par >= 0)
    a = world[kids, 3, :3] - world[par[kids], 3, :3]
    b = tpl.skeleton.rest_world()[kids, 3, :3] - tpl.skeleton.rest_world()[par[kids], 3, :3]
    ok = (np.linalg.norm(a, axis=1) > 1e-6) & (np.linalg.norm(b, axis=1) > 1e-6)
    cos = np.sum(a[ok] * b[ok], 1) / np.linalg.norm(a[ok], axis=1) / np.linalg.norm(b[ok], axis=1)
    angles = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    print(
        f"fitted rest bones vs template rest bones: median {np.median(angles):.1f} deg, "
        f"max {angles.max():.1f} deg"
    )
    # measured: median 0.0, max 3.0 degrees (the clavicles, whose inner ends the mesh
    # carries: the shoulders' and neck's joint anchors move it; 1.9 without them)
    assert np.median(angles) < 1.0 and angles.max() < 4.0
    fitted_len = np.linalg.norm(own[:, 3, :3], axis=1)
    np.testing.assert_allclose(np.linalg.norm(rest[:, 3, :3], axis=1), fitted_len, rtol=1e-12)
    # and H2b's reader accepts it as the rest pose to retarget from
    from usdanim.motion.blend import with_blend_rows
    from usdanim.usd.template_io import read_template

    fitted_template = read_template(case[1]["stage"])
    full = with_blend_rows(fitted_template.skeleton, rest)  # as usd.animated_stage does
    used = rest_skeleton(fitted_template, full)
    np.testing.assert_allclose(used.rest_local, full)


def test_joints_seen_through_the_camera_match_the_fit(case):
    character = case[0]
    seen = stage_joint_pixels(case[1]["stage"])
    px = character.camera.world_to_pixel(character.fit.joints)
    for j, name in enumerate(character.fit.posed.skeleton.names):
        np.testing.assert_allclose(seen[name], px[j], atol=1e-3)


def test_invalid_writes_author_nothing(case, tmp_path):
    from dataclasses import replace

    from usdanim.usd.fit_stage import write_fit_stage

    character = case[0]
    out = tmp_path / "x.usda"
    with pytest.raises(ValueError, match="assets"):
        write_fit_stage(character, out, assets={"plate": "p.png"})
    bad = replace(character, fit=replace(character.fit, anchor_names=("a",)))
    with pytest.raises(ValueError, match="anchor name"):
        write_fit_stage(bad, out, assets={"plate": "p.png", "mask": "m.png", "texture": "t.png"})
    assert list(tmp_path.iterdir()) == []
