"""Import a stage into Blender through a bpy Python and fix its importer's two bugs.

What to fix is read with OpenUSD here (bpy ships no ``pxr``): the stage's
timeCodesPerSecond and time range, and each orthographic camera's scale, the larger
of its apertures in scene units (USD apertures are tenths of a scene unit) times
metersPerUnit (Blender works in metres). :mod:`usdanim.blender.fixup_script` then runs
in the bpy Python.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
from pathlib import Path

from pxr import Usd, UsdGeom

from usdanim.errors import InputError

__all__ = ["blender_fixes", "blender_import"]

_SCRIPT = Path(__file__).with_name("fixup_script.py")


def blender_fixes(stage: Usd.Stage) -> dict:
    """{"fps", "start", "end", "cameras": {prim name: Blender ortho_scale}} of ``stage``."""
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    cameras = {}
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Camera):
            cam = UsdGeom.Camera(prim)
            if cam.GetProjectionAttr().Get() == UsdGeom.Tokens.orthographic:
                h = float(cam.GetHorizontalApertureAttr().Get())
                v = float(cam.GetVerticalApertureAttr().Get())
                cameras[prim.GetName()] = max(h, v) * 0.1 * mpu
    return {
        "fps": float(stage.GetTimeCodesPerSecond()),
        "start": float(stage.GetStartTimeCode()),
        "end": float(stage.GetEndTimeCode()),
        "cameras": cameras,
    }


def blender_import(
    stage_path: str | os.PathLike[str], output: str | os.PathLike[str], *, python: str | None
) -> dict:
    """Import ``stage_path`` into the .blend ``output`` (atomically); returns what was set."""
    from usdanim.usd.stage import open_stage

    target = Path(output)
    if target.suffix.lower() != ".blend":
        raise InputError("the output must be a .blend file", path=target)
    interpreter = python or os.environ.get("USDANIM_BLENDER_PYTHON")
    if not interpreter or not Path(interpreter).exists():
        raise InputError(
            "no Python with bpy: pass --python PY or set USDANIM_BLENDER_PYTHON "
            "(python3.11 -m venv bpy-env && bpy-env/bin/pip install bpy)",
            path=stage_path,
        )
    fixes = blender_fixes(open_stage(stage_path))
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise InputError("output folder does not exist; create it first", path=folder)
    with tempfile.TemporaryDirectory(dir=folder, prefix=".blend.") as tmp:
        fix_file = Path(tmp) / "fixes.json"
        fix_file.write_text(json.dumps(fixes))
        staged = Path(tmp) / target.name
        run = subprocess.run(
            [
                interpreter,
                str(_SCRIPT),
                str(Path(stage_path).resolve()),
                str(staged),
                str(fix_file),
            ],
            capture_output=True,
            text=True,
        )
        if run.returncode != 0 or not staged.exists():
            last = (run.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise InputError(f"Blender's import failed: {last}", path=stage_path)
        os.replace(staged, target)
    return fixes
