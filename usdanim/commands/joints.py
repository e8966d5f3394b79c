"""``usdanim joints``: find 2D joints from the character's shape; write our JSON and an overlay."""

from __future__ import annotations

import argparse
import logging

from usdanim.commands._types import add_cutout_hints, nonempty_path

NAME = "joints"
HELP = "find the character's 2D joints from its cut-out's shape: a joints JSON and an overlay"
EXAMPLES = """\
  usdanim joints drawing.png --mask mask.png -o joints.json
  usdanim joints pic.png --rect 40,20,300,560 -o joints.json
  usdanim fit --image drawing.png --mask mask.png --joints joints.json -o c.usda

Writes OUT ({"joints": {"Head": [x, y], ...}, "confidence": {"Head": 0.8, ...}} in the
picture's pixels, x right, y down from its top-left corner, joint names of the
template: the built-in one, or --template) and OUT_STEM_overlay.png beside it
(the cut-out's outline, the joints and bones; low-confidence joints hollow).
Move a joint by editing its [x, y] and pass the file to usdanim fit --joints.
The figure is taken as upright and facing the viewer: its left is on the
picture's right."""

log = logging.getLogger("usdanim.commands.joints")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "picture", type=nonempty_path, metavar="PICTURE", help="PNG, JPEG, TIFF, EXR ... picture"
    )
    parser.add_argument(
        "-o", "--output", required=True, type=nonempty_path, metavar="OUT", help="joints .json"
    )
    add_cutout_hints(parser)
    parser.add_argument(
        "--template",
        type=nonempty_path,
        metavar="FILE",
        help="template whose joint names and bones to use",
    )


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from usdanim.app.joints import found_joints, write_joints_files
    from usdanim.errors import InputError
    from usdanim.fileio import check_not_input, check_readable

    out = Path(args.output)
    if out.suffix.lower() != ".json":
        raise InputError("the joints file must end in .json", path=out)
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise InputError("output folder does not exist; create it first", path=out.parent)
    inputs = [p for p in (args.picture, args.mask, args.template) if p]
    for path in inputs:
        check_readable(path)
    overlay = out.with_name(f"{out.stem}_overlay.png")
    for path in (out, overlay):
        check_not_input(path, inputs)
    found = found_joints(
        args.picture, mask=args.mask, rect=args.rect, kind=args.kind, template=args.template
    )
    write_joints_files(found, out, overlay)
    if not args.quiet:
        low = [n for n, c in found.confidence.items() if c < 0.5]
        print(f"wrote {out}: {len(found.joints)} joints" + (
            f" (guessed, check them: {', '.join(low)})" if low else ""))  # fmt: skip
        print(f"wrote {overlay}")
    return 0
