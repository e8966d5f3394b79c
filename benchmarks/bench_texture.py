"""Step 8 texture (usdanim.fit.body.texture): the atlas for a 20k-vertex mesh on a 1024-px picture.

The scene is generated here: an ellipsoid body and a sphere head
(pymeshlab icospheres, 20,484 vertices in all) seen through a
1024x1229 picture camera, the picture a smooth pattern with a face and a
hair ring on the head over a flat background (the test's scene, scaled up).

Rows (best of 3, seconds):

- ``build_texture``: crop, silhouette band fill, head panel, face-varying
  UVs. Peer: the naive texture (the picture crop as is and per-vertex UVs from
  the projection, no band, no head), to show what the completion costs.
- ``extend_interior`` (the band fill: nearest interior pixel by a distance
  transform with labels) on the crop. Peer: OpenCV's Telea inpainting of the
  same band and outside (``cv2.inpaint``, radius 3), the other way to extend
  interior colours outward.

Run: ``python tools/bench.py texture`` (or ``python benchmarks/bench_texture.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import best  # noqa: E402

W, H = 1024, 1229


def _scene():
    import pymeshlab

    from usdanim.camera import PictureCamera

    parts = []
    for centre, axes, subdiv in (((0.0, -0.3, 0.0), (0.5, 0.7, 0.3), 5),
                                 ((0.0, 0.62, 0.0), (0.3, 0.3, 0.3), 5)):  # fmt: skip
        ms = pymeshlab.MeshSet()
        ms.create_sphere(radius=1.0, subdiv=subdiv)
        v = np.asarray(ms.current_mesh().vertex_matrix(), dtype=np.float64)
        v = v / np.linalg.norm(v, axis=1, keepdims=True) * axes + centre
        parts.append((v, np.asarray(ms.current_mesh().face_matrix(), dtype=np.int64)))
    (bp, bf), (hp, hf) = parts
    points = np.concatenate([bp, hp])
    faces = np.concatenate([bf, hf + len(bp)])
    head = np.zeros(len(points), bool)
    head[len(bp) :] = True
    cam = PictureCamera(W, H, 2.4 / H)
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    w = cam.pixel_to_world(np.column_stack([u.ravel(), v.ravel()]))
    x, y = w[:, 0].reshape(H, W), w[:, 1].reshape(H, W)
    body = ((x / 0.5) ** 2 + ((y + 0.3) / 0.7) ** 2) <= 1
    rh = np.hypot(x, y - 0.62) / 0.3
    pic = np.stack([0.5 + 0.4 * np.sin(x * 14), 0.1 + 0 * x, 0.5 + 0.4 * np.cos(y * 20)], -1)
    pic = np.where((rh <= 1)[..., None], np.where((rh <= 0.7)[..., None], (1, 0.8, 0.6),
                                                  (0.35, 0.15, 0.05)), pic)  # fmt: skip
    mask = body | (rh <= 1)
    pic = np.where(mask[..., None], pic, (0.1, 0.9, 0.1)).astype(np.float32)
    return points, faces, head, cam, pic, mask


def run() -> list[tuple[str, float, str | None, float | None, str]]:
    import cv2

    from usdanim.fit.body.texture import build_texture, extend_interior, interior_core

    points, faces, head, cam, pic, mask = _scene()
    n = f"{len(points)} vertices, {W}x{H} picture"

    def ours():
        return build_texture(points, faces, pic, mask, camera=cam, head=head)

    def naive():
        px = cam.world_to_pixel(points)
        ys, xs = np.nonzero(mask)
        crop = pic[ys.min() : ys.max() + 1, xs.min() : xs.max() + 1].copy()
        uv = np.column_stack([(px[:, 0] - xs.min()) / crop.shape[1],
                              1 - (px[:, 1] - ys.min()) / crop.shape[0]])  # fmt: skip
        return crop, uv

    atlas = ours()
    rows = [
        ("build_texture", best(ours), "naive crop + UVs", best(naive), f"{n}; atlas {atlas.size}")
    ]
    band = atlas.band
    core = interior_core(mask, band)
    u8 = np.round(pic * 255).astype(np.uint8)
    hole = (~core).astype(np.uint8)
    rows.append(
        (
            "extend_interior (band + outside)",
            best(lambda: extend_interior(pic, mask, band)),
            "cv2.inpaint Telea r=3",
            best(lambda: cv2.inpaint(u8, hole, 3, cv2.INPAINT_TELEA), repeat=1),
            f"{W}x{H}, band {band:g} px, {int(hole.sum())} pixels filled",
        )
    )
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
