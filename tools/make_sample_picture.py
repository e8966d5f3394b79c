"""Write the built-in sample picture and its ground truth into samples/.

    python tools/make_sample_picture.py [--out samples] [--seed 0] [--width 512 --height 768]
        [--arm-angle 45 48] [--knee-bend 0 14] [--girth 1.0] [--noise 0.02]

Writes picture.png, picture_mask.png (8-bit, 255 = figure) and
picture_joints.json ({"joints": {name: [x, y]}} in picture pixels). The
defaults reproduce the committed files byte for byte.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from usdanim.image.sample import SampleParams, render_sample

REPO = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    d = SampleParams()
    parser.add_argument("--out", type=Path, default=REPO / "samples")
    parser.add_argument("--prefix", default="picture")
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument("--width", type=int, default=d.width)
    parser.add_argument("--height", type=int, default=d.height)
    parser.add_argument("--noise", type=float, default=d.noise)
    parser.add_argument("--arm-angle", type=float, nargs=2, default=d.arm_angle)
    parser.add_argument("--elbow-bend", type=float, nargs=2, default=d.elbow_bend)
    parser.add_argument("--knee-bend", type=float, nargs=2, default=d.knee_bend)
    parser.add_argument("--leg-spread", type=float, nargs=2, default=d.leg_spread)
    parser.add_argument("--girth", type=float, default=d.girth)
    parser.add_argument("--arm-length", type=float, default=d.arm_length)
    parser.add_argument("--leg-length", type=float, default=d.leg_length)
    parser.add_argument("--head-size", type=float, default=d.head_size)
    args = parser.parse_args(argv)
    params = SampleParams(
        width=args.width,
        height=args.height,
        seed=args.seed,
        noise=args.noise,
        arm_angle=tuple(args.arm_angle),
        elbow_bend=tuple(args.elbow_bend),
        knee_bend=tuple(args.knee_bend),
        leg_spread=tuple(args.leg_spread),
        girth=args.girth,
        arm_length=args.arm_length,
        leg_length=args.leg_length,
        head_size=args.head_size,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    sample = render_sample(params)
    base = args.out / args.prefix
    sample.save(f"{base}.png", f"{base}_mask.png", f"{base}_joints.json")
    print(f"wrote {base}.png, {base}_mask.png, {base}_joints.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
