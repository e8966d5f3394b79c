"""``usdanim demo``: the whole pipeline on the built-in sample, no arguments needed."""

from __future__ import annotations

import argparse

from usdanim.commands._types import nonempty_path

NAME = "demo"
HELP = "run the whole pipeline on the built-in template, sample picture and walk"
EXAMPLES = """\
  usdanim demo
  usdanim demo -o /tmp/usdanim_demo

Built-in template -> built-in sample picture -> cut-out (GrabCut) -> fit (paper
4.1-4.5) -> built-in walk -> retarget and bake -> render over the inpainted
picture. Prints each stage's time and outputs: the fitted stage
(character.usda), the animated stage (walk.usda) and its walk.usdz, the fit
overlays (character_fit.png, character_skeleton.png), a contact sheet
(walk_sheet.png), walk.mp4 and walk.gif. Exits 1 if a written stage fails
validation.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-o",
        "--output",
        default="usdanim_demo",
        type=nonempty_path,
        metavar="DIR",
        help="folder for the outputs (default ./usdanim_demo, created if missing)",
    )


def run(args: argparse.Namespace) -> int:
    from usdanim.app.demo import run_demo

    say = (lambda line: None) if args.quiet else print
    say(f"usdanim demo -> {args.output}/")
    result = run_demo(args.output, report=say)
    total = sum(s for _, s in result.timings)
    say(f"{'total':<34s} {total:6.2f} s")
    if not args.quiet:
        print("open in usdview:  usdview " + str(result.files["animated"]))
        print(
            "look at:          "
            + ", ".join(str(result.files[k]) for k in ("sheet", "character_overlay", "mp4", "gif"))
        )
    return 1 if result.errors else 0
