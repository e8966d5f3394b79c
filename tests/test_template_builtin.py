"""The built-in template: closed clean mesh, CMU skeleton, bone-heat weights."""

import re

import numpy as np
import pymeshlab
import pytest
from template_helpers import dense_weights

from usdanim.template.builtin import builtin_mesh, builtin_skeleton, builtin_template
from usdanim.template.model import bones


@pytest.fixture(scope="module")
def template():
    return builtin_template()


def _bvh_hierarchy(path):
    """(name, parent name) pairs read straight from a BVH HIERARCHY block."""
    pairs, stack = [], []
    pending = None
    for line in path.read_text().splitlines():
        words = line.split()
        if not words:
            continue
        if words[0] in ("ROOT", "JOINT"):
            pending = words[1]
        elif words[0] == "End":
            pending = None
            stack.append(None)
        elif words[0] == "{" and pending is not None:
            pairs.append((pending, stack[-1] if stack else None))
            stack.append(pending)
            pending = None
        elif words[0] == "}":
            stack.pop()
        elif words[0] == "MOTION":
            break
    return pairs


def test_skeleton_matches_cmu_motionbuilder_hierarchy(shared_data):
    cmu = _bvh_hierarchy(shared_data / "bvh" / "cmu_12_01_walk.bvh")
    skel, _ = builtin_skeleton()
    ours = [
        (n, None if p < 0 else skel.names[p]) for n, p in zip(skel.names, skel.parents, strict=True)
    ]
    assert ours == cmu


def test_proportions_and_facing(template):
    lo, hi = template.points.min(axis=0), template.points.max(axis=0)
    assert 1.70 < hi[1] - lo[1] < 1.80 and abs(lo[1]) < 0.01  # stands on y = 0
    skel = template.skeleton
    pos = template.joint_positions()
    # Left is +x, arms out horizontally (T pose), toes and nose forward (+z).
    assert pos[skel.index("LeftHand"), 0] > 0.6 and pos[skel.index("RightHand"), 0] < -0.6
    assert abs(pos[skel.index("LeftHand"), 1] - pos[skel.index("LeftArm"), 1]) < 0.01
    assert pos[skel.index("LeftToeBase"), 2] > pos[skel.index("LeftFoot"), 2] + 0.1
    head = template.points[template.points[:, 1] > 1.55]
    assert head[:, 2].max() > 0.1 > -head[:, 2].min()  # the nose sticks out in front
    # The mesh is mirror symmetric to within the remeshing error.
    assert abs(lo[0] + hi[0]) < 0.02
    # Rest = bind, rotations are identity.
    assert np.allclose(template.bind_world, skel.rest_world())
    assert np.allclose(skel.rest_local[:, :3, :3], np.eye(3))


def test_mesh_is_watertight_two_manifold_and_outward(template):
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(template.points, template.faces.astype(np.int32)))
    topo = ms.get_topological_measures()
    assert topo["is_mesh_two_manifold"]
    assert topo["non_two_manifold_edges"] == 0 and topo["non_two_manifold_vertices"] == 0
    assert topo["boundary_edges"] == 0 and topo["number_holes"] == 0
    assert topo["connected_components_number"] == 1 and topo["genus"] == 0
    assert topo["unreferenced_vertices"] == 0
    # Consistent orientation: every edge is used once in each direction; outward: volume > 0.
    f = template.faces
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)
    tri = template.points[f]
    volume = np.einsum("ij,ij->", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6
    assert 0.04 < volume < 0.09  # m^3: an adult of 55-90 kg
    assert abs(template.n_points - 10_000) <= 500


def test_every_vertex_weighted_and_nearest_bone_dominates(template):
    w = template.joint_weights
    assert np.all(w[:, 0] > 0)
    assert np.allclose(w.sum(axis=1), 1.0) and np.all(np.diff(w, axis=1) <= 1e-12)
    assert w.shape[1] == 4
    b = bones(template)
    # Point-segment distances, computed here independently of the weights module.
    a, ab = b.start[None], (b.end - b.start)[None]
    p = template.points[:, None]
    t = np.clip(((p - a) * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
    dist = np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)
    nearest = b.joint[np.argmin(dist, axis=1)]
    agreement = float(np.mean(nearest == template.joint_indices[:, 0]))
    print(f"strongest bone == nearest bone for {100 * agreement:.1f} % of vertices")
    assert agreement >= 0.95


def test_deterministic(builtin_small):
    points, faces = builtin_mesh(3000)
    assert np.array_equal(points, builtin_small.points)
    assert np.array_equal(faces, builtin_small.faces)


def test_too_few_vertices_rejected():
    with pytest.raises(ValueError, match="at least"):
        builtin_mesh(100)


def test_cmu_names_are_valid_identifiers(template):
    assert all(re.fullmatch(r"[A-Za-z][A-Za-z0-9]*", n) for n in template.skeleton.names)
    assert template.n_joints == 31


# -- the shipped package data (usdanim.template.shipped) ---------------------------------


def _heat_condition(template) -> float:
    """kappa_1 of the bone-heat system of ``template``'s mesh (SciPy's 1-norm estimates of
    the matrix and of its inverse through the factorisation the builder uses)."""
    from unittest import mock

    import scipy.sparse.linalg as sla

    from usdanim.template.weights import heat_weights

    seen = {}

    def spy(matrix, **kw):
        seen["lu"] = lu = real(matrix, **kw)
        seen["matrix"] = matrix
        return lu

    real = sla.splu
    with mock.patch("scipy.sparse.linalg.splu", spy):
        heat_weights(template.points, template.faces, bones(template),
                     n_joints=template.n_joints)  # fmt: skip
    a, lu = seen["matrix"], seen["lu"]
    inverse = sla.LinearOperator(a.shape, matvec=lu.solve, rmatvec=lambda x: lu.solve(x, "T"))
    return float(sla.onenormest(a) * sla.onenormest(inverse))


#: How far a fresh build's joint weights may be from the shipped ones (see below).
WEIGHT_TOLERANCE = 1e-12


def test_shipped_data_matches_a_fresh_build(template):
    """The committed builtin_10000.npz is what the builder makes, on any machine.

    The mesh (marching tetrahedra, pymeshlab's remeshing: no BLAS, no solve), the
    skeleton and the faces are exact. The weights come from a sparse LU solve
    (SuperLU over OpenBLAS, whose kernels are chosen per CPU), so another CPU rounds
    them differently: two backward-stable solves of one system differ by about
    kappa(A) * eps relative to the solution (weights <= 1). kappa_1 of the 10k system is
    about 9e2 (estimated here), so 4 * kappa * eps is about 8e-13, under
    WEIGHT_TOLERANCE (1e-12, asserted: a builder change that makes the system worse
    conditioned must revisit it); measured, the committed data and a build on an AMD
    EPYC differ by 3.3e-16 (19,529 weights, one unit in the last place of numbers near
    1). The weights are compared joint by joint, so two nearly tied influences that
    swap slots still agree; the joint indices are compared exactly at every vertex
    whose weights are not near-ties (no two within 1e-9). The shipped file stays the
    one source: every machine loads it (test_shipped_data_is_what_the_loader_returns).
    If this fails: python tools/make_sample_template.py.
    """
    from usdanim.template import shipped

    assert shipped.DATA_FILE.is_file() and shipped.data_is_current()
    loaded = shipped._load(shipped.DATA_FILE)
    assert loaded is not None, "stale fingerprint: run python tools/make_sample_template.py"
    for name in ("points", "faces", "bind_world", "bone_tails"):
        a, b = getattr(loaded, name), getattr(template, name)
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), name
    assert loaded.skeleton.names == template.skeleton.names
    assert np.array_equal(loaded.skeleton.parents, template.skeleton.parents)
    assert loaded.materials == template.materials and loaded.source == template.source
    assert loaded.joint_weights.dtype == template.joint_weights.dtype
    assert loaded.joint_indices.dtype == template.joint_indices.dtype
    bound = 4 * _heat_condition(template) * np.finfo(np.float64).eps
    assert bound < WEIGHT_TOLERANCE, bound
    n = template.n_joints
    ours = dense_weights(template.joint_indices, template.joint_weights, n)
    theirs = dense_weights(loaded.joint_indices, loaded.joint_weights, n)
    difference = float(np.abs(ours - theirs).max())
    assert difference <= WEIGHT_TOLERANCE, (difference, bound)
    gaps = np.diff(np.sort(loaded.joint_weights, axis=1), axis=1).min(axis=1)
    clear = gaps > 1e-9
    assert clear.mean() > 0.5  # the exact check covers most vertices
    assert np.array_equal(loaded.joint_indices[clear], template.joint_indices[clear])


def test_shipped_data_is_what_the_loader_returns():
    """Every caller of the built-in 10k template gets the shipped arrays themselves (not
    a build that may round differently), through the package and the application."""
    from usdanim.app.template import builtin_template as app_builtin
    from usdanim.template import shipped

    with np.load(shipped.DATA_FILE, allow_pickle=False) as data:
        stored = {k: data[k] for k in ("points", "faces", "joint_indices", "joint_weights")}
    for got in (shipped.builtin_template(), app_builtin(shipped.SHIPPED_VERTICES)):
        for name, array in stored.items():
            assert getattr(got, name).tobytes() == array.tobytes(), name


def test_shipped_data_writer_is_deterministic(tmp_path):
    """Same template, same bytes (numpy's zip entries carry a fixed date): a same-machine
    promise (zlib's output may differ between builds of it), and the file reads back
    exactly."""
    from usdanim.template import shipped

    loaded = shipped._load(shipped.DATA_FILE)
    assert loaded is not None
    a = shipped.write_data(loaded, tmp_path / "a.npz")
    b = shipped.write_data(loaded, tmp_path / "b.npz")
    assert a.read_bytes() == b.read_bytes()
    again = shipped._load(a)
    assert again is not None
    for name in ("points", "faces", "joint_indices", "joint_weights"):
        assert getattr(again, name).tobytes() == getattr(loaded, name).tobytes(), name


def test_shipped_data_from_another_builder_is_not_used(tmp_path, caplog):
    """A fingerprint that is not the builder's source makes the loader refuse the file
    (the caller then builds); a missing file likewise."""
    from usdanim.template import shipped

    with np.load(shipped.DATA_FILE) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["fingerprint"] = np.array("0" * 64)
    stale = tmp_path / "stale.npz"
    np.savez_compressed(stale, **arrays)
    with caplog.at_level("WARNING", logger="usdanim.template.shipped"):
        assert shipped._load(stale) is None
        assert shipped._load(tmp_path / "missing.npz") is None
    assert not shipped.data_is_current(stale)
    assert not shipped.data_is_current(tmp_path / "missing.npz")
    assert "another version of the builder" in caplog.text and "missing" in caplog.text
    assert shipped.fingerprint() != "0" * 64
