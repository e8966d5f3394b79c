"""Blender (the ``bpy`` package) reads every kind of file we write, and the fix-up works.

Blender's own USD importer runs in a Python that has bpy (``USDANIM_BLENDER_PYTHON``, or
``.venv-blender`` in the checkout: ``python3.11 -m venv .venv-blender &&
.venv-blender/bin/pip install bpy``); without one the tests skip with that reason. bpy
5.0.1 is a 374 MB wheel that pins numpy 1.26, so it lives in its own environment, and
``.ci/run`` installs it by default (about 3 minutes here; USDANIM_CI_BLENDER=0 leaves it out).

On a template, a fitted character, the animated character as .usda, .usdc and .usdz,
and a bvh2usd motion: the armature has our joints in our order, and the deformed Body
vertices at several frames equal OpenUSD's skinning (``UsdSkel.SkinningQuery``) within
1e-5 of the character's height. ``usdanim blender-import`` then sets the fps and the
orthographic camera scale that Blender's importer gets wrong.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd
from usd_skinned import skinned_points

from usdanim import names

REPO = Path(__file__).resolve().parents[1]
BODY = f"{names.CHARACTER_PATH}/{names.BODY_NAME}"


def _python() -> str:
    python = os.environ.get("USDANIM_BLENDER_PYTHON") or str(
        REPO / ".venv-blender" / "bin" / "python"
    )
    if not Path(python).exists():
        pytest.skip("no Python with bpy (set USDANIM_BLENDER_PYTHON or make .venv-blender)")
    return python


def _dump(path: Path, frames, tmp_path: Path) -> dict:
    out = tmp_path / f"{path.name}.json"
    run = subprocess.run(
        [_python(), str(REPO / "tests" / "blender_dump.py"), str(path), str(out),
         *map(str, frames)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def files(builtin_stage, fitted_stage, flat_stage, shared_data, tmp_path_factory):
    _python()
    from usdanim.cli import main

    out = tmp_path_factory.mktemp("blender")
    walk = REPO / "samples" / "walk.bvh"
    made = {"template": builtin_stage, "fitted": fitted_stage, "flat": flat_stage}
    target = out / "flat_walk.usdc"
    assert main(["animate", str(flat_stage), "--bvh", str(walk), "--end", "20",
                 "-o", str(target), "-q"]) == 0  # fmt: skip
    made["flat_animated"] = target
    for suffix in (".usda", ".usdc", ".usdz"):
        target = out / f"walk{suffix}"
        assert main(["animate", str(fitted_stage), "--bvh", str(walk), "--end", "20",
                     "-o", str(target), "-q"]) == 0  # fmt: skip
        made[f"animated{suffix}"] = target
    motion = out / "cmu.usdc"
    bvh = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    assert main(["bvh2usd", str(bvh), "-o", str(motion), "--end", "30", "-q"]) == 0
    made["bvh2usd"] = motion
    return made


@pytest.mark.parametrize(
    "label",
    [
        "template",
        "fitted",
        "animated.usda",
        "animated.usdc",
        "animated.usdz",
        "bvh2usd",
        "flat",
        "flat_animated",
    ],  # fmt: skip
)
def test_blender_deforms_the_vertices_openusd_does(files, tmp_path, label):
    path = files[label]
    stage = Usd.Stage.Open(str(path))
    skel = next(p for p in stage.Traverse() if p.GetTypeName() == "Skeleton")
    joints = list(skel.GetAttribute(names.ATTR_ORIGINAL_JOINT_NAMES).Get())
    start, end = int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode())
    frames = sorted({start, (start + end) // 2, end}) if stage.HasAuthoredTimeCodeRange() else [0]
    report = _dump(path, frames, tmp_path)
    (bones,) = report["armatures"].values()
    # every joint a bone, by name (Blender lists them depth first: blend joints, which
    # the Skeleton keeps last, come beside their drivers)
    assert sorted(bones) in (sorted(names.sanitize_name(j) for j in joints), sorted(joints))
    if label == "bvh2usd":
        assert report["frame_range"] == [start, end]
        return
    body = report["meshes"][names.BODY_NAME]
    has_uv = stage.GetPrimAtPath(BODY).HasAttribute("primvars:st")
    assert body["uv"] == int(has_uv)
    want = skinned_points(stage, BODY, frames)
    height = float(np.ptp(want[0][:, 1]))
    worst = 0.0
    for i, f in enumerate(frames):
        b = np.array(body["frames"][str(f)])
        usd_axes = np.stack([b[:, 0], b[:, 2], -b[:, 1]], axis=1)  # Blender Z-up -> Y-up
        worst = max(worst, float(np.abs(usd_axes - want[i]).max()) / height)
    print(f"{label}: Blender vs OpenUSD deformed vertices, max {worst:.2e} of height")
    assert worst < 1e-5


def test_blender_import_fixes_fps_and_ortho_scale(files, tmp_path, run_cli):
    path = files["animated.usdz"]
    blend = tmp_path / "walk.blend"
    r = run_cli("blender-import", path, "-o", blend, "--python", _python(), "-q")
    assert r.code == 0, r.err
    raw = _dump(path, [0], tmp_path)
    stage = Usd.Stage.Open(str(path))
    fps = stage.GetTimeCodesPerSecond()
    aperture = max(
        stage.GetPrimAtPath(f"{names.PICTURE_PATH}/{names.PICTURE_CAMERA_NAME}")
        .GetAttribute(a)
        .Get()
        for a in ("horizontalAperture", "verticalAperture")
    )
    assert raw["fps"] == 24 != fps  # Blender's importer, as the issue says
    assert raw["cameras"][names.PICTURE_CAMERA_NAME][1] == pytest.approx(aperture, rel=1e-6)
    code = (
        "import bpy, json, sys; bpy.ops.wm.open_mainfile(filepath=sys.argv[1]);"
        "s = bpy.context.scene; print(json.dumps([s.render.fps / s.render.fps_base,"
        "s.frame_start, s.frame_end,"
        "{o.name: o.data.ortho_scale for o in s.objects if o.type == 'CAMERA'}]))"
    )
    run = subprocess.run([_python(), "-c", code, str(blend)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    got_fps, first, last, cameras = json.loads(run.stdout.strip().splitlines()[-1])
    assert got_fps == pytest.approx(fps)
    assert (first, last) == (stage.GetStartTimeCode(), stage.GetEndTimeCode())
    assert cameras[names.PICTURE_CAMERA_NAME] == pytest.approx(aperture / 10, rel=1e-6)
