"""How much of the picture's look a fitted character keeps in motion (issue 23's measure).

    python tools/eval_looks.py PICTURE [--mask M] [--joints J] --bvh B [--bvh B2 ...]
                               [--every 4] [--sheet looks.png] [--shape inflated]

Fits the picture (``usdanim fit`` in process, the built-in template unless
``--template``), animates it with each capture, renders every ``--every``-th frame
unlit with no plate through the take's own camera and from three-quarter, and measures
each frame's palette distance to the picture (:mod:`usdanim.image.palette`: the picture's
cut-out in 6 colours, the total variation distance of the colour shares among the
character's pixels; 0 = the picture's shares). Prints, per capture and view, the median
and worst frame, and the worst measured frame's share of edges past 2x or under 0.5x
their bind length as OpenUSD skins the take (:func:`usdanim.fit.quality.edge_stretch`).
A first row measures the fitted character at rest through the picture's own camera
(where it should be the picture).
``--sheet`` writes a contact sheet: the picture and the character at rest, then rows of
frames through the take's camera and from three-quarter.
"""

from __future__ import annotations

import argparse
import inspect
import sys
import tempfile
from pathlib import Path

import numpy as np

VIEWS = ("take", "three-quarter")


def _frames(stage, times, view: str, size: int):
    """(T, H, W, 4) straight-alpha sRGB frames of ``stage`` at ``times``, unlit, no plate."""
    from usdanim.render.color import linear_to_srgb8, unpremultiply
    from usdanim.usd.render_stage import RenderSession

    if view in ("take", "picture"):
        session = RenderSession(stage, times, frame=view, plate=False, lit=False, samples=1)
    else:
        session = RenderSession(stage, times, view=view, size=(size, size), plate=False,
                                lit=False, samples=1)  # fmt: skip
    out = []
    for t in times:
        rgba = unpremultiply(session.render(t))
        rgb = linear_to_srgb8(rgba[..., :3]).astype(np.float32) / 255.0
        out.append(np.concatenate([rgb, rgba[..., 3:]], axis=-1))
    return out


def _take_stretch(stage, times, edges: np.ndarray) -> float:
    """Worst share of torn edges (:func:`usdanim.fit.quality.edge_stretch`) over ``times``
    of the take as OpenUSD skins it (UsdSkel's skinning query of the Body)."""
    from pxr import Usd, UsdGeom, UsdSkel

    from usdanim import names
    from usdanim.fit.quality import edge_stretch

    body = stage.GetPrimAtPath(f"{names.CHARACTER_PATH}/{names.BODY_NAME}")
    cache = UsdSkel.Cache()
    cache.Populate(UsdSkel.Root(stage.GetPrimAtPath(names.CHARACTER_PATH)),
                   Usd.PrimDefaultPredicate)  # fmt: skip
    skinning = cache.GetSkinningQuery(body)
    query = cache.GetSkelQuery(UsdSkel.BindingAPI(body).GetInheritedSkeleton())
    bind = np.array(UsdGeom.Mesh(body).GetPointsAttr().Get(), dtype=np.float64)
    worst = 0.0
    for t in times:
        code = Usd.TimeCode(float(t))
        points = UsdGeom.Mesh(body).GetPointsAttr().Get(code)
        skinning.ComputeSkinnedPoints(query.ComputeSkinningTransforms(code), points, code)
        worst = max(worst, float(edge_stretch(bind, np.array(points, dtype=np.float64), edges)))
    return worst


def _row(images, height: int) -> np.ndarray:
    """Images (H, W, 3|4) over white, scaled to ``height``, side by side."""
    import cv2

    tiles = []
    for img in images:
        img = np.asarray(img, dtype=np.float32)
        if img.shape[2] == 4:
            img = img[..., :3] * img[..., 3:] + (1.0 - img[..., 3:])
        w = max(1, round(img.shape[1] * height / img.shape[0]))
        tiles.append(cv2.resize(img, (w, height), interpolation=cv2.INTER_AREA))
    return np.concatenate(tiles, axis=1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("picture")
    parser.add_argument("--mask")
    parser.add_argument("--joints")
    parser.add_argument("--template", help="a template file (default: the built-in)")
    parser.add_argument("--bvh", action="append", required=True, help="a capture (repeatable)")
    parser.add_argument("--every", type=int, default=4, help="every Nth frame (default 4)")
    parser.add_argument("--size", type=int, default=512, help="three-quarter view side, px")
    parser.add_argument("--sheet", help="write a contact sheet PNG here")
    parser.add_argument("--shape", default="inflated", help="the fit's shape, where it has one")
    args = parser.parse_args(argv)

    from pxr import Usd

    from usdanim.app.animate import AnimateOptions, animate
    from usdanim.app.fit_run import fit_picture, write_fitted
    from usdanim.fit.quality import mesh_edges
    from usdanim.image.io import write_image
    from usdanim.image.palette import palette_distance, picture_palette
    from usdanim.render.output import sheet_indices

    kwargs = {}
    if "shape" in inspect.signature(fit_picture).parameters:
        kwargs["shape"] = args.shape
    elif args.shape != "inflated":
        parser.error(f"this usdanim fits no {args.shape!r} shape")
    character = fit_picture(args.picture, template=args.template, mask=args.mask,
                            joints=args.joints, **kwargs)  # fmt: skip
    pic = character.picture
    palette = picture_palette(pic.rgb, pic.mask)
    print(f"{args.picture}: {args.shape}, palette shares "
          + " ".join(f"{s:.2f}" for s in sorted(palette.shares, reverse=True)))  # fmt: skip
    rows: list[np.ndarray] = []
    first = [pic.rgb]
    edges = mesh_edges(character.rig.faces)
    with tempfile.TemporaryDirectory() as tmp:
        stage_path = Path(tmp) / "character.usda"
        write_fitted(character, stage_path)
        print(f"{'capture':34s} {'view':14s} {'median':>7s} {'worst':>7s} {'stretch':>8s}")
        # at rest through the picture's own camera the character is the picture
        (still,) = _frames(Usd.Stage.Open(str(stage_path)), [0.0], "picture", args.size)
        at_rest = palette_distance(palette, still[..., :3], still[..., 3] > 0.5)
        print(f"{'(at rest)':34s} {'picture':14s} {at_rest:7.3f} {at_rest:7.3f} {'':>8s}")
        rows.append(_row([*first, still], 256))
        for bvh in args.bvh:
            take = Path(tmp) / f"{Path(bvh).stem}.usda"
            (clip,) = animate(stage_path, [bvh], take, AnimateOptions()).clips
            times = [float(t) for t in clip.times[:: args.every]]
            stage = Usd.Stage.Open(str(take))
            stretch = _take_stretch(stage, times, edges)
            for view in VIEWS:
                frames = _frames(stage, times, view, args.size)
                d = np.array([palette_distance(palette, f[..., :3], f[..., 3] > 0.5)
                              for f in frames])  # fmt: skip
                print(f"{Path(bvh).name:34s} {view:14s} {np.median(d):7.3f} {d.max():7.3f} "
                      f"{stretch:8.3%}")  # fmt: skip
                pick = sheet_indices(len(frames), 6)
                rows.append(_row([frames[k] for k in pick], 256))
    if args.sheet:
        width = max(r.shape[1] for r in rows)
        sheet = np.ones((sum(r.shape[0] for r in rows), width, 3), np.float32)
        y = 0
        for r in rows:
            sheet[y : y + r.shape[0], : r.shape[1]] = r
            y += r.shape[0]
        write_image(args.sheet, np.clip(sheet, 0.0, 1.0))
        print(f"wrote {args.sheet}")
    return 0


if __name__ == "__main__":
    import logging

    logging.disable(logging.WARNING)  # the fit's and animate's notes; the table is the output
    sys.exit(main())
