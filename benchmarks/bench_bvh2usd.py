"""bvh2usd end to end, and its parts, on a 10,000-frame, 31-joint BVH.

The input is generated in a temporary folder: the procedural walk (31 CMU-named
joints + 7 End Sites = 38 USD joints, 96 channels) for 10,000 frames, written
with 6 decimals. Timed (best of a few runs, in one process after a warm-up):

- the whole ``bvh_to_usd`` (parse, FK for the extent, author 10,000 time
  samples of translations/rotations/scales, save) to ``.usdc``, ``.usda``
  and ``.usdz`` - target under 1 s for ``.usdc`` on this 2-core machine;
- its parts: parse to a Motion, prepare (units, extent FK), build the stage,
  save ``.usdc``;
- ``usd_to_bvh`` of the ``.usdc`` back (SkeletonQuery/AnimQuery per frame) and
  ``validate_file`` (every UsdValidation validator + our UsdSkel checks).

Run: ``python tools/bench.py bvh2usd`` (or ``python benchmarks/bench_bvh2usd.py``).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from _timing import best

N_FRAMES = 10_000


def run() -> list[tuple[str, float, str | None, float | None, str]]:
    from usdanim.app.convert import ConvertOptions, bvh_to_usd, prepare_motion, usd_to_bvh
    from usdanim.bvh import BvhFile, read_bvh, write_bvh
    from usdanim.motion import walk
    from usdanim.usd.motion_stage import build_motion_stage
    from usdanim.usd.stage import save_stage
    from usdanim.usd.validate import validate_file

    options = ConvertOptions(units="cm")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "walk10k.bvh"
        bvh = BvhFile.from_motion(walk(cycles=N_FRAMES // 40, frames_per_cycle=40))
        write_bvh(bvh, src)
        mib = src.stat().st_size / 2**20
        what = f"{N_FRAMES} frames, {len(bvh.joints)} joints, {mib:.1f} MiB"
        bvh_to_usd(src, Path(tmp) / "warm.usdc", options)  # imports, plugin registration

        for suffix in (".usdc", ".usda", ".usdz"):
            dst = Path(tmp) / f"out{suffix}"
            seconds = best(lambda d=dst: bvh_to_usd(src, d, options))
            size = dst.stat().st_size / 2**20
            note = "target < 1 s" if suffix == ".usdc" else ""
            rows.append(
                (f"bvh2usd -> {suffix} ({what}) [{size:.1f} MiB out]", seconds, None, None, note)
            )

        motion = read_bvh(src).to_motion()
        prepared = prepare_motion(motion, options)

        def build():
            return build_motion_stage(
                prepared.motion,
                times=prepared.times,
                time_codes_per_second=prepared.time_codes_per_second,
                extent=prepared.extent,
            )

        stage = build()
        parts = [
            ("  part: parse + to_motion", lambda: read_bvh(src).to_motion()),
            ("  part: prepare (units, extent FK)", lambda: prepare_motion(motion, options)),
            ("  part: build stage (author time samples)", build),
            ("  part: save .usdc", lambda: save_stage(stage, Path(tmp) / "part.usdc")),
        ]
        for label, fn in parts:
            rows.append((label, best(fn), None, None, ""))

        usdc = Path(tmp) / "out.usdc"
        back = Path(tmp) / "back.bvh"
        rows.append(
            (
                "usd2bvh <- .usdc (10,000 frames)",
                best(lambda: usd_to_bvh(usdc, back)),
                None,
                None,
                "",
            )
        )
        rows.append(
            (
                "validate .usdc (all UsdValidation + UsdSkel checks)",
                best(lambda: validate_file(usdc)),
                None,
                None,
                "",
            )
        )
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
