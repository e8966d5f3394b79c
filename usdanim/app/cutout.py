"""The picture side end to end: read, cut out, trace loops, inpaint, place a camera.

:func:`prepare_picture` is what ``usdanim cutout`` runs and what the fitting
step can reuse; :func:`write_outputs` writes the stage, the plate beside it,
an overlay and optionally the matte. Everything is validated and computed
before the first file is written, so bad input leaves nothing behind.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usdanim.camera import PictureCamera
from usdanim.errors import InputError, naming
from usdanim.image.contour import DEFAULT_COUNT, ContourLoop, contour_loop
from usdanim.image.cutout import Cutout, check_mask, check_rect, cut_out
from usdanim.image.io import DEFAULT_MAX_SIDE, Picture, read_mask, read_picture

__all__ = [
    "PreparedPicture",
    "prepare_picture",
    "place_camera",
    "overlay_image",
    "write_outputs",
    "FIGURE_HEIGHT",
]

log = logging.getLogger(__name__)

#: World height (metres) the character's contour is given when no template sets the scale.
FIGURE_HEIGHT = 1.75


@dataclass(frozen=True)
class PreparedPicture:
    """A picture with its cut-out, loops, plate and camera (working resolution)."""

    picture: Picture
    cutout: Cutout
    loops: tuple[ContourLoop, ...]
    region: np.ndarray  # (H, W) bool: union of every cut-out (the plate's hole)
    plate: np.ndarray  # (H, W, 3) float32 sRGB
    camera: PictureCamera


def place_camera(
    size: tuple[int, int], loops: tuple[ContourLoop, ...], figure_height: float = FIGURE_HEIGHT
) -> PictureCamera:
    """A camera under which the loops' bounding box is ``figure_height`` metres tall,
    centred on x = 0 and standing on y = 0 (its lowest point on the ground)."""
    pts = np.vstack([loop.points for loop in loops])
    top, bottom = pts[:, 1].min(), pts[:, 1].max()
    s = figure_height / max(bottom - top, 1.0)
    mid_x = (pts[:, 0].min() + pts[:, 0].max()) / 2
    w, h = size
    return PictureCamera(w, h, s, (-(mid_x - w / 2) * s, (bottom - h / 2) * s))


def _checked_soft(matte: np.ndarray, what: str) -> np.ndarray:
    check_mask(matte >= 0.5, what)
    return matte


def prepare_picture(
    image: str | os.PathLike[str],
    *,
    mask: str | os.PathLike[str] | None = None,
    rect: tuple[int, int, int, int] | None = None,
    fg: str | os.PathLike[str] | None = None,
    bg: str | os.PathLike[str] | None = None,
    kind: str = "auto",
    parts: list[tuple[str, str | tuple[int, int, int, int]]] | None = None,
    count: int = DEFAULT_COUNT,
    max_side: int = DEFAULT_MAX_SIDE,
    figure_height: float = FIGURE_HEIGHT,
) -> PreparedPicture:
    """Cut a character out of a picture file and prepare everything the stage needs.

    ``rect`` and part rectangles are in the picture file's pixels (scaled to
    the working resolution here). With ``parts`` only, each part gives its own
    loop; with a main source (mask, rect, alpha or the automatic guess) too,
    its loop is called ``"body"``.
    """
    from usdanim.image.inpaint import inpaint_background

    if mask is not None and rect is not None:
        raise InputError("give either --mask or --rect, not both")
    pic = read_picture(image, max_side=max_side)
    size, orig = pic.size, pic.original_size

    def load(path, what: str, soft: bool = False) -> np.ndarray:
        return read_mask(path, size, original_size=orig, what=what, soft=soft)

    def scaled(r: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
        check_rect(r, orig)  # outside the picture file: an error in the user's own units
        x, y, w, h = (int(round(v * pic.scale)) for v in r)
        return check_rect((x, y, w, h), size)

    fg_mask = None if fg is None else load(fg, "--fg scribble mask")
    bg_mask = None if bg is None else load(bg, "--bg scribble mask")
    part_specs = list(parts or [])
    names = [n for n, _ in part_specs]
    if len(set(names)) != len(names):
        raise InputError(f"--parts: part names must be unique, got {names}")
    # read every part's mask before the (slow) cut-outs, so a bad file fails fast
    # (masks are read soft: an antialiased matte keeps its sub-pixel outline)
    loaded = [(n, load(v, f"mask of part {n!r}", True) if isinstance(v, str) else scaled(v))
              for n, v in part_specs]  # fmt: skip
    main_rect = None if rect is None else scaled(rect)
    main_mask = None
    if mask is not None:
        main_mask = load(mask, "mask", soft=True)
        check_mask(main_mask >= 0.5, path=mask)

    cutouts: list[tuple[str, Cutout]] = []
    with naming(image):  # the cut-out sees only pixels: its errors are about the picture
        if main_mask is not None or main_rect is not None or not part_specs:
            alpha = pic.alpha if main_mask is None else None
            cutouts.append(("body", cut_out(pic.rgb, mask=main_mask, alpha=alpha, rect=main_rect,
                                            fg=fg_mask, bg=bg_mask, kind=kind)))  # fmt: skip
        for name, value in loaded:
            if isinstance(value, tuple):
                cutouts.append((name, cut_out(pic.rgb, rect=value, kind=kind)))
            else:
                cutouts.append(
                    (name, cut_out(pic.rgb, mask=_checked_soft(value, f"mask of part {name!r}")))
                )
        loops = tuple(contour_loop(c.outline_source, count=count, part=n) for n, c in cutouts)
        for loop in loops:  # here, where the cut-out is made, not at every later tracing
            if loop.islands:
                log.warning(
                    "%s: %d island(s) apart from the main outline dropped (%d px in all; "
                    "the outline encloses %.0f px)",
                    loop.part, len(loop.islands), sum(loop.islands), loop.area,
                )  # fmt: skip
        region = np.logical_or.reduce([c.mask for _, c in cutouts])
        if region.all():
            raise InputError("the cut-out covers the whole picture: nothing is left as background")
    plate = inpaint_background(pic.rgb, region)
    camera = place_camera(size, loops, figure_height)
    first = cutouts[0][1]
    log.info(
        "cut-out by %s (%s): %d loop(s), %.1f %% of the picture",
        first.method,
        first.kind,
        len(loops),
        100 * region.mean(),
    )
    return PreparedPicture(pic, first, loops, region, plate, camera)


def overlay_image(prepared: PreparedPicture) -> np.ndarray:
    """(H, W, 3) uint8: the picture, its cut-out tinted, the loops drawn in yellow."""
    import cv2

    img = prepared.picture.to_uint8().astype(np.float32)
    tint = np.array([255.0, 220.0, 0.0])
    img[prepared.region] = 0.8 * img[prepared.region] + 0.2 * tint
    out = np.ascontiguousarray(np.round(img).astype(np.uint8))
    thickness = max(1, int(round(max(out.shape[:2]) / 400)))
    for loop in prepared.loops:
        pts = np.round((loop.points - 0.5) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pts], True, (255, 220, 0), thickness, cv2.LINE_AA, shift=4)
        start = tuple(int(v) for v in np.round(loop.points[0] - 0.5))
        cv2.circle(out, start, thickness + 2, (255, 60, 0), -1, cv2.LINE_AA)
    return out


def _relative(target: str | os.PathLike[str], stage_dir: Path) -> str:
    try:
        return Path(os.path.relpath(Path(target).resolve(), stage_dir.resolve())).as_posix()
    except ValueError:  # another drive on Windows
        return Path(target).resolve().as_posix()


def write_outputs(
    prepared: PreparedPicture,
    output: str | os.PathLike[str],
    *,
    source: str | os.PathLike[str],
    mask_out: str | os.PathLike[str] | None = None,
) -> dict[str, Path]:
    """Write ``output`` (the stage), ``<stem>_plate.png`` and ``<stem>_overlay.png``
    beside it, and the 8-bit matte to ``mask_out`` (at the picture file's size);
    returns what was written."""
    from usdanim.fileio import check_not_input
    from usdanim.image.io import write_image
    from usdanim.usd.picture import PictureRecord, write_picture_stage
    from usdanim.usd.stage import check_usd_suffix

    out = Path(output)
    check_usd_suffix(out)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise InputError("output folder does not exist; create it first", path=folder)
    files = {
        "stage": out,
        "plate": folder / f"{out.stem}_plate.png",
        "overlay": folder / f"{out.stem}_overlay.png",
    }
    if mask_out is not None:
        files["mask"] = Path(mask_out)
    check_not_input(out, [source])
    for path in list(files.values())[1:]:
        check_not_input(path, [source])
    pic, cut = prepared.picture, prepared.cutout
    record = PictureRecord(
        camera=prepared.camera,
        loops=prepared.loops,
        source=_relative(source, folder),
        mask=None if mask_out is None else _relative(mask_out, folder),
        plate=files["plate"].name,
        original_size=pic.original_size,
        working_scale=pic.scale,
        kind=cut.kind,
        method=cut.method,
        rect=cut.rect,
    )
    write_image(files["plate"], prepared.plate)
    write_image(files["overlay"], overlay_image(prepared))
    if mask_out is not None:  # at the picture file's size (usdanim fit --mask takes it)
        region = prepared.region
        if tuple(pic.original_size) != tuple(pic.size):
            import cv2

            region = cv2.resize(region.astype(np.float32), tuple(pic.original_size),
                                interpolation=cv2.INTER_LINEAR) >= 0.5  # fmt: skip
        write_image(files["mask"], region)
    write_picture_stage(record, out)
    return files
