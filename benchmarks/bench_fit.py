"""Fitting steps 3-7 on a ~20k-vertex closed figure, with peers for the skin solve.

The template is the capsule figure of ``tests/fit_shapes.py`` (a union of 8
capsules, marching cubes at 11.5 mm voxels: ~20k vertices, ~40k triangles,
many triangles seen exactly edge-on) with a 13-joint skeleton on the capsule
axes and one-hot weights (nearest bone). The picture contour is the exact
outline of a re-proportioned figure (torso 25 % wider, legs 15 % thicker,
arms lowered), traced at 1024 px height. Steps timed (best of 3):

3. outer silhouette loop; 4. automatic anchors and the 4.1 spreading; 5. T => I skin fit (assemble,
factorise, solve); 6. joint binding + re-evaluation; 7. D, D', ratios and
depth. Then the whole ``fit_template`` (steps 1 and 3-7) on the built-in
template at 20k vertices against a 1024-px picture of a 20 % wider copy.

Peers for step 5, same matrix: SuperLU with its default options (partial
pivoting, COLAMD), the equivalent real 2n x 2n system (x and y unknowns), and
assembly in a Python loop over triangles. The notes give the silhouette
flips of Igarashi's equal vertex weights vs. ours on the same targets.

Run: ``python tools/bench.py fit`` (or ``python benchmarks/bench_fit.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from _timing import best_with_result

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

JOINTS = np.array(
    [
        [0.0, 0.9, 0.0],  # 0 hips
        [0.0, 1.35, 0.0],  # 1 chest
        [0.0, 1.50, 0.0],  # 2 neck
        [0.0, 1.62, 0.05],  # 3 head
        [-0.1, 0.85, 0.0],  # 4 right hip
        [-0.14, 0.05, 0.0],  # 5 right foot
        [0.1, 0.85, 0.0],  # 6 left hip
        [0.14, 0.05, 0.0],  # 7 left foot
        [-0.2, 1.42, 0.0],  # 8 right shoulder
        [-0.72, 1.0, 0.0],  # 9 right hand
        [0.2, 1.42, 0.0],  # 10 left shoulder
        [0.30, 1.10, 0.12],  # 11 left elbow
        [-0.02, 1.02, 0.25],  # 12 left hand
    ]
)
PARENTS = np.array([-1, 0, 1, 2, 0, 4, 0, 6, 1, 8, 1, 10, 11])


def _weights(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-hot weights on the bone (joint -> child) nearest to each vertex."""
    best = np.full(len(points), np.inf)
    idx = np.zeros(len(points), dtype=np.int64)
    for c in range(1, len(JOINTS)):
        a, b = JOINTS[PARENTS[c]], JOINTS[c]
        ab = b - a
        u = np.clip((points - a) @ ab / (ab @ ab), 0, 1)
        d = np.linalg.norm(points - (a + u[:, None] * ab), axis=1)
        better = d < best
        best[better], idx[better] = d[better], PARENTS[c]
    return idx[:, None], np.ones((len(points), 1))


def _traced(distance_fn, pixel: float, lo, hi) -> np.ndarray:
    """Counter-clockwise (y up) outer outline of {distance < 0} traced on a pixel grid."""
    import cv2

    from usdanim.fit.polyline import signed_area

    x = np.arange(lo[0], hi[0], pixel)
    y = np.arange(lo[1], hi[1], pixel)
    gx, gy = np.meshgrid(x, y)
    d = distance_fn(np.stack([gx.ravel(), gy.ravel()], 1)).reshape(gx.shape)
    cs, _ = cv2.findContours((d < 0).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(cs, key=cv2.contourArea).reshape(-1, 2)
    out = np.stack([x[c[:, 0]], y[c[:, 1]]], 1)
    return out if signed_area(out) > 0 else out[::-1]


def _python_loop_matrix(points, faces):
    """The same Hermitian matrix assembled one triangle at a time (the naive peer)."""
    import scipy.sparse as sp

    z = points[:, 0] + 1j * points[:, 1]
    rows, cols, vals = [], [], []
    mean_area = np.mean(
        [0.5 * abs(np.imag(np.conj(z[b] - z[a]) * (z[c] - z[a]))) for a, b, c in faces]
    )
    for a, b, c in faces:
        area = 0.5 * abs(np.imag(np.conj(z[b] - z[a]) * (z[c] - z[a])))
        if area <= 1e-10 * mean_area:
            continue
        coef = (z[c] - z[b], z[a] - z[c], z[b] - z[a])
        tri = (a, b, c)
        for i in range(3):
            for j in range(3):
                rows.append(tri[i])
                cols.append(tri[j])
                vals.append(np.conj(coef[i]) * coef[j] / (16 * area))
    return sp.coo_matrix((vals, (rows, cols)), shape=(len(z), len(z))).tocsc()


def run() -> list[tuple[str, float, str | None, float | None, str]]:
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    from fit_shapes import FIGURE, capsule_outline_distance, capsule_union

    from usdanim.fit.body.correspond import auto_anchors, loop_parameters, spread
    from usdanim.fit.body.silhouette import outer_silhouette_loop, projected_signed_areas
    from usdanim.fit.body.skeleton_fit import apply_binding, bind_joints
    from usdanim.fit.body.skin import conformal_matrix, prepare_skin_fit
    from usdanim.fit.body.thickness import adjust_depth, bone_distances, thickness_ratios

    v, f = capsule_union(voxel=0.0115)
    v, f = np.array(v), np.array(f)
    idx, w = _weights(v)
    target_caps = list(FIGURE)
    target_caps[0] = (FIGURE[0][0], FIGURE[0][1], FIGURE[0][2] * 1.25)
    target_caps[3] = (FIGURE[3][0], FIGURE[3][1], FIGURE[3][2] * 1.15)
    target_caps[4] = (FIGURE[4][0], FIGURE[4][1], FIGURE[4][2] * 1.15)
    target_caps[5] = ((-0.2, 1.42, 0.0), (-0.65, 0.9, 0.0), 0.055)
    lo, hi = (-1.0, -0.15), (1.0, 1.95)
    pixel = 1.8 / 1024  # a 1024-px tall picture of the figure
    contour = _traced(lambda p: capsule_outline_distance(p, tuple(target_caps)), pixel, lo, hi)
    what = f"{len(v)} vertices, {len(f)} triangles"
    rows = []

    t3, loop = best_with_result(lambda: outer_silhouette_loop(v, f))
    rows.append((f"3 silhouette loop ({what}; {len(loop)} on the loop)", t3, None, None, ""))

    def step4():
        s = v[loop, :2]
        pos, arcs = auto_anchors(s, contour)
        par = loop_parameters(s)
        return pos, spread(len(loop), pos, arcs, contour, spacing="length", parameters=par)

    t4, (pos, targets) = best_with_result(step4)
    rows.append((f"4 anchors + 4.1 spread ({len(pos)} anchors)", t4, None, None, ""))

    t5a, fit = best_with_result(lambda: prepare_skin_fit(v, f, loop))
    t5b, xy = best_with_result(lambda: fit.solve(targets))
    areas0 = projected_signed_areas(v, f)
    areas1 = projected_signed_areas(np.c_[xy, v[:, 2]], f)
    flips = int(np.sum((areas0 > 0) & (areas1 <= 0)))
    rows.append(("5 skin fit: assemble + factorise (SuperLU symmetric mode)", t5a, None, None,
                 f"{len(fit.free)} complex unknowns"))  # fmt: skip
    rows.append(("5 skin fit: solve", t5b, None, None, f"front-facing flips: {flips}"))

    t6, joints_xy = best_with_result(
        lambda: apply_binding(bind_joints(v, f, JOINTS, PARENTS, idx, w), f, xy)
    )
    rows.append((f"6 skeleton fit ({len(JOINTS)} joints)", t6, None, None, ""))

    def step7():
        d0 = bone_distances(v[loop], loop, JOINTS, PARENTS, idx, w)
        d1 = bone_distances(xy[loop], loop, np.c_[joints_xy, JOINTS[:, 2]], PARENTS, idx, w)
        th = thickness_ratios(d0, d1, PARENTS, min_distance=1e-4)
        return adjust_depth(v, xy, JOINTS, joints_xy, PARENTS, idx, w, th.ratio)

    t7, _ = best_with_result(step7)
    rows.append(("7 thickness (D, D', R, depth)", t7, None, None, ""))
    total = t3 + t4 + t5a + t5b + t6 + t7
    rows.append(("steps 3-7 total", total, None, None, "target < 1 s"))

    # --- the whole fit (steps 1, 3-7) on the built-in template -----------------------
    from usdanim.camera import PictureCamera
    from usdanim.fit.body.pipeline import fit_template
    from usdanim.fit.raster import template_mask
    from usdanim.image.contour import contour_loop
    from usdanim.template.builtin import builtin_template

    tpl = builtin_template(20_000)
    wide = np.array(tpl.points)
    wide[:, 0] *= 1.2  # the picture: the template 20 % wider
    lo_t, hi_t = wide.min(0), wide.max(0)
    cam = PictureCamera(1024, 1024, float(np.ptp(wide[:, 1])) / 950,
                        ((lo_t[0] + hi_t[0]) / 2, (lo_t[1] + hi_t[1]) / 2))  # fmt: skip
    t_trace, c_px = best_with_result(lambda: contour_loop(template_mask(wide, tpl.faces, cam),
                                               count=4096).points, 1)  # fmt: skip
    t_fit, _ = best_with_result(lambda: fit_template(tpl, c_px, (1024, 1024)))
    rows.append((f"fit_template, steps 1+3-7 (built-in, {tpl.n_points} vertices, 1024 px)",
                 t_fit, None, None, "target < 1 s"))  # fmt: skip
    rows.append(("  picture side: mask of the picture -> contour loop (H4)", t_trace, None, None,
                 "not a fitting step"))  # fmt: skip

    # --- peers for the skin system -------------------------------------------------
    m, _ = conformal_matrix(v, f)
    free = fit.free
    a_ff = (m[free][:, free] + fit.mu * sp.identity(len(free))).tocsc()
    symmetric = {"permc_spec": "MMD_AT_PLUS_A", "diag_pivot_thresh": 0.0,
                 "options": {"SymmetricMode": True}}  # fmt: skip
    t_sym, _ = best_with_result(lambda: spla.splu(a_ff, **symmetric))
    t_def, _ = best_with_result(lambda: spla.splu(a_ff), 1)
    rows.append(("5 factorise only, ours (symmetric mode, AMD on A+A^T)", t_sym,
                 "splu default (COLAMD+pivot)", t_def, "same complex matrix"))  # fmt: skip
    re, im = a_ff.real, a_ff.imag
    real2 = sp.bmat([[re, -im], [im, re]]).tocsc()
    t_real, _ = best_with_result(lambda: spla.splu(real2), 1)
    rows.append(("5 factorise only, ours", t_sym, "real 2n system, splu default", t_real,
                 f"{real2.shape[0]} real unknowns"))  # fmt: skip
    t_vec, _ = best_with_result(lambda: conformal_matrix(v, f))
    t_loop, _ = best_with_result(lambda: _python_loop_matrix(v, f), 1)
    rows.append(("5 assemble only, ours (vectorised COO)", t_vec, "Python loop over triangles",
                 t_loop, ""))  # fmt: skip

    # equal vertex weights (Igarashi's own) on the same targets: how many flips
    z = v[:, 0] + 1j * v[:, 1]
    c = np.stack([z[f[:, 2]] - z[f[:, 1]], z[f[:, 0]] - z[f[:, 2]], z[f[:, 1]] - z[f[:, 0]]], 1)
    e2 = np.abs(c) ** 2
    ok = np.all(e2 > 1e-12 * e2.mean(), axis=1)
    wt = np.where(ok, np.sum(1 / np.where(ok[:, None], e2, 1.0), axis=1), 0.0)
    vals = (wt[:, None, None] * np.conj(c)[:, :, None] * c[:, None, :]).ravel()
    m_eq = sp.coo_matrix(
        (vals, (np.repeat(f, 3, axis=1).ravel(), np.tile(f, (1, 3)).ravel())), shape=m.shape
    ).tocsc()
    mu = 1e-9 * np.abs(m_eq.diagonal()).mean()
    zc = targets[:, 0] + 1j * targets[:, 1]
    rhs = -(m_eq[free][:, loop] @ zc)
    a_eq = (m_eq[free][:, free] + mu * sp.identity(len(free))).tocsc()
    t_eq, lu = best_with_result(lambda: spla.splu(a_eq, **symmetric), 1)
    out = z.copy()
    out[free] = lu.solve(rhs)
    out[loop] = zc
    areas_eq = projected_signed_areas(np.c_[out.real, out.imag, v[:, 2]], f)
    flips_eq = int(np.sum((areas0 > 0) & (areas_eq <= 0)))
    rows.append(
        (
            "5 factorise, Igarashi equal vertex weights (same targets)",
            t_eq,
            None,
            None,
            f"front-facing flips: {flips_eq} (ours: {flips}) of {int(np.sum(areas0 > 0))}",
        )
    )
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
