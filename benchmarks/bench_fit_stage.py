"""``usdanim fit`` steps 1-8 for a 20k-vertex template and a 1024-px picture.

The template is the built-in one at 20k vertices; the picture is that template
re-proportioned (limb lengths +-20 %, girth +-30 %) and re-posed
(``tests/fit_cases.py``), rendered with our raster at 1024 x 1024 with its
exact mask and 14 2D joints. Timed, best of 5 (the machine is shared: single
runs vary up to 5x), with the picture already cut out (GrabCut and inpainting
are not fitting steps and are excluded, as the paper's "within a second"
excludes them):

- the contour loop of the mask at ~1 px spacing (picture side, step 3's input);
- steps 1-7: ``fit_template`` with the 2D joints (placement, pose, silhouette,
  correspondences, skin, skeleton, thickness);
- step 8: ``build_texture`` (atlas + face-varying UVs);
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

    import numpy as np
    from fit_cases import picture_camera_for, render_truth, truth_character

    from usdanim.app.fit_run import FittedCharacter, anchor_names, character_texture, fit_contour
    from usdanim.fit.body.pipeline import fit_template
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
        t_t, atlas = best_with_result(lambda: character_texture(result, picture, mask), 5)
        rows.append((f"contour loop of the mask ({len(loop)} points)", t_c, None, None,
                     "picture side"))  # fmt: skip
        rows.append((f"steps 1-7 fit_template with 14 2D joints ({what})", t_f, None, None, ""))
        rows.append((f"step 8 texture ({atlas.size[0]}x{atlas.size[1]} atlas)", t_t, None, None,
                     ""))  # fmt: skip
        total = t_c + t_f + t_t
        rows.append(("steps 1-8 total, GrabCut and inpainting excluded", total, None, None,
                     "target < 1 s"))  # fmt: skip
        character = FittedCharacter(
            result=result, template_rest=np.array(tpl.skeleton.rest_local),
            material=tpl.materials[0], loops=(loop,), picture=picture, mask=mask,
            plate=picture, source=str(files["picture"]), original_size=(1024, 1024),
            texture=atlas, anchor_names=anchor_names(result),
        )  # fmt: skip
        out = Path(tmp) / "fit.usda"
        assets = {"texture": "t.png", "plate": "p.png", "mask": "m.png"}
        t_w, _ = best_with_result(lambda: write_fit_stage(character, out, assets=assets), 5)
        size = out.stat().st_size / 1e6
        rows.append((f"write the fitted stage (.usda, {size:.1f} MB)", t_w, None, None,
                     "not a fitting step"))  # fmt: skip
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
