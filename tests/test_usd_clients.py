"""Every kind of stage we write reads right in every client (issue 14, item 1).

The stages are made here: the built-in template, a cut-out picture stage, a fitted
character (inflated and flat), those animated (``.usda`` and ``.usdz``), the template animated
with a ``motion`` variant set and as a point cache, and ``bvh2usd`` of every capture in
``../shared/data/bvh``. On each:

- ``pxr.UsdValidation`` (every registered validator) and our own checks find nothing;
- no value is NaN or infinite (every attribute, default and every time sample), and a
  text layer holds no ``nan``/``inf`` token (tinyusdz cannot parse them);
- every authored extent, at every time it could change, is what
  ``UsdGeom.Boundable.ComputeExtentFromPlugins`` computes, and a SkelRoot's extent holds
  the mesh as OpenUSD skins it (``UsdSkel.SkinningQuery``) at that time;
- NVIDIA's validators (``usd-validation-nvidia``) report nothing but the one finding
  docs/FILES.md explains (large arrays in a text ``.usda``);
- the defaultPrim holds everything: referencing it brings the camera, plate and record.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel
from usd_skinned import skinned_meshes, skinned_points

from usdanim import names

REPO = Path(__file__).resolve().parents[1]
CI = os.environ.get("CI") == "true"


@pytest.fixture(scope="module")
def stages(builtin_stage, fitted_stage, flat_stage, shared_data, tmp_path_factory):
    """{label: path} of every kind of stage we write."""
    from usdanim.camera import PictureCamera
    from usdanim.cli import main
    from usdanim.image.contour import ContourLoop
    from usdanim.usd.picture import PictureRecord, write_picture_stage

    out = tmp_path_factory.mktemp("clients")
    walk = REPO / "samples" / "walk.bvh"
    made = {"template": builtin_stage, "fitted": fitted_stage, "flat": flat_stage}
    loop = ContourLoop(np.array([[10.0, 5.0], [5.0, 20.0], [20.0, 20.0]]), "body")
    record = PictureRecord(
        camera=PictureCamera(40, 30, 0.01), loops=(loop,), source="pic.png", plate="plate.png"
    )
    import cv2

    for name in ("pic.png", "plate.png"):
        cv2.imwrite(str(out / name), np.full((30, 40, 3), 128, np.uint8))
    made["cutout"] = write_picture_stage(record, out / "cut.usda")
    runs = {
        "animated": [fitted_stage, "--bvh", walk, "--end", "24", "-o", out / "walk.usda"],
        "animated_usdz": [fitted_stage, "--bvh", walk, "--end", "24", "-o", out / "walk.usdz"],
        "flat_animated": [flat_stage, "--bvh", walk, "--end", "24", "-o", out / "flat_walk.usda"],
        "variants": [
            builtin_stage,
            *("--bvh", walk, "--bvh", shared_data / "bvh" / "cmu_12_01_walk.bvh"),
            *("--end", "20", "--variants", "-o", out / "variants.usdc"),
        ],
        "baked": [
            builtin_stage, "--bvh", walk, "--end", "12", "--bake-points", "-o", out / "baked.usda"
        ],
    }  # fmt: skip
    for label, argv in runs.items():
        assert main(["animate", *map(str, argv), "-q"]) == 0, label
        made[label] = Path(argv[argv.index("-o") + 1])
    bvh_dir = out / "bvh"
    assert main(["bvh2usd", str(shared_data / "bvh"), "-o", str(bvh_dir), "-q"]) == 0
    for path in sorted(bvh_dir.glob("*.usdc")):
        made[f"bvh2usd:{path.stem}"] = path
    assert len([k for k in made if k.startswith("bvh2usd:")]) == len(
        list((shared_data / "bvh").glob("*.bvh"))
    )
    return made


def _labels():
    return [
        "template",
        "fitted",
        "flat",
        "cutout",
        "animated",
        "flat_animated",
        "animated_usdz",
        "variants",
        "baked",
        "bvh2usd",
    ]


def _paths(stages, label):
    return [p for k, p in stages.items() if k == label or k.startswith(label + ":")]


def _stages_with_variants(path: Path):
    """The stage, once per selection of its 'motion' variant set (or once)."""
    stage = Usd.Stage.Open(str(path))
    root = stage.GetDefaultPrim()
    vset = root.GetVariantSets().GetVariantSet("motion") if root else None
    if not vset or not vset.GetVariantNames():
        yield stage
        return
    for name in vset.GetVariantNames():
        vset.SetVariantSelection(name)
        yield stage


@pytest.mark.parametrize("label", _labels())
def test_openusd_validators_find_nothing(stages, label):
    from usdanim.usd.validate import validate

    for path in _paths(stages, label):
        for stage in _stages_with_variants(path):
            findings = [f for f in validate(stage) if f.severity in ("error", "warning")]
            assert not findings, f"{path.name}: " + "; ".join(f.format() for f in findings)


def _values(attr: Usd.Attribute):
    yield Usd.TimeCode.Default(), attr.Get()
    for t in attr.GetTimeSamples():
        yield Usd.TimeCode(t), attr.Get(t)


@pytest.mark.parametrize("label", _labels())
def test_no_nan_or_infinity_anywhere(stages, label):
    checked = 0
    for path in _paths(stages, label):
        for stage in _stages_with_variants(path):
            for prim in stage.Traverse(Usd.PrimAllPrimsPredicate):
                for attr in prim.GetAttributes():
                    for time, value in _values(attr):
                        if value is None or isinstance(value, str | Sdf.AssetPath):
                            continue
                        try:
                            arr = np.asarray(value, dtype=np.float64)
                        except (TypeError, ValueError):
                            continue  # tokens, strings
                        checked += arr.size
                        assert np.all(np.isfinite(arr)), f"{path.name}: {attr.GetPath()} at {time}"
        layer = Sdf.Layer.FindOrOpen(str(path))
        text = layer.ExportToString()
        bad = re.findall(r"(?<![\w:.])-?(?:nan|inf)(?![\w:])", text)
        assert not bad, f"{path.name}: {bad[:3]} in the layer text"
    assert checked > 0


def _times_that_move(prim: Usd.Prim) -> list[Usd.TimeCode]:
    """Default, plus every time sample of the attributes its extent depends on."""
    times = {float(t) for a in prim.GetAttributes() for t in a.GetTimeSamples()}
    if prim.IsA(UsdSkel.Root):
        cache = UsdSkel.Cache()
        cache.Populate(UsdSkel.Root(prim), Usd.PrimDefaultPredicate)
        for sub in Usd.PrimRange(prim):
            if sub.IsA(UsdSkel.Skeleton):
                anim = cache.GetSkelQuery(UsdSkel.Skeleton(sub)).GetAnimQuery()
                if anim:
                    times |= {float(t) for t in anim.GetJointTransformTimeSamples()}
    out = [Usd.TimeCode(t) for t in sorted(times)]
    return out if prim.IsA(UsdSkel.Root) and out else [Usd.TimeCode.Default(), *out]


@pytest.mark.parametrize("label", _labels())
def test_every_extent_is_what_openusd_computes(stages, label):
    compared = 0
    for path in _paths(stages, label):
        for stage in _stages_with_variants(path):
            for prim in stage.Traverse(Usd.PrimAllPrimsPredicate):
                if not prim.IsA(UsdGeom.Boundable):
                    continue
                attr = UsdGeom.Boundable(prim).GetExtentAttr()
                if not attr.HasAuthoredValue():
                    assert prim.IsA(UsdSkel.Skeleton), f"{path.name}: {prim.GetPath()} no extent"
                    continue
                for time in _times_that_move(prim):
                    want = UsdGeom.Boundable.ComputeExtentFromPlugins(UsdGeom.Boundable(prim), time)
                    assert want is not None, f"{prim.GetPath()}: OpenUSD computes no extent"
                    got = np.array(attr.Get(time), dtype=np.float64)
                    scale = max(1.0, float(np.abs(want).max()))
                    assert np.allclose(got, np.array(want), atol=1e-6 * scale), (
                        f"{path.name}: {prim.GetPath()} at {time}: {got.tolist()} vs {list(want)}"
                    )
                    compared += 1
    assert compared > 0


# UsdSkel's SkelRoot bound (the joints padded by the points' reach in the bind pose) is
# not exact: the skinned body leaves it by up to 0.113 % of the character's height
# (measured: 0.113 % on the animated sample walk, 0.061 % with variants; 0.049 % before
# the pelvis was weighed rigidly with Hips, fit.bind.merge_helpers, which moves it
# farther from the helper joints the bound pads). We author OpenUSD's value (what
# validators compare) and hold it to 0.15 % of the height here.
_SKEL_BOUND_SLACK = 1.5e-3


@pytest.mark.parametrize("label", ["fitted", "animated", "variants", "flat_animated"])
def test_skel_root_extent_holds_the_mesh_openusd_skins(stages, label):
    worst = np.inf
    for path in _paths(stages, label):
        for stage in _stages_with_variants(path):
            root = stage.GetPrimAtPath(names.CHARACTER_PATH)
            times = _times_that_move(root)
            codes = [t.GetValue() if not t.IsDefault() else 0.0 for t in times][::3]
            extent_attr = UsdGeom.Boundable(root).GetExtentAttr()
            body = f"{names.CHARACTER_PATH}/{names.BODY_NAME}"
            assert body in skinned_meshes(stage)
            posed = skinned_points(stage, body, codes)
            height = float(np.ptp(posed[0][:, 1]))
            for t, pts in zip(codes, posed, strict=True):
                lo, hi = np.array(extent_attr.Get(t), dtype=np.float64)
                margin = min((pts.min(0) - lo).min(), (hi - pts.max(0)).min()) / height
                worst = min(worst, margin)
                assert margin >= -_SKEL_BOUND_SLACK, f"{path.name} at {t}: the body leaves it"
    print(f"{label}: smallest margin of the skinned body in the SkelRoot extent {worst:+.5f} h")


def test_referencing_the_default_prim_brings_camera_plate_and_record(stages, tmp_path):
    fitted = stages["fitted"]
    shot = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    UsdGeom.SetStageUpAxis(shot, UsdGeom.Tokens.y)
    hero = shot.DefinePrim("/World/Hero")
    hero.GetReferences().AddReference(os.path.relpath(fitted, tmp_path))

    def there(path: str) -> Usd.Prim:
        return shot.GetPrimAtPath(
            Sdf.Path(path).ReplacePrefix(Sdf.Path(names.CHARACTER_PATH), Sdf.Path("/World/Hero"))
        )

    assert there(f"{names.PICTURE_PATH}/{names.PICTURE_CAMERA_NAME}").IsA(UsdGeom.Camera)
    assert there(f"{names.PICTURE_PATH}/{names.PLATE_NAME}").IsA(UsdGeom.Mesh)
    fit = there(names.FIT_PATH)
    assert names.FIT_API in fit.GetAppliedSchemas()
    assert Usd.ModelAPI(hero).GetKind() == "component"
    # the record's relationships were remapped into the reference
    rel = fit.GetRelationship(names.REL_FIT_MESH).GetTargets()
    assert [str(t) for t in rel] == [f"/World/Hero/{names.BODY_NAME}"]
    alone = Usd.Stage.Open(str(fitted))
    assert [p.GetName() for p in alone.GetPseudoRoot().GetChildren()] == [
        Sdf.Path(names.CHARACTER_PATH).name
    ]


def _nvidia_engine():
    try:
        from usd_validation_nvidia import ValidationEngine
    except ImportError:
        if CI:
            raise
        pytest.skip("usd-validation-nvidia is not installed (pip install -e '.[test]')")
    return ValidationEngine


# The one finding left on text layers (docs/FILES.md, "Files every client reads"): arrays of more
# than a few thousand values in a .usda; write .usdc (or .usdz) where that matters.
_EXPLAINED = {"UsdAsciiPerformanceChecker"}


@pytest.mark.parametrize("label", _labels())
def test_nvidia_validators_find_only_what_files_md_explains(stages, label):
    engine_type = _nvidia_engine()
    for path in _paths(stages, label):
        results = engine_type().validate(str(path))
        left = []
        for issue in results.issues():
            rule = getattr(issue.rule, "__name__", str(issue.rule))
            explained = rule in _EXPLAINED and path.suffix == ".usda"
            if not explained:
                left.append(f"{rule}: {issue.message} at {issue.at}")
        assert not left, f"{path.name}: " + "; ".join(left)


def test_files_in_the_old_layout_are_still_read(fitted_stage, tmp_path):
    """/Picture and /Fit beside /Character (before one root): fit --from still reads them."""
    from pxr import Sdf

    from usdanim.usd.fit_stage import read_fit_record

    layer = Sdf.Layer.FindOrOpen(str(fitted_stage))
    old = Sdf.Layer.CreateAnonymous(".usda")
    old.TransferContent(layer)
    edit = Sdf.BatchNamespaceEdit()
    edit.Add(names.FIT_PATH, names.LEGACY_FIT_PATH)
    edit.Add(names.PICTURE_PATH, names.LEGACY_PICTURE_PATH)
    assert old.Apply(edit)
    path = tmp_path / "old_layout.usda"
    old.Export(str(path))
    assert Usd.Stage.Open(str(path)).GetPrimAtPath(names.LEGACY_FIT_PATH)
    new, legacy = read_fit_record(fitted_stage), read_fit_record(path)
    assert np.array_equal(new.fitted_points, legacy.fitted_points)
    assert np.array_equal(new.anchor_points, legacy.anchor_points)
    assert new.picture.camera == legacy.picture.camera
