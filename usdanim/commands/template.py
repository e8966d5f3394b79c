"""``usdanim template``: the built-in humanoid, or an imported rig, as a UsdSkel template."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from usdanim.commands._types import add_arkit, check_arkit, nonempty_path, whole_number

NAME = "template"
HELP = "write the built-in template character, or import a rigged character, as UsdSkel"
EXAMPLES = """\
  usdanim template -o template.usda
  usdanim template -o template.usdc --vertices 20000
  usdanim template RiggedFigure.usdz -o figure.usda
  usdanim template RobotExpressive.glb -o robot.usda
  usdanim template base.obj --skeleton rig.cmu_mb.json --weights weights.cmu_mb.json -o mh.usda
  usdanim template body.ply --skeleton joints.json -o body.usda   # automatic weights

Without SRC: our generated adult humanoid (1.75 m, T pose, CMU MotionBuilder joint
names, bone-heat weights), metres, Y up, facing +Z. With SRC: a UsdSkel asset
(.usda .usdc .usdz), a rigged glTF 2.0 (.gltf .glb), or a bare mesh (.obj .ply .stl
.off) with --skeleton (a joints JSON, or a MakeHuman/MPFB2 rig JSON) and optionally
--weights (MakeHuman/MPFB2 weights JSON; default: automatic bone-heat weights).
Units and axes are converted to metres / Y up; safe repairs are logged (-v)."""

log = logging.getLogger("usdanim.commands.template")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--usdz", action="store_true", help="also package OUT as OUT_STEM.usdz beside it"
    )
    add_arkit(parser)
    parser.add_argument(
        "source",
        nargs="?",
        type=nonempty_path,
        metavar="SRC",
        help="asset to import (default: the built-in)",
    )
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        type=nonempty_path,
        metavar="OUT",
        help="output .usda/.usdc/.usdz",
    )
    parser.add_argument(
        "--vertices",
        type=whole_number(500, 200_000),
        default=None,
        metavar="N",
        help="vertex count of the built-in template (default 10000)",
    )
    parser.add_argument(
        "--skeleton", type=nonempty_path, metavar="JSON", help="skeleton for a bare mesh"
    )
    parser.add_argument(
        "--weights", type=nonempty_path, metavar="JSON", help="skin weights for a bare mesh"
    )


def run(args: argparse.Namespace) -> int:
    from usdanim.errors import InputError
    from usdanim.fileio import check_not_input
    from usdanim.usd.stage import check_usd_suffix

    check_usd_suffix(args.output)
    check_arkit(args)
    inputs = [p for p in (args.source, args.skeleton, args.weights) if p]
    check_not_input(args.output, inputs)
    if args.usdz:
        check_not_input(Path(args.output).with_suffix(".usdz"), inputs)
    if args.source is None:
        if args.skeleton or args.weights:
            raise InputError("--skeleton/--weights need a mesh SRC to apply to")
        from usdanim.app.template import builtin_template
        from usdanim.template.builtin import DEFAULT_VERTICES

        template = builtin_template(args.vertices or DEFAULT_VERTICES, child=True)
    else:
        if args.vertices is not None:
            raise InputError("--vertices applies to the built-in template only (no SRC)")
        from usdanim.app.template import load_template

        template = load_template(args.source, skeleton=args.skeleton, weights=args.weights)
    from usdanim.usd.template_io import write_template_stage

    out = write_template_stage(template, args.output)
    written = [out]
    if args.usdz and out.suffix.lower() != ".usdz":
        from usdanim.usd.stage import package_usdz

        written.append(package_usdz(out, out.with_suffix(".usdz")))
    if args.arkit:
        from usdanim.usd.arkit import make_arkit_packages

        make_arkit_packages(written)
    if not args.quiet:
        print(
            f"wrote {out}: {template.n_points} vertices, {len(template.faces)} triangles, "
            f"{template.n_joints} joints, height {template.height:.3f} m"
        )
        for extra in written[1:]:
            print(f"wrote {extra}")
    return 0
