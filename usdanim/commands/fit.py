"""``usdanim fit``: fit a rigged template to the character in a picture (paper 4.1-4.5)."""

from __future__ import annotations

import argparse
import logging

NAME = "fit"
HELP = "fit a rigged template to the character in a picture: a textured UsdSkel character"
EXAMPLES = """\
  usdanim fit --image pic.png -o character.usda                 # built-in template
  usdanim fit --image pic.png --template tpl.usda -o character.usda --mask mask.png
  usdanim fit --image drawing.png --rect 40,20,300,560 --joints char_cfg.yaml -o c.usda
  usdanim fit --image photo.jpg --mask m.png --joints coco.json -o c.usda --usdz
  usdanim fit --image pic.png -o c.usda --correspondences c.json
  usdanim fit --from character.usda -o refit.usda               # after editing the record

Writes OUT (the character under /Character, the picture camera and plate under
/Picture, the fitting record under /Fit) and beside it OUT_STEM_texture.png,
OUT_STEM_plate.png and OUT_STEM_mask.png (the stage's assets), OUT_STEM_fit.png
(contour yellow, silhouette blue, correspondences red) and OUT_STEM_skeleton.png
(the skeleton before and after the fit); with --usdz also OUT_STEM.usdz.
--joints takes our JSON ({"joints": {"Head": [x, y], ...}}), an AnimatedDrawings
char_cfg.yaml or a COCO keypoints file; it poses the template to the picture.
--correspondences takes {"correspondences": [{"name": "headTop", "vertex": N,
"point": [x, y]}, ...]} (silhouette vertices and where they go on the outline).
--from re-runs the fit from a stage written by usdanim fit, reusing its contour,
camera and correspondences (usdanim:fit:anchors:points, which you may edit).
Pixel coordinates are the picture's, x right, y down, from its top-left corner."""

log = logging.getLogger("usdanim.commands.fit")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    start = parser.add_mutually_exclusive_group(required=True)
    start.add_argument("--image", metavar="PICTURE", help="PNG, JPEG, TIFF, EXR ... picture")
    start.add_argument(
        "--from",
        dest="from_stage",
        metavar="STAGE",
        help="re-run from a stage written by usdanim fit",
    )
    parser.add_argument("-o", "--output", required=True, metavar="OUT", help=".usda/.usdc/.usdz")
    parser.add_argument(
        "--template",
        metavar="FILE",
        help="rigged template (.usda/.usdc/.usdz/.gltf/.glb); default built-in",
    )
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--mask", metavar="PNG", help="cut-out mask (white = character)")
    source.add_argument("--rect", metavar="X,Y,W,H", help="rectangle around the character")
    parser.add_argument(
        "--kind", choices=("auto", "drawing", "photo"), default="auto", help="picture kind"
    )
    parser.add_argument(
        "--joints", metavar="FILE", help="2D joints: our JSON, char_cfg.yaml or COCO keypoints JSON"
    )
    parser.add_argument(
        "--correspondences",
        metavar="JSON",
        help="silhouette vertices and their places on the outline",
    )
    parser.add_argument("--usdz", action="store_true", help="also write OUT_STEM.usdz")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from usdanim.errors import InputError
    from usdanim.fileio import check_not_input, check_readable
    from usdanim.fit.run import fit_picture, refit, write_fitted
    from usdanim.image.cutout import parse_rect
    from usdanim.usd.stage import check_usd_suffix

    check_usd_suffix(args.output)
    folder = Path(args.output).parent
    if not folder.is_dir():  # before the fit, not after it
        raise InputError("output folder does not exist; create it first", path=folder)
    if args.from_stage is not None:
        extra = [
            f"--{n}" for n in ("template", "mask", "rect", "joints") if getattr(args, n) is not None
        ]
        if extra:
            raise InputError(
                f"{', '.join(extra)} cannot be used with --from: the stage's "
                "record is reused (fit from the picture to change them)"
            )
        inputs = [p for p in (args.from_stage, args.correspondences) if p]
    else:
        inputs = [
            p
            for p in (args.image, args.template, args.mask, args.joints, args.correspondences)
            if p
        ]
    for path in inputs:
        check_readable(path)
    check_not_input(args.output, inputs)
    if args.from_stage is not None:
        character = refit(args.from_stage, correspondences=args.correspondences)
    else:
        character = fit_picture(
            args.image,
            template=args.template,
            mask=args.mask,
            rect=None if args.rect is None else parse_rect(args.rect),
            kind=args.kind,
            joints=args.joints,
            correspondences=args.correspondences,
        )
    files = write_fitted(character, args.output, inputs=inputs, usdz=args.usdz)
    if not args.quiet:
        r = character.result
        print(
            f"wrote {files['stage']}: {r.posed.n_points} vertices, {r.posed.n_joints} joints, "
            f"{len(r.silhouette)} silhouette vertices, {len(r.anchors)} "
            f"{character.anchor_source} correspondences"
        )
        for key, path in files.items():
            if key != "stage":
                print(f"wrote {path}")
        if args.verbose:
            total = sum(s for _, s in character.timings)
            steps = ", ".join(f"{step} {s:.2f} s" for step, s in character.timings)
            print(f"time: {steps}; total {total:.2f} s")
    return 0
