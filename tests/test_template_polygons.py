"""One fan triangulation (usdanim.template.polygons) for OBJ files, USD templates and stages."""

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

from usdanim.template.meshfile import _load_mesh
from usdanim.template.polygons import fan_triangles
from usdanim.usd.evaluate import triangulate

# A triangle, a quad, a pentagon, a two-corner and an empty (degenerate) face, a hexagon:
# 3 + 4 + 5 + 2 + 0 + 6 = 20 corners.
COUNTS = [3, 4, 5, 2, 0, 6]
# Each polygon fanned from its first corner, by hand: corner indices into the 20.
FAN = [
    [0, 1, 2],
    [3, 4, 5], [3, 5, 6],
    [7, 8, 9], [7, 9, 10], [7, 10, 11],
    [14, 15, 16], [14, 16, 17], [14, 17, 18], [14, 18, 19],
]  # fmt: skip
POLYGON = [0, 1, 1, 2, 2, 2, 5, 5, 5, 5]


def test_fan_triangles_by_hand():
    corners, polygon = fan_triangles(COUNTS)
    np.testing.assert_array_equal(corners, FAN)
    np.testing.assert_array_equal(polygon, POLYGON)
    assert corners.dtype == np.int64 and polygon.dtype == np.int64
    empty, none = fan_triangles([])
    assert empty.shape == (0, 3) and none.shape == (0,)
    assert fan_triangles([2, 1, 0])[0].shape == (0, 3)


def test_stage_meshes_fan_the_same_way():
    """usd.evaluate.triangulate: the fan, holes dropped, leftHanded flipped."""
    indices = np.arange(100, 120)
    faces, corners, polygon = triangulate(COUNTS, indices, holes=[1])
    keep = [k for k, p in enumerate(POLYGON) if p != 1]
    np.testing.assert_array_equal(corners, np.array(FAN)[keep])
    np.testing.assert_array_equal(faces, 100 + np.array(FAN)[keep])
    np.testing.assert_array_equal(polygon, np.array(POLYGON)[keep])
    left, _, _ = triangulate(COUNTS, indices, left_handed=True)
    np.testing.assert_array_equal(left, 100 + np.array(FAN)[:, [0, 2, 1]])


def test_obj_polygons_fan_the_same_way(tmp_path):
    """The OBJ reader: a triangle, a quad and a pentagon become the fans of their corners."""
    obj = tmp_path / "poly.obj"
    rows = [f"v {i} {i % 3} 0" for i in range(8)]
    rows += ["f 1 2 3", "f 2 4 5 3", "f 8 7 6 5 4"]
    obj.write_text("\n".join(rows) + "\n")
    mesh = _load_mesh(obj)
    np.testing.assert_array_equal(
        mesh["tri"], [[0, 1, 2], [1, 3, 4], [1, 4, 2], [7, 6, 5], [7, 5, 4], [7, 4, 3]]
    )


def test_usd_template_polygons_fan_the_same_way():
    """usd.template_read: the same fans, read from a USD mesh's faceVertexCounts."""
    from usdanim.usd.template_read import read_raw_template

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    _skinned_polygons(stage)
    raw = read_raw_template(stage, source="polygons.usda")
    keep = [k for k, p in enumerate(POLYGON) if p != 1]  # polygon 1 is a hole
    np.testing.assert_array_equal(raw.faces, (np.array(FAN) % 8)[keep])


def _skinned_polygons(stage) -> None:
    """/Rig: one joint and a mesh of COUNTS polygons on 8 points, corner i on point i % 8."""
    root = UsdSkel.Root.Define(stage, "/Rig")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, "/Rig/Skel")
    skel.CreateJointsAttr(["a"])
    skel.CreateRestTransformsAttr([Gf.Matrix4d(1)])
    skel.CreateBindTransformsAttr([Gf.Matrix4d(1)])
    mesh = UsdGeom.Mesh.Define(stage, "/Rig/Mesh")
    pts = np.c_[np.cos(np.arange(8)), np.sin(np.arange(8)), np.zeros(8)]
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(COUNTS)
    mesh.CreateFaceVertexIndicesAttr((np.arange(20) % 8).tolist())
    mesh.CreateHoleIndicesAttr([1])
    api = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    api.CreateSkeletonRel().SetTargets([skel.GetPath()])
    api.CreateJointIndicesPrimvar(False, 1).Set(Vt.IntArray([0] * 8))
    api.CreateJointWeightsPrimvar(False, 1).Set(Vt.FloatArray([1.0] * 8))
