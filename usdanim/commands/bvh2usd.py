"""``usdanim bvh2usd``: BVH motion capture → UsdSkel Skeleton + SkelAnimation."""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path

from usdanim.commands._types import (
    add_arkit,
    add_jobs,
    bounded_float,
    check_arkit,
    frame_number,
    frame_rate,
    nonempty_path,
)
from usdanim.names import USD_SUFFIXES

NAME = "bvh2usd"
HELP = "convert BVH motion capture to a UsdSkel Skeleton and SkelAnimation"
EXAMPLES = """\
  usdanim bvh2usd walk.bvh -o walk.usda
  usdanim bvh2usd walk.bvh -o walk.usdz --units cm --fps 30 --start 10 --end 200
  usdanim bvh2usd capture_zup.bvh -o capture.usdc --up z --no-root-motion
  usdanim bvh2usd mocap/ more.bvh -o usd/ --format usdc --jobs 2

Output: /Character (SkelRoot, defaultPrim) > Skeleton > Motion (SkelAnimation),
Y up, metres (metersPerUnit 1), timeCodesPerSecond = the BVH frame rate, one
time code per frame (frame N at time code N). End Sites become tip joints
named <Parent>_end. With a folder or several inputs, -o is a folder (created
if missing); a bad file is reported and the others still convert (exit 1).

--units auto (default) guesses the unit from the figure's size (1.3-1.7 m for
an adult): it logs its guess (-v shows it); pass --units or --scale when you
know. --no-root-motion keeps the root's height and removes its horizontal
(X/Z) travel: the figure moves in place."""


log = logging.getLogger("usdanim.commands.bvh2usd")

_UNITS = ("auto", "mm", "cm", "in", "cmu", "ft", "m")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "inputs", nargs="+", type=nonempty_path, metavar="INPUT", help="BVH files or folders"
    )
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        type=nonempty_path,
        metavar="OUT",
        help="output .usda/.usdc/.usdz file, or a folder for several inputs",
    )
    parser.add_argument(
        "--units",
        choices=_UNITS,
        default="auto",
        help="length unit of the BVH (default auto: guessed from the figure's size; "
        "cmu = CMU ASF unit, inches/0.45)",
    )
    parser.add_argument(
        "--scale",
        type=bounded_float(1e-9, 1e3, "metres per BVH unit"),
        metavar="F",
        help="metres per BVH unit (overrides --units)",
    )
    parser.add_argument(
        "--up",
        choices=("auto", "y", "z"),
        default="auto",
        help="up axis of the capture (default auto: detected from its feet and head as "
        "animate does, logged with -v); z converts a Z-up capture to Y-up",
    )
    parser.add_argument("--start", type=frame_number, metavar="N", help="first frame (0-based)")
    parser.add_argument("--end", type=frame_number, metavar="N", help="last frame (inclusive)")
    parser.add_argument(
        "--fps",
        type=frame_rate,
        metavar="F",
        help="resample to this frame rate, 1 to 10000 (slerp rotations, lerp translations)",
    )
    parser.add_argument(
        "--no-root-motion",
        dest="root_motion",
        action="store_false",
        help="keep the root's height, remove its horizontal travel",
    )
    parser.add_argument(
        "--no-end-sites",
        dest="end_sites",
        action="store_false",
        help="drop End Sites instead of keeping them as <Parent>_end tip joints",
    )
    parser.add_argument(
        "--format",
        choices=("usda", "usdc", "usdz"),
        default="usdc",
        help="output format when -o is a folder (default usdc)",
    )
    parser.add_argument(
        "--usdz", action="store_true", help="also package each output as a .usdz beside it"
    )
    add_arkit(parser)
    add_jobs(parser, "worker processes for several files (default 1)")


def _also_usdz(stages: list[Path], wanted: bool) -> list[Path]:
    """Package each written stage as ``<stem>.usdz`` beside it (when asked and not one already)."""
    if not wanted:
        return []
    from usdanim.usd.stage import package_usdz

    return [package_usdz(p, p.with_suffix(".usdz")) for p in stages if p.suffix != ".usdz"]


def run(args: argparse.Namespace) -> int:
    from usdanim.app.batch import collect, report_failures
    from usdanim.app.convert import ConvertOptions, bvh_to_usd, convert_many, plan_batch
    from usdanim.errors import InputError
    from usdanim.fileio import output_folder
    from usdanim.render.memory import keep_freed_memory

    # the conversion's multi-megabyte arrays come and go: reusing their pages saves about
    # a tenth of a 10k-frame conversion's CPU (page faults) on this project's VMs
    keep_freed_memory()
    check_arkit(args, folder_usdz=args.format == "usdz")
    options = ConvertOptions(
        units=args.units,
        scale=args.scale,
        up=args.up,
        start=args.start,
        end=args.end,
        fps=args.fps,
        root_motion=args.root_motion,
        end_sites=args.end_sites,
    )
    out = Path(args.output)
    inputs: list[str | os.PathLike[str]] = [Path(p) for p in args.inputs]
    wants_folder = out.is_dir() or args.output.endswith(("/", os.sep))
    single = len(inputs) == 1 and not Path(inputs[0]).is_dir() and not wants_folder
    if single:
        bvh_to_usd(inputs[0], out, options)
        written = [out] + _also_usdz([out], args.usdz)
        if args.arkit:
            from usdanim.usd.arkit import make_arkit_packages

            make_arkit_packages(written)
        if not args.quiet:
            for path in written:
                print(f"wrote {path}")
        return 0

    if out.suffix.lower() in USD_SUFFIXES or out.is_file():
        raise InputError("with several inputs or a folder, -o must be a folder", path=out)
    pairs = plan_batch(inputs, out, "." + args.format)
    order = {str(src): i for i, (src, _) in enumerate(pairs)}

    def done(result) -> None:
        log.info("wrote %s", result.dst)
        written = [Path(result.dst), *_also_usdz([Path(result.dst)], args.usdz)]
        if args.arkit:
            from usdanim.usd.arkit import make_arkit_packages

            make_arkit_packages(written)

    with output_folder(out):  # removed again if a signal stops the run before a file
        results = collect(convert_many(pairs, options, jobs=args.jobs), total=len(pairs),
                          desc=NAME, order=lambda r: order[r.src], done=done)  # fmt: skip
    status = report_failures(results, NAME)
    if not args.quiet:
        converted = sum(r.error is None for r in results)
        print(f"converted {converted} of {len(pairs)} file(s) into {out}")
    return status
