"""Synthetic closed meshes for the fitting tests: ellipsoids and capsule figures.

Built with pymeshlab (icosphere; marching cubes of an implicit union of
capsules), so the tests do not depend on the template code under test. The
figures' capsule axes give analytic 2D outlines: a capsule whose axis lies in a
plane z = const projects to a 2D stadium with the same radius.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

#: Capsules (a, b, radius) of a standing figure, metres; the right forearm
#: crosses in front of the belly (z > 0) and the head sits forward of the neck.
FIGURE = (
    ((0.0, 0.9, 0.0), (0.0, 1.35, 0.0), 0.17),  # torso
    ((0.0, 1.60, 0.05), (0.0, 1.64, 0.05), 0.11),  # head, forward
    ((0.0, 1.40, 0.0), (0.0, 1.55, 0.0), 0.05),  # neck
    ((-0.1, 0.85, 0.0), (-0.14, 0.05, 0.0), 0.075),  # legs
    ((0.1, 0.85, 0.0), (0.14, 0.05, 0.0), 0.075),
    ((-0.2, 1.42, 0.0), (-0.72, 1.0, 0.0), 0.05),  # left arm, out
    ((0.2, 1.42, 0.0), (0.30, 1.10, 0.12), 0.05),  # right upper arm, forward
    ((0.30, 1.10, 0.12), (-0.02, 1.02, 0.25), 0.045),  # right forearm, across the belly
)


def capsule_expr(a, b, r) -> str:
    """muparser expression of the signed distance to a capsule."""
    ax, ay, az = a
    dx, dy, dz = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    length2 = dx * dx + dy * dy + dz * dz
    t = f"min(max(((x-({ax}))*({dx})+(y-({ay}))*({dy})+(z-({az}))*({dz}))/{length2},0),1)"
    return f"sqrt((x-({ax})-{t}*({dx}))^2+(y-({ay})-{t}*({dy}))^2+(z-({az})-{t}*({dz}))^2)-{r}"


@lru_cache(maxsize=8)
def capsule_union(capsules=FIGURE, voxel: float = 0.02, remesh: float | None = None):
    """(V, 3), (F, 3) closed mesh of the union of capsules (outward, counter-clockwise)."""
    import pymeshlab

    expr = capsule_expr(*capsules[0])
    for c in capsules[1:]:
        expr = f"min({expr},{capsule_expr(*c)})"
    pts = np.array([p for a, b, r in capsules for p in (a, b)])
    rmax = max(r for _, _, r in capsules) + 2 * voxel
    lo, hi = pts.min(axis=0) - rmax, pts.max(axis=0) + rmax
    ms = pymeshlab.MeshSet()
    ms.create_implicit_surface(
        voxelsize=voxel,
        minx=lo[0],
        miny=lo[1],
        minz=lo[2],
        maxx=hi[0],
        maxy=hi[1],
        maxz=hi[2],
        expr=expr,
    )
    if remesh:
        ms.meshing_isotropic_explicit_remeshing(iterations=4, targetlen=pymeshlab.PureValue(remesh))
    m = ms.current_mesh()
    v = np.asarray(m.vertex_matrix(), dtype=np.float64)
    f = np.asarray(m.face_matrix(), dtype=np.int64)
    v.setflags(write=False)
    f.setflags(write=False)
    return v, f


def capsule_outline_distance(xy: np.ndarray, capsules=FIGURE) -> np.ndarray:
    """Signed distance (N,) of 2D points to the union of the capsules' projections.

    Exact for capsules; the projection of a capsule along z is the 2D stadium
    of its projected axis and radius (also for tilted axes).
    """
    d = np.full(len(xy), np.inf)
    for a, b, r in capsules:
        a2, b2 = np.array(a[:2]), np.array(b[:2])
        ab = b2 - a2
        den = float(ab @ ab)
        u = np.clip((xy - a2) @ ab / den, 0, 1) if den > 0 else np.zeros(len(xy))
        d = np.minimum(d, np.linalg.norm(xy - (a2 + u[:, None] * ab), axis=1) - r)
    return d


def rotation(ax: float, ay: float, az: float) -> np.ndarray:
    """3x3 rotation (column vectors) from x-y-z Euler angles in degrees."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", [ax, ay, az], degrees=True).as_matrix()


@lru_cache(maxsize=8)
def ellipsoid(axes=(0.5, 0.8, 0.3), angles=(20.0, 35.0, 10.0), subdiv: int = 5):
    """(V, 3), (F, 3) icosphere ellipsoid with semi-axes ``axes``, rotated by ``angles``.

    Its vertices lie exactly on the ellipsoid ``x^T Q x = 1`` with
    ``Q = R diag(1/axes²) R^T``.
    """
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.create_sphere(radius=1.0, subdiv=subdiv)
    m = ms.current_mesh()
    u = np.asarray(m.vertex_matrix(), dtype=np.float64)
    u /= np.linalg.norm(u, axis=1, keepdims=True)  # exactly on the unit sphere
    v = (u * np.array(axes)) @ rotation(*angles).T
    f = np.asarray(m.face_matrix(), dtype=np.int64)
    v.setflags(write=False)
    f.setflags(write=False)
    return v, f


def ellipsoid_outline(axes=(0.5, 0.8, 0.3), angles=(20.0, 35.0, 10.0)) -> np.ndarray:
    """2x2 matrix P of the projected outline ellipse ``x^T P x = 1`` (view along z).

    The Schur complement of the ellipsoid's quadric on its z row and column.
    """
    r = rotation(*angles)
    q = r @ np.diag(1.0 / np.square(axes)) @ r.T
    return q[:2, :2] - np.outer(q[:2, 2], q[2, :2]) / q[2, 2]
