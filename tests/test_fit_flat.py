"""The flat character (``usdanim fit --shape flat``, issue 23 item 1).

Analytic cases for the triangulation (a disc, a notched figure), then the sample picture
fitted flat and animated, read back through OpenUSD: the sheet covers the cut-out (an
independent rasteriser, ``cv2.fillPoly``), renders the picture at rest through the
picture camera, skins in OpenUSD as in numpy, keeps every joint in the picture plane
(``UsdSkel`` joint world transforms), orders an arm crossing the body in front of it,
stretches little, and exports to usdc, usdz and glTF; the CLI's errors are one line.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from usdanim.fit.flat.mesh import cutout_mesh, triangulate_loop
from usdanim.fit.polyline import signed_area

REPO = Path(__file__).resolve().parents[1]
WALK = REPO / "samples" / "walk.bvh"


def _edges(faces: np.ndarray) -> set[tuple[int, int]]:
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return set(map(tuple, e.tolist()))


def _areas(px: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = px[faces[:, 0]], px[faces[:, 1]], px[faces[:, 2]]
    return 0.5 * (
        (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    )


def _check_conforming(loop: np.ndarray, px: np.ndarray, faces: np.ndarray, n_b: int) -> None:
    """Every loop edge is a mesh edge, the triangles tile the loop's area exactly (none
    overlaps, none is outside) and face the camera (clockwise on screen)."""
    edges = _edges(faces)
    ring = [(min(i, (i + 1) % n_b), max(i, (i + 1) % n_b)) for i in range(n_b)]
    assert all(e in edges for e in ring)
    areas = _areas(px, faces)
    assert np.all(areas < 0)  # y down: clockwise on screen = counter-clockwise with y up
    assert abs(-areas.sum() - abs(signed_area(px[:n_b]))) < 1e-6 * abs(signed_area(px[:n_b]))
    # the ring lies on the loop: each of its points is on one of the loop's segments
    a, b = loop, np.roll(loop, -1, axis=0)
    ab = b - a
    d = []
    for p in px[:n_b]:
        u = np.clip(np.einsum("mk,mk->m", p - a, ab) / np.einsum("mk,mk->m", ab, ab), 0, 1)
        d.append(np.min(np.linalg.norm(a + u[:, None] * ab - p, axis=1)))
    assert max(d) < 1e-9


def test_disc_is_tiled_with_even_interior_points():
    angle = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    loop = np.column_stack([50 + 30 * np.cos(angle), 50 + 30 * np.sin(angle)])
    px, faces, n_b = triangulate_loop(loop, 4.0)
    _check_conforming(loop, px, faces, n_b)
    inner = px[n_b:]
    from scipy.spatial import cKDTree

    d, _ = cKDTree(inner).query(inner, k=2)
    # a hexagonal grid 4 px apart: every interior point's nearest neighbour is 4 px away
    assert np.allclose(d[:, 1], 4.0, atol=1e-9)
    r = np.linalg.norm(inner - 50, axis=1)
    # none nearer the loop than half a spacing (measured to its points h/8 apart: the
    # distance to a chord between them is at most 2 - sqrt(2^2 - 0.25^2) = 0.016 less)
    assert r.max() < 30 * np.cos(np.pi / 200) - 0.5 * 4.0 + 0.016


def test_notched_figure_keeps_its_outline():
    # two legs 1.5 px apart under a body: Delaunay alone bridges the gap
    loop = np.array(
        [[0, 0], [40, 0], [40, 60], [20.75, 60], [20.75, 20], [19.25, 20], [19.25, 60], [0, 60]],
        dtype=float,
    )
    px, faces, n_b = triangulate_loop(loop, 6.0)
    _check_conforming(loop, px, faces, n_b)
    mesh = cutout_mesh([loop, loop + [100.0, 0.0]], 6.0)
    assert set(np.unique(mesh.part)) == {0, 1}
    assert len(mesh.boundary) == 2
    same = mesh.part[mesh.faces]
    assert np.all(same == same[:, :1])  # parts cut out separately stay apart


@pytest.fixture(scope="module")
def flat(flat_stage):
    """(stage path, Usd.Stage, the fitted record's camera, mask) of the flat sample."""
    import cv2
    from pxr import Usd

    from usdanim.usd.picture import fit_record_path, read_picture_record

    stage = Usd.Stage.Open(str(flat_stage))
    record = read_picture_record(stage, fit_record_path(stage))
    mask = cv2.imread(str(REPO / "samples" / "picture_mask.png"), cv2.IMREAD_GRAYSCALE) > 127
    return flat_stage, stage, record.camera, mask


def test_stage_records_the_shape_and_validates(flat):
    from pxr import UsdGeom

    from usdanim import names
    from usdanim.cli import main

    path, stage, cam, _ = flat
    fit = stage.GetPrimAtPath(names.FIT_PATH)
    assert fit.GetAttribute(names.ATTR_FIT_SHAPE).Get() == "flat"
    assert not fit.GetAttribute(names.ATTR_SILHOUETTE_INDICES).HasAuthoredValue()
    body = UsdGeom.Mesh(stage.GetPrimAtPath(f"{names.CHARACTER_PATH}/{names.BODY_NAME}"))
    z = np.asarray(body.GetPointsAttr().Get())[:, 2]
    assert np.all(np.abs(z - cam.plane_z) < 1e-6)
    assert main(["validate", str(path), "-q"]) == 0


def test_sheet_covers_the_cutout(flat):
    """IoU >= 0.98 of the Body's triangles, as OpenUSD reads them, filled by OpenCV."""
    import cv2
    from pxr import UsdGeom

    from usdanim import names

    _, stage, cam, mask = flat
    body = UsdGeom.Mesh(stage.GetPrimAtPath(f"{names.CHARACTER_PATH}/{names.BODY_NAME}"))
    pts = np.asarray(body.GetPointsAttr().Get(), dtype=np.float64)
    faces = np.asarray(body.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
    s = cam.meters_per_pixel
    u = (pts[:, 0] - cam.center[0]) / s + cam.width / 2
    v = cam.height / 2 - (pts[:, 1] - cam.center[1]) / s
    shift = 4  # pixel centres at +0.5: OpenCV's integer pixel k is the centre k + 0.5
    fixed = np.round((np.column_stack([u, v]) - 0.5) * (1 << shift)).astype(np.int32)
    cover = np.zeros(mask.shape, np.uint8)
    cv2.fillPoly(cover, list(fixed[faces]), 1, lineType=cv2.LINE_8, shift=shift)
    cover = cover.astype(bool)
    iou = (cover & mask).sum() / (cover | mask).sum()
    assert iou >= 0.98, iou


def test_rest_render_is_the_picture(flat):
    """Through the picture camera, unlit, the character is the picture inside the mask."""
    import cv2

    from usdanim.color import linear_to_srgb
    from usdanim.usd.render_stage import RenderSession

    _, stage, cam, mask = flat
    # one sample per pixel, at its centre: each lands on the texel it came from
    session = RenderSession(stage, camera="/Character/Picture/Camera", plate=False, lit=False,
                            samples=1, size=(cam.width, cam.height))  # fmt: skip
    rgba = session.render(session.times[0])
    alpha = rgba[..., 3]
    rgb = linear_to_srgb(rgba[..., :3] / np.maximum(alpha[..., None], 1e-6))
    picture = cv2.imread(str(REPO / "samples" / "picture.png"))[..., ::-1] / 255.0
    inner = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert np.all(alpha[inner] > 0.999)
    err = np.abs(rgb - picture).mean(axis=-1)[inner]
    print(f"rest error inside the mask: mean {err.mean():.5f}, 99th percentile "
          f"{np.percentile(err, 99):.5f}, max {err.max():.5f}")  # fmt: skip
    assert err.mean() < 0.005, err.mean()
    assert np.percentile(err, 99) < 0.02


@pytest.fixture(scope="module")
def take(flat_stage, shared_data, tmp_path_factory):
    """The flat sample animated with the dab capture (every 4th frame), and its loaded character."""
    from usdanim.cli import main

    out = tmp_path_factory.mktemp("flat_take") / "dab.usda"
    bvh = shared_data / "bvh" / "ad_fair1_dab.bvh"
    assert main(["animate", str(flat_stage), "--bvh", str(bvh), "-o", str(out), "-q"]) == 0
    return out


def _times(stage, step: int = 4) -> list[float]:
    return list(np.arange(stage.GetStartTimeCode(), stage.GetEndTimeCode() + 1, step))


def test_every_joint_stays_in_the_picture_plane(take, flat):
    """OpenUSD's joint world transforms: every joint at the plane (a limb's layer offset at
    most LAYER_DEPTH, shared by all its joints), every skinning transform a turn about z."""
    from pxr import Usd, UsdGeom, UsdSkel

    from usdanim.motion.flat import LAYER_DEPTH, layer_of
    from usdanim.usd.template_io import read_template

    _, _, cam, _ = flat
    stage = Usd.Stage.Open(str(take))
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/Character"))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    query = cache.GetSkelQuery(skel)
    layers = layer_of(read_template(take).skeleton)
    bind = np.array([np.array(m) for m in skel.GetBindTransformsAttr().Get()])
    assert np.allclose(bind[:, 3, 2], cam.plane_z, atol=1e-6)
    spread = []
    for t in _times(stage):
        xf = UsdGeom.XformCache(Usd.TimeCode(t))
        world = np.array([np.array(m) for m in query.ComputeJointWorldTransforms(xf)])
        z = world[:, 3, 2] - cam.plane_z
        assert np.all(np.abs(z) <= LAYER_DEPTH + 1e-9)
        assert np.all(np.abs(z[layers == 0]) < 1e-6)  # the torso's joints on the plane
        for k in np.unique(layers[layers > 0]):
            spread.append(np.ptp(z[layers == k]))
        skin = np.array([np.array(m) for m in query.ComputeSkinningTransforms(Usd.TimeCode(t))])
        assert np.allclose(skin[:, :3, 2], [0, 0, 1], atol=1e-6)
        assert np.allclose(skin[:, 2, :3], [0, 0, 1], atol=1e-6)
    assert max(spread) < 1e-6  # within a limb every bone is parallel to the plane


def test_openusd_skins_the_take_as_we_do(take, flat_stage, shared_data):
    """UsdSkel's skinning of the take equals usdanim.skinning of the clip animate made
    (:func:`usdanim.app.animate.prepare_clip`, flattened); edges stretch little
    (usdanim.fit.quality.edge_stretch)."""
    from pxr import Usd
    from usd_skinned import skinned_points

    from usdanim.app.animate import prepare_clip, rest_skeleton
    from usdanim.fit.quality import edge_stretch, mesh_edges
    from usdanim.skinning import skin_points, skinning_matrices
    from usdanim.usd.animated_stage import load_character

    ch = load_character(flat_stage)
    tpl = ch.template
    bvh = shared_data / "bvh" / "ad_fair1_dab.bvh"
    clip = prepare_clip(tpl, rest_skeleton(tpl, ch.template_rest), bvh, flat_plane=ch.flat_plane)
    stage = Usd.Stage.Open(str(take))
    rows = np.arange(0, len(clip.times), 8)
    theirs = skinned_points(stage, "/Character/Body", clip.times[rows])
    world = clip.motion.world_matrices()[rows]
    mats = skinning_matrices(tpl.bind_world, world)
    ours = skin_points(tpl.points, tpl.joint_indices, tpl.joint_weights, mats)
    assert np.abs(theirs - ours).max() < 1e-5
    torn = edge_stretch(tpl.points, theirs, mesh_edges(tpl.faces))
    assert torn.max() < 0.02, torn.max()


def test_arm_crossing_the_body_passes_in_front(flat):
    """A synthetic pose: the right arm swung across the chest in front of it (and, mirrored,
    behind it); flattened, its vertices lie in front of (behind) the torso's, and through the
    picture camera the elbow's pixels show the arm (in front) or the torso (behind)."""
    from usdanim.motion.flat import flatten_motion, follow_joints, layer_of
    from usdanim.motion.quat import matrix_quats, qbetween
    from usdanim.motion.rest_pose import rest_skeleton
    from usdanim.render.raster import EMPTY, zbuffer
    from usdanim.skeleton import Motion, quat_to_matrix
    from usdanim.skinning import skin_points, skinning_matrices
    from usdanim.usd.animated_stage import load_character

    path, _, cam, _ = flat
    ch = load_character(path)
    tpl = ch.template
    rest = rest_skeleton(tpl, ch.template_rest)
    sk = tpl.skeleton
    arm, fore, hand = (sk.index(n) for n in ("RightArm", "RightForeArm", "RightHand"))
    world = rest.rest_world()
    pos = world[:, 3, :3]
    frames = []
    for forward in (1.0, -1.0):
        # the right arm (on the character's right, world -x) points across to +x, in front
        # (+z, towards the camera) or behind, straight to the hand
        target = np.array([1.0, -0.15, 0.6 * forward])
        bone = pos[fore] - pos[arm]
        q = qbetween(bone / np.linalg.norm(bone), target / np.linalg.norm(target))
        w = world.copy()
        turn = quat_to_matrix(q)
        for j in range(sk.n_joints):
            if j == arm or (sk.parents[j] >= 0 and _descends(sk.parents, j, arm)):
                w[j, :3, :3] = w[j, :3, :3] @ turn
                w[j, 3, :3] = (w[j, 3, :3] - pos[arm]) @ turn + pos[arm]
        local = w.copy()
        for j, p in enumerate(sk.parents):
            if p >= 0:
                local[j] = w[j] @ np.linalg.inv(w[p])
        frames.append(local)
    local = np.array(frames)
    motion = Motion(rest, matrix_quats(local[..., :3, :3]), local[..., 3, :3], 1 / 30)
    flat_motion = flatten_motion(motion, tpl.bind_world, ch.flat_plane, layer_of(sk),
                                 follow_joints(sk))  # fmt: skip
    fw = flat_motion.world_matrices()
    layers = layer_of(sk)
    owner = tpl.joint_indices[:, 0]
    limb = layers[arm]
    share = (tpl.joint_weights * (layers[tpl.joint_indices] == limb)).sum(axis=1)
    arm_v = share > 0.999  # wholly the arm's (the shoulder's blend lies between)
    torso_v = (tpl.joint_weights * (layers[tpl.joint_indices] == 0)).sum(axis=1) > 0.999
    for k, sign in enumerate((1, -1)):
        posed = skin_points(tpl.points, tpl.joint_indices, tpl.joint_weights,
                            skinning_matrices(tpl.bind_world, fw[k : k + 1]))[0]  # fmt: skip
        gap = posed[arm_v, 2].min() - posed[torso_v, 2].max()
        if sign < 0:
            gap = posed[torso_v, 2].min() - posed[arm_v, 2].max()
        assert gap > 0.001, (sign, gap)
        # through the picture camera (orthographic, looking down -z: nearer is larger z)
        px = cam.world_to_pixel(posed)
        depth = -(posed[:, 2] - cam.plane_z) / 0.1
        keys = zbuffer(px, depth, tpl.faces, cam.width, cam.height).reshape(cam.height, cam.width)
        # the elbow, over the chest
        hx, hy = np.round(cam.world_to_pixel(fw[k, fore, 3, :3][None])[0] - 0.5).astype(int)
        tri = keys[hy - 2 : hy + 3, hx - 2 : hx + 3]
        assert np.all(tri != EMPTY)
        seen = tpl.faces[(tri & ((1 << 24) - 1)).ravel()]
        shows_arm = np.isin(owner[seen], [arm, fore, hand]).all(axis=1).mean()
        shows_torso = (layers[owner[seen]] == 0).all(axis=1).mean()
        if sign > 0:
            assert shows_arm == 1.0, shows_arm
        else:
            assert shows_torso == 1.0, shows_torso


def _descends(parents, j, ancestor) -> bool:
    while parents[j] >= 0:
        j = int(parents[j])
        if j == ancestor:
            return True
    return False


def test_take_exports_to_every_format(take, flat_stage, tmp_path):
    from pxr import Usd

    from usdanim.cli import main

    for suffix in (".usdc", ".usdz"):
        out = tmp_path / f"walk{suffix}"
        argv = ["animate", str(flat_stage), "--bvh", str(WALK), "--end", "12", "-o", str(out)]
        assert main([*argv, "-q"]) == 0
        stage = Usd.Stage.Open(str(out))
        assert stage.GetPrimAtPath("/Character/Skeleton/Motion")
        assert main(["validate", str(out), "-q"]) == 0
    glb = tmp_path / "dab.glb"
    assert main(["export", str(take), "-o", str(glb), "-q"]) == 0
    gltf = json.loads(_glb_json(glb))
    assert gltf["skins"] and gltf["animations"] and gltf["images"]
    assert "TEXCOORD_0" in gltf["meshes"][0]["primitives"][0]["attributes"]


def _glb_json(path: Path) -> str:
    data = path.read_bytes()
    length = int.from_bytes(data[12:16], "little")
    return data[20 : 20 + length].decode()


def test_cli_errors_are_one_line(flat_stage, tmp_path, run_cli):
    bad = run_cli("fit", "--image", str(REPO / "samples" / "picture.png"), "--shape", "round",
                  "-o", str(tmp_path / "x.usda"))  # fmt: skip
    assert bad.code == 2 and "--shape" in bad.err and "invalid choice" in bad.err
    refit = run_cli("fit", "--from", str(flat_stage), "-o", str(tmp_path / "y.usda"))
    assert refit.code == 1
    lines = refit.err.strip().splitlines()
    assert len(lines) == 1 and "flat character" in lines[0] and "--shape flat" in lines[0]
    assert not (tmp_path / "y.usda").exists()


def test_folder_mode_makes_flat_characters(tmp_path, run_cli):
    """``fit --image DIR --shape flat``: each character of the folder is flat."""
    from pxr import Usd

    from usdanim import names

    pictures = tmp_path / "in"
    pictures.mkdir()
    samples = REPO / "samples"
    for name, to in (("picture.png", "pic.png"), ("picture_mask.png", "pic_mask.png"),
                     ("picture_joints.json", "pic_joints.json")):  # fmt: skip
        (pictures / to).write_bytes((samples / name).read_bytes())
    r = run_cli("fit", "--image", pictures, "-o", tmp_path / "out", "--shape", "flat")
    assert r.code == 0, r.err
    stage = Usd.Stage.Open(str(tmp_path / "out" / "pic.usda"))
    assert stage.GetPrimAtPath(names.FIT_PATH).GetAttribute(names.ATTR_FIT_SHAPE).Get() == "flat"
    assert "fitted 1 of 1" in r.out
