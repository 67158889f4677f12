"""Which points lie inside the body's surface: the ray test the skeleton checks and the joint
confidences share.

A point is tested along a Fibonacci sphere of directions in one batched Embree call; a direction
counts as inside where its first hit meets a surface from the inside, by the normal of its part
oriented by the part's signed volume (ray parity and a file's winding are not trusted).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import template, welding
from .raycast import RayScene

# Directions each sample is tested along: a Fibonacci sphere, so that no axis is favoured (a
# point between the legs sees the legs sideways but escapes forward, back and down).
_INSIDE_DIRECTIONS = 16
# A sample is inside when at least this share of its directions meets a surface from its inside
# (by the normal of its part, oriented by the part's signed volume) ...
_INSIDE_VOTE = 0.5
# ... or when nearly every direction meets a surface at all: characters of interpenetrating parts
# (a neck stuck into a torso, a limb into a sleeve) show the outside of an inner part to a point
# inside the outer one.  A point outside the body escapes along half the sphere or more (measured
# in the gap between a hanging arm and the torso: 0.6 to 0.75 of directions hit).
_ENCLOSED_SHARE = 0.85
# A surface further than this (fraction of height) does not enclose the point: a point outside
# the body in front of the chest still sees the legs and the floor of its own scene far off.  A
# chibi's head measures 0.2 from its centre to its crown.
_INSIDE_REACH = 0.3
# Points along each bone tested (fractions of its length; its ends are joints, tested as joints).
_BONE_SAMPLES = np.linspace(0.15, 0.85, 5)


def sphere_directions(n: int = _INSIDE_DIRECTIONS) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = k * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), z, r * np.sin(phi)], axis=1)


def face_orientation(scene: RayScene) -> np.ndarray:
    """+1 for each triangle whose part (connected component) encloses a positive volume, else -1.

    Ray parity is not trusted, and neither is every file's winding: a part modelled inside out
    has its normals flipped as a whole, which its signed volume shows.
    """
    f = scene.faces
    n_v = len(scene.vertices)
    if len(f) == 0:
        return np.zeros(0)
    # Flat-shaded meshes split every corner: parts are welded by position first.
    weld = welding.weld_rounded(scene.vertices, 6)
    f = weld[f]
    rows = np.repeat(f[:, 0], 2)
    cols = f[:, 1:].ravel()
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_v, n_v))
    _, label = connected_components(graph, directed=False)
    v = scene.vertices - scene.vertices.mean(axis=0)
    g = scene.faces
    vol = np.einsum("ij,ij->i", v[g[:, 0]], np.cross(v[g[:, 1]], v[g[:, 2]]))
    part = label[f[:, 0]]
    per_part = np.bincount(part, weights=vol, minlength=label.max() + 1)
    return np.where(per_part[part] >= 0, 1.0, -1.0)


def inside_share(scene: RayScene, points: np.ndarray, orientation: np.ndarray | None = None) -> np.ndarray:
    """Per point, the share of directions whose first hit meets a surface from its inside (one
    batched Embree call over every point and direction)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros(0)
    if orientation is None:
        orientation = face_orientation(scene)
    dirs = sphere_directions()
    origins = np.repeat(points, len(dirs), axis=0)
    rays = np.tile(dirs, (len(points), 1))
    hits = scene.first_hits(origins, rays, max_distance=_INSIDE_REACH)
    tri = np.where(hits.hit, hits.triangle, 0)
    facing = np.einsum("ij,ij->i", hits.normal, rays) * orientation[tri]
    from_inside = (hits.hit & (facing > 0)).reshape(len(points), len(dirs)).mean(axis=1)
    enclosed = hits.hit.reshape(len(points), len(dirs)).mean(axis=1)
    # One figure per point: 1 where either test finds it inside, else the share of directions
    # that meet a surface at all (a point outside escapes along half the sphere or more).
    return np.where((from_inside >= _INSIDE_VOTE) | (enclosed >= _ENCLOSED_SHARE), 1.0, enclosed)


def _bones(names=template.JOINT_NAMES, parents=template.PARENT_INDEX):
    return [(p, j) for j, p in enumerate(parents) if p >= 0]


def bone_inside_scores(positions: np.ndarray, scene: RayScene, orientation=None) -> tuple[list, np.ndarray]:
    """Every bone (parent, child) and its inside measure, one batched ray call for all of them."""
    bones = _bones()
    a = positions[[p for p, _ in bones]]
    b = positions[[j for _, j in bones]]
    samples = a[:, None] + _BONE_SAMPLES[None, :, None] * (b - a)[:, None]
    share = inside_share(scene, samples.reshape(-1, 3), orientation).reshape(len(bones), -1)
    return bones, share.mean(axis=1)
