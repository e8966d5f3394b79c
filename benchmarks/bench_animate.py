"""``usdanim animate``: skinning against UsdSkel.BakeSkinning, and retargeting at scale.

Inputs are generated in a temporary folder (not timed): the built-in template
at 20k vertices (31 joints, 4 influences) written as a stage, and BVH files of
our procedural walk (31 CMU joints + End Sites) of 1,000 and 10,000 frames.

- **Skinning 1,000 frames of a 20k-vertex character**: ours
  (:func:`usdanim.skinning.skin_frames`, the LBS ``--bake-points`` uses, on chunks
  of 100 frames of the retargeted motion's joint transforms) side by side with
  ``UsdSkel.BakeSkinning`` over the same 1,000 time codes of the stage
  ``animate`` wrote (opened in memory; the bake, which also authors the points
  into the layer, is timed alone). Target: ours no slower than 1.5x of it.
  Also ours writing the whole point cache (``--bake-points``, .usdc).
- **Retargeting plus writing a 10,000-frame motion** onto the 3k-vertex
  template: read the BVH, map the joints, retarget, put the feet on the ground
  (skinning the foot vertices on every frame), author the SkelAnimation and
  save .usdc. Target: under 2 s. Loading the character stage is shown apart.

Best of 3 runs (1 for the whole --bake-points command). Run:
``python tools/bench.py animate``. The machine's 2 cores are shared: figures vary by
up to 2x between runs; the side-by-side ratio is what to read.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from _timing import best

BAKE_FRAMES = 1_000
LONG_FRAMES = 10_000


def _walk_bvh(path: Path, frames: int) -> None:
    from usdanim.bvh import BvhFile, write_bvh
    from usdanim.motion import walk
    from usdanim.skeleton import Motion

    motion = walk(cycles=frames // 40 + 1, frames_per_cycle=40)
    motion = Motion(
        motion.skeleton,
        motion.rotations[:frames],
        motion.translations[:frames],
        motion.frame_time,
    )
    write_bvh(BvhFile.from_motion(motion), path)


def _bake_rows(tmp: Path) -> list:
    from pxr import Gf, Usd, UsdSkel

    from usdanim.app.animate import AnimateOptions, animate
    from usdanim.skinning import skin_frames, skinning_matrices
    from usdanim.template.builtin import builtin_template
    from usdanim.usd.template_io import write_template_stage

    template = builtin_template(20_000)
    character = tmp / "big.usdc"
    write_template_stage(template, character)
    bvh = tmp / "walk1k.bvh"
    _walk_bvh(bvh, BAKE_FRAMES)
    out = tmp / "big_walk.usdc"
    (clip,) = animate(character, [bvh], out).clips
    world = clip.motion.world_matrices()
    n = len(template.points)

    def ours(dtype=np.float64):
        for a in range(0, len(world), 100):  # chunks of frames, as --bake-points does
            skin = skinning_matrices(template.bind_world, world[a : a + 100])
            skin_frames(
                template.points,
                template.joint_indices,
                template.joint_weights,
                skin,
                dtype=dtype,
            )

    t64 = best(ours, 3)
    t32 = best(lambda: ours(np.float32), 3)
    t_usd = np.inf
    for _ in range(3):  # the bake authors into the stage: a fresh one each time
        stage = Usd.Stage.Open(str(out))
        root = UsdSkel.Root(stage.GetPrimAtPath("/Character"))
        t0 = time.perf_counter()
        assert UsdSkel.BakeSkinning(root, Gf.Interval(clip.times[0], clip.times[-1]))
        t_usd = min(t_usd, time.perf_counter() - t0)
        del stage, root
    cached = tmp / "big_cached.usdc"
    t_cache = best(lambda: animate(character, [bvh], cached, AnimateOptions(bake_points=True)), 1)
    label = f"LBS {n} vertices x {len(world)} frames"
    return [
        (label + " (float64)", t64, "UsdSkel.BakeSkinning", t_usd, "target <= 1.5x of it"),
        (label + " (float32)", t32, "UsdSkel.BakeSkinning", t_usd, "float32 arithmetic"),
        (
            f"animate --bake-points, {n} vertices x {len(world)} frames",
            t_cache,
            None,
            None,
            f"whole command, {cached.stat().st_size / 2**20:.0f} MiB .usdc",
        ),
    ]


def _long_rows(tmp: Path) -> list:
    from usdanim.app.animate import prepare_clip, rest_skeleton
    from usdanim.template.builtin import builtin_template
    from usdanim.usd.animated_stage import Clip, load_character, write_animated_stage
    from usdanim.usd.template_io import write_template_stage

    character = tmp / "small.usdc"
    write_template_stage(builtin_template(3000), character)
    bvh = tmp / "walk10k.bvh"
    _walk_bvh(bvh, LONG_FRAMES)
    out = tmp / "walk10k.usdc"
    t_load = best(lambda: load_character(character), 3)
    parts: dict[str, float] = {}

    def once():
        loaded = load_character(character)
        t = time.perf_counter()
        rest = rest_skeleton(loaded.template, loaded.template_rest)
        clip = prepare_clip(loaded.template, rest, bvh)
        t_prep = time.perf_counter() - t
        t = time.perf_counter()
        write_animated_stage(
            loaded,
            [Clip(clip.name, clip.motion, clip.times)],
            out,
            time_codes_per_second=clip.time_codes_per_second,
        )
        t_write = time.perf_counter() - t
        total = t_prep + t_write
        if total < parts.get("total", np.inf):
            parts.update(total=total, prep=t_prep, write=t_write)

    once()  # warm-up
    for _ in range(3):
        once()
    label = f"retarget + write {LONG_FRAMES} frames (31 joints)"
    return [
        (label, parts["total"], None, None, "target < 2 s"),
        ("  of which read BVH, map, retarget, ground", parts["prep"], None, None, ""),
        ("  of which author SkelAnimation, save .usdc", parts["write"], None, None, ""),
        ("load a 3k-vertex character stage", t_load, None, None, "read_template + flatten"),
    ]


def run() -> list[tuple[str, float, str | None, float | None, str]]:
    with tempfile.TemporaryDirectory() as tmp:
        rows = _long_rows(Path(tmp))
        rows += _bake_rows(Path(tmp))
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
