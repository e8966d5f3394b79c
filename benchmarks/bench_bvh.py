"""BVH parsing, FK and writing, side by side with bvhio in the same run.

The input is generated in a temporary folder: the procedural walk (31 CMU-named
joints, 7 End Sites, 96 channels) for 10,000 frames, written with 6 decimals
(about 7 MB). Ours: ``read_bvh`` (parse), ``read_bvh(...).to_motion()`` +
world matrices of every joint at every frame (parse + FK), ``write_bvh``.
Peers: ``bvhio.readAsBvh`` (parse), ``bvhio.readAsHierarchy`` (parse into a
posed joint hierarchy), ``bvhio.writeBvh``. Times are the best of a few runs
(5 runs for ours, 2 for readAsBvh, 1 for the slower peers).

Run: ``python tools/bench.py bvh`` (or ``python benchmarks/bench_bvh.py``).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from _timing import best

N_FRAMES = 10_000


def run() -> list[tuple[str, float, str | None, float | None, str]]:
    import bvhio

    from usdanim.bvh import BvhFile, read_bvh, write_bvh
    from usdanim.motion import walk

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "walk10k.bvh"
        motion = walk(cycles=N_FRAMES // 40, frames_per_cycle=40)
        bvh = BvhFile.from_motion(motion)
        write_bvh(bvh, path)
        size = path.stat().st_size / 2**20
        what = f"{N_FRAMES} frames, {len(bvh.joints)} joints, {bvh.n_channels} ch, {size:.1f} MiB"

        ours_parse = best(lambda: read_bvh(path), 5)
        peer_parse = best(lambda: bvhio.readAsBvh(str(path)), 2)
        rows.append((f"BVH parse ({what})", ours_parse, "bvhio.readAsBvh", peer_parse, ""))

        def parse_fk():
            read_bvh(path).to_motion().world_matrices()

        ours_fk = best(parse_fk, 3)
        peer_fk = best(lambda: bvhio.readAsHierarchy(str(path)), 1)
        rows.append(
            (
                "BVH parse + FK, world matrices of all joints/frames",
                ours_fk,
                "bvhio.readAsHierarchy",
                peer_fk,
                "peer: hierarchy with local keyframes",
            )
        )

        container = bvhio.readAsBvh(str(path))
        ours_write = best(lambda: write_bvh(bvh, Path(tmp) / "ours.bvh"), 3)
        peer_write = best(lambda: bvhio.writeBvh(str(Path(tmp) / "peer.bvh"), container), 1)
        rows.append(("BVH write (6 decimals)", ours_write, "bvhio.writeBvh", peer_write, ""))
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
