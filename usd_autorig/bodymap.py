"""Silhouette outline -> body map (Lopez & Poirel 2013, sec. 2, fig. 1b).

The outline of the silhouette is walked as one closed path, counter-clockwise from the top of the
head.  On it: the hand tips (the lateral extremes), the feet (the lowest points on each side), the
*crotch arch* (the stretch of outline between the two feet; its highest point is the crotch) and
the two *side paths* (foot -> hand tip along the body's outer side; where a side path stops
climbing and turns out along the underside of the arm is the armpit).  The paper leaves these
searches open; each is defined below where it is made.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from skimage import measure

from .errors import NotHumanoidError
from .silhouette import Silhouette, row_runs

# Arc length (fraction of height) over which the outline's heading is read: longer than a belt or
# a hem jog, shorter than a forearm.
_HEADING_WINDOW = 0.03
# Length of outline (fraction of height) over which an arm's underside keeps going out.
_ARM_STRETCH = 0.08
# A side path "climbs" while its heading is steeper than this (sine of ~20 degrees); the armpit is
# where it stops climbing.
_CLIMB = 0.35
# The armpit must sit this far above the crotch (a hem or a belt lower down is not an armpit).
_ARMPIT_ABOVE_CROTCH = 0.05


@dataclass(frozen=True)
class BodyMap:
    outline: np.ndarray  # (n, 2) closed outline, counter-clockwise, starting at the head top
    center_x: float
    top: np.ndarray  # (2,) head top
    crotch: np.ndarray
    hand: dict  # side ("left"/"right") -> (2,) hand tip
    foot: dict  # side -> (2,) lowest outline point of the foot
    armpit: dict  # side -> (2,)
    arch: np.ndarray  # (k, 2) the crotch arch
    side_path: dict  # side -> (k, 2) foot -> hand tip
    notes: tuple[str, ...] = field(default=())


SIDES = ("left", "right")
SIGN = {"left": 1.0, "right": -1.0}


def outline(sil: Silhouette) -> np.ndarray:
    """The silhouette's outer outline as an ordered closed path in the normalised frame, CCW."""
    padded = np.pad(sil.mask.astype(float), 1)
    contours = measure.find_contours(padded, 0.5)
    if not contours:
        raise NotHumanoidError("the frontal silhouette is empty")
    rc = max(contours, key=len)[:-1] - 1.0  # drop the repeated closing point and the pad
    xy = sil.xy(rc[:, 0], rc[:, 1])
    x, y = xy[:, 0], xy[:, 1]
    if 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
        xy = xy[::-1]
    return xy


def body_map(sil: Silhouette, where: str = "") -> BodyMap:
    path = outline(sil)
    top_y = path[:, 1].max()
    # The head top: the middle of the outline's highest plateau.
    top_idx = np.flatnonzero(path[:, 1] >= top_y - 0.5 * sil.spacing)
    start = int(top_idx[len(top_idx) // 2])
    path = np.roll(path, -start, axis=0)
    rows, cols = np.nonzero(sil.mask)
    center_x = float(np.median(sil.xy(rows, cols)[:, 0]))

    # CCW from the top: down the character's right (-x) side first.
    i_hand_r = int(np.argmin(path[:, 0]))
    i_hand_l = int(np.argmax(path[:, 0]))
    if not i_hand_r < i_hand_l:
        raise NotHumanoidError("the outline has no left and right extremities (arms) on either side of the head")
    between = np.arange(i_hand_r, i_hand_l + 1)
    lower = path[between]
    right_side = lower[:, 0] < center_x
    left_side = ~right_side
    if not right_side.any() or not left_side.any():
        raise NotHumanoidError("the silhouette has no feet on both sides")
    i_foot_r = int(between[right_side][_lowest(lower[right_side, 1])])
    i_foot_l = int(between[left_side][_lowest(lower[left_side, 1])])
    if not i_hand_r < i_foot_r < i_foot_l < i_hand_l:
        raise NotHumanoidError("the outline does not run hand, foot, foot, hand: no two legs found")
    arch = path[i_foot_r : i_foot_l + 1]
    crotch = arch[int(np.argmax(arch[:, 1]))]
    if crotch[1] - min(path[i_foot_r, 1], path[i_foot_l, 1]) < 0.05:
        raise NotHumanoidError("no gap between the legs: the crotch arch is flat")

    side_path = {"left": path[i_foot_l : i_hand_l + 1], "right": path[i_hand_r : i_foot_r + 1][::-1]}
    armpit = {side: _armpit(side_path[side], SIGN[side], crotch[1]) for side in SIDES}
    for side in SIDES:
        if armpit[side] is None:
            raise NotHumanoidError(f"no armpit on the character's {side} side: the arm is not clear of the body")
    return BodyMap(
        outline=path,
        center_x=center_x,
        top=path[0],
        crotch=crotch,
        hand={"left": path[i_hand_l], "right": path[i_hand_r]},
        foot={"left": path[i_foot_l], "right": path[i_foot_r]},
        armpit=armpit,
        arch=arch,
        side_path=side_path,
    )


def _lowest(y: np.ndarray) -> int:
    """Index of the middle of the lowest plateau."""
    idx = np.flatnonzero(y <= y.min() + 1e-9)
    return int(idx[len(idx) // 2])


def _armpit(side: np.ndarray, sign: float, crotch_y: float) -> np.ndarray | None:
    """Where the side path (foot -> hand) stops climbing and turns out along the arm.

    The turn must hold over a short and a long stretch: a belt or a hem jogs outward for a short
    stretch and climbs again; the underside of an arm keeps going out.
    """
    step = np.linalg.norm(np.diff(side, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    turning = (side[:, 1] > crotch_y + _ARMPIT_ABOVE_CROTCH) & (arc[-1] - arc > _ARM_STRETCH)
    for window, outward in ((_HEADING_WINDOW, 0.3), (_ARM_STRETCH, 0.0)):
        ahead = np.minimum(np.searchsorted(arc, arc + window), len(side) - 1)
        heading = side[ahead] - side
        length = np.linalg.norm(heading, axis=1)
        turning &= (heading[:, 1] < _CLIMB * length) & (sign * heading[:, 0] > outward * length) & (length > 0)
    candidates = np.flatnonzero(turning)
    if len(candidates) == 0:
        return None
    i = int(candidates[0])
    ahead = min(int(np.searchsorted(arc, arc[i] + _HEADING_WINDOW)), len(side) - 1)
    window = side[i : ahead + 1]
    return window[int(np.argmax(window[:, 1]))]


def central_runs(sil: Silhouette, center_x: float):
    """Per row, the [x_start, x_end] of the filled run containing (or nearest to) center_x."""
    col = float((center_x - sil.x0) / sil.spacing)
    out = np.full((sil.shape[0], 2), np.nan)
    for r in range(sil.shape[0]):  # rows, not rays: a few hundred
        runs = row_runs(sil.mask[r])
        if len(runs) == 0:
            continue
        dist = np.where((runs[:, 0] <= col) & (runs[:, 1] > col), 0.0, np.minimum(abs(runs[:, 0] - col), abs(runs[:, 1] - 1 - col)))
        a, b = runs[int(np.argmin(dist))]
        out[r] = [sil.x0 + a * sil.spacing, sil.x0 + (b - 1) * sil.spacing]
    return out
