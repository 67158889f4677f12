"""How a limb is marched for its joints: the step and the gaps stepped over, the mask that keeps a
march inside its limb, the straight prolongation of a chain that stopped short, and the joint
between two rigid parts of a limb."""

from __future__ import annotations

import numpy as np

# March step, fraction of height: 120 slices over a T-pose arm span.
STEP = 0.008
# Widest gap between two parts of a limb the march steps over (a robot's knee), fraction of height.
BRIDGE = 0.06


def _extend(points, target, direction, at_start, min_gap):
    """Prolong a chain along ``direction`` to the plane through ``target`` across it."""
    end = points[0] if at_start else points[-1]
    gap = (target - end) @ direction
    if (at_start and gap < -min_gap) or (not at_start and gap > min_gap):
        extra = end + gap * direction
        return np.vstack([extra, points]) if at_start else np.vstack([points, extra])
    return points

def _within(sil, mask=None):
    mask = sil.mask if mask is None else mask

    def inside(point):
        r, c = int(sil.row(point[1])), int(sil.col(point[0]))
        return 0 <= r < sil.shape[0] and 0 <= c < sil.shape[1] and bool(mask[r, c])

    return inside


# Where a limb is built of rigid parts, its middle joint is looked for this far (a share of the
# limb's root-to-end length: shoulder to wrist, hip to ankle) either side of where the ratio puts
# it: the upper arm of a robot or a mannequin runs from 0.3 to 0.8 of shoulder-to-wrist, a human's
# 0.56, the thigh 0.5 of hip-to-ankle (Drillis & Contini).
_ARTICULATION_WINDOW = 0.25
# A part's end cap faces along the limb (within ~45 degrees) and lies on its axis (within half its
# radius of the chain): a sleeve's wall or the limb's own skin, grazed where the chain bends, do not.
_CAP_LAYERS = 16
_CAP_FACING = 0.7
_CAP_OFF_AXIS = 0.5


def articulation(scene, arm, at: float, reach: float) -> float:
    """Arc length along the chain ``arm`` (an arm's or a leg's) of the joint between two of its rigid
    parts nearest ``at``, within ``at`` +- ``_ARTICULATION_WINDOW * reach``; ``at`` itself where
    the limb shows none there.

    A robot's or a mannequin's limb is built of separate parts and bends only between them: rays
    along the limb's axis meet the end caps that close one part and open the next (a human limb of
    one skin has none inside it), several rays side by side the same cap.  The joint goes to the cap nearest where the template's
    ratio puts it.  Measured: Quaternius_Robot's elbows 7.1-11.6 -> 2.0-2.5 % of height from the
    artist's, RobotExpressive's 9.8-10.0 -> 2.0-2.3 %; CryptovoxelsAvatar's knee pieces 3.9 ->
    2.1 %, Quaternius_Skeleton's knees 2.5-2.6 -> 1.4 %.
    """
    window = _ARTICULATION_WINDOW * reach
    start, end = arm.at_length(at - window), arm.at_length(at + window)
    length = float(np.linalg.norm(end - start))
    if length <= 0:
        return at
    d = (end - start) / length
    radius = float(np.median([sl.radius for sl in arm.slices]))
    ray, dist, tri, offset = parallel_hits(scene, start, d, _SPREAD * radius)
    if len(dist) == 0:
        return at
    corners = scene.vertices[scene.faces[tri]]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-18)[:, None]
    hit = start + offset[ray] + dist[:, None] * d
    off_axis = np.linalg.norm(hit[:, None] - arm.points[None], axis=2).min(axis=1)
    cap = (np.abs(normal @ d) > _CAP_FACING) & (dist <= length) & (off_axis <= (_CAP_OFF_AXIS + _SPREAD) * radius)
    cap[cap] = seen_by_several(dist[cap], ray[cap], _CAP_OFF_AXIS * radius)
    if not cap.any():
        return at
    s = at - window + dist[cap]
    return float(s[np.argmin(np.abs(s - at))])


# Rays cast side by side along a limb's axis (the axis and four around it, this share of the limb's
# radius off it): a surface across the limb is seen by several at once; a hole in it (an open scan,
# a face missing) hides it from one ray at most, and a stray face is met by one only.
_SPREAD = 0.3
_PARALLEL = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


def parallel_hits(scene, start, direction, spread: float):
    """Every hit of the rays from ``start`` along ``direction`` and four beside them ``spread`` off
    it, in one batched cast: (ray index, distance, triangle, each ray's offset from ``start``)."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    ref = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(d, ref)
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    offset = spread * (_PARALLEL[:, :1] * u + _PARALLEL[:, 1:] * v)
    ray, dist, tri = scene.all_hits(np.asarray(start, float) + offset, np.tile(d, (len(offset), 1)), max_hits=_CAP_LAYERS)
    return ray, dist, tri, offset


def seen_by_several(dist: np.ndarray, ray: np.ndarray, tolerance: float) -> np.ndarray:
    """Per hit, whether at least two of the rays meet a surface within ``tolerance`` of its distance."""
    near = np.abs(dist[:, None] - dist[None, :]) <= tolerance
    rays = ray[None, :] == np.arange(len(_PARALLEL))[:, None]
    return (near.astype(int) @ rays.T.astype(int) > 0).sum(axis=1) >= 2
