"""The simple raster: frames per second at 512x512 for a 20k-triangle textured character.

The character is generated here: 10 ellipsoids (torso, head, arms, legs,
hands, feet) from subdivided icosahedra, 20,480 triangles and 10,260 points,
with spherical ``st`` per part and a seeded 1024x1024 procedural texture.
Each timed frame turns it by 7 degrees about y so no two frames are alike.

Rows (times are seconds per frame, median of the timed frames):

- ``render`` through an orthographic front view and a perspective
  three-quarter view: projection, z-buffer, texture, light, 2x2
  supersampling, compositing over a background (and one with the ground
  shadow). Peer: the naive baseline, OpenCV ``fillPoly`` called once per
  triangle after a painter's sort (flat colour, no texture, no light, no
  antialiasing), on the same frames; and like for like, ours with flat
  colour, no light, no antialiasing against the same baseline.
- the same scene at 64x64 without antialiasing against the reference ray
  caster of the tests (one ray per pixel, Moller-Trumbore in numpy), to show
  what a per-pixel method costs even when vectorised.
- ``UsdSkel`` evaluation: the character skinned to a 7-joint skeleton (4
  influences per point) in a stage; ours is ``StageScene.points`` per frame
  (UsdSkel.SkeletonQuery + SkinningQuery.ComputeSkinnedPoints + transforms +
  numpy conversion); peer ``UsdSkel.BakeSkinning`` of all frames, per frame.
- the whole per-frame work of ``usdanim render`` except encoding:
  ``RenderSession.render`` (skinning + raster) at 512x512.

Run: ``python tools/bench.py render`` (or ``python benchmarks/bench_render.py``).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

N_FRAMES = 12
SIZE = 512


def _icosphere(level: int):
    t = (1 + 5**0.5) / 2
    v = np.array(
        [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t)]
        + [(0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)],
        float,
    )
    f = np.array(
        [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4)]
        + [(11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8)]
        + [(3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    )
    for _ in range(level):  # split every triangle in 4, sharing edge midpoints
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = len(v) + inv.reshape(3, -1).T  # (F, 3): midpoints of edges 01, 12, 20
        v = np.concatenate([v, (v[uniq[:, 0]] + v[uniq[:, 1]]) / 2])
        a, b, c = f.T
        ab, bc, ca = mid.T
        f = np.concatenate(
            [np.stack(x, 1) for x in ((a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca))]
        )
    return v / np.linalg.norm(v, axis=1, keepdims=True), f


# (centre, radii, subdivision level) of each part, metres: 2 x 5120 + 8 x 1280 triangles.
PARTS = [
    ((0.0, 1.15, 0.0), (0.19, 0.32, 0.12), 4),  # torso
    ((0.0, 1.62, 0.0), (0.11, 0.13, 0.12), 4),  # head
    ((-0.33, 1.2, 0.0), (0.2, 0.05, 0.05), 3),  # arms
    ((0.33, 1.2, 0.0), (0.2, 0.05, 0.05), 3),
    ((-0.1, 0.45, 0.0), (0.07, 0.42, 0.07), 3),  # legs
    ((0.1, 0.45, 0.0), (0.07, 0.42, 0.07), 3),
    ((-0.1, 0.03, 0.05), (0.05, 0.03, 0.11), 3),  # feet
    ((0.1, 0.03, 0.05), (0.05, 0.03, 0.11), 3),
    ((-0.58, 1.2, 0.0), (0.06, 0.035, 0.05), 3),  # hands
    ((0.58, 1.2, 0.0), (0.06, 0.035, 0.05), 3),
]


def character():
    """(points, faces, uv per vertex, texture) of the 20k-triangle character."""
    import cv2

    pts, faces, uvs, off = [], [], [], 0
    for i, (c, r, level) in enumerate(PARTS):
        v, f = _icosphere(level)
        u = np.arctan2(v[:, 0], v[:, 2]) / (2 * np.pi) + 0.5
        w = np.arccos(np.clip(v[:, 1], -1, 1)) / np.pi
        uvs.append(np.stack([(u + i) / len(PARTS), 1 - w], 1))
        pts.append(v * r + c)
        faces.append(f + off)
        off += len(v)
    rng = np.random.default_rng(0)
    tex = cv2.GaussianBlur(rng.random((1024, 1024, 3)).astype(np.float32), (0, 0), 6)
    tex = (tex - tex.min()) / (tex.max() - tex.min())
    stripes = (np.sin(np.arange(1024) / 9.0) > 0)[:, None, None] * 0.25
    tex = np.clip(0.2 + 0.6 * tex + stripes, 0, 1).astype(np.float32)
    return np.concatenate(pts), np.concatenate(faces), np.concatenate(uvs), tex


def _turn(points, degrees):
    a = np.radians(degrees)
    r = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
    return points @ r


def _median_time(fn, frames) -> float:
    fn(frames[0])  # warm-up (imports, tables)
    times = []
    for f in frames:
        t = time.perf_counter()
        fn(f)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _fillpoly_painter(points, faces, m, width, height):
    """Naive baseline: sort by depth, cv2.fillPoly per triangle, far to near."""
    import cv2

    from usdanim.render import project

    xy, z, _ = project(points, m, width, height)
    img = np.zeros((height, width, 3), np.uint8)
    order = np.argsort(-z[faces].mean(1))
    tri = np.round(xy[faces] * 16).astype(np.int32)  # 4 fractional bits
    colours = (faces[:, 0] * 2654435761 % 255).astype(int)
    for t in order:
        c = int(colours[t])
        cv2.fillPoly(img, [tri[t]], (c, 255 - c, 128), lineType=cv2.LINE_8, shift=4)
    return img


def _skinned_stage(points, faces, frames: int):
    from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

    stage = Usd.Stage.CreateInMemory()
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(frames - 1)
    root = UsdSkel.Root.Define(stage, "/Character")
    skel = UsdSkel.Skeleton.Define(stage, "/Character/Skeleton")
    names = ["Hips", "Hips/Chest", "Hips/Chest/Head", "Hips/Chest/LArm", "Hips/Chest/RArm"]
    names += ["Hips/LLeg", "Hips/RLeg"]
    heads = np.array(
        [[0, 0.9, 0], [0, 1.2, 0], [0, 1.5, 0], [-0.15, 1.2, 0], [0.15, 1.2, 0]]
        + [[-0.1, 0.85, 0], [0.1, 0.85, 0]],
        float,
    )
    parents = [-1, 0, 1, 1, 1, 0, 0]
    skel.GetJointsAttr().Set(names)
    bind = [Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(*h)) for h in heads]
    rest = [
        Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(*(h - (heads[p] if p >= 0 else 0))))
        for h, p in zip(heads, parents, strict=True)
    ]
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray(bind))
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray(rest))
    anim = UsdSkel.Animation.Define(stage, "/Character/Skeleton/Motion")
    anim.GetJointsAttr().Set(names)
    for t in range(frames):
        rot = [
            Gf.Quatf(Gf.Rotation(Gf.Vec3d(0, 0, 1), 20 * np.sin(t / 3 + j)).GetQuat())
            for j in range(7)
        ]
        anim.GetTranslationsAttr().Set(
            Vt.Vec3fArray([Gf.Vec3f(*r[3, :3]) for r in map(np.array, rest)]), t
        )
        anim.GetRotationsAttr().Set(Vt.QuatfArray(rot), t)
        anim.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1)] * 7), t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    mesh = UsdGeom.Mesh.Define(stage, "/Character/Body")
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray([3] * len(faces)))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(faces.ravel().astype(np.int32)))
    d = np.linalg.norm(points[:, None, :] - heads[None], axis=2)
    idx = np.argsort(d, axis=1)[:, :4]
    w = 1.0 / (np.take_along_axis(d, idx, 1) + 1e-3) ** 2
    w /= w.sum(1, keepdims=True)
    b = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    b.CreateSkeletonRel().SetTargets([skel.GetPath()])
    b.CreateJointIndicesPrimvar(False, 4).Set(Vt.IntArray.FromNumpy(idx.astype(np.int32).ravel()))
    b.CreateJointWeightsPrimvar(False, 4).Set(Vt.FloatArray.FromNumpy(w.astype(np.float32).ravel()))
    b.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(1))
    return stage, root


def run() -> list[tuple[str, float, str | None, float | None, str]]:
    from usdanim.render import GroundShadow, RasterMesh, render
    from usdanim.render.camera_views import camera_relative_light, view_camera
    from usdanim.render.shade import Light

    points, faces, uv, tex = character()
    n_tri = len(faces)
    lo, hi = points.min(0) - 0.05, points.max(0) + 0.05
    bg = np.full((SIZE, SIZE, 3), 0.3, np.float32)
    angles = [7.0 * i for i in range(N_FRAMES)]
    rows = []
    baseline = None
    for view in ("front", "three-quarter"):
        m = view_camera(view, lo, hi, 1.0)
        light = Light(direction=camera_relative_light(m))

        def frame(angle, m=m, light=light, shadow=None):
            mesh = RasterMesh(_turn(points, angle), faces, uv=uv, texture=tex)
            return render([mesh], m, SIZE, SIZE, light=light, background=bg, shadow=shadow)

        ours = _median_time(frame, angles)
        if baseline is None:
            baseline = _median_time(
                lambda a, m=m: _fillpoly_painter(_turn(points, a), faces, m, SIZE, SIZE),
                angles[:4],
            )
        rows.append(
            (
                f"render {SIZE}x{SIZE} {n_tri // 1000}k tri textured, {view}, 2x2 AA",
                ours,
                "cv2.fillPoly per triangle",
                baseline,
                f"{1 / ours:.1f} frames/s; peer: painter's sort, flat colour, no AA",
            )
        )
    m = view_camera("front", lo, hi, 1.0)
    flat = _median_time(
        lambda a: render(
            [RasterMesh(_turn(points, a), faces, color=(0.8, 0.5, 0.3))],
            m,
            SIZE,
            SIZE,
            light=None,
            samples=1,
        ),
        angles,
    )
    rows.append(
        (
            f"render {SIZE}x{SIZE} flat colour, unlit, no AA, front",
            flat,
            "cv2.fillPoly per triangle",
            baseline,
            "like for like: z-buffered vs painter's",
        )
    )
    m = view_camera("three-quarter", lo, hi, 1.0)
    ground = GroundShadow(ground=float(lo[1]) + 0.05)
    light = Light(direction=camera_relative_light(m))

    def shadowed(angle):
        mesh = RasterMesh(_turn(points, angle), faces, uv=uv, texture=tex)
        return render([mesh], m, SIZE, SIZE, light=light, background=bg, shadow=ground)

    t = _median_time(shadowed, angles)
    rows.append(
        (f"render {SIZE}x{SIZE} + ground shadow, three-quarter", t, None, None, f"{1 / t:.1f} fps")
    )

    # Small case against the per-pixel reference ray caster of the tests.
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from raster_reference import ray_cast

    def small(angle):
        mesh = RasterMesh(_turn(points, angle), faces, uv=uv, texture=tex)
        return render([mesh], m, 64, 64, light=None, samples=1)

    ours = _median_time(small, angles[:4])
    peer = _median_time(lambda a: ray_cast(_turn(points, a), faces, m, 64, 64, chunk=256), [0.0])
    rows.append(
        (
            f"visibility+texture 64x64 {n_tri // 1000}k tri, no AA",
            ours,
            "ray caster (tests)",
            peer,
            "",
        )
    )

    # UsdSkel evaluation per frame.
    from pxr import Gf, UsdSkel

    from usdanim.usd.evaluate import StageScene
    from usdanim.usd.render_stage import RenderSession

    n_anim = 30
    stage, _ = _skinned_stage(points, faces, n_anim)
    scene = StageScene(stage)
    ours = _median_time(lambda t: scene.points(float(t)), list(range(n_anim)))
    bake_stage, bake_root = _skinned_stage(points, faces, n_anim)
    t0 = time.perf_counter()
    UsdSkel.BakeSkinning(bake_root, Gf.Interval(0, n_anim - 1))
    bake = (time.perf_counter() - t0) / n_anim
    rows.append(
        (
            f"UsdSkel skinned points per frame, {len(points)} pts x 4 infl",
            ours,
            "UsdSkel.BakeSkinning / frame",
            bake,
            "ours: SkinningQuery.ComputeSkinnedPoints + world xform",
        )
    )
    session = RenderSession(stage, list(range(n_anim)), view="three-quarter", size=(SIZE, SIZE))
    t = _median_time(lambda f: session.render(float(f)), list(range(N_FRAMES)))
    rows.append(
        (
            f"render session per frame {SIZE}x{SIZE} (skin+raster, untextured)",
            t,
            None,
            None,
            f"{1 / t:.1f} frames/s",
        )
    )
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
