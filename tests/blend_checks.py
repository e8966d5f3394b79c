"""What UsdSkel plays of a character's blend joints, checked against scipy and usdanim.

:func:`check_blend_playback` is the interop check shared by the blend-joint tests: on
an animated stage, OpenUSD's own joint transforms turn every blend joint by its share of
its driver's turn from the bind pose (``q = (q_c q_b^-1)^f q_b``, scipy's rotation power
as the reference), and OpenUSD skins the mesh as usdanim does.
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdSkel
from scipy.spatial.transform import Rotation

__all__ = ["check_blend_playback"]


def check_blend_playback(stage: Usd.Stage, fitted, clip, drivers, fractions, names,
                         every: int = 10) -> int:  # fmt: skip
    """Assert both checks at every ``every``-th time code of ``clip`` (an animate clip on
    ``stage``, the take of the fitted stage file ``fitted``); ``drivers`` (J,) a driver
    name per joint ("" for a joint of its own), ``fractions`` (J,), ``names`` (J,) the
    joints' original names. Returns how many blend joint poses were checked (a turn near
    180 degrees is ambiguous and skipped)."""
    from usd_skinned import skinned_points

    from usdanim.skinning import skin_frames, skinning_matrices
    from usdanim.usd.template_io import read_template

    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    query = UsdSkel.Cache().GetSkelQuery(skel)
    parents = np.array(query.GetTopology().GetParentIndices())
    bind = np.array(skel.GetBindTransformsAttr().Get()).reshape(-1, 4, 4)

    def rot(m):
        return Rotation.from_matrix(np.asarray(m)[:3, :3].T)

    checked = 0
    for t in clip.times[::every]:
        local = np.array(query.ComputeJointLocalTransforms(Usd.TimeCode(float(t))))
        local = local.reshape(-1, 4, 4)
        for j, d in enumerate(drivers):
            if not d:
                continue
            c = list(names).index(d)
            b = rot(bind[c] @ np.linalg.inv(bind[parents[c]]))
            turn = rot(local[c]) * b.inv()
            if turn.magnitude() > np.radians(170):  # the shortest way round is ambiguous
                continue
            want = (turn ** float(fractions[j])) * b
            assert (rot(local[j]) * want.inv()).magnitude() < 1e-5, (t, names[j])
            checked += 1
    template = read_template(fitted)
    ours = skin_frames(template.points, template.joint_indices, template.joint_weights,
                       skinning_matrices(template.bind_world,
                                         clip.motion.world_matrices()[::every]))  # fmt: skip
    theirs = skinned_points(stage, "/Character/Body", clip.times[::every])
    height = np.ptp(template.points[:, 1])
    assert np.abs(ours - theirs).max() < 1e-5 * height
    return checked
