"""Inside Blender (bpy): import one USD file, dump what Blender made of it as JSON.

usage: PYTHON blender_dump.py FILE.usd OUT.json FRAME [FRAME ...]  (PYTHON with bpy)

Per mesh object: its evaluated (deformed) vertices in world space at each frame,
Blender's Z-up axes. Also the scene's fps and frame range, the armatures' bone names,
the cameras' type and orthographic scale, and the images the materials use.
"""

import json
import sys

import bpy

path, out, *frames = sys.argv[1:]
frames = [int(f) for f in frames]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.usd_import(filepath=path)
scene = bpy.context.scene
report = {
    "fps": scene.render.fps / scene.render.fps_base,
    "frame_range": [scene.frame_start, scene.frame_end],
    "armatures": {
        o.name: [b.name for b in o.data.bones] for o in scene.objects if o.type == "ARMATURE"
    },
    "cameras": {
        o.name: [o.data.type, o.data.ortho_scale] for o in scene.objects if o.type == "CAMERA"
    },
    "images": sorted(i.name for i in bpy.data.images),
    "meshes": {},
}
meshes = [o for o in scene.objects if o.type == "MESH"]
for obj in meshes:
    report["meshes"][obj.name] = {
        "frames": {},
        "uv": len(obj.data.uv_layers),
        "groups": [g.name for g in obj.vertex_groups],
    }
for f in frames:
    scene.frame_set(f)
    graph = bpy.context.evaluated_depsgraph_get()
    for obj in meshes:
        ev = obj.evaluated_get(graph)
        mesh = ev.to_mesh()
        m = ev.matrix_world
        report["meshes"][obj.name]["frames"][str(f)] = [list(m @ v.co) for v in mesh.vertices]
        ev.to_mesh_clear()
with open(out, "w") as fh:
    json.dump(report, fh)
