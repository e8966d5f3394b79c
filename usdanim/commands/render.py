"""``usdanim render``: draw a USD stage with the simple raster into frames, MP4, GIF or a sheet."""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path

from usdanim.commands._types import (
    frame_range,
    image_size,
    nonempty_path,
    prim_path,
    whole_number,
)

NAME = "render"
HELP = "render a UsdSkel stage (through OpenUSD's skinning) to PNG/EXR frames, MP4, GIF or a sheet"
EXAMPLES = """\
  usdanim render walk.usda -o walk.mp4
  usdanim render walk.usda -o walk.gif --size 320x320 --frames 0:47:2
  usdanim render walk.usda -o frames/ --no-plate          # transparent PNG frames
  usdanim render walk.usda -o frames/ --frame-format exr  # linear half-float EXR frames
  usdanim render walk.usda -o sheet.png --contact-sheet 12 --view three-quarter --shadow
  usdanim render walk.usda -o still.png --frames 10 --view side

Camera: --camera PATH, else the stage's /Character/Picture/ShotCamera (authored
by 'usdanim animate' on a fitted character: the picture's camera widened to keep
the whole character in view through the whole take, the plate mirrored beyond
the picture), else /Character/Picture/Camera or the first camera, else --view
front. --frame picture looks through /Character/Picture/Camera instead: the
picture's own frame. Through a stage camera with a picture plate (a textured
card under /Character/Picture filling the view), the plate image is composited
directly behind the character; --no-plate leaves it out (transparent PNG/EXR,
grey MP4/GIF). Free views (--view front|side|back|three-quarter|orbit) frame the
character over all rendered frames and leave /Character/Picture out. Frames:
time codes a:b:step, inclusive (default: the stage's start to end time code,
step 1); MP4/GIF play at timeCodesPerSecond / step.
Frames outside the stage's start to end time code are left out with a warning
(none inside: an error); a stage without a time range renders any time code.
Size: --size WxH, default the plate's size, else 512 on the longer side."""

log = logging.getLogger("usdanim.commands.render")

#: More frames than this is refused with a hint: 10,000 frames of the raster take about
#: 30 min at 0.2 s each on a two-core machine.
_MAX_FRAMES = 10_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from usdanim.render.views import VIEWS

    parser.add_argument(
        "stage", type=nonempty_path, metavar="STAGE", help="USD stage (.usda/.usdc/.usdz)"
    )
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        type=nonempty_path,
        metavar="OUT",
        help="out.mp4, out.gif, a folder (frames), out.png/.exr (one frame) or a sheet .png",
    )
    parser.add_argument(
        "--camera", type=prim_path, metavar="PATH", help="camera prim to look through"
    )
    parser.add_argument("--view", choices=VIEWS, help="a free camera instead of the stage's")
    parser.add_argument(
        "--frame",
        choices=("take", "picture"),
        default="take",
        help="through a fitted character's cameras: the whole take in view (default) "
        "or the picture's own frame",
    )
    parser.add_argument("--size", type=image_size, metavar="WxH", help="image size in pixels")
    parser.add_argument("--frames", type=frame_range, metavar="A:B:STEP", help="time codes")
    parser.add_argument(
        "--contact-sheet", type=whole_number(1), metavar="N", help="write N frames as one .png grid"
    )
    parser.add_argument("--shadow", action="store_true", help="a soft shadow on the ground")
    parser.add_argument("--no-plate", action="store_true", help="leave the picture plate out")
    parser.add_argument("--unlit", action="store_true", help="show colours without lighting")
    parser.add_argument(
        "--samples",
        type=whole_number(1),
        default=2,
        metavar="S",
        help="antialiasing: SxS (default 2)",
    )
    parser.add_argument(
        "--frame-format",
        choices=("png", "exr"),
        default="png",
        help="image format in a frames folder (default png)",
    )


def _output_kind(args) -> str:
    from usdanim.errors import InputError

    out = Path(args.output)
    suffix = out.suffix.lower()
    folder = args.output.endswith(("/", "\\")) or out.is_dir() or not suffix
    if args.contact_sheet:
        if suffix != ".png" or folder:
            raise InputError("--contact-sheet writes one .png; give -o sheet.png", path=out)
        return "sheet"
    if folder:
        return "folder"
    if suffix in (".mp4", ".gif"):
        return "movie"
    if suffix in (".png", ".exr"):
        return "image"
    raise InputError(
        f"unknown output type {suffix!r}; use .mp4, .gif, .png, .exr or a folder/", path=out
    )


def _within(frames: tuple[float, float | None, float], first: float, last: float, where: str):
    """``--frames`` (start, end or None, step) cut to the stage's time codes ``first``..``last``
    on the same grid of steps: InputError if none is inside, a warning if some are not."""
    from usdanim.errors import InputError

    start, given_end, step = frames
    end = last if given_end is None else given_end
    asked = f"{start:g}" + {None: ":", start: ""}.get(given_end, f":{end:g}")
    asked += "" if step == 1 else f":{step:g}"
    lo = start + max(0, math.ceil((first - start) / step - 1e-9)) * step
    hi = lo + math.floor((min(end, last) - lo) / step + 1e-9) * step
    if end < first or start > last or hi < lo:
        raise InputError(
            f"--frames {asked} lies outside the stage's time codes {first:g} to {last:g}; "
            "choose frames in that range",
            path=where,
        )
    if lo != start or min(end, last) != end:
        log.warning(
            "%s: --frames %s reaches beyond the stage's time codes %g to %g; rendering %g to %g",
            where, asked, first, last, lo, hi,
        )  # fmt: skip
    return lo, hi, step


def _times(args, stage) -> list[float]:
    from usdanim.errors import InputError
    from usdanim.usd.evaluate import time_range

    start, end, _ = time_range(stage)
    step = 1.0
    if args.frames is not None:
        if stage.HasAuthoredTimeCodeRange():
            start, end, step = _within(args.frames, start, end, args.stage)
        else:  # a still stage: every time code shows the same
            start, given_end, step = args.frames
            end = end if given_end is None else given_end
    count = int(math.floor((end - start) / step + 1e-9)) + 1
    if count < 1:
        raise InputError(f"no frames between {start:g} and {end:g}", path=args.stage)
    if count > _MAX_FRAMES and args.frames is None:
        raise InputError(
            f"the stage's time codes {start:g} to {end:g} make {count} frames, which would take "
            f"hours to render; choose them with --frames a:b[:step] (up to {_MAX_FRAMES})",
            path=args.stage,
        )
    if count > _MAX_FRAMES:
        raise InputError(
            f"--frames selects {count} frames, which would take hours; at most {_MAX_FRAMES} "
            "(use a larger step)",
            path=args.stage,
        )
    if count > 1000:
        log.info("rendering %d frames", count)
    return [start + i * step for i in range(count)]


def run(args: argparse.Namespace) -> int:

    from usdanim import progress
    from usdanim.errors import InputError
    from usdanim.fileio import check_not_input
    from usdanim.render import output
    from usdanim.usd.render_stage import RenderSession
    from usdanim.usd.stage import open_stage

    kind = _output_kind(args)
    check_not_input(args.output, [args.stage])
    if args.view and args.camera:
        raise InputError("give --camera or --view, not both")
    stage = open_stage(args.stage)
    times = _times(args, stage)
    if kind == "image" and len(times) > 1 and args.frames is not None:
        raise InputError(
            f"--frames selects {len(times)} frames but {args.output} holds one; "
            "write to a folder (-o frames/), a movie, or use --contact-sheet",
            path=args.output,
        )
    if kind == "image":
        times = times[:1]
    if kind == "sheet":
        times = [times[i] for i in output.sheet_indices(len(times), args.contact_sheet)]
    transparent = kind in ("image", "folder")
    session = RenderSession(
        stage,
        times,
        camera=args.camera,
        view=args.view,
        size=args.size,
        plate=not args.no_plate,
        shadow=args.shadow,
        lit=not args.unlit,
        samples=args.samples,
        transparent=transparent,
        frame=args.frame,
        source=args.stage,
    )
    check_not_input(args.output, session.inputs)  # e.g. the plate or a texture
    # frames drawn two at a time on two cores (session.frames); written in order
    frames = progress.progress(session.frames(times), total=len(times), desc="render")
    w, h = session.size
    fps = session.fps / (times[1] - times[0] if len(times) > 1 else 1.0)
    what = output.write_frames(args.output, kind, frames, fps=fps, stem=Path(args.stage).stem,
                               frame_suffix="." + args.frame_format)  # fmt: skip
    if not args.quiet:
        print(f"wrote {args.output}: {what}, {w}x{h}, camera {session.camera_label}")
    return 0
