"""``usdanim fit``: fit a rigged template to the character in a picture (paper 4.1-4.5).

With ``--image DIR`` it fits every character in a folder (one level deep,
sorted by name) into ``-o OUTDIR/``: AnimatedDrawings subfolders
(``texture.png``, ``mask.png``, ``char_cfg.yaml``) and loose pictures with
optional ``<stem>_mask.png`` and ``<stem>_joints.json|yaml`` sidecars; see
:mod:`usdanim.app.fit_batch`.
"""

from __future__ import annotations

import argparse
import logging

from usdanim.commands._types import (
    add_arkit,
    add_cutout_hints,
    add_jobs,
    check_arkit,
    nonempty_path,
)

NAME = "fit"
HELP = "fit a rigged template to the character in a picture: a textured UsdSkel character"
EXAMPLES = """\
  usdanim fit --image pic.png -o character.usda                 # built-in template
  usdanim fit --image pic.png --template tpl.usda -o character.usda --mask mask.png
  usdanim fit --image drawing.png --rect 40,20,300,560 --joints char_cfg.yaml -o c.usda
  usdanim fit --image photo.jpg --mask m.png --joints coco.json -o c.usda --usdz
  usdanim fit --image pic.png -o c.usda --correspondences c.json
  usdanim fit --image pic.png --joints joints.json --shape flat -o flat.usda
  usdanim fit --from character.usda -o refit.usda               # after editing the record
  usdanim fit --image pictures/ -o characters/ --template tpl.usda --jobs 2

Writes OUT (the character under /Character, the picture camera and plate under
/Character/Picture, the fitting record on /Character/Fit) and beside it
OUT_STEM_texture.png, OUT_STEM_plate.png and OUT_STEM_mask.png (the stage's
assets), OUT_STEM_fit.png (contour yellow, silhouette blue, correspondences red)
and OUT_STEM_skeleton.png (the skeleton before and after the fit); with --usdz
also OUT_STEM.usdz.
--arkit makes each .usdz an AR Quick Look / ARKit package (see usdanim animate).
--joints takes our JSON ({"joints": {"Head": [x, y], ...}}), an AnimatedDrawings
char_cfg.yaml or a COCO keypoints file; it poses the template to the picture.
Before writing, the fit measures its own quality (contour IoU through the
camera, given-joint residual, fit distortion, tearing under a test walk; stored
under usdanim:fit:quality:*) and refuses with one line, writing nothing, a
character the template cannot represent (a four-legged figure on a two-legged
template, IoU far below the usual); --force writes it anyway with a warning.
The gate applies to --from and to every character of a folder too.
--weights fitted binds the mesh with bone heat computed on the fitted shape
instead of the template's weights.
--shape flat makes a flat character instead of the inflated body: the cut-out
triangulated in the picture plane, textured by the picture exactly, bound to the
same fitted skeleton by bone heat on the sheet; usdanim animate keeps its bones
in the picture plane and orders its limbs front to back as the motion does
(--weights, --correspondences are the body's and do not apply).
Without --joints they are found from the cut-out's shape (as usdanim joints
does; a note says so). With a COCO file of several people, --person ID picks
one by annotation id, else the one whose box lies under --rect.
--correspondences takes {"correspondences": [{"name": "headTop", "vertex": N,
"point": [x, y]}, ...]} (silhouette vertices and where they go on the outline).
--from re-runs the fit from a stage written by usdanim fit, reusing its contour,
camera and correspondences (usdanim:fit:anchors:points, which you may edit), and
binds as its record says (usdanim:fit:binding:*). Any template gets the output
binding and blend joints where its content allows them (docs/DESIGN.md).
Pixel coordinates are the picture's, x right, y down, from its top-left corner.

Folder mode (--image DIR, -o OUTDIR/, created if missing): every character in
DIR, one level deep, sorted by name - a subfolder holding texture.png, mask.png
and char_cfg.yaml (the AnimatedDrawings layout; named after the subfolder;
other subfolders are skipped), and each picture (.png .jpg .jpeg .tif .tiff
.exr, not named *_mask.*) with optional sidecars <stem>_mask.png (else the
automatic cut-out) and <stem>_joints.json or <stem>_joints.yaml (named after
its stem). Each is written as OUTDIR/<name>.<format> (--format, default usda)
with its side files, as one `usdanim fit --image ... -o OUTDIR/<name>.usda`
would. A character that fails is reported (one line) and writes nothing; the
others are still written; the exit code is then 1. --jobs N fits in N worker
processes (the same files whatever N)."""

log = logging.getLogger("usdanim.commands.fit")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    start = parser.add_mutually_exclusive_group(required=True)
    start.add_argument(
        "--image",
        type=nonempty_path,
        metavar="PICTURE",
        help="PNG, JPEG, TIFF, EXR ... picture, or a folder of characters",
    )
    start.add_argument(
        "--from",
        dest="from_stage",
        type=nonempty_path,
        metavar="STAGE",
        help="re-run from a stage written by usdanim fit",
    )
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        type=nonempty_path,
        metavar="OUT",
        help=".usda/.usdc/.usdz, or a folder with --image DIR",
    )
    parser.add_argument(
        "--template",
        type=nonempty_path,
        metavar="FILE",
        help="rigged template (.usda/.usdc/.usdz/.gltf/.glb); default built-in",
    )
    add_cutout_hints(parser)
    parser.add_argument(
        "--joints",
        type=nonempty_path,
        metavar="FILE",
        help="2D joints: our JSON, char_cfg.yaml or COCO keypoints JSON",
    )
    parser.add_argument(
        "--person", type=int, metavar="ID",
        help="COCO joints: the person's annotation id (default: the one under --rect)",
    )  # fmt: skip
    parser.add_argument(
        "--correspondences",
        type=nonempty_path,
        metavar="JSON",
        help="silhouette vertices and their places on the outline",
    )
    parser.add_argument(
        "--shape",
        choices=("inflated", "flat"),
        default="inflated",
        help="inflated (default): the paper's 3D body; flat: the cut-out on a sheet in "
        "the picture plane, textured by the picture, bones kept in the plane by animate",
    )
    parser.add_argument(
        "--weights",
        choices=("template", "fitted"),
        default="template",
        help="skin weights: the template's (default, the paper) or bone heat on the fitted shape",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="write the character even when the quality gate refuses it (with a warning)",
    )
    parser.add_argument("--usdz", action="store_true", help="also write OUT_STEM.usdz")
    add_arkit(parser)
    parser.add_argument(
        "--format",
        choices=("usda", "usdc", "usdz"),
        help="stage format in folder mode (default usda)",
    )
    add_jobs(parser, "worker processes in folder mode (default 1)")


#: Options that describe one picture: refused in folder mode, with the sidecar to use.
_PER_PICTURE = (
    ("mask", "--mask", "<stem>_mask.png (mask.png in an AnimatedDrawings folder)"),
    ("rect", "--rect", None),
    ("joints", "--joints", "<stem>_joints.json or <stem>_joints.yaml (char_cfg.yaml)"),
    ("person", "--person", None),
    ("correspondences", "--correspondences", None),
)


def _run_folder(args: argparse.Namespace) -> int:
    """``--image DIR -o OUTDIR/``: every character of the folder (usdanim.app.fit_batch)."""
    from pathlib import Path

    from usdanim.app.batch import collect, report_failures
    from usdanim.app.fit_batch import fit_many, plan_fit_batch
    from usdanim.errors import InputError
    from usdanim.fileio import check_readable, output_folder

    given = [(flag, sidecar) for attr, flag, sidecar in _PER_PICTURE if getattr(args, attr)]
    if given:
        flags = ", ".join(flag for flag, _ in given)
        sidecars = "; ".join(f"{flag}: {s}" for flag, s in given if s)
        raise InputError(
            f"{flags} describe one picture and cannot be used with a folder of pictures; "
            "put a sidecar beside each picture instead"
            + (f" ({sidecars})" if sidecars else "")
            + ", or fit the pictures one by one"
        )
    if args.template is not None:
        check_readable(args.template, "template")
    out = Path(args.output)
    plan = plan_fit_batch(args.image, out, "." + (args.format or "usda"))
    pending = fit_many(plan, args.template, kind=args.kind, usdz=args.usdz, jobs=args.jobs,
                       force=args.force, weights=args.weights, shape=args.shape)  # fmt: skip

    def done(result) -> None:
        log.info("wrote %s: %s", result.output, result.summary)

    # made only once the plan and template are good; removed again if a signal stops the
    # run before a character is written
    with output_folder(out):
        results = collect(pending, total=len(plan), desc=NAME, order=lambda r: r.index,
                          done=done)  # fmt: skip
    if args.arkit:
        from usdanim.usd.arkit import make_arkit_packages

        make_arkit_packages(p for r in results if r.error is None for _, p in r.files)
    status = report_failures(results, NAME)
    if not args.quiet:
        fitted = sum(r.error is None for r in results)
        print(f"fitted {fitted} of {len(plan)} characters -> {out}")
    return status


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from usdanim.app.fit_run import fit_picture, refit, write_fitted
    from usdanim.errors import InputError
    from usdanim.fileio import check_not_input, check_readable
    from usdanim.usd.stage import check_usd_suffix

    check_arkit(args, folder_usdz=args.format == "usdz")
    if args.image is not None and Path(args.image).is_dir():
        return _run_folder(args)
    if args.from_stage is not None and Path(args.from_stage).is_dir():
        raise InputError(
            "--from re-runs one stage written by usdanim fit, not a folder; "
            "to fit a folder of pictures use --image DIR -o OUTDIR/",
            path=args.from_stage,
        )
    if args.format is not None:
        raise InputError(
            "--format is for a folder of pictures (--image DIR); with one picture "
            "the suffix of -o chooses the format"
        )
    check_usd_suffix(args.output)
    folder = Path(args.output).parent
    if not folder.is_dir():  # before the fit, not after it
        raise InputError("output folder does not exist; create it first", path=folder)
    if args.from_stage is not None and args.shape != "inflated":
        raise InputError("--shape cannot be used with --from: the stage's record is reused")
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
            rect=args.rect,
            kind=args.kind,
            joints=args.joints,
            correspondences=args.correspondences,
            weights=args.weights,
            person=args.person,
            shape=args.shape,
        )
    if character.refusal is not None:  # the quality gate, for a fit and a refit alike
        where = args.from_stage if args.from_stage is not None else args.image
        if not args.force:
            raise InputError(character.refusal, path=where)
        log.warning("%s: written anyway (--force): %s", where, character.refusal)
    files = write_fitted(character, args.output, inputs=inputs, usdz=args.usdz)
    if args.arkit:
        from usdanim.usd.arkit import make_arkit_packages

        make_arkit_packages(files.values())
    if not args.quiet:
        from usdanim.fit.body.pipeline import BodyFit

        r = character.fit
        if isinstance(r, BodyFit):
            print(
                f"wrote {files['stage']}: {r.posed.n_points} vertices, {r.posed.n_joints} "
                f"joints, {len(r.silhouette)} silhouette vertices, {len(r.anchors)} "
                f"{r.anchor_source} correspondences"
            )
        else:
            print(
                f"wrote {files['stage']}: a flat character, {len(r.points)} vertices, "
                f"{len(r.mesh.faces)} triangles, {r.posed.n_joints} joints"
            )
        for key, path in files.items():
            if key != "stage":
                print(f"wrote {path}")
        if args.joints is None and args.from_stage is None:
            print(
                "note: no --joints given: the 2D joints were found from the cut-out's shape; "
                "see them with `usdanim joints`, correct and pass them back with --joints"
            )
        if args.verbose:
            total = sum(s for _, s in character.timings)
            steps = ", ".join(f"{step} {s:.2f} s" for step, s in character.timings)
            print(f"time: {steps}; total {total:.2f} s")
    return 0
