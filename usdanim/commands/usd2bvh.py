"""``usdanim usd2bvh``: a SkelAnimation (ours or anyone's) back to BVH."""

from __future__ import annotations

import argparse
import logging

from usdanim.commands._types import nonempty_path, prim_path, rotation_order

NAME = "usd2bvh"
HELP = "export a UsdSkel SkelAnimation (any USD file) as a BVH file"
EXAMPLES = """\
  usdanim usd2bvh walk.usda -o walk.bvh
  usdanim usd2bvh character.usdz -o dance.bvh --skeleton /Character/Skeleton --units m

The motion is written in world space, Y up: the Skeleton's transform, the
stage's metersPerUnit and a Z-up stage's up axis are baked into the root.
Joints keep their names; leaf joints named <Parent>_end that never move
become End Sites. Frames are the animation's time samples (or every time code
between its first and last sample when those are further apart)."""

log = logging.getLogger("usdanim.commands.usd2bvh")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "input", type=nonempty_path, metavar="INPUT", help="USD file (.usda, .usdc, .usd, .usdz)"
    )
    parser.add_argument(
        "-o", "--output", required=True, type=nonempty_path, metavar="OUT.bvh", help="BVH file"
    )
    parser.add_argument(
        "--skeleton",
        type=prim_path,
        metavar="PATH",
        help="Skeleton prim to export (default: the first with a bound animation)",
    )
    parser.add_argument(
        "--units",
        choices=("mm", "cm", "in", "cmu", "ft", "m"),
        default="cm",
        help="length unit of the BVH file (default cm)",
    )
    parser.add_argument(
        "--order",
        type=rotation_order,
        default=None,
        metavar="XYZ",
        help="Euler rotation order of every joint's channels (default: each joint's order "
        "in the BVH the stage came from, when bvh2usd recorded it, else ZXY)",
    )


def run(args: argparse.Namespace) -> int:
    from usdanim.app.convert import usd_to_bvh

    usd_to_bvh(
        args.input,
        args.output,
        skeleton=args.skeleton,
        units=args.units,
        rotation_order=args.order,
    )
    log.info("wrote %s", args.output)
    return 0
