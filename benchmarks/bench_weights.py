"""Automatic weights and skinning of the built-in template.

- Bone-heat weights (``heat_weights``) for the built-in body at 10k vertices with
  its 31 CMU joints (34 bone segments; Hips, whose children all sit on it, has
  none). Target: under 2 s on the 2-core machine. Mesh generation is not timed.
- Linear blend skinning of that mesh over 120 frames of random joint rotations:
  ours (``skin_points`` on (T, J, 4, 4), float64 and float32) side by side with
  ``UsdSkel.BakeSkinning`` on the stage we write (in memory; bake only, the
  stage setup is not timed).

Best of 3 runs (1 for BakeSkinning). Run: ``python tools/bench.py weights``.
"""

from __future__ import annotations

import time

import numpy as np
from _timing import best

N_FRAMES = 120


def _pose_stage(template, local):
    from pxr import Gf, Usd, UsdSkel, Vt

    from usdanim.usd.stage import new_stage
    from usdanim.usd.template_io import author_template

    stage = new_stage(time_codes_per_second=30.0, start=0, end=len(local) - 1)
    author_template(stage, template)
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    anim = UsdSkel.Animation.Define(stage, "/Character/Skeleton/Pose")
    anim.CreateJointsAttr(skel.GetJointsAttr().Get())
    tr, ro, sc = anim.CreateTranslationsAttr(), anim.CreateRotationsAttr(), anim.CreateScalesAttr()
    for t, frame in enumerate(local):
        xfs = [Gf.Transform(Gf.Matrix4d(m.tolist())) for m in frame]
        tr.Set(Vt.Vec3fArray([Gf.Vec3f(x.GetTranslation()) for x in xfs]), t)
        ro.Set(Vt.QuatfArray([Gf.Quatf(x.GetRotation().GetQuat()) for x in xfs]), t)
        sc.Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(xfs)), t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    return stage, Usd


def run() -> list[tuple[str, float, str | None, float | None, str]]:
    from pxr import Gf, UsdSkel
    from scipy.spatial.transform import Rotation

    from usdanim.skeleton import local_to_world
    from usdanim.skinning import skin_points, skinning_matrices
    from usdanim.template.builtin import builtin_template
    from usdanim.template.model import bones
    from usdanim.template.weights import heat_weights

    template = builtin_template(10_000)
    b = bones(template)
    n = template.n_points
    t_heat = best(
        lambda: heat_weights(template.points, template.faces, b, n_joints=template.n_joints), 3
    )
    rows = [
        (
            f"bone-heat weights, {n} vertices, {template.n_joints} joints ({len(b)} bones)",
            t_heat,
            None,
            None,
            "target < 2 s",
        )
    ]
    rng = np.random.default_rng(0)
    j = template.n_joints
    local = np.repeat(np.array(template.skeleton.rest_local)[None], N_FRAMES, axis=0)
    rot = Rotation.from_rotvec(rng.uniform(-0.5, 0.5, (N_FRAMES * j, 3))).as_matrix()
    local[..., :3, :3] = rot.reshape(N_FRAMES, j, 3, 3).transpose(0, 1, 3, 2)
    skin = skinning_matrices(template.bind_world, local_to_world(local, template.skeleton.parents))
    args = (template.points, template.joint_indices, template.joint_weights, skin)
    t64 = best(lambda: skin_points(*args), 3)
    t32 = best(lambda: skin_points(*args, dtype=np.float32), 3)
    stage, _ = _pose_stage(template, local)
    t0 = time.perf_counter()
    UsdSkel.BakeSkinning(stage.Traverse(), Gf.Interval(0, N_FRAMES - 1))
    t_usd = time.perf_counter() - t0
    label = f"LBS {n} vertices x {N_FRAMES} frames"
    rows.append((label + " (float64)", t64, "UsdSkel.BakeSkinning", t_usd, "4 influences"))
    rows.append((label + " (float32)", t32, "UsdSkel.BakeSkinning", t_usd, "4 influences"))
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
