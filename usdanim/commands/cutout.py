"""``usdanim cutout``: cut the character out of a picture; write camera, plate and contours."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from usdanim.commands._types import named_part, nonempty_path, rectangle, whole_number

NAME = "cutout"
HELP = "cut a character out of a picture: camera, inpainted plate and contour loops as USD"
EXAMPLES = """\
  usdanim cutout pic.png -o cut.usda                      # automatic guess (reported)
  usdanim cutout pic.png -o cut.usda --rect 40,20,300,560 # GrabCut / line-drawing path
  usdanim cutout pic.png -o cut.usda --rect 40,20,300,560 --fg fg.png --bg bg.png
  usdanim cutout drawing.png -o cut.usda --mask mask.png --mask-out cut_mask.png
  usdanim cutout pic.png -o cut.usda --parts body=body.png leftArm=120,200,80,220

Writes OUT (the picture camera, the plate card, the /Character/Fit record with the
UsdanimPictureAPI schema and the loops as guide curves), OUT_STEM_plate.png (the
inpainted background) and OUT_STEM_overlay.png (the loops over the picture)
beside it, and with --mask-out the cut-out matte (8-bit, 255 = character).
Rectangles are x,y,width,height in the picture's pixels from its top-left corner;
scribble masks mark certain foreground (--fg) or background (--bg) in white.
--kind drawing uses the line-art path (ink, gap closing, hole filling); photo uses
GrabCut; auto (default) decides from the picture."""

log = logging.getLogger("usdanim.commands.cutout")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "picture", type=nonempty_path, metavar="PICTURE", help="PNG, JPEG, TIFF, EXR ... picture"
    )
    parser.add_argument(
        "-o", "--output", required=True, type=nonempty_path, metavar="OUT", help=".usda/.usdc/.usdz"
    )
    source = parser.add_mutually_exclusive_group()
    source.add_argument(
        "--mask", type=nonempty_path, metavar="PNG", help="cut-out mask (white = character)"
    )
    source.add_argument(
        "--rect", type=rectangle, metavar="X,Y,W,H", help="rectangle around the character"
    )
    parser.add_argument(
        "--fg", type=nonempty_path, metavar="PNG", help="scribbles of certain foreground (white)"
    )
    parser.add_argument(
        "--bg", type=nonempty_path, metavar="PNG", help="scribbles of certain background (white)"
    )
    parser.add_argument(
        "--kind", choices=("auto", "drawing", "photo"), default="auto", help="picture kind"
    )
    parser.add_argument(
        "--parts", nargs="+", type=named_part, default=[], metavar="NAME=SRC",
        help="named parts (NAME=MASK.png or NAME=x,y,w,h): one contour loop each",
    )  # fmt: skip
    parser.add_argument(
        "--mask-out", type=nonempty_path, metavar="PNG", help="also write the cut-out matte here"
    )
    parser.add_argument(
        "--usdz", action="store_true", help="also package OUT (and its images) as OUT_STEM.usdz"
    )
    parser.add_argument(
        "--count",
        type=whole_number(8, 100_000),
        default=None,
        metavar="N",
        help="points per loop (default 512)",
    )
    parser.add_argument(
        "--max-side", type=whole_number(64, zero="no limit"), default=None, metavar="PX",
        help="longest side of the working resolution (default 2048; 0 = full size)",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from usdanim.app.cutout import prepare_picture, write_outputs
    from usdanim.fileio import check_not_input, check_readable
    from usdanim.image.contour import DEFAULT_COUNT
    from usdanim.image.io import DEFAULT_MAX_SIDE
    from usdanim.usd.stage import check_usd_suffix

    check_usd_suffix(args.output)
    inputs = [p for p in (args.picture, args.mask, args.fg, args.bg) if p]
    parts = args.parts
    inputs += [v for _, v in parts if isinstance(v, str)]
    for path in inputs:
        check_readable(path)
    check_not_input(args.output, inputs)
    if args.usdz:
        check_not_input(Path(args.output).with_suffix(".usdz"), inputs)
    if args.mask_out:
        check_not_input(args.mask_out, inputs)
    prepared = prepare_picture(
        args.picture,
        mask=args.mask,
        rect=args.rect,
        fg=args.fg,
        bg=args.bg,
        kind=args.kind,
        parts=parts,
        count=args.count or DEFAULT_COUNT,
        max_side=DEFAULT_MAX_SIDE if args.max_side is None else args.max_side,
    )
    files = write_outputs(prepared, args.output, source=args.picture, mask_out=args.mask_out)
    if args.usdz and files["stage"].suffix.lower() != ".usdz":
        from usdanim.usd.stage import package_usdz

        files["usdz"] = package_usdz(files["stage"], files["stage"].with_suffix(".usdz"))
    cut = prepared.cutout
    if cut.guessed:
        print(f"note: the cut-out is an automatic guess; check {files['overlay']}")
    if not args.quiet:
        loops = ", ".join(f"{lp.part} ({len(lp)} points)" for lp in prepared.loops)
        print(f"wrote {files['stage']}: cut-out by {cut.method} ({cut.kind}); loops: {loops}")
        for key in ("plate", "overlay", "mask", "usdz"):
            if key in files:
                print(f"wrote {files[key]}")
    return 0
