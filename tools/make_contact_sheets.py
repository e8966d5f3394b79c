"""Front, side, back and three-quarter contact sheets of the fitted real pictures, for docs/.

Usage::

    python tools/make_contact_sheets.py                 # every picture, into docs/
    python tools/make_contact_sheets.py ad_char1 -o /tmp/sheets

Each picture of ../shared/data/pictures (USDANIM_SHARED_DATA overrides it)
with a mask and 2D joints is fitted by ``usdanim fit`` with the built-in
template (samples/template.usda) in a temporary folder, and its character
is rendered (the raster, lit, the pose it has in the picture) from the four
free views into ``docs/sheet_<name>.png``: the picture's own camera first,
then front, side, back and three-quarter. The COCO skier's mask is its
person's polygon, rasterised. Nothing is downloaded; nothing of
../shared/data is copied into the repository but these renders.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("USDANIM_SHARED_DATA", REPO.parent / "shared" / "data"))
TEMPLATE = REPO / "samples" / "template.usda"
VIEWS = ("front", "side", "back", "three-quarter")
SIZE = (384, 512)


def _coco_mask(folder: Path, out: Path) -> tuple[Path, Path, str]:
    import cv2

    data = json.loads((folder / "test_coco.json").read_text())
    image = next(im for im in data["images"] if im["file_name"] == "000000000785.jpg")
    person = next(a for a in data["annotations"] if a["image_id"] == image["id"])
    mask = np.zeros((image["height"], image["width"]), np.uint8)
    for poly in person["segmentation"]:
        pts = np.round(np.asarray(poly).reshape(-1, 2) * 16).astype(np.int32)
        cv2.fillPoly(mask, [pts], 255, shift=4)
    cv2.imwrite(str(out), mask)
    return folder / "000000000785.jpg", folder / "test_coco.json", "000000000785.jpg"


def cases() -> dict[str, tuple[Path, Path | None, Path]]:
    """name -> (picture, mask or None for COCO's polygon, joints)."""
    found = {}
    pictures = SHARED / "pictures"
    for name in ("ad_char1", "ad_char2"):
        folder = pictures / name
        if (folder / "char_cfg.yaml").is_file():
            found[name] = (folder / "texture.png", folder / "mask.png", folder / "char_cfg.yaml")
    coco = pictures / "coco_000000000785"
    if (coco / "test_coco.json").is_file():
        found["coco_785"] = (coco / "000000000785.jpg", None, coco / "test_coco.json")
    return found


def sheet(name: str, picture: Path, mask: Path | None, joints: Path, out: Path) -> Path:
    from usdanim.cli import main
    from usdanim.render import output
    from usdanim.usd.render_stage import RenderSession
    from usdanim.usd.stage import open_stage

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if mask is None:
            mask = folder / "mask.png"
            _coco_mask(picture.parent, mask)
        stage_path = folder / "character.usda"
        argv = ["fit", "--image", picture, "--mask", mask, "--joints", joints,
                "--template", TEMPLATE, "-o", stage_path, "-q"]  # fmt: skip
        if main([str(a) for a in argv]) != 0:
            raise SystemExit(f"make_contact_sheets: error: fitting {name} failed")
        stage = open_stage(stage_path)
        frames, labels = [], []
        session = RenderSession(stage, None, transparent=False, samples=2)
        frames.append(_fit(session.render(session.times[0]), SIZE))
        labels.append("picture camera")
        for view in VIEWS:
            session = RenderSession(stage, None, view=view, size=SIZE, transparent=False)
            frames.append(session.render(session.times[0]))
            labels.append(view)
        target = out / f"sheet_{name}.png"
        output.contact_sheet(target, frames, labels, max_width=3 * SIZE[0])
    return target


def _fit(rgba: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``rgba`` scaled to fit inside ``size`` (width, height) and centred on transparency."""
    import cv2

    w, h = size
    k = min(w / rgba.shape[1], h / rgba.shape[0])
    small = cv2.resize(rgba, (max(1, round(rgba.shape[1] * k)), max(1, round(rgba.shape[0] * k))),
                       interpolation=cv2.INTER_AREA)  # fmt: skip
    canvas = np.zeros((h, w, 4), np.float32)
    y0, x0 = (h - small.shape[0]) // 2, (w - small.shape[1]) // 2
    canvas[y0 : y0 + small.shape[0], x0 : x0 + small.shape[1]] = small
    return canvas


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="pictures to do (default: all)")
    parser.add_argument("-o", "--output", type=Path, default=REPO / "docs")
    args = parser.parse_args(argv)
    if not SHARED.is_dir():
        print(f"make_contact_sheets: error: {SHARED}: no shared data", file=sys.stderr)
        return 1
    todo = cases()
    for name in args.names or list(todo):
        if name not in todo:
            print(f"make_contact_sheets: error: no picture {name!r} ({', '.join(todo)})",
                  file=sys.stderr)  # fmt: skip
            return 1
        print(f"wrote {sheet(name, *todo[name], args.output)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
