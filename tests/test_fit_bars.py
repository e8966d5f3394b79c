"""Issue 11's bars, on everything they name.

- The real pictures in ../shared/data fitted by ``usdanim fit`` (the built-in template)
  with their joint files,
  then animated by ``usdanim animate`` with the three captures of the stretch bar: in
  the WRITTEN stages, as OpenUSD skins them (UsdSkel queries, every 10th frame), at
  most 0.6 % of the mesh edges past 2x or under 0.5x their bind length in any frame.
- The whole generated family (tests/fit_family.py, 56 drawn characters with exact masks
  and joints) fitted in memory: IoU >= 0.95, given joints within 1 px and worst-frame
  stretch <= 0.6 % under the three captures, each for >= 90 % of the cases
  (usdanim.skinning is checked against UsdSkel.BakeSkinning in test_fit_quality.py).

About 3 minutes on one core: the family is one module-scoped fixture.
"""

from __future__ import annotations

import numpy as np
import pytest
from fit_cases import coco_skier
from fit_family import CAPTURES, family_case, fit_case

pytestmark = pytest.mark.slow  # whole commands end to end and the whole family

BAR = 0.006
EVERY = 10


def _torn_share(bind: np.ndarray, posed: np.ndarray, faces: np.ndarray) -> float:
    """Share of the triangle mesh's edges past 2x or under 0.5x their bind length."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    e = np.unique(e, axis=0)
    before = np.linalg.norm(bind[e[:, 0]] - bind[e[:, 1]], axis=1)
    after = np.linalg.norm(posed[e[:, 0]] - posed[e[:, 1]], axis=1)
    ratio = after / np.maximum(before, 1e-12)
    return float(np.mean((ratio > 2.0) | (ratio < 0.5)))


def _worst_through_openusd(stage_path) -> float:
    from pxr import Usd, UsdGeom
    from usd_skinned import skinned_points

    stage = Usd.Stage.Open(str(stage_path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Character/Body"))
    faces = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
    bind = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64)
    start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    times = np.arange(start, end + 0.5, EVERY)
    posed = skinned_points(stage, "/Character/Body", times)
    return max(_torn_share(bind, p, faces) for p in posed)


def _real_pictures(shared_data):
    pictures = shared_data / "pictures"
    out = {}
    for name in ("ad_char1", "ad_char2"):
        folder = pictures / name
        out[name] = (folder / "texture.png", folder / "mask.png", folder / "char_cfg.yaml", None)
    folder, _, _, mask = coco_skier(shared_data)
    out["coco_785"] = (folder / "000000000785.jpg", mask, folder / "test_coco.json",
                       "000000000785.jpg")  # fmt: skip
    return out


@pytest.mark.parametrize("name", ["ad_char1", "ad_char2", "coco_785"])
def test_real_pictures_tear_under_the_bar_as_openusd_plays_them(
    run_cli, tmp_path, shared_data, name
):
    from usdanim.image.io import write_image

    picture, mask, joints, _ = _real_pictures(shared_data)[name]
    if isinstance(mask, np.ndarray):
        write_image(tmp_path / "mask.png", mask)
        mask = tmp_path / "mask.png"
    character = tmp_path / "character.usda"
    r = run_cli("fit", "--image", picture, "--mask", mask, "--joints", joints, "-o", character,
                "-q")  # fmt: skip
    assert r.code == 0, r.err
    worst = {}
    for capture in CAPTURES:
        out = tmp_path / f"{capture}.usdc"
        r = run_cli("animate", character, "--bvh", shared_data / "bvh" / capture, "-o", out, "-q")
        assert r.code == 0, r.err
        worst[capture] = _worst_through_openusd(out)
    print(f"\n{name}: worst frame " + ", ".join(f"{c} {w:.3%}" for c, w in worst.items()))
    assert max(worst.values()) <= BAR


@pytest.fixture(scope="module")
def family_rows(shared_data):
    from fit_family import capture_motions

    from usdanim.app.fit_run import builtin
    from usdanim.fit.quality import mesh_edges, motion_stretch

    tpl = builtin()
    motions = capture_motions(shared_data / "bvh", EVERY)
    rows = {}
    for k in range(56):
        case = family_case(k)
        ch = fit_case(tpl, case.mask, case.joints, "template")
        fitted = ch.rig.as_template()
        edges = mesh_edges(fitted.faces)
        worst = max(float(np.max(motion_stretch(fitted, ch.rig.rest_transforms, m, edges)))
                    for m in motions)  # fmt: skip
        rows[case.name] = (ch.quality.iou, ch.quality.joint_residual, worst)
    lines = [f"{n} iou {i:.4f} joints {j:.2g} px worst {w:.3%}" for n, (i, j, w) in rows.items()]
    print("\n" + "\n".join(lines))
    return rows


def test_the_family_meets_the_bars(family_rows):
    n = len(family_rows)
    iou = sum(i >= 0.95 for i, _, _ in family_rows.values())
    joints = sum(j <= 1.0 for _, j, _ in family_rows.values())
    stretch = sum(w <= BAR for _, _, w in family_rows.values())
    together = sum(i >= 0.95 and j <= 1.0 and w <= BAR for i, j, w in family_rows.values())
    print(f"\nof {n}: IoU {iou}, joints {joints}, stretch {stretch}, all three {together}")
    assert min(iou, joints, stretch, together) >= 0.9 * n
