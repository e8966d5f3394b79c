"""Small stages for the render tests, authored with pxr directly (not with usdanim's writers).

``two_bone_stage``: a SkelRoot with a two-joint Skeleton (a lower and an upper
bone), a SkelAnimation that bends the upper joint by 70 degrees about z at
time code 1 (straight at 0), and a skinned box column 0.4 m wide and 2 m tall.
The Skeleton, the SkelRoot and the mesh all carry transforms (the mesh's own
is ignored by UsdSkel). Optionally a picture set-up like the fitted stages:
``<PICTURE_PATH>/Camera`` (orthographic, looking down -z) and ``<PICTURE_PATH>/Plate``, a
card exactly filling that view with a UsdPreviewSurface + UsdUVTexture.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from usdanim import names

# The picture camera: 3 m x 2.25 m view centred at (0, 1.1), 64 x 48 pixels.
VIEW_W, VIEW_H, VIEW_CX, VIEW_CY, CAM_Z = 3.0, 2.25, 0.0, 1.1, 10.0
PICTURE_SIZE = (64, 48)


def picture_matrix() -> np.ndarray:
    """World -> clip of the picture camera, from its definition (independent of pxr)."""
    near, far = 0.1, 30.0
    view = np.eye(4)
    view[3, :3] = [-VIEW_CX, -VIEW_CY, -CAM_Z]
    proj = np.zeros((4, 4))
    proj[0, 0], proj[1, 1] = 2 / VIEW_W, 2 / VIEW_H
    proj[2, 2], proj[3, 2], proj[3, 3] = -2 / (far - near), -(far + near) / (far - near), 1.0
    return view @ proj


def column(width=0.4, height=2.0, rows=10):
    """Points (V, 3) and quads (Q, 4) of an open box column standing on y = 0 (outward CCW)."""
    pts = []
    h = width / 2
    for y in np.linspace(0, height, rows + 1):
        pts += [(-h, y, h), (h, y, h), (h, y, -h), (-h, y, -h)]
    quads = []
    for i in range(rows):
        for k in range(4):
            a, b = i * 4 + k, i * 4 + (k + 1) % 4
            quads.append((a, b, b + 4, a + 4))
    top = rows * 4
    quads.append((top, top + 1, top + 2, top + 3))
    quads.append((3, 2, 1, 0))
    return np.array(pts, np.float64), np.array(quads, np.int64)


def quads_to_triangles(quads: np.ndarray) -> np.ndarray:
    return np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def write_texture(path: Path, pixels: np.ndarray) -> None:
    import OpenImageIO as oiio  # noqa: N813

    h, w, c = pixels.shape
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(w, h, c, oiio.UINT8))
    out.write_image(np.ascontiguousarray(pixels))
    out.close()


def plate_pixels() -> np.ndarray:
    """A 64 x 48 uint8 RGB picture: gradients plus a seeded pattern."""
    rng = np.random.default_rng(5)
    w, h = PICTURE_SIZE
    x = np.linspace(0, 1, w)[None, :, None]
    y = np.linspace(0, 1, h)[:, None, None]
    img = np.concatenate([x + 0 * y, y + 0 * x, 0.5 + 0 * x * y], axis=2) * 200
    img += rng.integers(0, 50, (h, w, 3))
    return img.astype(np.uint8)


def textured_material(stage, path: str, texture: str, varname: str = "st") -> UsdShade.Material:
    mat = UsdShade.Material.Define(stage, path)
    surf = UsdShade.Shader.Define(stage, path + "/Surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    tex = UsdShade.Shader.Define(stage, path + "/Texture")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(texture)
    tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("clamp")
    tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("clamp")
    reader = UsdShade.Shader.Define(stage, path + "/Reader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set(varname)
    st_out = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st_out)
    rgb = tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(rgb)
    mat.CreateSurfaceOutput().ConnectToSource(
        surf.CreateOutput("surface", Sdf.ValueTypeNames.Token)
    )
    return mat


def two_bone_stage(*, picture: bool = True, plate_texture: str = "plate.png") -> Usd.Stage:
    """The stage described in the module docstring (in memory)."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(1)
    stage.SetTimeCodesPerSecond(24)
    root = UsdSkel.Root.Define(stage, "/Character")
    UsdGeom.Xformable(root).AddTranslateOp().Set(Gf.Vec3d(0.1, 0.0, 0.0))
    skel = UsdSkel.Skeleton.Define(stage, "/Character/Skeleton")
    UsdGeom.Xformable(skel).AddTranslateOp().Set(Gf.Vec3d(0.0, 0.05, 0.0))
    skel.GetJointsAttr().Set(["Lower", "Lower/Upper"])
    up = Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 1, 0))
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray([Gf.Matrix4d(1), up]))
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray([Gf.Matrix4d(1), Gf.Matrix4d(up)]))
    anim = UsdSkel.Animation.Define(stage, "/Character/Skeleton/Motion")
    anim.GetJointsAttr().Set(["Lower", "Lower/Upper"])
    q0 = Gf.Quatf(1, 0, 0, 0)
    bent = Gf.Quatf(Gf.Rotation(Gf.Vec3d(0, 0, 1), 70).GetQuat())
    for t, q in ((0, q0), (1, bent)):
        anim.GetTranslationsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(0), Gf.Vec3f(0, 1, 0)]), t)
        anim.GetRotationsAttr().Set(Vt.QuatfArray([q0, q]), t)
        anim.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1)] * 2), t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    pts, quads = column()
    mesh = UsdGeom.Mesh.Define(stage, "/Character/Body")
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray([4] * len(quads)))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(quads.ravel().astype(np.int32)))
    UsdGeom.Xformable(mesh).AddTranslateOp().Set(Gf.Vec3d(5, 5, 5))  # ignored by UsdSkel
    mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([(0.8, 0.1, 0.1)]))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    w = np.clip((pts[:, 1] - 0.6) / 0.8, 0, 1)
    idx = np.stack([np.zeros(len(pts)), np.ones(len(pts))], 1).astype(np.int32)
    wts = np.stack([1 - w, w], 1).astype(np.float32)
    binding.CreateJointIndicesPrimvar(False, 2).Set(Vt.IntArray.FromNumpy(idx.ravel()))
    binding.CreateJointWeightsPrimvar(False, 2).Set(Vt.FloatArray.FromNumpy(wts.ravel()))
    binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(1))
    if picture:
        add_picture(stage, plate_texture)
    stage.SetDefaultPrim(root.GetPrim())
    return stage


def add_picture(stage: Usd.Stage, plate_texture: str | None) -> None:
    # under the moved SkelRoot (names.PICTURE_PATH), but placed in world space as before
    UsdGeom.Xform.Define(stage, names.PICTURE_PATH).SetResetXformStack(True)
    cam = UsdGeom.Camera.Define(stage, f"{names.PICTURE_PATH}/Camera")
    cam.GetProjectionAttr().Set(UsdGeom.Tokens.orthographic)
    cam.GetHorizontalApertureAttr().Set(VIEW_W * 10)  # tenths of a scene unit
    cam.GetVerticalApertureAttr().Set(VIEW_H * 10)
    cam.GetClippingRangeAttr().Set(Gf.Vec2f(0.1, 30.0))
    cam.AddTranslateOp().Set(Gf.Vec3d(VIEW_CX, VIEW_CY, CAM_Z))
    if plate_texture is None:
        return
    x0, x1 = VIEW_CX - VIEW_W / 2, VIEW_CX + VIEW_W / 2
    y0, y1 = VIEW_CY - VIEW_H / 2, VIEW_CY + VIEW_H / 2
    card = UsdGeom.Mesh.Define(stage, f"{names.PICTURE_PATH}/Plate")
    card.GetPointsAttr().Set(
        Vt.Vec3fArray([(x0, y0, -1), (x1, y0, -1), (x1, y1, -1), (x0, y1, -1)])
    )
    card.GetFaceVertexCountsAttr().Set(Vt.IntArray([4]))
    card.GetFaceVertexIndicesAttr().Set(Vt.IntArray([0, 1, 2, 3]))
    st = UsdGeom.PrimvarsAPI(card).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex
    )
    st.Set(Vt.Vec2fArray([(0, 0), (1, 0), (1, 1), (0, 1)]))
    mat = textured_material(stage, f"{names.PICTURE_PATH}/Looks/Plate", plate_texture)
    UsdShade.MaterialBindingAPI.Apply(card.GetPrim()).Bind(mat)


def save_with_plate(folder: Path, name: str = "walk.usda", **kwargs) -> Path:
    """Write the two-bone stage and its plate texture into ``folder``; return the stage path."""
    write_texture(folder / "plate.png", plate_pixels())
    stage = two_bone_stage(**kwargs)
    path = folder / name
    stage.GetRootLayer().Export(str(path))
    return path
