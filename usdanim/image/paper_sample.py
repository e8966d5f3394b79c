"""A generated phone photo of a figure drawn in ink on a sheet of paper, with exact truth.

The figure is the sample generator's (usdanim.image.sample), drawn as an ink
outline: the stroke is where the exact distance to the figure's outline is
under half the pen width, plus a few strokes inside (eyes, a belt). The truth
mask is the figure grown by the stroke's outer half (what an artist would cut
round). The sheet (off-white, fibre texture) lies on a wooden table; a shadow
gradient darkens the picture towards one corner (to 45 % of the light); then
sensor noise. The file is stored rotated 90 degrees with the EXIF Orientation
that turns it upright (6: rotate 90 clockwise to display).
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["paper_photo", "write_rotated_jpeg"]


def paper_photo(
    width: int = 3000, height: int = 4000, seed: int = 0, pen: float = 0.003
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) float32 upright sRGB photo and its (H, W) bool truth mask (pixels,
    y down); ``pen`` is the stroke width as a fraction of the height."""
    from usdanim.image.sample import SampleParams, figure_sdf

    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    # the table: brown wood with grain
    grain = 0.06 * np.sin(xx / width * 40 + 3 * np.sin(yy / height * 7)) + 0.03 * np.sin(
        yy / height * 300 + xx / width * 5
    )
    img = np.empty((height, width, 3), np.float32)
    for c, base in enumerate((0.55, 0.36, 0.20)):
        img[..., c] = base * (1 + grain)
    # the sheet, a little rotated, with a soft contact shadow
    cx, cy, sw, sh, ang = width * 0.5, height * 0.5, width * 0.7, height * 0.78, np.radians(3)
    u = (xx - cx) * np.cos(ang) + (yy - cy) * np.sin(ang)
    v = -(xx - cx) * np.sin(ang) + (yy - cy) * np.cos(ang)
    out = np.maximum(np.abs(u) - sw / 2, np.abs(v) - sh / 2)  # > 0 outside the sheet
    img *= (1 - 0.35 * np.exp(-np.maximum(out, 0) / (0.01 * width)) * (out > 0))[..., None]
    fibre: np.ndarray = rng.normal(0, 1, (height // 8 + 1, width // 8 + 1)).astype(np.float32)
    import cv2

    fibre = cv2.resize(cv2.GaussianBlur(fibre, (0, 0), 1.0), (width, height))
    paper = np.array([0.93, 0.92, 0.88], np.float32) * (1 + 0.02 * fibre)[..., None]
    img = np.where((out <= 0)[..., None], paper, img)
    # the figure, inside the sheet: its exact distance field on a 4x coarser grid,
    # bilinearly interpolated (the drawing and the truth both come from that field)
    fw, fh = int(sw * 0.9), int(sh * 0.9)
    x0, y0 = int(cx - fw / 2), int(cy - fh / 2)
    params = SampleParams(width=fw, height=fh, figure_height=0.85, arm_angle=(50, 58))
    q = 4
    gy, gx = np.mgrid[0 : fh // q + 2, 0 : fw // q + 2].astype(np.float64) * q
    coarse = figure_sdf(params, np.stack([gx, gy], axis=-1)).astype(np.float32)
    sy, sx = np.mgrid[0:fh, 0:fw].astype(np.float32) + 0.5
    d = cv2.remap(coarse, sx / q, sy / q, cv2.INTER_LINEAR)
    half = pen * height / 2
    truth = np.zeros((height, width), bool)
    truth[y0 : y0 + fh, x0 : x0 + fw] = d < half
    stroke = np.clip(half + 0.5 - np.abs(d), 0, 1)
    # strokes inside: two eyes and a belt (figure space: heights from the soles)
    scale = params.figure_height * fh
    sole = (fh + scale) / 2
    for ex in (-0.018, 0.018):
        r = np.hypot(sx - (fw / 2 + ex * scale), sy - (sole - 0.937 * scale))
        stroke = np.maximum(stroke, np.clip(half + 0.5 - np.abs(r - 0.006 * scale), 0, 1))
    belt = (np.abs(sy - (sole - 0.56 * scale)) < half) & (d < -half)
    stroke = np.maximum(stroke, belt.astype(np.float32))
    ink = np.array([0.10, 0.10, 0.35], np.float32)
    sub = img[y0 : y0 + fh, x0 : x0 + fw]
    img[y0 : y0 + fh, x0 : x0 + fw] = sub * (1 - stroke[..., None]) + ink * stroke[..., None]
    # the shadow gradient: light falls to 45 % towards the lower right
    t = np.clip((xx / width + yy / height - 0.7) / 0.9, 0, 1)
    img *= (1 - 0.55 * t * t * (3 - 2 * t))[..., None]
    img += rng.normal(0, 0.01, img.shape).astype(np.float32)
    return np.clip(img, 0, 1).astype(np.float32), truth


def write_rotated_jpeg(path: str | os.PathLike[str], upright: np.ndarray) -> None:
    """Store ``upright`` turned 90 degrees counter-clockwise, EXIF Orientation 6."""
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    stored = np.ascontiguousarray(np.rot90(upright, k=1))
    spec = oiio.ImageSpec(stored.shape[1], stored.shape[0], 3, oiio.UINT8)
    spec.attribute("Orientation", 6)
    spec.attribute("Compression", "jpeg:92")
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise OSError(f"{path}: {oiio.geterror()}")
    out.open(str(path), spec)
    out.write_image(np.round(stored * 255).astype(np.uint8))
    out.close()
