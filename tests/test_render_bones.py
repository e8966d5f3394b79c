"""Skeleton-only stages (bvh2usd output) render as octahedral bones."""

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from usdanim.render.bones import bone_faces, bone_pairs, bone_points
from usdanim.render.raster import project
from usdanim.usd.render_stage import RenderSession


def _volume(points, faces):
    a, b, c = (points[faces[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def test_one_bone_is_a_closed_outward_octahedron():
    world = np.tile(np.eye(4), (2, 1, 1))
    world[1, 3, :3] = [2.0, 0.0, 0.0]
    pairs = bone_pairs(world, np.array([-1, 0]), min_length=1e-6)
    assert pairs.tolist() == [[0, 1]]
    pts = bone_points(world, pairs)
    faces = bone_faces(1)
    assert np.allclose(pts[0], 0) and np.allclose(pts[5], [2, 0, 0])
    assert np.allclose(pts[1:5, 0], 0.5)  # the ring a quarter of the way along
    assert np.allclose(np.linalg.norm(pts[1:5, 1:], axis=1), 0.2)  # 0.1 of the length
    # Two square pyramids on a ring of diagonal 0.4: base area 0.08, heights 0.5 + 1.5.
    assert np.isclose(_volume(pts, faces), 0.08 * 2.0 / 3.0)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 2).all()  # closed: every edge shared by two triangles


def test_zero_length_bones_are_left_out():
    world = np.tile(np.eye(4), (3, 1, 1))
    world[2, 3, :3] = [0.0, 1.0, 0.0]
    assert bone_pairs(world, np.array([-1, 0, 1]), min_length=1e-3).tolist() == [[1, 2]]


def test_bvh2usd_output_renders_where_usdskel_puts_the_joints(tmp_path, run_cli):
    from usdanim.bvh import motion_to_bvh, write_bvh
    from usdanim.motion import walk

    bvh = tmp_path / "walk.bvh"
    write_bvh(motion_to_bvh(walk(cycles=1)), bvh)
    out = tmp_path / "walk.usda"
    assert run_cli("bvh2usd", bvh, "-o", out, "--units", "cm").code == 0
    stage = Usd.Stage.Open(str(out))
    size = 192
    session = RenderSession(stage, [10.0], view="front", size=(size, size), samples=1)
    alpha = session.render(10.0)[..., 3]
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    cache = UsdSkel.Cache()
    cache.Populate(UsdSkel.Root(stage.GetPrimAtPath("/Character")), Usd.TraverseInstanceProxies())
    world = cache.GetSkelQuery(skel).ComputeJointWorldTransforms(UsdGeom.XformCache(10.0))
    joints = np.array(world).reshape(-1, 4, 4)[:, 3, :3]
    parents = np.array(cache.GetSkelQuery(skel).GetTopology().GetParentIndices())
    xy, _, _ = project(joints, session.matrix(0), size, size)
    # Every bone long on screen is drawn at its thickest point (a quarter along it) ...
    pairs = np.array([(p, j) for j, p in enumerate(parents) if p >= 0])
    head, tail = xy[pairs[:, 0]], xy[pairs[:, 1]]
    long_bones = np.linalg.norm(tail - head, axis=1) > 12
    ring = (head + 0.25 * (tail - head))[long_bones]
    covered = [alpha[int(y) - 1 : int(y) + 2, int(x) - 1 : int(x) + 2].max() > 0.5 for x, y in ring]
    assert long_bones.sum() >= 10 and all(covered)
    # ... and nothing is drawn outside the joints' bounding box (plus the bone width).
    ys, xs = np.nonzero(alpha > 0.5)
    assert xs.min() >= xy[:, 0].min() - 3 and xs.max() <= xy[:, 0].max() + 3
    assert ys.min() >= xy[:, 1].min() - 3 and ys.max() <= xy[:, 1].max() + 3
