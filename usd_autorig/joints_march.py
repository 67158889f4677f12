"""How a limb is marched for its joints: the step and the gaps stepped over, the mask that keeps a
march inside its limb, and the straight prolongation of a chain that stopped short."""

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
