"""``usdanim export``: a fitted or animated character as glTF 2.0 (.glb or .gltf)."""

from __future__ import annotations

import argparse
import logging

from usdanim.commands._types import nonempty_path

NAME = "export"
HELP = "export a skinned character stage (fitted, template or animated) as glTF 2.0"
EXAMPLES = """\
  usdanim export walk.usda -o walk.glb
  usdanim export character.usda -o character.gltf

Writes the skinned mesh (positions, normals, UVs, the four strongest joint
influences of each point, normalised), the skeleton as joint nodes with their
inverse bind matrices, a PBR material with the texture embedded, and one
animation per motion (each 'motion' variant) sampled at the animation's time
samples, in seconds from the stage's start. A .gltf holds its buffer as a data
URI (one self-contained file). A point cache (animate --bake-points) is refused:
it has no skinning to export."""

log = logging.getLogger("usdanim.commands.export")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "input", type=nonempty_path, metavar="STAGE", help="USD file (.usda, .usdc, .usd, .usdz)"
    )
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        type=nonempty_path,
        metavar="OUT.glb",
        help="glTF file (.glb or .gltf)",
    )


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from usdanim.errors import InputError
    from usdanim.usd.gltf_export import export_gltf

    if Path(args.output).resolve() == Path(args.input).resolve():
        raise InputError(
            "the output would overwrite the input; choose another -o", path=args.output
        )
    export_gltf(args.input, args.output)
    return 0
