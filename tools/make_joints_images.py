"""Regenerate docs/joints_overlay.png: the no-joints path of the README.

Usage: ``python tools/make_joints_images.py``. Generates a phone photo of a
drawing on paper (usdanim.image.paper_sample, 1500x2000, EXIF-rotated, a shadow
across the sheet) and the sample figure with its arms along the body, runs
``usdanim cutout`` (no hint) then ``usdanim joints`` on each, and puts the two
joints overlays side by side, 1200 pixels wide.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

DOCS = Path(__file__).resolve().parent.parent / "docs"
WIDTH = 1200


def main() -> int:
    from usdanim.cli import main as usdanim
    from usdanim.image.io import read_picture, write_image
    from usdanim.image.paper_sample import paper_photo, write_rotated_jpeg
    from usdanim.image.sample import SampleParams, render_sample

    DOCS.mkdir(exist_ok=True)
    panels = []
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        img, _ = paper_photo(width=1500, height=2000)
        write_rotated_jpeg(t / "photo.jpg", img)
        s = render_sample(SampleParams(arm_angle=(80, 82), elbow_bend=(5, 5)))
        write_image(t / "sample.png", s.image)
        write_image(t / "sample_mask.png", s.mask)
        steps = [
            ["cutout", t / "photo.jpg", "-o", t / "cut.usda", "--mask-out", t / "photo_mask.png"],
            ["joints", t / "photo.jpg", "--mask", t / "photo_mask.png", "-o", t / "photo.json"],
            ["joints", t / "sample.png", "--mask", t / "sample_mask.png", "-o", t / "sample.json"],
        ]
        for argv in steps:
            print("usdanim", *map(str, argv))
            if usdanim([str(a) for a in argv]) != 0:
                return 1
        for name in ("photo", "sample"):
            panels.append(read_picture(t / f"{name}_overlay.png", max_side=0).rgb)
    h = max(p.shape[0] for p in panels)
    panels = [cv2.resize(p, (round(p.shape[1] * h / p.shape[0]), h)) for p in panels]
    strip = np.concatenate([panels[0], np.ones((h, 8, 3), np.float32), panels[1]], axis=1)
    size = (WIDTH, round(strip.shape[0] * WIDTH / strip.shape[1]))
    write_image(DOCS / "joints_overlay.png", cv2.resize(strip, size, interpolation=cv2.INTER_AREA))
    print(f"wrote {DOCS / 'joints_overlay.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
