"""Skeleton model, FK and the UsdSkel skeleton writer, checked against OpenUSD."""

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel
from scipy.spatial.transform import Rotation

from usdanim.skeleton import Motion, Skeleton, compose, joint_paths, local_to_world, quat_to_matrix
from usdanim.usd.skel import define_skel_root, define_skeleton, vt_to_matrices
from usdanim.usd.stage import new_stage


def _chain(n=4, seed=0):
    rng = np.random.default_rng(seed)
    parents = np.arange(-1, n - 1)
    rest = compose(Rotation.random(n, random_state=seed).as_quat(), rng.normal(size=(n, 3)))
    return Skeleton(tuple(f"j{i}" for i in range(n)), parents, rest)


def test_quat_to_matrix_matches_scipy_row_vectors():
    q = Rotation.random(20, random_state=1)
    v = np.random.default_rng(2).normal(size=(20, 3))
    ours = np.einsum("ni,nij->nj", v, quat_to_matrix(q.as_quat()))
    assert np.allclose(ours, q.apply(v))


def test_fk_against_explicit_products():
    skel = _chain()
    world = skel.rest_world()
    m = skel.rest_local
    assert np.allclose(world[3], m[3] @ m[2] @ m[1] @ m[0])


def test_fk_vectorised_over_frames():
    skel = _chain()
    rng = np.random.default_rng(3)
    rot = Rotation.random(5 * 4, random_state=3).as_quat().reshape(5, 4, 4)
    motion = Motion(skel, rot, rng.normal(size=(5, 4, 3)), 1 / 30)
    world = motion.world_matrices()
    for f in range(5):
        assert np.allclose(world[f], local_to_world(motion.local_matrices()[f], skel.parents))


def test_topological_order_required():
    with pytest.raises(ValueError):
        Skeleton(("a", "b"), np.array([1, -1]), np.tile(np.eye(4), (2, 1, 1)))


def test_joint_paths_sanitised_and_unique():
    skel = Skeleton(
        ("mixamorig:Hips", "a b", "a b", "x"),
        np.array([-1, 0, 0, 2]),
        np.tile(np.eye(4), (4, 1, 1)),
    )
    assert joint_paths(skel) == [
        "mixamorig_x3a_Hips",
        "mixamorig_x3a_Hips/a_x20_b",
        "mixamorig_x3a_Hips/a_x20_b__2",
        "mixamorig_x3a_Hips/a_x20_b__2/x",
    ]


def test_define_skeleton_world_transforms_match_usdskel():
    skel = _chain(6, seed=4)
    stage = new_stage()
    define_skel_root(stage, "/Character")
    prim = define_skeleton(stage, "/Character/Skeleton", skel)
    assert UsdSkel.Topology(prim.GetJointsAttr().Get()).Validate()[0]
    cache = UsdSkel.Cache()
    cache.Populate(UsdSkel.Root(stage.GetPrimAtPath("/Character")), Usd.TraverseInstanceProxies())
    query = cache.GetSkelQuery(prim)
    usd_world = vt_to_matrices(query.ComputeJointWorldTransforms(UsdGeom.XformCache(), atRest=True))
    assert np.allclose(usd_world, skel.rest_world(), atol=1e-9)
    assert np.allclose(vt_to_matrices(prim.GetBindTransformsAttr().Get()), skel.rest_world())
