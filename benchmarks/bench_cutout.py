"""Cut-out of a photo of a drawing on paper, with no hint (usdanim.image.paper via cut_out).

The photo is generated (usdanim.image.paper_sample): 3000x4000 (12 MP), a
wooden table, a textured sheet, an ink outline figure, a shadow gradient to
45 % of the light. The peer is the same photo reduced to 1 MP (866x1155,
INTER_AREA) cut out the same way in the same run: the paper path works at
about 1 MP and refines only the figure's box at full size, so the 12 MP cut-out
should cost at most about 3x the 1 MP one (the issue's bound), not 12x.
The ratio column is t(1 MP) / t(12 MP); 1/ratio is the slow-down.

Run: ``python tools/bench.py cutout`` (or ``python benchmarks/bench_cutout.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import best  # noqa: E402


def run() -> list[tuple[str, float, str | None, float | None, str]]:
    import cv2

    from usdanim.image.cutout import cut_out
    from usdanim.image.paper_sample import paper_photo

    big, truth = paper_photo()
    small = cv2.resize(big, (866, 1155), interpolation=cv2.INTER_AREA)
    cut = cut_out(big)
    iou = float(np.sum(cut.mask & truth) / np.sum(cut.mask | truth))
    t12 = best(lambda: cut_out(big), repeat=3)
    t1 = best(lambda: cut_out(small), repeat=3)
    note = (f"12 MP {t12 / t1:.2f}x the 1 MP time (bound 3x); IoU {iou:.4f} at 12 MP; "
            "includes the picture-kind check")  # fmt: skip
    return [("cut_out, 12 MP paper photo, no hint", t12, "same photo at 1 MP", t1, note)]


if __name__ == "__main__":
    for row in run():
        print(row)
