"""``usdanim demo``: the whole pipeline on built-in inputs, every stage timed.

Built-in template → built-in sample picture → cut-out (GrabCut from a
rectangle) → fit (paper 4.1–4.5) → a built-in walk → retarget and bake →
render through the picture's camera. Nothing is downloaded: the template,
the picture and the motion are all made by our own code
(:mod:`usdanim.template.builtin`, :mod:`usdanim.image.sample`,
:mod:`usdanim.motion.walk`).

Outputs in the demo folder:

==========================  ===================================================
``template.usda``           the built-in template (UsdSkel, T pose)
``picture.png``             the sample picture (+ ``picture_mask.png``, its exact
                            mask, and ``picture_joints.json``, its 2D joints)
``character.usda``          the fitted, textured character standing in its picture
                            (+ texture, plate, mask and the overlays
                            ``character_fit.png`` (paper Figure 2) and
                            ``character_skeleton.png`` (Figure 4))
``walk.bvh``                the built-in walk
``walk.usda``, ``walk.usdz`` the character playing the walk (SkelAnimation)
``walk.mp4``, ``walk.gif``  the walk rendered over the inpainted picture
``walk_sheet.png``          a contact sheet of 8 frames
==========================  ===================================================
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["DemoResult", "run_demo", "DEMO_FILES"]

log = logging.getLogger(__name__)

# Role → file name inside the demo folder (the stage's own side files are named by fit/animate).
DEMO_FILES = {
    "template": "template.usda",
    "picture": "picture.png",
    "picture_mask": "picture_mask.png",
    "picture_joints": "picture_joints.json",
    "character": "character.usda",
    "motion": "walk.bvh",
    "animated": "walk.usda",
    "usdz": "walk.usdz",
    "mp4": "walk.mp4",
    "gif": "walk.gif",
    "sheet": "walk_sheet.png",
}

SHEET_FRAMES = 8
GIF_SCALE = 0.5


@dataclass(frozen=True)
class DemoResult:
    """What the demo wrote and how long each stage took.

    Attributes
    ----------
    folder : Path
    files : dict of role → Path
        Every file written (see the module table), including the fit's side files.
    timings : tuple of (stage, seconds)
    errors : int
        Validation errors found in the written stages (0 expected).
    """

    folder: Path
    files: dict[str, Path] = field(default_factory=dict)
    timings: tuple[tuple[str, float], ...] = ()
    errors: int = 0


def _sample_rect(mask: np.ndarray, grow: float = 0.05) -> tuple[int, int, int, int]:
    """The mask's bounding box grown by ``grow`` of its size each side, clipped: x, y, w, h."""
    ys, xs = np.nonzero(mask)
    x0, x1, y0, y1 = xs.min(), xs.max() + 1, ys.min(), ys.max() + 1
    gx, gy = int(round(grow * (x1 - x0))), int(round(grow * (y1 - y0)))
    h, w = mask.shape
    x0, y0 = max(0, x0 - gx), max(0, y0 - gy)
    x1, y1 = min(w, x1 + gx), min(h, y1 + gy)
    return int(x0), int(y0), int(x1 - x0), int(y1 - y0)


def run_demo(
    folder: str | os.PathLike[str],
    *,
    report: Callable[[str], None] | None = None,
) -> DemoResult:
    """Run the whole pipeline into ``folder`` (created if missing).

    ``report`` receives one line per finished stage (its time and outputs);
    the CLI prints them. Returns the files written and the stage timings.
    """
    from usdanim.app.animate import AnimateOptions, animate
    from usdanim.app.fit_run import builtin, fit_picture, write_fitted
    from usdanim.bvh import motion_to_bvh, write_bvh
    from usdanim.fileio import transaction
    from usdanim.image.sample import render_sample
    from usdanim.motion.walk import walk
    from usdanim.progress import progress
    from usdanim.render import output
    from usdanim.template.shipped import data_is_current
    from usdanim.usd.render_stage import RenderSession
    from usdanim.usd.stage import open_stage
    from usdanim.usd.template_io import write_template_stage
    from usdanim.usd.validate import errors_only, validate_file

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    path = {role: out / name for role, name in DEMO_FILES.items()}
    files: dict[str, Path] = {}
    timings: list[tuple[str, float]] = []
    say = report or (lambda line: None)

    def done(stage: str, t0: float, *written: Path) -> None:
        seconds = time.perf_counter() - t0
        timings.append((stage, seconds))
        names = ", ".join(p.name for p in written)
        say(f"{stage:<34s} {seconds:6.2f} s   {names}")

    t0 = time.perf_counter()
    shipped = data_is_current()  # else builtin() builds it (bone heat; it warns)
    template = builtin()
    with transaction():  # each stage's files go into place before the next reads them
        write_template_stage(template, path["template"])
    files["template"] = path["template"]
    done(f"template (built-in, {'shipped data' if shipped else 'rebuilt'})", t0, path["template"])

    t0 = time.perf_counter()
    sample = render_sample()
    with transaction():
        sample.save(path["picture"], path["picture_mask"], path["picture_joints"])
    for role in ("picture", "picture_mask", "picture_joints"):
        files[role] = path[role]
    done("sample picture", t0, path["picture"], path["picture_mask"], path["picture_joints"])

    t0 = time.perf_counter()
    character = fit_picture(
        path["picture"],
        template=template,
        rect=_sample_rect(sample.mask),
        joints=path["picture_joints"],
    )
    written = write_fitted(character, path["character"])
    files.update({f"character_{k}" if k != "stage" else "character": v for k, v in written.items()})
    steps = ", ".join(f"{step} {s:.2f} s" for step, s in character.timings)
    done("cut-out and fit (4.1-4.5)", t0, *written.values())
    say(f"{'':<34s}          ({steps})")

    t0 = time.perf_counter()
    motion = walk(units="cm")
    with transaction():
        write_bvh(motion_to_bvh(motion), path["motion"], precision=4)
    files["motion"] = path["motion"]
    done("walk motion (procedural BVH)", t0, path["motion"])

    t0 = time.perf_counter()
    with transaction():
        result = animate(
            path["character"], [path["motion"]], path["animated"], AnimateOptions(), usdz=True
        )
    files["animated"], files["usdz"] = result.outputs[0], result.outputs[1]
    done("retarget and bake (SkelAnimation)", t0, *result.outputs)

    t0 = time.perf_counter()
    stage = open_stage(path["animated"])
    start, end = int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode())
    times = [float(t) for t in range(start, end + 1)]
    session = RenderSession(stage, times, transparent=False, source=str(path["animated"]))
    sheet_pick = set(output.sheet_indices(len(times), SHEET_FRAMES))
    sheet: list[tuple[float, np.ndarray]] = []
    import cv2

    w, h = session.size
    gif_size = (max(1, int(w * GIF_SCALE)), max(1, int(h * GIF_SCALE)))
    with (
        output.MovieWriter(path["mp4"], session.fps) as mp4,
        output.MovieWriter(path["gif"], session.fps) as gif,
    ):
        drawn = session.frames(times)  # two at a time (usdanim.usd.render_stage)
        for i, (t, rgba) in enumerate(progress(drawn, total=len(times), desc="render")):
            mp4.write(rgba)
            gif.write(cv2.resize(rgba, gif_size, interpolation=cv2.INTER_AREA))
            if i in sheet_pick:
                sheet.append((t, rgba))
    output.contact_sheet(path["sheet"], [f for _, f in sheet], [f"{t:g}" for t, _ in sheet])
    for role in ("mp4", "gif", "sheet"):
        files[role] = path[role]
    done(f"render {len(times)} frames {w}x{h}", t0, path["mp4"], path["gif"], path["sheet"])

    t0 = time.perf_counter()
    errors = 0
    for role in ("template", "character", "animated", "usdz"):
        found = errors_only(validate_file(files[role]))
        for finding in found:
            log.error("%s: %s", files[role], finding.message)
        errors += len(found)
    done(f"validate 4 stages: {errors} error(s)", t0)
    return DemoResult(out, files, tuple(timings), errors)
