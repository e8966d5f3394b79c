"""Bad templates: safe defects repaired and logged, the rest one clear error, no output."""

import logging

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

from usdanim.app.template import load_template
from usdanim.errors import InputError

# An octahedron around a 2-joint chain: a closed 2-manifold of 6 vertices and 8 faces.
OCT_POINTS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
OCT_FACES = np.array(
    [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]
)


def _write(
    path,
    points=OCT_POINTS,
    faces=OCT_FACES,
    idx=None,
    wts=None,
    k=2,
    skeletons=1,
    bind_mesh=True,
    root=True,
):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Y")
    prim_root = (UsdSkel.Root if root else UsdGeom.Xform).Define(stage, "/Rig")
    stage.SetDefaultPrim(prim_root.GetPrim())
    skels = []
    for s in range(skeletons):
        skel = UsdSkel.Skeleton.Define(stage, f"/Rig/Skel{s}")
        skel.CreateJointsAttr(["a", "a/b"])
        m = [Gf.Matrix4d(1), Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 1, 0))]
        skel.CreateRestTransformsAttr(m)
        skel.CreateBindTransformsAttr([m[0], m[1]])
        skels.append(skel)
    for s in range(skeletons if bind_mesh else 0):
        mesh = UsdGeom.Mesh.Define(stage, f"/Rig/Mesh{s}")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(points, np.float32)))
        mesh.CreateFaceVertexCountsAttr([3] * len(faces))
        mesh.CreateFaceVertexIndicesAttr(np.asarray(faces).ravel().tolist())
        n = len(points)
        i = np.zeros((n, k), int) if idx is None else np.asarray(idx)
        w = np.c_[np.ones(n), np.zeros((n, k - 1))] if wts is None else np.asarray(wts)
        api = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        api.CreateSkeletonRel().SetTargets([skels[s].GetPath()])
        api.CreateJointIndicesPrimvar(False, k).Set(Vt.IntArray([int(x) for x in i.ravel()]))
        api.CreateJointWeightsPrimvar(False, k).Set(Vt.FloatArray([float(x) for x in w.ravel()]))
    stage.Save()
    return path


@pytest.fixture
def warnings(caplog):
    caplog.set_level(logging.WARNING, logger="usdanim")
    return caplog


def _repaired(caplog):
    return [r.getMessage() for r in caplog.records if "repaired" in r.getMessage()]


def test_clean_file_needs_no_repair(tmp_path, warnings):
    t = load_template(_write(tmp_path / "ok.usda"))
    assert t.n_points == 6 and len(t.faces) == 8 and _repaired(warnings) == []


def test_degenerate_duplicate_faces_and_unreferenced_vertices(tmp_path, warnings):
    pts = np.r_[OCT_POINTS, [[5.0, 5, 5]]]  # vertex 6 is used by no face
    faces = np.r_[OCT_FACES, [[0, 0, 2], [0, 2, 4], [4, 0, 2]]]  # repeated corner, 2 duplicates
    t = load_template(_write(tmp_path / "bad.usda", pts, faces))
    assert t.n_points == 6 and len(t.faces) == 8
    text = " ".join(_repaired(warnings))
    assert "1 degenerate face" in text and "2 duplicate face" in text
    assert "1 unreferenced vertex" in text


def test_zero_area_face_removed(tmp_path, warnings):
    pts = np.r_[OCT_POINTS, [[0.5, 0, 0.5]]]  # on the segment 0-4: a zero-area face 0-6-4
    faces = np.r_[OCT_FACES, [[0, 6, 4]]]
    t = load_template(_write(tmp_path / "bad.usda", pts, faces))
    assert len(t.faces) == 8 and any("degenerate" in m for m in _repaired(warnings))


def test_non_manifold_edge_repaired(tmp_path, warnings):
    import pymeshlab

    pts = np.r_[OCT_POINTS, [[0.5, 0.5, 2.0]]]
    faces = np.r_[OCT_FACES, [[0, 2, 6]]]  # a fin: edge 0-2 now has three faces
    t = load_template(_write(tmp_path / "fin.usda", pts, faces))
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(t.points, t.faces.astype(np.int32)))
    assert ms.get_topological_measures()["non_two_manifold_edges"] == 0
    assert any("non-manifold" in m for m in _repaired(warnings))


def test_weights_normalised_and_empty_vertices_filled(tmp_path, warnings):
    idx = np.array([[0, 1]] * 6)
    wts = np.array([[0.6, 0.6], [0.3, 0.1], [0, 0], [1, 0], [0.2, 0.8], [1, 0]])
    t = load_template(_write(tmp_path / "w.usda", idx=idx, wts=wts))
    assert np.allclose(t.joint_weights.sum(1), 1)
    assert np.allclose(t.joint_weights[1], [0.75, 0.25])
    assert np.allclose(t.joint_weights[4], [0.8, 0.2]) and t.joint_indices[4, 0] == 1
    # Vertex 2 (0, 1, 0) had none: it takes the weights of its nearest weighted vertex.
    assert t.joint_weights[2, 0] > 0
    text = " ".join(_repaired(warnings))
    assert "normalised the weights of 2" in text and "1 vertex/vertices had no influence" in text


def test_zero_weight_on_missing_joint_repaired(tmp_path, warnings):
    idx = np.array([[0, 7]] * 6)
    wts = np.array([[1.0, 0.0]] * 6)
    t = load_template(_write(tmp_path / "j.usda", idx=idx, wts=wts))
    assert t.joint_indices.max() < 2 and any("missing joints" in m for m in _repaired(warnings))


def test_weight_on_missing_joint_is_an_error(tmp_path):
    idx = np.array([[0, 1]] * 5 + [[0, 9]])
    wts = np.array([[0.5, 0.5]] * 6)
    with pytest.raises(InputError, match=r"Mesh0 vertex 5: weight 0.5 on joint index 9"):
        load_template(_write(tmp_path / "j.usda", idx=idx, wts=wts))


def test_negative_weight_is_an_error(tmp_path):
    wts = np.array([[1.5, -0.5]] + [[1.0, 0.0]] * 5)
    with pytest.raises(InputError, match="Mesh0 vertex 0: negative joint weight"):
        load_template(_write(tmp_path / "n.usda", idx=np.array([[0, 1]] * 6), wts=wts))


def test_several_skeletons_is_an_error(tmp_path):
    with pytest.raises(InputError, match=r"several skeletons .*/Rig/Skel0, /Rig/Skel1"):
        load_template(_write(tmp_path / "two.usda", skeletons=2))


def test_no_skeleton_is_an_error(tmp_path):
    path = tmp_path / "plain.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.Mesh.Define(stage, "/M").CreatePointsAttr([(0, 0, 0)])
    stage.Save()
    with pytest.raises(InputError, match="no Skeleton prim"):
        load_template(path)


def test_skeleton_without_mesh_is_an_error(tmp_path):
    with pytest.raises(InputError, match="/Rig/Skel0: the Skeleton has no skinned mesh"):
        load_template(_write(tmp_path / "bare.usda", bind_mesh=False))


def test_no_skelroot_is_an_error(tmp_path):
    with pytest.raises(InputError, match="no SkelRoot"):
        load_template(_write(tmp_path / "noroot.usda", root=False))


@pytest.mark.parametrize(
    "kind, expected",
    [
        ("two", "several skeletons"),
        ("weight", "on joint index 9"),
        ("bare", "has no skinned mesh"),
    ],
)
def test_cli_one_line_error_and_no_output(run_cli, tmp_path, kind, expected):
    if kind == "two":
        src = _write(tmp_path / "src.usda", skeletons=2)
    elif kind == "bare":
        src = _write(tmp_path / "src.usda", bind_mesh=False)
    else:
        src = _write(
            tmp_path / "src.usda", idx=np.array([[0, 9]] * 6), wts=np.array([[0.5, 0.5]] * 6)
        )
    out = tmp_path / "out.usda"
    r = run_cli("template", src, "-o", out)
    assert r.code == 1 and expected in r.err
    assert r.err.count("\n") == 1 and r.err.startswith("usdanim template: error: ")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["src.usda"]


def test_cli_repair_is_logged(run_cli, tmp_path):
    src = _write(tmp_path / "src.usda", np.r_[OCT_POINTS, [[5.0, 5, 5]]], OCT_FACES)
    r = run_cli("template", src, "-o", tmp_path / "out.usda")
    assert r.code == 0 and "repaired: removed 1 unreferenced vertex" in r.err
