"""Evaluate the fit on the generated family and on every real picture in ../shared/data.

    python tools/eval_fit.py [--cases N] [--weights template fitted] [--every 10] [--hard]
                             [--no-real] [--start 0] [--iou-only] [--option NAME=VALUE ...]
                             [--skinning lbs dq]

Per case: the built-in template fitted to the exact mask with the case's given
2D joints (steps 1-7, no texture), then

- ``iou``: contour IoU of the fitted mesh through the picture camera;
- ``joint``: largest distance (px) of a given joint to the fitted one;
- ``dist``: fit distortion (share of triangles stretched past 2:1);
- ``walk``: worst-frame torn-edge share under the built-in walk;
- ``capN``: worst-frame share of edges past 2x / under 0.5x their bind length
  under capture N (every ``--every``-th frame) retargeted onto the fitted
  character, LBS (UsdSkel's; tests/test_fit_quality.py checks it against
  UsdSkel.BakeSkinning); with ``--skinning lbs dq`` also ``worst_dq``, the same
  worst with dual-quaternion skinning (UsdSkel's ``dualQuaternion``, checked likewise);
- ``worst``: the largest of cap0-cap2 (the stretch bar's three captures);
- ``time``: seconds for the fit and the weights.

With ``--iou-only`` only steps 1-7 run (no weights, walk or captures: ``iou``,
``joint`` and ``time``), which is what the correspondence constants are swept
with; ``--option NAME=VALUE`` sets a :class:`~usdanim.fit.body.options.FitOptions`
field (e.g. ``notch_skip_cost=0.1``) for every fit, ``--girth NAME=VALUE`` a
keyword of :func:`usdanim.fit.body.girth.girth_ratios` (e.g. ``threshold=1.3``),
``--binding heat=C`` / ``influences=K`` / ``smooth=S`` the output binding and
``--blend drivers=A,B`` / ``fractions=F,G`` / ``smooth=S`` its blend joints (``drivers=``
none): fields of the :class:`~usdanim.fit.bind.BindingOptions` every fit is bound with
(the rest as :func:`usdanim.app.binding.binding_options` chooses for the template);
``--list K ...`` fits those cases only.

Then the distribution (min, 10 %, median, 90 %, max) of each column and the
share of cases meeting the bars (IoU >= 0.95, joints <= 1 px, stretch <= 0.6 %).
Every quadruped case must be refused by the gate.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
DATA = REPO.parent / "shared" / "data"
sys.path.insert(0, str(REPO / "tests"))

#: Two harder captures reported beside the stretch bar's three (fit_family.CAPTURES,
#: cap0-cap2): cap3-cap4, the template itself tears 1.34 % and 0.97 % of its edges.
HARD = ("ad_rokoko_jesse_dance.bvh", "bvhpython_test_mocapbank.bvh")


def real_cases():
    """(name, mask, joints2d in working pixels) of the real pictures with joint files."""
    from usdanim.app.fit_run import builtin
    from usdanim.app.inputs import read_joints
    from usdanim.fit.joints.joints2d import joints_to_template
    from usdanim.image.io import read_mask

    skel = builtin().skeleton
    for name in ("ad_char1", "ad_char2"):
        folder = DATA / "pictures" / name
        import yaml

        cfg = yaml.safe_load((folder / "char_cfg.yaml").read_text())
        mask = read_mask(folder / "mask.png", (cfg["width"], cfg["height"]))
        kind, raw = read_joints(folder / "char_cfg.yaml")
        yield name, mask, joints_to_template(kind, raw, skel)
    from fit_cases import coco_skier

    folder, w, h, mask = coco_skier(DATA)
    kind, raw = read_joints(folder / "test_coco.json", picture="000000000785.jpg")
    yield "coco_000000000785", mask, joints_to_template(kind, raw, skel)


def _row(name, ch, motions, seconds, methods=("lbs",)):
    from usdanim.fit.quality import mesh_edges, motion_stretch

    q = ch.quality
    fitted = ch.rig.as_template()
    edges = mesh_edges(fitted.faces)
    caps = {how: [float(np.max(motion_stretch(fitted, ch.rig.rest_transforms, m, edges,
                                              method=how))) for m in motions]
            for how in methods}  # fmt: skip
    first = caps[methods[0]]
    return {"name": name, "iou": q.iou, "joint": q.joint_residual, "dist": q.distortion,
            "walk": q.stretch, **{f"cap{k}": c for k, c in enumerate(first)},
            "worst": max(first[:3]),
            **{f"worst_{how}": max(c[:3]) for how, c in caps.items() if how != methods[0]},
            "time": seconds, "refusal": ch.refusal}  # fmt: skip


def _iou_row(name, tpl, mask, joints, options, seconds0):
    from usdanim.app.fit_run import fit_contour
    from usdanim.fit.body.pipeline import fit_template
    from usdanim.fit.quality import joint_residual, mesh_iou

    loop = fit_contour(mask)
    r = fit_template(tpl, loop.points, (mask.shape[1], mask.shape[0]), joints2d=joints,
                     options=options, mask=mask)  # fmt: skip
    return {"name": name, "iou": mesh_iou(r.points, tpl.faces, r.camera, mask),
            "joint": joint_residual(r.joints, tpl.skeleton.names, r.camera, joints),
            "time": time.perf_counter() - seconds0, "refusal": None}  # fmt: skip


def _print_rows(rows, label):
    if "walk" not in rows[0]:
        return _print_iou_rows(rows, label)
    n_caps = sum(k.startswith("cap") for k in rows[0])
    others = [k for k in rows[0] if k.startswith("worst_")]
    keys = (["iou", "joint", "dist", "walk"] + [f"cap{k}" for k in range(n_caps)] + others
            + ["time"])  # fmt: skip
    print(f"\n== {label}")
    print("case".ljust(20) + "".join(k.rjust(9) for k in keys) + "  gate")
    for r in rows:
        cells = "".join(f"{r[k]:9.4f}" for k in keys)
        print(r["name"].ljust(20) + cells + ("  refused" if r["refusal"] else ""))
    print("distribution (min / 10% / median / 90% / max):")
    for k in ["iou", "joint", "dist", "walk", "worst"] + keys[7:-1] + ["time"]:
        v = np.array([r[k] for r in rows])
        qs = np.percentile(v, [0, 10, 50, 90, 100])
        print(f"  {k:6s} " + " / ".join(f"{x:.4f}" for x in qs))
    ok_iou = np.mean([r["iou"] >= 0.95 for r in rows])
    ok_j = np.mean([r["joint"] <= 1.0 for r in rows])
    ok_s = np.mean([r["worst"] <= 0.006 for r in rows])
    ok_all = np.mean([r["iou"] >= 0.95 and r["joint"] <= 1 and r["worst"] <= 0.006 for r in rows])
    print(f"  bars: IoU>=0.95 {ok_iou:.0%}, joints<=1px {ok_j:.0%}, stretch<=0.6% {ok_s:.0%}, "
          f"all three {ok_all:.0%} of {len(rows)}")  # fmt: skip
    for k in others:
        ok = np.mean([r[k] <= 0.006 for r in rows])
        print(f"  stretch<=0.6% with {k[6:]} skinning {ok:.0%}")


def _print_iou_rows(rows, label):
    print(f"\n== {label}")
    for r in rows:
        print(r["name"].ljust(20) + "".join(f"{r[k]:9.4f}" for k in ("iou", "joint", "time")))
    v = np.array([r["iou"] for r in rows])
    qs = np.percentile(v, [0, 10, 50, 90, 100])
    print("  iou (min / 10% / median / 90% / max) " + " / ".join(f"{x:.4f}" for x in qs))
    below = [f"{r['name']} {r['iou']:.3f}" for r in rows if r["iou"] < 0.95]
    print(f"  IoU>=0.95 {len(rows) - len(below)} of {len(rows)}; below: {', '.join(below)}")
    print(f"  joints<=1px {sum(r['joint'] <= 1.0 for r in rows)} of {len(rows)}")


def _options(pairs):
    from dataclasses import fields

    from usdanim.fit.body.options import FitOptions

    types = {f.name: f.type for f in fields(FitOptions)}
    values = {}
    for pair in pairs:
        name, _, value = pair.partition("=")
        if name not in types:
            raise SystemExit(f"eval_fit: error: unknown FitOptions field {name!r}")
        kind = types[name] if isinstance(types[name], str) else types[name].__name__
        values[name] = (value.lower() in ("1", "true", "yes") if kind == "bool"
                        else float(value) if kind == "float" else value)  # fmt: skip
    return FitOptions(**values)


def _binding_fields(flag: str, pairs: list[str], table: dict) -> dict:
    """``NAME=VALUE`` pairs of ``flag`` as :class:`~usdanim.fit.bind.BindingOptions` fields
    per ``table`` (name -> (field, parse))."""
    out = {}
    for pair in pairs:
        name, _, value = pair.partition("=")
        if name not in table:
            takes = ", ".join(f"{k}=" for k in table)
            raise SystemExit(f"eval_fit: error: {flag} takes {takes}, not {name!r}")
        field, parse = table[name]
        out[field] = parse(value)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", type=int, default=None, help="default: the whole family")
    parser.add_argument("--start", type=int, default=0)
    parser.add_argument("--weights", nargs="+", default=["template", "fitted"])
    parser.add_argument(
        "--skinning",
        nargs="+",
        default=["lbs"],
        choices=["lbs", "dq"],
        help="skinning methods the captures are measured with (the first "
        "gives cap0-cap4 and worst, the others worst_<method>)",
    )
    parser.add_argument("--every", type=int, default=10, help="capture frame stride")
    parser.add_argument("--hard", action="store_true", help="also the two harder captures")
    parser.add_argument("--no-real", action="store_true")
    parser.add_argument("--quadrupeds", type=int, default=3)
    parser.add_argument(
        "--iou-only",
        action="store_true",
        help="steps 1-7 only: IoU and given-joint residual, no motion",
    )
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a FitOptions field for every fit (repeatable)",
    )
    parser.add_argument("--list", type=int, nargs="+", help="these case numbers instead")
    parser.add_argument(
        "--binding",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="heat=C, influences=K or smooth=S of the output binding "
        "(usdanim.fit.bind.BindingOptions.heat / influences / smooth)",
    )
    parser.add_argument(
        "--blend",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="drivers=A,B (empty: no blend joints), fractions=F,G or smooth=S of the output "
        "binding's blend joints (usdanim.fit.bind.BindingOptions.blend_drivers / "
        "blend_fractions / blend_smooth)",
    )
    parser.add_argument(
        "--girth",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a keyword of usdanim.fit.body.girth.girth_ratios for every fit",
    )
    args = parser.parse_args(argv)
    options = _options(args.option)
    if args.girth:
        from dataclasses import replace

        kw = tuple((k, float(v)) for k, v in (g.split("=") for g in args.girth))
        options = replace(options, girth_keywords=kw)
        print("girth_ratios:", dict(kw))

    def floats(value):
        return tuple(float(v) for v in value.split(",") if v)

    def names(value):
        return tuple(v for v in value.split(",") if v)

    overrides = _binding_fields(
        "--binding",
        args.binding,
        {"heat": ("heat", float), "influences": ("influences", int), "smooth": ("smooth", float)},
    )
    overrides.update(_binding_fields("--blend", args.blend, {
        "drivers": ("blend_drivers", names), "fractions": ("blend_fractions", floats),
        "smooth": ("blend_smooth", float)}))  # fmt: skip
    import logging

    logging.disable(logging.WARNING)
    from fit_family import family_case, fit_case, quadruped_case

    from usdanim.app.fit_run import builtin

    tpl = builtin()
    from dataclasses import replace

    from fit_family import FAMILY_SIZE

    from usdanim.app.binding import binding_options
    from usdanim.fit.bind import pelvis_heat

    heats: dict = {}  # (heat, influences) -> the template's pelvis heat: once per run

    def bound(weights):
        """The binding options for ``weights`` and the template's pelvis heat for them."""
        b = replace(binding_options(tpl, weights), **overrides)
        key = (b.heat, b.influences)
        if b.output and b.weights == "template" and key not in heats:
            heats[key] = pelvis_heat(tpl, *key)
        return b, heats.get(key)

    if overrides:
        print("binding:", bound("template")[0])

    n = FAMILY_SIZE - args.start if args.cases is None else args.cases
    ks = args.list if args.list else range(args.start, args.start + n)
    if args.iou_only:
        rows = []
        for k in ks:
            case = family_case(k)
            rows.append(_iou_row(case.name, tpl, case.mask, case.joints, options,
                                 time.perf_counter()))  # fmt: skip
            print(f"  {case.name} {case.params} iou {rows[-1]['iou']:.4f}", flush=True)
        if rows:
            _print_rows(rows, f"family, {options}")
        if not args.no_real:
            real = [_iou_row(n, tpl, m, j, options, time.perf_counter())
                    for n, m, j in real_cases()]  # fmt: skip
            _print_rows(real, "real pictures")
        return 0
    from fit_family import CAPTURES, capture_motions

    methods = tuple(dict.fromkeys(args.skinning))
    names = CAPTURES + (HARD if args.hard else ())
    motions = capture_motions(DATA / "bvh", args.every, names)
    print("captures:", ", ".join(names), f"(every {args.every}th frame)")
    for weights in args.weights:
        rows = []
        for k in ks:
            case = family_case(k)
            t0 = time.perf_counter()
            ch = fit_case(tpl, case.mask, case.joints, weights, options, *bound(weights))
            rows.append(_row(case.name, ch, motions, time.perf_counter() - t0, methods))
            more = "".join(f" {k} {v:.4f}" for k, v in rows[-1].items() if k.startswith("worst_"))
            print(f"  {case.name} {case.params} iou {rows[-1]['iou']:.4f} "
                  f"worst {rows[-1]['worst']:.4f}{more}", flush=True)  # fmt: skip
        if rows:
            _print_rows(rows, f"family, weights={weights}")
        if not args.no_real:
            real = []
            for name, mask, joints in real_cases():
                t0 = time.perf_counter()
                ch = fit_case(tpl, mask, joints, weights, options, *bound(weights))
                real.append(_row(name, ch, motions, time.perf_counter() - t0, methods))
            _print_rows(real, f"real pictures, weights={weights}")
    refused = 0
    for k in range(args.quadrupeds):
        q = quadruped_case(k)
        ch = fit_case(tpl, q.mask, None, "template", options, *bound("template"))
        refused += ch.refusal is not None
        print(f"{q.name}: {'refused: ' + ch.refusal if ch.refusal else 'NOT refused'}")
    print(f"quadrupeds refused: {refused} of {args.quadrupeds}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
