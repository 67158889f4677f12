"""The character's plane of mirror symmetry, whose normal is its left-right axis.

The spread of the surface across the floor gives the left-right axis of a character in a T-pose at
once: the arm span.  With the arms down, a backpack, a cape, a tail or long feet can spread it as far front to back, and the spread alone may take the depth for the span.  A
humanoid's sagittal plane is a plane of mirror symmetry (the left arm onto the right, the left leg
onto the right); its coronal plane is none (the face onto the back of the head, the toes onto the
heels, a backpack onto the chest).  Where the spread does not clearly tell, the vertical plane whose
mirror image of the surface lies nearest to the surface itself gives the axis.
"""

from __future__ import annotations

import numpy as np

# Below this ratio of the largest spread over the other, the spread may not tell the span from the
# depth.  Measured on the shared characters: T-poses 1.3 (KayKit's barrel bodies) to 29, their
# copies with the arms lowered 80 degrees 1.0 to 6.6; a backpack or a tail took CesiumMan and
# KayKit_Knight down to 1.0.
CLEAR_SPREAD = 3.0
# Vertical planes tried, this many over half a turn (5 degrees apart; the best is refined between).
_CANDIDATES = 36
# Surface samples the mirror images are measured on (area-weighted, drawn with a fixed seed).
_SAMPLES = 3000
# The spread's axis is kept unless another plane's mirror image lies this much nearer (ratio).  On
# every shared character and lowered-arm copy the sagittal plane mirrors the surface nearer than the
# coronal one (0.88 of its distance at most), while a shield held on one arm makes the sagittal
# plane 1.6 times worse than the coronal: only a plane twice as near overrules the spread.
_CLEARLY_NEARER = 0.5


def mirror_distance(points: np.ndarray, tree, normal: np.ndarray) -> float:
    """Mean distance from each point's mirror image, across the vertical plane with this normal
    through the points' median, to the nearest point.  Every point counts: a trimmed or median
    distance drops the very parts that have no mirror image (the face, the toes, a backpack).  So a
    prop held on one side (a shield) weighs against the right plane: the spread decides wherever it
    can."""
    offset = (points - np.median(points, axis=0)) @ normal
    mirrored = points - 2.0 * offset[:, None] * normal
    d, _ = tree.query(mirrored)
    return float(d.mean())


def left_right_axis(centroids, areas, e1, e2, spread_axis: np.ndarray, spread_ratio: float):
    """The left-right axis (a unit vector in the floor plane spanned by ``e1`` and ``e2``, sign
    arbitrary) and how it was chosen.

    ``spread_axis`` is the direction of the surface's largest spread (in world space), and
    ``spread_ratio`` its variance over the other's.
    """
    if spread_ratio >= CLEAR_SPREAD or len(centroids) < 16:
        return spread_axis, "span"
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(0)
    keep = areas > 0
    p = areas[keep] / areas[keep].sum()
    pick = rng.choice(np.flatnonzero(keep), size=min(_SAMPLES, int(keep.sum())), replace=True, p=p)
    points = centroids[pick]
    tree = cKDTree(points)
    angles = np.arange(_CANDIDATES) * (np.pi / _CANDIDATES)
    normals = np.cos(angles)[:, None] * e1 + np.sin(angles)[:, None] * e2
    costs = np.array([mirror_distance(points, tree, n) for n in normals])  # 36 batched queries
    k = int(np.argmin(costs))
    # Between the best plane and its neighbours: the vertex of the parabola through the three.
    a, b, c = costs[(k - 1) % _CANDIDATES], costs[k], costs[(k + 1) % _CANDIDATES]
    shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) > 0 else 0.0
    best = angles[k] + float(np.clip(shift, -0.5, 0.5)) * (np.pi / _CANDIDATES)
    best_axis = np.cos(best) * e1 + np.sin(best) * e2
    spread_cost = mirror_distance(points, tree, spread_axis)
    if mirror_distance(points, tree, best_axis) < _CLEARLY_NEARER * spread_cost:
        return best_axis / np.linalg.norm(best_axis), "mirror symmetry"
    return spread_axis, "span"
