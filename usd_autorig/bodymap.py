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
    """Walk the outline: crotch, then each leg down to its foot, then each side path up to the head.

    The walk starts from the crotch, not from the body's lateral extremes, so that it holds for
    any arm pose from T to arms hanging down: hands may hang lower or reach further out than
    anything else.
    """
    path = outline(sil)
    top_y = path[:, 1].max()
    # The head top: the middle of the outline's highest plateau.
    top_idx = np.flatnonzero(path[:, 1] >= top_y - 0.5 * sil.spacing)
    start = int(top_idx[len(top_idx) // 2])
    path = np.roll(path, -start, axis=0)
    n = len(path)
    rows, cols = np.nonzero(sil.mask)
    center_x = float(np.median(sil.xy(rows, cols)[:, 0]))

    i_crotch = _crotch(sil, path, center_x)
    crotch = path[i_crotch]
    # CCW from the head top runs down the character's right side first, so the outline after the
    # crotch goes down the inside of the left leg, and before it the inside of the right leg.
    i_foot_l = _foot(path, i_crotch, +1, crotch[1], sil.spacing)
    i_foot_r = _foot(path, i_crotch, -1, crotch[1], sil.spacing)
    if i_foot_l is None or i_foot_r is None:
        raise NotHumanoidError("the crotch arch does not come down to two feet")
    arch = path[i_foot_r : i_foot_l + 1]
    side_path = {"left": np.vstack([path[i_foot_l:], path[:1]]), "right": path[: i_foot_r + 1][::-1]}
    armpit, hand = {}, {}
    for side in SIDES:
        # The first turn out of the side path that leads along a whole arm: a rib, a belt buckle
        # or a hip plate turns out too, but comes back within a few centimetres.
        for i_armpit, point in _armpits(side_path[side], SIGN[side], crotch[1]):
            tip = _hand(side_path[side], i_armpit, SIGN[side])
            if np.linalg.norm(tip - point) >= _MIN_ARM_REACH:
                armpit[side], hand[side] = point, tip
                break
        else:
            raise NotHumanoidError(f"no armpit on the character's {side} side: the arm is not clear of the body")
    return BodyMap(
        outline=path,
        center_x=center_x,
        top=path[0],
        crotch=crotch,
        hand=hand,
        foot={"left": path[i_foot_l], "right": path[i_foot_r]},
        armpit=armpit,
        arch=arch,
        side_path=side_path,
    )


# From the armpit to the hand tip, at least (fraction of height; a chibi's arm measures 0.2).
_MIN_ARM_REACH = 0.12
# How far above the armpit a hand tip may be (fraction of height): a T-pose arm rising slightly.
_HAND_ABOVE_ARMPIT = 0.06
# The crotch is looked for this far to either side of the body's middle (fraction of height).
_CROTCH_WINDOW = 0.12
# A crotch lower than this (fraction of height) is no gap between the legs.
_MIN_CROTCH = 0.04


def _crotch(sil: Silhouette, path: np.ndarray, center_x: float) -> int:
    """The highest outline point near the middle that has nothing under it: the top of the leg gap."""
    filled = sil.mask.any(axis=0)
    lowest = np.where(filled, np.argmax(sil.mask, axis=0), sil.shape[0])
    cols = np.clip(sil.col(path[:, 0]), 0, sil.shape[1] - 1)
    bottom_y = sil.y0 + lowest[cols] * sil.spacing
    underside = np.abs(path[:, 1] - bottom_y) <= 1.5 * sil.spacing
    # Between the feet: from the middle of the nearest foot on one side of the body's middle to the
    # middle of the nearest on the other (feet touching at the floor leave only a slit between them).
    on_floor = filled & (sil.y0 + lowest * sil.spacing < _MIN_CROTCH)
    feet = row_runs(on_floor)
    centers = sil.x0 + (feet.mean(axis=1) - 0.5) * sil.spacing if len(feet) else np.zeros(0)
    right, left = centers[centers < center_x], centers[centers >= center_x]
    if len(right) and len(left):
        between = (path[:, 0] > right.max()) & (path[:, 0] < left.min())
    else:
        between = np.abs(path[:, 0] - center_x) < _CROTCH_WINDOW
    candidates = np.flatnonzero(underside & between & (path[:, 1] < 0.7))
    if len(candidates) == 0:
        raise NotHumanoidError("no gap between the legs under the body")
    i = int(candidates[np.argmax(path[candidates, 1])])
    i = _climb(path, i, 2 * sil.spacing)
    if path[i, 1] < _MIN_CROTCH:
        raise NotHumanoidError("no gap between the legs: the crotch arch is flat")
    return i


def _climb(path: np.ndarray, i: int, slack: float) -> int:
    """Follow the outline up from ``i`` to the top of its notch (a gap too narrow for a pixel
    column to see its top is still on the outline)."""
    n = len(path)
    for _ in range(n):  # each round moves up; the outline is finite
        best = i
        for direction in (1, -1):
            j = i
            for _ in range(n):  # walk along the notch's side while it does not drop away
                k = (j + direction) % n
                if path[k, 1] < path[i, 1] - slack:
                    break
                j = k
                if path[j, 1] > path[best, 1]:
                    best = j
        if best == i:
            break
        i = best
    # A flat notch top (a robot's pelvis plate): its middle.
    top = path[i, 1]
    ends = []
    for direction in (1, -1):
        j = i
        for _ in range(n):  # along the plateau
            k = (j + direction) % n
            if path[k, 1] < top - slack:
                break
            j = k
        ends.append(j)
    span = (ends[0] - ends[1]) % n
    return (ends[1] + span // 2) % n


def _foot(path: np.ndarray, i_crotch: int, direction: int, crotch_y: float, spacing: float) -> int | None:
    """Walking from the crotch down the inside of a leg: the lowest point before the walk climbs
    back above the crotch (up the outside of that leg)."""
    n = len(path)
    order = (i_crotch + direction * np.arange(1, n)) % n
    y = path[order, 1]
    # Well above: the arch itself may wander a few pixels over the crotch point (a codpiece).
    back_up = np.flatnonzero(y > crotch_y + _MIN_CROTCH)
    if len(back_up) == 0 or back_up[0] == 0:
        return None
    stretch = y[: back_up[0]]
    if crotch_y - stretch.min() < _MIN_CROTCH:
        return None
    lowest = np.flatnonzero(stretch <= stretch.min() + 1e-9)
    return int(order[lowest[len(lowest) // 2]])


def _hand(side: np.ndarray, i_armpit: int, sign: float) -> np.ndarray:
    """The arm's far end: of the outline loop from the armpit around the arm and back over the
    shoulder, the point farthest from the armpit (the tip in a T, the lowest point hanging down)."""
    armpit = side[i_armpit]
    rest = side[i_armpit:]
    back = np.flatnonzero((sign * (rest[:, 0] - armpit[0]) <= 0) & (rest[:, 1] > armpit[1]))
    loop = rest[: back[0]] if len(back) else rest
    # From T to hanging down, the hand is never above the armpit by more than the arm is thick;
    # a chibi head wider than the shoulders must not be taken for it.
    loop = loop[loop[:, 1] <= armpit[1] + _HAND_ABOVE_ARMPIT]
    return loop[int(np.argmax(np.linalg.norm(loop - armpit, axis=1)))]


def _lowest(y: np.ndarray) -> int:
    """Index of the middle of the lowest plateau."""
    idx = np.flatnonzero(y <= y.min() + 1e-9)
    return int(idx[len(idx) // 2])


def _armpits(side: np.ndarray, sign: float, crotch_y: float):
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
    # One candidate per run of turning points, in order up the side path.
    starts = candidates[np.concatenate([[True], np.diff(candidates) > 1])] if len(candidates) else candidates
    for i in starts:
        ahead = min(int(np.searchsorted(arc, arc[i] + _HEADING_WINDOW)), len(side) - 1)
        k = int(i) + int(np.argmax(side[i : ahead + 1, 1]))
        yield k, side[k]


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
