"""The built-in template: closed clean mesh, CMU skeleton, bone-heat weights."""

import re

import numpy as np
import pymeshlab
import pytest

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


def test_shipped_data_is_a_fresh_build(template, tmp_path):
    """The committed builtin_10000.npz holds exactly what the builder makes now, and the
    tool's writer reproduces its bytes (else: python tools/make_sample_template.py)."""
    from usdanim.template import shipped

    assert shipped.DATA_FILE.is_file() and shipped.data_is_current()
    loaded = shipped._load(shipped.DATA_FILE)
    assert loaded is not None, "stale fingerprint: run python tools/make_sample_template.py"
    for name in ("points", "faces", "joint_indices", "joint_weights", "bind_world", "bone_tails"):
        a, b = getattr(loaded, name), getattr(template, name)
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), name
    assert loaded.skeleton.names == template.skeleton.names
    assert np.array_equal(loaded.skeleton.parents, template.skeleton.parents)
    assert loaded.materials == template.materials and loaded.source == template.source
    again = shipped.write_data(template, tmp_path / "again.npz")
    assert again.read_bytes() == shipped.DATA_FILE.read_bytes()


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
