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

    A robot's or a mannequin's limb is built of separate parts and bends only between them: one
    ray along the limb's axis meets the end caps that close one part and open the next (a human
    limb of one skin has none inside it).  The joint goes to the cap nearest where the template's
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
    _, dist, tri = scene.all_hits(start[None], d[None], max_hits=_CAP_LAYERS)
    if len(dist) == 0:
        return at
    corners = scene.vertices[scene.faces[tri]]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-18)[:, None]
    hit = start + dist[:, None] * d
    off_axis = np.linalg.norm(hit[:, None] - arm.points[None], axis=2).min(axis=1)
    radius = float(np.median([sl.radius for sl in arm.slices]))
    cap = (np.abs(normal @ d) > _CAP_FACING) & (dist <= length) & (off_axis <= _CAP_OFF_AXIS * radius)
    if not cap.any():
        return at
    s = at - window + dist[cap]
    return float(s[np.argmin(np.abs(s - at))])
