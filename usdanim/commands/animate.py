"""``usdanim animate``: BVH motions retargeted onto a character, baked into its stage."""

from __future__ import annotations

import argparse
import logging

from usdanim.commands._types import (
    add_arkit,
    bounded_float,
    check_arkit,
    frame_number,
    frame_rate,
    nonempty_path,
)

NAME = "animate"
HELP = "retarget BVH motion onto a character and bake it into a UsdSkel SkelAnimation"
EXAMPLES = """\
  usdanim animate character.usda --bvh walk.bvh -o walk.usda
  usdanim animate character.usda --bvh dance.bvh -o dance.usdc --fps 24 --start 100 --end 400
  usdanim animate character.usda --bvh walk.bvh --bvh run.bvh -o motions/
  usdanim animate character.usda --bvh walk.bvh --bvh run.bvh --variants -o both.usda
  usdanim animate robot.glb.usda --bvh capture.bvh --map map.json --in-place -o out.usda
  usdanim animate character.usda --bvh walk.bvh --bake-points --usdz -o walk.usda
  usdanim animate character.usda --bvh jump.bvh --ground-mode constant -o jump.usda

The character is any rigged stage (a 'usdanim template' output, a fitted
character, or another UsdSkel asset, re-authored in usdanim's layout). Joints
are matched by name and hierarchy with no configuration (CMU, Mixamo, Rokoko,
Bandai-Namco, Perfume, Left*/L_*/*_l/*.L styles); the mapping and the joints
left unmapped are printed. --map takes a JSON object {"character joint":
"BVH joint" or null} that overrides it (--print-map shows the automatic one
as JSON). Rotations are transferred relative to each skeleton's rest pose;
bones keep the character's lengths; the root's travel is scaled by the ratio
of leg lengths and the feet are put on the ground (y = the character's lowest
rest point, or --ground): by default per frame, through the frames where a
foot is planted (--ground-mode contact: the capture's floor drift goes, jumps
stay), or by one offset for the whole take (--ground-mode constant). The
capture's up axis and facing are found from the whole take (--up/--facing to
say them); leading calibration frames (a T/A pose the take pops out of) are
dropped (-v reports them; --keep-rest-frames keeps them). Time codes are BVH
frame numbers at the BVH's frame rate (or --fps).
Several --bvh: one stage each in the -o folder, or with --variants one stage
with a 'motion' variant set.
--bake-points writes time-sampled points on the Body instead of skinning,
for tools that do not read UsdSkel."""


log = logging.getLogger("usdanim.commands.animate")

_AXES = ("auto", "+x", "-x", "+y", "-y", "+z", "-z", "x", "y", "z")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "character",
        type=nonempty_path,
        metavar="CHARACTER",
        help="character stage (.usda/.usdc/.usdz)",
    )
    parser.add_argument(
        "--bvh",
        action="append",
        required=True,
        type=nonempty_path,
        metavar="BVH",
        help="BVH motion (repeat for several)",
    )
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        type=nonempty_path,
        metavar="OUT",
        help="output stage; a folder for several --bvh without --variants",
    )
    parser.add_argument(
        "--fps", type=frame_rate, metavar="F", help="resample to this rate (1 to 10000)"
    )
    parser.add_argument("--start", type=frame_number, metavar="N", help="first BVH frame (0-based)")
    parser.add_argument("--end", type=frame_number, metavar="N", help="last BVH frame (inclusive)")
    parser.add_argument(
        "--in-place", action="store_true", help="no horizontal root travel (keep the height)"
    )
    parser.add_argument(
        "--map", type=nonempty_path, metavar="JSON", help="joint map overriding the automatic one"
    )
    parser.add_argument(
        "--print-map", action="store_true", help="print the joint map as JSON (for --map)"
    )
    parser.add_argument(
        "--up",
        choices=_AXES,
        default="auto",
        metavar="AXIS",
        help="the capture's up axis: auto (default), x, y, z, +x ... -z (write --up=-z)",
    )
    parser.add_argument(
        "--facing",
        choices=_AXES,
        default="auto",
        metavar="AXIS",
        help="where the capture faces over its take (auto, or an axis as for --up)",
    )
    parser.add_argument(
        "--ground",
        type=bounded_float(-1e4, 1e4, "the ground height (metres)"),
        metavar="Y",
        help="ground height in metres (default: the lowest point of the mesh as bound)",
    )
    parser.add_argument(
        "--ground-mode",
        choices=("contact", "constant"),
        default="contact",
        help="feet on the ground per frame through the foot contacts (default), "
        "or by one constant offset for the whole take",
    )
    parser.add_argument(
        "--keep-rest-frames",
        action="store_true",
        help="keep the capture's leading calibration frames (a T/A pose the take pops "
        "out of; dropped by default, reported with -v)",
    )
    parser.add_argument(
        "--variants", action="store_true", help="several --bvh as a 'motion' variant set"
    )
    parser.add_argument(
        "--bake-points", action="store_true", help="write a point cache instead of skinning"
    )
    parser.add_argument(
        "--usdz", action="store_true", help="also package each output as a .usdz beside it"
    )
    add_arkit(parser)
    parser.add_argument(
        "--format",
        choices=("usda", "usdc", "usdz"),
        default="usdc",
        help="output format when -o is a folder (default usdc)",
    )


def run(args: argparse.Namespace) -> int:
    from usdanim.app.animate import AnimateOptions, animate
    from usdanim.motion.joint_map import read_joint_map_json

    check_arkit(args, folder_usdz=args.format == "usdz")
    overrides = read_joint_map_json(args.map) if args.map else None
    options = AnimateOptions(
        fps=args.fps,
        start=args.start,
        end=args.end,
        in_place=args.in_place,
        up=args.up,
        facing=args.facing,
        ground=args.ground,
        ground_mode=args.ground_mode,
        joint_map=overrides,
        joint_map_path=args.map,
        bake_points=args.bake_points,
        keep_rest_frames=args.keep_rest_frames,
    )
    result = animate(
        args.character,
        args.bvh,
        args.output,
        options,
        variants=args.variants,
        suffix="." + args.format,
        usdz=args.usdz,
    )
    if args.arkit:
        from usdanim.usd.arkit import make_arkit_packages

        make_arkit_packages(result.outputs)
    if not args.quiet:
        for clip in result.clips:
            print(f"{clip.source} -> {args.character}:")
            print(clip.joint_map.to_json() if args.print_map else clip.joint_map.report())
        for path in result.outputs:
            print(f"wrote {path}")
    return 0
