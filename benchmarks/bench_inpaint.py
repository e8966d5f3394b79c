"""The background plate (usdanim.image.inpaint): grain kept, against Telea and xphoto shift-map.

The pictures are the tests' (tests/test_inpaint.py ``grainy_scene``): a
gradient with generated grain of random strength and size, the sample
figure over it with a dark antialiased ink outline, 240x360 px, so the true
background is known. On the mask grown by 4 px: the grain ratio (high-pass
energy, image minus its Gaussian of sigma 3 px, inside over that of a ring
outside; 1 is the surroundings' grain) and the low-frequency error (mean
absolute difference of the sigma-3 Gaussians of plate and truth), as
median over three pictures.

Rows (best of 2, seconds per picture, seeds 0-2):

- ``inpaint patch`` (ours, the default). Peer: ``cv2.inpaint`` Telea (the
  previous default; smooth).
- ``inpaint patch`` against OpenCV contrib's exemplar method,
  ``cv2.xphoto.inpaint`` with ``INPAINT_SHIFTMAP`` (one run each: it is slow).

Run: ``python tools/bench.py inpaint`` (or ``python benchmarks/bench_inpaint.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from _timing import best_with_result  # noqa: E402

SEEDS = (0, 1, 2)


def run():
    from test_inpaint import grain_and_error, grainy_scene

    from usdanim.image.inpaint import inpaint_background

    scenes = [grainy_scene(s) for s in SEEDS]
    stats, times = {}, {}
    for method, repeat in (("patch", 2), ("telea", 2), ("shiftmap", 1)):
        t_all, q = [], []
        for picture, bg, mask in scenes:
            t, plate = best_with_result(
                lambda p=picture, m=mask, k=method: inpaint_background(p, m, method=k), repeat
            )
            t_all.append(t)
            q.append(grain_and_error(plate, bg, mask))
        times[method] = float(np.median(t_all))
        stats[method] = np.median(np.array(q), axis=0)

    def note(k):
        return f"{k}: grain {stats[k][0]:.2f}, low-freq error {stats[k][1]:.4f}"

    return [
        ("inpaint patch 240x360", times["patch"], "cv2 Telea", times["telea"],
         f"{note('patch')}; {note('telea')}"),
        ("inpaint patch 240x360", times["patch"], "xphoto shift-map", times["shiftmap"],
         note("shiftmap")),
    ]  # fmt: skip


if __name__ == "__main__":
    for row in run():
        print(row)
