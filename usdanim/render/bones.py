"""Skeletons drawn as bones: one octahedron per bone, for stages with no skinned mesh.

A stage written by ``usdanim bvh2usd`` holds a Skeleton and its animation but
no mesh; drawing each bone as the familiar octahedral "bone" shape (a point at
the joint, a square ring a quarter of the way along, a point at the child) lets
the raster show the motion. Pure numpy; world positions in, triangles out.
"""

from __future__ import annotations

import numpy as np

__all__ = ["bone_pairs", "bone_faces", "bone_points", "BONE_COLOR"]

BONE_COLOR = (0.55, 0.62, 0.75)  # linear RGB, a light steel blue
_WIDTH = 0.1  # ring half-width as a fraction of the bone's length
_RING = 0.25  # where the ring sits along the bone

# Vertex order per bone: 0 head, 1-4 ring, 5 tail. Counter-clockwise seen from outside.
_FACES = np.array(
    [[0, 2, 1], [0, 3, 2], [0, 4, 3], [0, 1, 4], [5, 1, 2], [5, 2, 3], [5, 3, 4], [5, 4, 1]]
)


def bone_pairs(rest_world: np.ndarray, parents: np.ndarray, *, min_length: float) -> np.ndarray:
    """(B, 2) int (parent joint, child joint) of the bones worth drawing.

    Parameters
    ----------
    rest_world : (J, 4, 4)
        Rest world transforms (USD row-vector convention).
    parents : (J,) int
        Parent index per joint, -1 for roots.
    min_length
        Bones shorter than this in the rest pose (e.g. zero-offset helper
        joints) are left out.
    """
    parents = np.asarray(parents)
    pos = np.asarray(rest_world)[:, 3, :3]
    pairs = [(int(p), j) for j, p in enumerate(parents) if p >= 0]
    keep = [pr for pr in pairs if np.linalg.norm(pos[pr[1]] - pos[pr[0]]) >= min_length]
    return np.array(keep, dtype=np.int64).reshape(-1, 2)


def bone_faces(n_bones: int) -> np.ndarray:
    """(8·B, 3) triangles into the points of :func:`bone_points`."""
    return (_FACES[None] + 6 * np.arange(n_bones)[:, None, None]).reshape(-1, 3)


def bone_points(world: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(6·B, 3) octahedron points for world joint transforms (J, 4, 4).

    The ring is oriented by the head joint's own axes (the axis most
    perpendicular to the bone), so it turns with the joint instead of flipping.
    """
    world = np.asarray(world, dtype=np.float64)
    head = world[pairs[:, 0], 3, :3]
    tail = world[pairs[:, 1], 3, :3]
    d = tail - head
    length = np.linalg.norm(d, axis=1, keepdims=True)
    axis = d / np.where(length > 0, length, 1.0)
    frames = world[pairs[:, 0], :3, :3]  # rows: the joint's x, y, z axes in world space
    frames = frames / np.maximum(np.linalg.norm(frames, axis=2, keepdims=True), 1e-12)
    k = np.argmin(np.abs(np.einsum("bij,bj->bi", frames, axis)), axis=1)
    u = frames[np.arange(len(pairs)), k]
    u = u - np.sum(u * axis, axis=1, keepdims=True) * axis
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    v = np.cross(axis, u)
    w = _WIDTH * length
    centre = head + _RING * d
    ring = [centre + w * u, centre + w * v, centre - w * u, centre - w * v]
    return np.stack([head, *ring, tail], axis=1).reshape(-1, 3)
