"""What a stage shows, through OpenUSD's own evaluation: posed meshes, surfaces, cameras.

This is the raster's view of a USD file, so what it draws is what the file
says, not what our in-memory arrays say:

- **Skinned meshes** (UsdSkelBindingAPI with joint influences, under a
  SkelRoot) are posed by OpenUSD: ``UsdSkel.Cache`` → ``SkeletonQuery.
  ComputeSkinningTransforms`` → ``SkinningQuery.ComputeSkinnedPoints``. The
  result is in skeleton space; the Skeleton prim's local-to-world brings it
  to the world (UsdSkel ignores the mesh's own transform). Blend shapes are
  not applied (a warning says so).
- **Skeletons that pose no mesh** (a bvh2usd output) are drawn as
  octahedral bones (:mod:`usdanim.render.bones`) from
  ``SkeletonQuery.ComputeJointWorldTransforms``.
- **Other meshes**: ``points`` at the time code times the mesh's
  local-to-world transform (time-sampled points and transforms both work).
- A mesh whose faces are bound to several materials through GeomSubsets
  (family ``materialBind``) becomes one part per subset.
- Meshes are skipped when invisible at that time or of purpose ``guide`` or
  ``proxy``. Polygons are fan-triangulated (holes dropped, ``leftHanded``
  orientation flipped to counter-clockwise); subdivision is ignored.
- **Surface**: the bound material's UsdPreviewSurface ``diffuseColor`` (or,
  for a black diffuse with an ``emissiveColor``, that, unlit); when
  it comes from a UsdUVTexture, its ``file`` (resolved by OpenUSD relative to
  the layer that authored it), ``wrapS``/``wrapT``, ``scale``/``bias`` and
  ``sourceColorSpace``, with the texture coordinates of the primvar its
  UsdPrimvarReader_float2 names (``st`` by default; constant, uniform,
  vertex, varying or faceVarying, indexed or not). Without a material:
  ``primvars:displayColor``, else USD's 18 % grey.
- **Camera**: a UsdGeom.Camera's ``GetCamera(time).frustum`` (orthographic or
  perspective, its transform and clipping range), with the window widened to
  the image's aspect ratio if they differ (the whole aperture stays visible).

Textures are decoded to linear light here (sRGB unless the shader says
``raw`` about an integer file), as :mod:`usdanim.render.color` expects.
"""

from __future__ import annotations

import logging
from collections.abc import Collection, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdShade, UsdSkel

from usdanim.errors import InputError
from usdanim.names import PICTURE_PATH
from usdanim.render.bones import BONE_COLOR, bone_faces, bone_pairs, bone_points
from usdanim.render.color import srgb_to_linear
from usdanim.render.raster import vertex_normals
from usdanim.render.shade import RasterMesh
from usdanim.template.polygons import fan_triangles

__all__ = [
    "SurfaceInfo",
    "MeshSource",
    "StageCamera",
    "StageScene",
    "triangulate",
    "read_camera",
    "list_cameras",
    "y_up_matrix",
    "time_range",
]

log = logging.getLogger(__name__)
_WRAPS = ("repeat", "clamp", "mirror", "black")  # UsdUVTexture's; anything else: repeat


@dataclass(frozen=True, eq=False)
class SurfaceInfo:
    """The diffuse surface of a mesh.

    Attributes
    ----------
    texture : (H, W, 3) float32 or None
        Linear RGB texture (scale and bias applied).
    texture_path : str or None
        Resolved file of the texture.
    color : (3,), (V, 3) or (F, 3, 3) float32
        Linear RGB colour when there is no texture.
    wrap : (str, str)
        Wrap modes in s and t.
    emissive : bool
        The colour is emitted (drawn unlit), e.g. the picture plate.
    """

    texture: np.ndarray | None
    texture_path: str | None
    color: np.ndarray
    wrap: tuple[str, str] = ("repeat", "repeat")
    emissive: bool = False


@dataclass(frozen=True, eq=False)
class MeshSource:
    """The time-independent part of one mesh prim (or of one of its material subsets).

    Attributes
    ----------
    path : str
        Prim path.
    faces : (F, 3) int64
        Counter-clockwise triangles into the prim's points.
    uv : (F, 3, 2) float32 or None
        Texture coordinates per triangle corner.
    surface : SurfaceInfo
    double_sided : bool
    skinned : bool
        True when OpenUSD's skinning poses it.
    in_picture : bool
        True for meshes under ``/Character/Picture`` (the plate card).
    subset : str or None
        The material-bind GeomSubset this part is, if any (a mesh with
        several materials has one part per subset, sharing its points).
    """

    path: str
    faces: np.ndarray
    uv: np.ndarray | None
    surface: SurfaceInfo
    double_sided: bool
    skinned: bool
    in_picture: bool
    subset: str | None = None


@dataclass(frozen=True)
class StageCamera:
    """A stage camera at one time code, as a matrix for the raster.

    Attributes
    ----------
    path : str
    world_to_clip : (4, 4) float64
        Row-vector world → OpenGL clip matrix (window conformed to the aspect).
    orthographic : bool
    aperture_aspect : float
        Horizontal / vertical aperture of the camera itself.
    """

    path: str
    world_to_clip: np.ndarray
    orthographic: bool
    aperture_aspect: float


def time_range(stage: Usd.Stage) -> tuple[float, float, float]:
    """(start, end, timeCodesPerSecond); (0, 0, tcps) when the stage has no time range."""
    tcps = float(stage.GetTimeCodesPerSecond())
    if not stage.HasAuthoredTimeCodeRange():
        return 0.0, 0.0, tcps
    return float(stage.GetStartTimeCode()), float(stage.GetEndTimeCode()), tcps


def triangulate(
    counts: Sequence[int] | np.ndarray,
    indices: Sequence[int] | np.ndarray,
    holes: Sequence[int] | np.ndarray = (),
    *,
    left_handed: bool = False,
    path: str = "",
    source: str = "",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fan-triangulate polygons.

    Parameters
    ----------
    counts : (P,) int
        faceVertexCounts.
    indices : (sum(counts),) int
        faceVertexIndices.
    holes : sequence of int
        holeIndices (faces to drop).
    left_handed
        Flip the winding to counter-clockwise.
    path, source
        The mesh's prim path and the file it is in, named by the InputError on
        inconsistent counts.

    Returns
    -------
    faces : (F, 3) int64 point indices
    corners : (F, 3) int64 face-vertex (corner) indices into ``indices``
    polygon : (F,) int64 index of the polygon each triangle comes from
    """
    counts = np.asarray(counts, dtype=np.int64).ravel()
    indices = np.asarray(indices, dtype=np.int64).ravel()
    if counts.sum() != len(indices) or (counts < 0).any():
        raise InputError(
            f"faceVertexCounts add up to {int(counts.sum())} but there are {len(indices)} "
            "faceVertexIndices; fix the mesh topology",
            path=source or None,
            element=path or None,
        )
    corners, polygon = fan_triangles(counts)
    if len(holes):
        keep = np.ones(len(counts), dtype=bool)
        keep[np.asarray(holes, dtype=np.int64)[np.asarray(holes) < len(counts)]] = False
        corners, polygon = corners[keep[polygon]], polygon[keep[polygon]]
    if left_handed:
        corners = corners[:, [0, 2, 1]]
    return indices[corners], corners, polygon


def y_up_matrix(stage: Usd.Stage) -> np.ndarray:
    """(4, 4) row-vector rotation from the stage's up axis to y up (identity for Y-up stages).

    Z up: ``(x, y, z) → (x, z, -y)``, so a Z-up character facing -y faces +z.
    """
    m = np.eye(4)
    if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z:
        m[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    return m


def list_cameras(stage: Usd.Stage) -> list[str]:
    """Paths of every UsdGeom.Camera on the stage, in traversal order."""
    return [str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdGeom.Camera)]


def read_camera(
    stage: Usd.Stage, path: str | None, time: float, aspect: float | None = None
) -> StageCamera:
    """The camera at ``path`` (default: the first one) as a world → clip matrix.

    ``aspect`` is the image's width / height; the frustum window is widened
    in one direction to match it. Raises InputError when there is no camera.
    """
    if path is None:
        cams = list_cameras(stage)
        if not cams:
            raise InputError("the stage has no camera; give --view instead", path=_name(stage))
        path = cams[0]
    prim = stage.GetPrimAtPath(path)
    if not prim or not prim.IsA(UsdGeom.Camera):
        found = ", ".join(list_cameras(stage)) or "none"
        raise InputError(f"no camera at {path} (cameras: {found})", path=_name(stage))
    frustum = UsdGeom.Camera(prim).GetCamera(Usd.TimeCode(time)).frustum
    window = frustum.GetWindow()
    wmin, wmax = np.array(window.GetMin()), np.array(window.GetMax())
    size = wmax - wmin
    if not (size > 0).all():
        raise InputError("the camera's aperture is empty", path=_name(stage), element=path)
    cam_aspect = float(size[0] / size[1])
    if aspect is not None and not np.isclose(aspect, cam_aspect, rtol=1e-6):
        centre = (wmin + wmax) / 2
        if aspect > cam_aspect:
            size = np.array([size[1] * aspect, size[1]])
        else:
            size = np.array([size[0], size[0] / aspect])
        frustum.SetWindow(
            Gf.Range2d(Gf.Vec2d(*(centre - size / 2)), Gf.Vec2d(*(centre + size / 2)))
        )
    view = np.array(frustum.ComputeViewMatrix(), dtype=np.float64)
    proj = np.array(frustum.ComputeProjectionMatrix(), dtype=np.float64)
    ortho = frustum.GetProjectionType() == Gf.Frustum.Orthographic
    return StageCamera(str(path), view @ proj, bool(ortho), cam_aspect)


def _name(stage: Usd.Stage) -> str:
    return stage.GetRootLayer().realPath or stage.GetRootLayer().identifier


class StageScene:
    """The meshes of a stage, ready to be posed at any time code.

    Parameters
    ----------
    stage
        An open stage.
    world : (4, 4) float, optional
        Applied after each mesh's local-to-world transform (e.g.
        :func:`y_up_matrix` to see a Z-up stage in usdanim's y-up world).
    """

    def __init__(self, stage: Usd.Stage, *, world: np.ndarray | None = None) -> None:
        self.stage = stage
        self.world = None if world is None else np.asarray(world, dtype=np.float64)
        self._cache = UsdSkel.Cache()
        self._textures: dict[str, np.ndarray] = {}
        self._skinning: dict[str, tuple[UsdSkel.SkeletonQuery, UsdSkel.SkinningQuery]] = {}
        for prim in stage.Traverse():
            if prim.IsA(UsdSkel.Root):
                self._add_skel_root(UsdSkel.Root(prim))
        self.meshes: list[MeshSource] = []
        self._prims: list[Usd.Prim] = []
        for prim in Usd.PrimRange(stage.GetPseudoRoot(), Usd.TraverseInstanceProxies()):
            if prim.IsA(UsdGeom.Mesh):
                purpose = UsdGeom.Imageable(prim).ComputePurpose()
                if purpose in (UsdGeom.Tokens.guide, UsdGeom.Tokens.proxy):
                    continue
                parts = self._read_mesh(prim)
                self.meshes.extend(parts)
                self._prims.extend([prim] * len(parts))
        self._bones: dict[str, tuple[UsdSkel.SkeletonQuery, np.ndarray]] = {}
        self._add_bones()

    # -- skinning --------------------------------------------------------------
    def _add_skel_root(self, root: UsdSkel.Root) -> None:
        predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        self._cache.Populate(root, predicate)
        for binding in self._cache.ComputeSkelBindings(root, predicate):
            skel_query = self._cache.GetSkelQuery(binding.GetSkeleton())
            if not skel_query:
                continue
            for target in binding.GetSkinningTargets():
                if target.HasJointInfluences() and target.GetPrim().IsA(UsdGeom.Mesh):
                    if target.HasBlendShapes():
                        log.warning(
                            "%s: blend shapes are not applied by the raster", target.GetPrim()
                        )
                    self._skinning[str(target.GetPrim().GetPath())] = (skel_query, target)

    def _add_bones(self) -> None:
        """Skeletons that pose no mesh (e.g. bvh2usd output) are drawn as octahedral bones."""
        skinned = {str(q.GetPrim().GetPath()) for q, _ in self._skinning.values()}
        for prim in self.stage.Traverse():
            path = str(prim.GetPath())
            if not prim.IsA(UsdSkel.Skeleton) or path in skinned:
                continue
            if UsdGeom.Imageable(prim).ComputePurpose() in (UsdGeom.Tokens.guide, "proxy"):
                continue
            query = self._cache.GetSkelQuery(UsdSkel.Skeleton(prim))
            if not query or not query.HasRestPose():
                continue
            rest = np.array(query.ComputeJointWorldTransforms(UsdGeom.XformCache(), True))
            rest = rest.reshape(-1, 4, 4)
            parents = np.array(query.GetTopology().GetParentIndices(), dtype=np.int64)
            pos = rest[:, 3, :3]
            size = float(np.ptp(pos, axis=0).max()) if len(pos) else 0.0
            pairs = bone_pairs(rest, parents, min_length=1e-3 * size)
            if not len(pairs):
                continue
            self._bones[path] = (query, pairs)
            color = np.array(BONE_COLOR, dtype=np.float32)
            surface = SurfaceInfo(texture=None, texture_path=None, color=color)
            self.meshes.append(
                MeshSource(path, bone_faces(len(pairs)), None, surface, False, False, False)
            )
            self._prims.append(prim)

    # -- topology and surface ----------------------------------------------------
    def _read_mesh(self, prim: Usd.Prim) -> list[MeshSource]:
        """The mesh's parts: one per material-bind GeomSubset, plus the rest of its faces."""
        mesh = UsdGeom.Mesh(prim)
        path = str(prim.GetPath())
        counts = mesh.GetFaceVertexCountsAttr().Get()
        indices = mesh.GetFaceVertexIndicesAttr().Get()
        points = mesh.GetPointsAttr().Get(Usd.TimeCode.EarliestTime())
        if counts is None or indices is None or points is None or not len(counts):
            return []
        holes = mesh.GetHoleIndicesAttr().Get() or []
        left = mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded
        faces, corners, polygon = triangulate(
            counts, indices, holes, left_handed=left, path=path, source=_name(self.stage)
        )
        if len(faces) and (faces.min() < 0 or faces.max() >= len(points)):
            raise InputError(
                f"a faceVertexIndex is out of range for {len(points)} points",
                path=_name(self.stage),
                element=path,
            )
        # One part per GeomSubset of the materialBind family, plus the faces left to the mesh.
        groups: list[tuple[Usd.Prim, np.ndarray, str | None]] = []
        assigned = np.zeros(len(counts), bool)
        for subset in UsdShade.MaterialBindingAPI(prim).GetMaterialBindSubsets():
            ids = np.asarray(subset.GetIndicesAttr().Get() or [], dtype=np.int64)
            ids = ids[(ids >= 0) & (ids < len(counts))]
            member = np.zeros(len(counts), bool)
            member[ids] = True
            member &= ~assigned
            assigned |= member
            groups.append((subset.GetPrim(), member[polygon], str(subset.GetPath())))
        rest = ~assigned[polygon]
        if rest.any() or not groups:
            groups.insert(0, (prim, rest, None))
        double_sided = bool(mesh.GetDoubleSidedAttr().Get())
        in_picture = path == PICTURE_PATH or path.startswith(PICTURE_PATH + "/")
        parts = []
        for bind_prim, tri, subset_path in groups:
            f, c, pg = faces[tri], corners[tri], polygon[tri]
            shader_info = _preview_surface(bind_prim)
            varname = shader_info.get("varname", "st")
            uv = None
            if shader_info.get("file") is not None:
                uv = self._primvar_corners(prim, varname, 2, f, c, pg)
                if uv is None:
                    log.warning(
                        "%s: the texture needs primvars:%s, which is missing; using its colour",
                        subset_path or path,
                        varname,
                    )
            surface = self._surface(prim, shader_info, f, c, pg, uv is not None)
            parts.append(
                MeshSource(
                    path=path,
                    faces=f,
                    uv=uv,
                    surface=surface,
                    double_sided=double_sided,
                    skinned=path in self._skinning,
                    in_picture=in_picture,
                    subset=subset_path,
                )
            )
        return parts

    def _primvar_corners(self, prim, name, width, faces, corners, polygon):
        """Primvar ``name`` expanded to (F, 3, width) float32 per triangle corner, or None."""
        pv = UsdGeom.PrimvarsAPI(prim).FindPrimvarWithInheritance(name)
        if not pv or not pv.HasValue():
            return None
        values = pv.ComputeFlattened(Usd.TimeCode.EarliestTime())
        if values is None or not len(values):
            return None
        arr = np.asarray(values, dtype=np.float32).reshape(len(values), -1)[:, :width]
        interp = pv.GetInterpolation()
        lookup = {
            UsdGeom.Tokens.constant: np.zeros_like(faces),
            UsdGeom.Tokens.uniform: np.repeat(polygon[:, None], 3, axis=1),
            UsdGeom.Tokens.vertex: faces,
            UsdGeom.Tokens.varying: faces,
            UsdGeom.Tokens.faceVarying: corners,
        }
        index = lookup.get(interp)
        if index is None:
            raise InputError(
                f"primvars:{name} has an unknown interpolation {interp!r}",
                path=_name(self.stage),
                element=str(prim.GetPath()),
            )
        if len(index) and index.max() >= len(arr):
            raise InputError(
                f"primvars:{name} has {len(arr)} values, too few for {interp} interpolation; "
                "give one per "
                + {"uniform": "face", "faceVarying": "face corner"}.get(interp, "point"),
                path=_name(self.stage),
                element=str(prim.GetPath()),
            )
        return np.ascontiguousarray(arr[index])

    def _surface(self, prim, info, faces, corners, polygon, has_uv) -> SurfaceInfo:
        colour = info.get("color")
        if colour is None:
            display = self._primvar_corners(prim, "displayColor", 3, faces, corners, polygon)
            colour = display if display is not None else np.array([0.18, 0.18, 0.18], np.float32)
        colour = np.asarray(colour, dtype=np.float32)
        texture, tex_path = None, None
        file = info.get("file")
        if file is not None and has_uv:
            if not file or not (Path(file).is_file() or _in_package(file)):
                log.warning(
                    "%s: texture %s not found; using the surface colour",
                    prim.GetPath(),
                    info.get("asset") or "(empty path)",
                )
            else:
                texture = self._load_texture(file, info)
                tex_path = file
        wrap = info.get("wrap", ("repeat", "repeat"))
        return SurfaceInfo(texture, tex_path, colour, wrap, bool(info.get("emissive")))

    def _load_texture(self, file: str, info: dict) -> np.ndarray:
        from usdanim.image.io import read_picture

        key = f"{file}|{info.get('colorspace')}|{info.get('scale')}|{info.get('bias')}"
        if key not in self._textures:
            with _local_file(file) as local:
                pic = read_picture(local, max_side=4096, what="texture")
            integer = "lin" not in pic.colorspace.lower()  # 8/16-bit files read as sRGB
            if info.get("colorspace") == "raw" and integer:
                rgb = np.asarray(pic.rgb, dtype=np.float32)
            else:
                rgb = srgb_to_linear(pic.rgb)
            scale, bias = info.get("scale"), info.get("bias")
            if scale is not None:
                rgb = rgb * np.asarray(scale, np.float32)[:3]
            if bias is not None:
                rgb = rgb + np.asarray(bias, np.float32)[:3]
            self._textures[key] = np.ascontiguousarray(rgb, dtype=np.float32)
        return self._textures[key]

    # -- posing -------------------------------------------------------------------
    def points(self, time: float, *, skip: Collection[str] = ()) -> list[np.ndarray | None]:
        """World points (V, 3) float64 of every mesh at ``time``.

        None for meshes invisible at that time and for paths in ``skip``.
        """
        tc = Usd.TimeCode(time)
        xf_cache = UsdGeom.XformCache(tc)
        out: list[np.ndarray | None] = []
        done: dict[str, np.ndarray | None] = {}  # parts of one prim share its points
        for source, prim in zip(self.meshes, self._prims, strict=True):
            if source.path in skip:
                out.append(None)
                continue
            if source.path in done:
                out.append(done[source.path])
                continue
            done[source.path] = None
            if UsdGeom.Imageable(prim).ComputeVisibility(tc) == UsdGeom.Tokens.invisible:
                out.append(None)
                continue
            if source.path in self._bones:
                query, pairs = self._bones[source.path]
                world = np.array(query.ComputeJointWorldTransforms(xf_cache)).reshape(-1, 4, 4)
                p = bone_points(world, pairs)
                done[source.path] = (
                    p if self.world is None else p @ self.world[:3, :3] + (self.world[3, :3])
                )
                out.append(done[source.path])
                continue
            pts = UsdGeom.Mesh(prim).GetPointsAttr().Get(tc)
            if pts is None:
                out.append(None)
                continue
            if source.skinned:
                skel_query, skinning = self._skinning[source.path]
                xforms = skel_query.ComputeSkinningTransforms(tc)
                if not skinning.ComputeSkinnedPoints(xforms, pts, tc):
                    raise InputError(
                        "OpenUSD could not skin this mesh (check jointIndices/jointWeights "
                        "against the Skeleton's joints)",
                        path=_name(self.stage),
                        element=source.path,
                    )
                to_world = xf_cache.GetLocalToWorldTransform(skel_query.GetPrim())
            else:
                to_world = xf_cache.GetLocalToWorldTransform(prim)
            p = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
            m = np.array(to_world, dtype=np.float64)
            if self.world is not None:
                m = m @ self.world
            done[source.path] = p @ m[:3, :3] + m[3, :3]
            out.append(done[source.path])
        return out

    def raster_meshes(self, time: float, *, skip: Collection[str] = ()) -> list[RasterMesh]:
        """:class:`~usdanim.render.shade.RasterMesh` list at ``time``.

        Invisible meshes and those whose path is in ``skip`` are left out.
        Meshes under ``/Character/Picture`` (the plate card) are unlit and cast no shadow.
        """
        out = []
        normals: dict[str, np.ndarray] = {}  # per prim, over all its parts' faces
        for source, pts in zip(self.meshes, self.points(time, skip=skip), strict=True):
            if pts is None:
                continue
            s = source.surface
            n = None
            if source.subset is not None or self._multi_part(source.path):
                if source.path not in normals:
                    faces = np.concatenate([m.faces for m in self.meshes if m.path == source.path])
                    normals[source.path] = vertex_normals(pts, faces)
                n = normals[source.path]
            out.append(
                RasterMesh(
                    pts,
                    source.faces,
                    uv=source.uv if s.texture is not None else None,
                    texture=s.texture,
                    color=s.color,
                    double_sided=source.double_sided,
                    lit=not (source.in_picture or s.emissive),
                    wrap=s.wrap,
                    casts_shadow=not source.in_picture,
                    name=source.subset or source.path,
                    normals=n,
                )
            )
        return out

    def _multi_part(self, path: str) -> bool:
        return sum(m.path == path for m in self.meshes) > 1


def _preview_surface(prim: Usd.Prim) -> dict:
    """What the bound UsdPreviewSurface says about the mesh's colour (empty: no material).

    The diffuse colour (constant or UsdUVTexture) is used, lit. A surface
    whose diffuse colour is black and whose ``emissiveColor`` is a texture or
    a non-black constant (an unlit card, as the picture plate) is drawn unlit
    with the emissive colour instead (``info["emissive"]``).
    """
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    if not material:
        return {}
    shader, _, _ = material.ComputeSurfaceSource()
    if not shader or shader.GetIdAttr().Get() != "UsdPreviewSurface":
        return {}
    diffuse = _shader_input(shader, "diffuseColor", (0.18, 0.18, 0.18))
    emissive = _shader_input(shader, "emissiveColor", (0.0, 0.0, 0.0))
    black = "file" not in diffuse and not np.any(diffuse["color"] > 0)
    if black and ("file" in emissive or np.any(emissive["color"] > 0)):
        emissive["emissive"] = True
        return emissive
    return diffuse


def _shader_input(shader: UsdShade.Shader, name: str, default) -> dict:
    """{"color": constant} or a UsdUVTexture's settings for a colour input of ``shader``."""
    info: dict = {"color": np.array(default, np.float32)}
    inp = shader.GetInput(name)
    if not inp:
        return info
    for attr in inp.GetValueProducingAttributes():
        if UsdShade.Input.IsInput(attr):
            value = attr.Get()
            if value is not None:
                info["color"] = np.array(value, np.float32)
            continue
        source = UsdShade.Shader(attr.GetPrim())
        if source.GetIdAttr().Get() == "UsdUVTexture":
            info.update(_uv_texture(source))
    return info


def _package_member(resolved: str) -> bool:
    """Does ``resolved`` name a file inside a package (``/path/a.usdz[0/tex.png]``)."""
    return resolved.endswith("]") and "[" in resolved


def _in_package(resolved: str) -> bool:
    """Is ``resolved`` a package member that exists."""
    from pxr import Ar

    return _package_member(resolved) and bool(Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved)))


@contextmanager
def _local_file(resolved: str):
    """A path OpenImageIO can open for a resolved asset path: the file itself, or a
    member of a .usdz package (read through Ar) copied to a temporary file."""
    if not _package_member(resolved):
        yield resolved
        return
    import tempfile

    from pxr import Ar

    data = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved)).GetBuffer()
    suffix = Path(resolved[resolved.rindex("[") + 1 : -1]).suffix
    with tempfile.TemporaryDirectory(prefix="usdanim-") as folder:
        local = Path(folder) / f"texture{suffix}"
        local.write_bytes(data)
        yield str(local)


def _uv_texture(tex: UsdShade.Shader) -> dict:
    def value(name, default=None):
        inp = tex.GetInput(name)
        if not inp:
            return default
        for attr in inp.GetValueProducingAttributes():
            v = attr.Get()
            if v is not None:
                return v
        return default

    asset = value("file")
    info = {
        "file": (asset.resolvedPath or "") if asset is not None else "",
        "asset": asset.path if asset is not None else "",
        "colorspace": str(value("sourceColorSpace", "auto")),
        "wrap": tuple(
            w if w in _WRAPS else "repeat" for w in (str(value(n)) for n in ("wrapS", "wrapT"))
        ),
    }
    scale, bias = value("scale"), value("bias")
    info["scale"] = None if scale is None else tuple(scale)
    info["bias"] = None if bias is None else tuple(bias)
    st = tex.GetInput("st")
    if st:
        for attr in st.GetValueProducingAttributes():
            reader = UsdShade.Shader(attr.GetPrim())
            if reader and str(reader.GetIdAttr().Get() or "").startswith("UsdPrimvarReader"):
                inp = reader.GetInput("varname")
                name = None
                if inp:
                    for a in inp.GetValueProducingAttributes():
                        name = a.Get()
                if name:
                    info["varname"] = str(name)
    return info
