"""Regenerate the pictures the README shows (docs/*.png) from a fresh ``usdanim demo`` run.

Usage: ``python tools/make_readme_images.py``. Writes ``docs/demo_fit.png`` (the
picture, the fit overlay of paper Figure 2 and the skeleton before/after of
Figure 4) and ``docs/demo_walk.png`` (six frames of the animated character in its
picture), each scaled to 1200 pixels wide.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

DOCS = Path(__file__).resolve().parent.parent / "docs"
WIDTH = 1200


def _read(path: Path) -> np.ndarray:
    from usdanim.image.io import read_picture

    return read_picture(path, max_side=0).rgb


def _strip(images: list[np.ndarray], gap: int = 8) -> np.ndarray:
    h = max(i.shape[0] for i in images)
    padded = [
        np.pad(i, ((0, h - i.shape[0]), (0, gap), (0, 0)), constant_values=1.0) for i in images
    ]
    strip = np.concatenate(padded, axis=1)[:, :-gap]
    scale = WIDTH / strip.shape[1]
    size = (WIDTH, int(round(strip.shape[0] * scale)))
    return cv2.resize(strip, size, interpolation=cv2.INTER_AREA)


def main() -> int:
    from usdanim.app.demo import run_demo
    from usdanim.image.io import write_image
    from usdanim.render.output import to_srgb8
    from usdanim.usd.render_stage import RenderSession
    from usdanim.usd.stage import open_stage

    DOCS.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        result = run_demo(tmp, report=print)
        f = result.files
        fit = [_read(f["picture"]), _read(f["character_overlay"]), _read(f["character_skeleton"])]
        write_image(DOCS / "demo_fit.png", _strip(fit))
        stage = open_stage(f["animated"])
        times = [float(t) for t in np.linspace(0, stage.GetEndTimeCode(), 6).round()]
        session = RenderSession(stage, times, transparent=False, source=str(f["animated"]))
        frames = [to_srgb8(session.render(t)).astype(np.float32) / 255.0 for t in times]
        write_image(DOCS / "demo_walk.png", _strip(frames))
    print(f"wrote {DOCS / 'demo_fit.png'} and {DOCS / 'demo_walk.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
