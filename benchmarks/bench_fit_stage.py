"""``usdanim fit`` steps 1-8 for a 20k-vertex template and a 1024-px picture.

The template is the built-in one at 20k vertices; the picture is that template
re-proportioned (limb lengths +-20 %, girth +-30 %) and re-posed
(``tests/fit_cases.py``), rendered with our raster at 1024 x 1024 with its
exact mask and 14 2D joints. Timed, best of 5 (the machine is shared: single
runs vary up to 5x), with the picture already cut out (GrabCut and inpainting
are not fitting steps and are excluded, as the paper's "within a second"
excludes them):

- the contour loop of the mask at ~1 px spacing (picture side, step 3's input);
- the fit's steps ``place`` .. ``thickness``: ``fit_template`` with the 2D joints
  (placement, pose, silhouette, correspondences, skin, skeleton, thickness);
- ``texture``: ``build_texture`` (atlas + face-varying UVs);
- re-runs as an editor makes them (``usdanim.fit.body.pipeline.rerun``, the template
  prepared once): from ``place`` after a joint moved, and from ``deform`` after a
  target moved (the loop's factorisation reused; the gaps' systems too when their
  handles come out the same, else factorised again: the note says which), and the next
  drag of that target chained on the last result;
- then, not a fitting step, writing the stage (``write_fit_stage``, .usda).

Run: ``python tools/bench.py fit_stage`` (or ``python benchmarks/bench_fit_stage.py``).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from _timing import best_with_result

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))


def run() -> list[tuple[str, float, str | None, float | None, str]]:
    import json

    from fit_cases import picture_camera_for, render_truth, truth_character

    from usdanim.app.binding import binding_options
    from usdanim.app.fit_run import finish_fit, fit_contour
    from usdanim.fit.bind import FitBinding
    from usdanim.fit.body.pipeline import fit_template, rerun, run_fit
    from usdanim.fit.body.steps import Correspondence, prepare_body
    from usdanim.fit.body.texture import body_texture
    from usdanim.fit.character import FitPicture
    from usdanim.fit.joints.place import place
    from usdanim.image.io import read_picture
    from usdanim.template.builtin import builtin_template
    from usdanim.usd.fit_stage import write_fit_stage

    tpl = builtin_template(20_000)
    truth, joints = truth_character(tpl)
    camera = picture_camera_for(truth, 1024, 1024)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        files = render_truth(tpl, truth, camera, Path(tmp), joints=joints)
        mask = files["mask_array"]
        picture = read_picture(files["picture"]).rgb
        given = {k: tuple(v) for k, v in json.loads(files["joints"].read_text())["joints"].items()}
        what = f"{tpl.n_points} vertices, 1024 px"

        t_c, loop = best_with_result(lambda: fit_contour(mask), 5)
        t_f, result = best_with_result(
            lambda: fit_template(tpl, loop.points, (1024, 1024), joints2d=given), 5
        )
        t_t, atlas = best_with_result(
            lambda: body_texture(result.posed, result.points, result.camera, picture, mask), 5
        )
        rows.append((f"contour loop of the mask ({len(loop)} points)", t_c, None, None,
                     "picture side"))  # fmt: skip
        rows.append((f"fit place..thickness, fit_template with 14 2D joints ({what})", t_f,
                     None, None, ""))  # fmt: skip
        rows.append((f"texture ({atlas.size[0]}x{atlas.size[1]} atlas)", t_t, None, None,
                     ""))  # fmt: skip
        total = t_c + t_f + t_t
        rows.append(("fit and texture total, GrabCut and inpainting excluded", total, None, None,
                     "target < 1 s"))  # fmt: skip

        # re-runs, as an editor makes them: the template prepared once, earlier steps kept
        body = prepare_body(tpl)
        run = run_fit(place(tpl, loop.points, (1024, 1024), joints2d=given), body=body)
        moved = dict(given)
        name = next(iter(moved))
        moved[name] = (moved[name][0] + 4.0, moved[name][1])

        def from_place():
            placed = place(tpl, loop.points, (1024, 1024), joints2d=moved)
            return rerun(run, "place", placement=placed)

        t_p, _ = best_with_result(from_place, 5)
        rows.append((f"rerun from place (a joint moved 4 px; {what})", t_p, None, None,
                     "template prepared once"))  # fmt: skip
        c = run.correspondence
        targets = c.targets.copy()
        targets[0] += 4.0 * camera.meters_per_pixel
        shifted = Correspondence(c.anchors, c.arcs, targets, c.user)
        t_d, dragged = best_with_result(lambda: rerun(run, "deform", correspondence=shifted), 5)
        same = _reused(dragged, run)
        rows.append((f"rerun from deform (a target moved 4 px; {what})", t_d, None, None,
                     f"loop's factorisation reused; gaps' {same}"))  # fmt: skip
        # the next drag of the same point, from the last result (as an editor chains them)
        targets = targets.copy()
        targets[0] += 0.5 * camera.meters_per_pixel
        again = Correspondence(c.anchors, c.arcs, targets, c.user)
        t_n, chained = best_with_result(lambda: rerun(dragged, "deform", correspondence=again), 5)
        rows.append((f"rerun from deform, the next drag (0.5 px more; {what})", t_n, None, None,
                     f"gaps' {_reused(chained, dragged)}"))  # fmt: skip

        fitted = FitPicture(rgb=picture, mask=mask, plate=picture, loops=(loop,),
                            source=str(files["picture"]), original_size=(1024, 1024))  # fmt: skip
        binding = FitBinding(binding_options(tpl))
        character = finish_fit(result, tpl, fitted, texture=True, quality=False, binding=binding)
        out = Path(tmp) / "fit.usda"
        assets = {"texture": "t.png", "plate": "p.png", "mask": "m.png"}
        t_w, _ = best_with_result(lambda: write_fit_stage(character, out, assets=assets), 5)
        size = out.stat().st_size / 1e6
        rows.append((f"write the fitted stage (.usda, {size:.1f} MB)", t_w, None, None,
                     "not a fitting step"))  # fmt: skip
    return rows


def _reused(after, before) -> str:
    """Whether ``after``'s gap systems are ``before``'s (close_gaps found the same handles)."""
    a, b = after.deformation.gap_fits, before.deformation.gap_fits
    if a and len(a) == len(b) and all(x is y for x, y in zip(a, b, strict=True)):
        return "systems reused: the solve alone"
    return "handles changed: factorised again"


if __name__ == "__main__":
    for row in run():
        print(row)
