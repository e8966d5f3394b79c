"""Run by Blender's Python (bpy), not by usdanim: import one USD file, fix the scene, save.

usage: PYTHON fixup_script.py FILE.usd OUT.blend FIXES.json

FIXES.json (written by ``usdanim blender-import`` from OpenUSD's reading of the file):
``{"fps": float, "start": float, "end": float, "cameras": {name: ortho_scale}}``.
Blender's USD importer (5.0) leaves the scene at 24 fps whatever the stage's
timeCodesPerSecond, and takes an orthographic camera's aperture (tenths of a scene unit
in USD) as scene units, ten times too wide; both are set here from the stage's values.
"""

import json
import os
import sys

import bpy

path, out, fixes_path = sys.argv[1:4]
with open(fixes_path) as fh:
    fixes = json.load(fh)
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.usd_import(filepath=path)
scene = bpy.context.scene
fps = float(fixes["fps"])
scene.render.fps = max(1, round(fps))
scene.render.fps_base = scene.render.fps / fps
scene.frame_start, scene.frame_end = int(fixes["start"]), int(fixes["end"])
done = {"fps": scene.render.fps / scene.render.fps_base, "cameras": {}}
for obj in scene.objects:
    if obj.type == "CAMERA" and obj.data.type == "ORTHO" and obj.name in fixes["cameras"]:
        obj.data.ortho_scale = float(fixes["cameras"][obj.name])
        done["cameras"][obj.name] = obj.data.ortho_scale
tmp = out + ".tmp.blend"
bpy.ops.wm.save_as_mainfile(filepath=tmp, compress=False)
os.replace(tmp, out)
print(json.dumps(done))
