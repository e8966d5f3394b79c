"""``usdanim blender-import``: a stage into a .blend, with Blender's importer bugs fixed."""

from __future__ import annotations

import argparse
import logging

from usdanim.commands._types import nonempty_path

NAME = "blender-import"
HELP = "import a USD stage into Blender (.blend) with the right fps and ortho camera scale"
EXAMPLES = """\
  usdanim blender-import walk.usdz -o walk.blend
  usdanim blender-import character.usda -o character.blend --python ~/bpy-env/bin/python

Blender's USD importer (5.0) plays every stage at 24 fps whatever its
timeCodesPerSecond says, and reads an orthographic camera's aperture ten times
too wide (it omits USD's tenths of a scene unit), so the picture camera sees the
character at 1 % of its frame. This imports the file with Blender's own importer
through --python (a Python with the bpy package, 'pip install bpy' on Python
3.11; or USDANIM_BLENDER_PYTHON), then sets the scene's fps and frame range and
each orthographic camera's scale from the stage as OpenUSD reads it, and saves
the .blend."""

log = logging.getLogger("usdanim.commands.blender_import")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "input", type=nonempty_path, metavar="STAGE", help="USD file (.usda, .usdc, .usd, .usdz)"
    )
    parser.add_argument(
        "-o", "--output", required=True, type=nonempty_path, metavar="OUT.blend", help=".blend file"
    )
    parser.add_argument(
        "--python",
        type=nonempty_path,
        metavar="PY",
        help="a Python interpreter that has bpy (default: $USDANIM_BLENDER_PYTHON)",
    )


def run(args: argparse.Namespace) -> int:
    from usdanim.blender.importer import blender_import

    fixes = blender_import(args.input, args.output, python=args.python)
    log.info("wrote %s (fps %s, cameras %s)", args.output, fixes["fps"], fixes["cameras"])
    return 0
