"""The outline walk: the silhouette's outline as one closed path from the head top, the crotch on
it (the top of the gap between the legs) and the feet (the lowest points down each leg from it),
and the side paths (foot -> hand tip along the body's outer side) that the arms are read from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skimage import measure

from ..errors import NotHumanoidError
from ..silhouette import Silhouette, nearest_run, row_runs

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


@dataclass(frozen=True)
class _Walk:
    path: np.ndarray  # the outline from the head top
    center_x: float
    i_crotch: int
    i_foot: dict
    side_path: dict
    crotch_rank: int = 0  # 0: the highest gap between the legs; 1, 2: the next lower ones


class NoReading(NotHumanoidError):
    """The silhouette allows no reading with this choice (no further armpit, seam or crotch)."""


def _walk(sil: Silhouette, crotch_rank: int = 0) -> _Walk:
    path = outline(sil)
    top_y = path[:, 1].max()
    # The head top: the middle of the outline's highest plateau.
    top_idx = np.flatnonzero(path[:, 1] >= top_y - 0.5 * sil.spacing)
    start = int(top_idx[len(top_idx) // 2])
    path = np.roll(path, -start, axis=0)
    rows, cols = np.nonzero(sil.mask)
    center_x = float(np.median(sil.xy(rows, cols)[:, 0]))

    i_crotch = _crotch(sil, path, center_x, crotch_rank)
    crotch = path[i_crotch]
    # CCW from the head top runs down the character's right side first, so the outline after the
    # crotch goes down the inside of the left leg, and before it the inside of the right leg.
    i_foot_l = _foot(path, i_crotch, +1, crotch[1], sil.spacing)
    i_foot_r = _foot(path, i_crotch, -1, crotch[1], sil.spacing)
    if i_foot_l is None or i_foot_r is None:
        raise NotHumanoidError("the crotch arch does not come down to two feet")
    side_path = {"left": np.vstack([path[i_foot_l:], path[:1]]), "right": path[: i_foot_r + 1][::-1]}
    return _Walk(path, center_x, i_crotch, {"left": i_foot_l, "right": i_foot_r}, side_path, crotch_rank)



# The crotch is looked for this far to either side of the body's middle (fraction of height).
_CROTCH_WINDOW = 0.12
# A crotch higher than this (fraction of height) is no crotch: the tallest legs (realistic adults)
# put it at 0.48, a long-legged stylised figure under 0.6.
_MAX_CROTCH = 0.7
# A crotch lower than this (fraction of height) is no gap between the legs.
_MIN_CROTCH = 0.02


def _crotch(sil: Silhouette, path: np.ndarray, center_x: float, rank: int = 0) -> int:
    """The highest outline point near the middle that has nothing under it: the top of the leg gap.

    ``rank`` 1, 2, ...: the top of the next lower stretch of such outline (a lower crotch: where a
    tunic's or a codpiece's underside was taken for the top of the gap)."""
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
    candidates = np.flatnonzero(underside & between & (path[:, 1] < _MAX_CROTCH))
    if len(candidates) == 0:
        raise NotHumanoidError("no gap between the legs under the body")
    if rank:
        # Stretches of underside along the outline, highest first.
        runs = np.split(candidates, np.flatnonzero(np.diff(candidates) > 1) + 1)
        runs.sort(key=lambda run: -path[run, 1].max())
        if rank >= len(runs):
            raise NoReading(f"no gap between the legs lower than the {rank} found")
        candidates = runs[rank]
    i = int(candidates[np.argmax(path[candidates, 1])])
    climbed = _climb(path, i, 2 * sil.spacing)
    # Up a narrow notch, not up the outside of the body: a crotch stays in the lower body.
    if path[climbed, 1] < _MAX_CROTCH:
        i = climbed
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
    back up (the outside of that leg).

    Back up is higher than the lowest point so far by the crotch's least height: a hand hanging
    beside the leg may reach lower than the foot, but the walk climbs the outside of the leg
    before it comes down to the hand.
    """
    n = len(path)
    order = (i_crotch + direction * np.arange(1, n)) % n
    y = path[order, 1]
    # Well above: the arch itself may wander a few pixels over the crotch point (a codpiece).
    lowest_so_far = np.minimum(np.minimum.accumulate(y), crotch_y)
    back_up = np.flatnonzero(y > lowest_so_far + _MIN_CROTCH)
    if len(back_up) == 0 or back_up[0] == 0:
        return None
    stretch = y[: back_up[0]]
    if crotch_y - stretch.min() < _MIN_CROTCH:
        return None
    sole = _sole_beside_lower(path[order[: back_up[0]]], crotch_y, spacing)
    if sole is not None:
        return int(order[sole])
    lowest = np.flatnonzero(stretch <= stretch.min() + 1e-9)
    return int(order[lowest[len(lowest) // 2]])


# A sole: the walk down the inside of a leg runs this far sideways and out, level (fraction of
# height: a realistic foot seen from the front is 0.05 wide, a chibi's 0.08) ...
_SOLE_WIDTH = 0.03
# ... in the lower half of the way from the lowest point up to the crotch (a foot is at the bottom
# of its leg); and a tip that the walk reaches after it lower than it by this much (fraction of
# height) is no foot.
_SOLE_BAND = 0.5
_BELOW_SOLE = 0.01


def _sole_beside_lower(stretch: np.ndarray, crotch_y: float, spacing: float) -> int | None:
    """The middle of the leg's sole where the walk down the inside of the leg (``stretch``, from
    the crotch) goes on past the sole's outer end down to a tip lower than it (a hand that hangs
    to the floor or below it beside short legs, flush with the foot's outer side); else None (the
    lowest point is the foot).

    A leg stands on the floor under the crotch: going down its inside, the walk lands on the sole
    and runs out along it, level; what goes on lower past the sole's outer end without the walk
    climbing back up hangs beside the leg.  Not chosen: telling a hand's end from a sole by its
    flatness (a chibi's slab hand ends in a level run as wide as a foot's).
    """
    x, y = stretch[:, 0], stretch[:, 1]
    tol = 1.5 * spacing
    n = len(stretch)
    runs, i = [], 0
    while i < n:  # level runs of the stretch, each point visited once
        j = i
        while j + 1 < n and abs(y[j + 1] - y[i]) <= tol:
            j += 1
        if np.ptp(x[i : j + 1]) >= _SOLE_WIDTH:
            runs.append((i, j))
        i = j + 1
    low = y.min()
    for i, j in runs:  # the first sole the walk lands on
        outward = abs(x[j] - stretch[0, 0]) > abs(x[i] - stretch[0, 0])
        if outward and y[i] < crotch_y - _MIN_CROTCH and y[i] <= low + _SOLE_BAND * (crotch_y - low):
            return (i + j) // 2 if y[j + 1 :].min(initial=np.inf) < y[i] - _BELOW_SOLE else None
    return None


def central_runs(sil: Silhouette, center_x: float):
    """Per row, the [x_start, x_end] of the filled run containing (or nearest to) center_x."""
    col = float((center_x - sil.x0) / sil.spacing)
    out = np.full((sil.shape[0], 2), np.nan)
    for r in range(sil.shape[0]):  # rows, not rays: a few hundred
        runs = row_runs(sil.mask[r])
        if len(runs) == 0:
            continue
        a, b = nearest_run(runs, col)
        out[r] = [sil.x0 + a * sil.spacing, sil.x0 + (b - 1) * sil.spacing]
    return out
