"""Silhouette outline -> body map (Lopez & Poirel 2013, sec. 2, fig. 1b).

The outline of the silhouette is walked as one closed path, counter-clockwise from the top of the
head.  On it: the hand tips (the lateral extremes), the feet (the lowest points on each side), the
*crotch arch* (the stretch of outline between the two feet; its highest point is the crotch) and
the two *side paths* (foot -> hand tip along the body's outer side; where a side path stops
climbing and turns out along the underside of the arm is the armpit).  The paper leaves these
searches open; each is defined below where it is made.

Arms against the body.  Where an arm hangs close to the body, the front silhouette shows no gap
between them: the side path never turns out (no armpit), or turns out only under a hand that hangs
free below the contact (an "arm" a fist long).  The outline cannot separate them; the depth of the
frontal grid can, so the body map cuts the silhouette along the seam between arm and body and
walks it again:

* Evidence (``silhouette.depth_seams``): inside the silhouette, the first solid shell's depth
  steps between horizontal neighbours, or dips into a narrow valley, by more than a smooth surface
  can away from its rim.
* Where: a seam is only looked for from where an arm's seam must begin.  On a side with no armpit:
  at the side path's turns (the notch under a hand hanging free), else wherever a depth seam meets
  the outline (a hand reaching the floor beside the foot).  On a side whose outline arm is only the
  end of an arm (``_arm_end_only``: short, its two edges diverging): at that armpit.  Faces, belts,
  coats and armour make depth seams too; they are never followed from anywhere else.
* How (``_arm_seams``): one dynamic programme over the rows per side: the smooth curve up from a
  start, inside the silhouette and on its own side of the body, coming nearer the body's middle and
  never turning out again once it has, that runs on depth seams for the longest stretch (at least
  ``_SEAM_SUPPORT`` of it).  Where the seams stop, the contact ends: that top is the armpit.
* Check (``_arm_at``): the seam is cut as a one-pixel slit open to the gap it starts from, and the
  walk made again must find, from the slit's top, a whole arm: a hand tip ``_MIN_ARM_REACH`` away,
  the seam along the arm's long axis (within 45 degrees; the root of a T-pose arm shows the torso's
  side as a seam across the arm), and, for an arm that showed no armpit at all, a hand hanging
  down to the hip.  Otherwise the cut is undone.
* The cut stays in ``sil.mask`` (in place), so that the joints see the arm apart from the torso.

Not chosen: cutting the silhouette along every steep depth edge tears chibi faces, helmets and
armour apart (the head or the torso comes off as its own blob); a side view shows a hanging arm in
front of the torso, never beside it; clustering each row's depths finds as many layers as a coat
has, with nothing to say which one is the arm.  A seam followed from where an arm must begin, and
kept only when the walk then finds an arm, uses a depth edge only where it means one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from skimage import measure

from .errors import NotHumanoidError
from .silhouette import SEAM_STEP, Silhouette, depth_seams, nearest_run, row_runs

# Arc length (fraction of height) over which the outline's heading is read: longer than a belt or
# a hem jog, shorter than a forearm.
_HEADING_WINDOW = 0.03
# Length of outline (fraction of height) over which an arm's underside keeps going out.
_ARM_STRETCH = 0.08
# An armpit candidate with the side path in this band below it (fraction of height) reaching this
# much further out is at the far end of a notch, not on the body's side (measured: real armpits
# 0.03 at most, a skeleton's gaps between ribs 0.08 to 0.11).
_NOTCH_BAND = 0.05
_NOTCH_DEPTH = 0.05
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
    anything else.  Where an arm lies against the body, the seam between them is found in depth
    and cut into ``sil.mask`` (in place: the joints must see the arm apart from the torso), and the
    walk is made again (see the module's docstring).
    """
    walk = _walk(sil)
    crotch_y = walk.path[walk.i_crotch][1]
    evidence = depth_seams(sil)
    arms, notes = {}, []
    for side in SIDES:
        sign = SIGN[side]
        arm, turns = _outline_arm(sil, walk.side_path[side], sign, crotch_y, walk.center_x)
        if arm is not None:
            arms[side] = arm
            if not _arm_end_only(walk.side_path[side], arm, sign):
                continue
            # Only the end of an arm shows: does the arm go on above the armpit, against the body?
            tiers = [[arm[0]]]
        else:
            # No arm shows at all: it lies against the body from the shoulder down, and its seam
            # starts at a turn of the side path (the notch under a hand hanging free), else
            # wherever a depth seam meets the outline (a hand that reaches the floor).
            tiers = [turns, _touches(sil, walk.side_path[side], evidence)]
        freed = _free_arm(sil, walk, evidence, tiers, side, crotch_y, hanging=arm is None)
        if freed is not None:
            (arms[side], walk), seam_start = freed[:2], freed[2]
            notes.append(f"{side} arm cut free of the body along a depth seam from height "
                         f"{seam_start[1]:.2f} up to the armpit at {arms[side][0][1]:.2f}")
    for side in SIDES:
        if side not in arms:
            raise NotHumanoidError(f"no armpit on the character's {side} side: the arm is not clear of the body, "
                                   "and no seam in depth parts it from the body")
    path = walk.path
    return BodyMap(
        outline=path,
        center_x=walk.center_x,
        top=path[0],
        crotch=path[walk.i_crotch],
        hand={side: arms[side][1] for side in SIDES},
        foot={"left": path[walk.i_foot["left"]], "right": path[walk.i_foot["right"]]},
        armpit={side: arms[side][0] for side in SIDES},
        arch=path[walk.i_foot["right"] : walk.i_foot["left"] + 1],
        side_path=walk.side_path,
        notes=tuple(notes),
    )


def readings(sil: Silhouette, where: str = ""):
    """The body maps the silhouette allows, most likely first, each as ``(cut, body_map)``: ``cut``
    is a copy of ``sil`` with that reading's seams cut into its mask (the joints must see them).

    The skeleton checks take the first reading whose skeleton passes; a generator, so that the
    alternatives are only worked out when the first reading fails.  Raises the first reading's
    error when the silhouette allows none.
    """
    cut = dataclasses.replace(sil, mask=sil.mask.copy())
    yield cut, body_map(cut, where)


@dataclass(frozen=True)
class _Walk:
    path: np.ndarray  # the outline from the head top
    center_x: float
    i_crotch: int
    i_foot: dict
    side_path: dict


def _walk(sil: Silhouette) -> _Walk:
    path = outline(sil)
    top_y = path[:, 1].max()
    # The head top: the middle of the outline's highest plateau.
    top_idx = np.flatnonzero(path[:, 1] >= top_y - 0.5 * sil.spacing)
    start = int(top_idx[len(top_idx) // 2])
    path = np.roll(path, -start, axis=0)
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
    side_path = {"left": np.vstack([path[i_foot_l:], path[:1]]), "right": path[: i_foot_r + 1][::-1]}
    return _Walk(path, center_x, i_crotch, {"left": i_foot_l, "right": i_foot_r}, side_path)


# From the armpit to the hand tip, at least (fraction of height; a chibi's arm measures 0.2).
_MIN_ARM_REACH = 0.12
# How far above the armpit a hand tip may be (fraction of height): a T-pose arm rising slightly.
_HAND_ABOVE_ARMPIT = 0.06
# The hand tip lies within this angle of the direction the arm's underside leaves the armpit in
# (an elbow bent up to this much still reaches its hand).
_ARM_CONE = 40.0
# ... and the straight way from the armpit to it runs at least this much through the silhouette
# (an elbow bent by the cone's angle keeps ~70 % of it inside a forearm as wide as a tenth of it).
_THROUGH_ARM = 0.6
# The crotch is looked for this far to either side of the body's middle (fraction of height).
_CROTCH_WINDOW = 0.12
# A crotch higher than this (fraction of height) is no crotch: the tallest legs (realistic adults)
# put it at 0.48, a long-legged stylised figure under 0.6.
_MAX_CROTCH = 0.7
# A crotch lower than this (fraction of height) is no gap between the legs.
_MIN_CROTCH = 0.02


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
    candidates = np.flatnonzero(underside & between & (path[:, 1] < _MAX_CROTCH))
    if len(candidates) == 0:
        raise NotHumanoidError("no gap between the legs under the body")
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
    lowest = np.flatnonzero(stretch <= stretch.min() + 1e-9)
    return int(order[lowest[len(lowest) // 2]])


def _outline_arm(sil: Silhouette, side: np.ndarray, sign: float, crotch_y: float, center_x: float):
    """The armpit and hand tip the outline shows, or None; and every turn out of the side path,
    at any height (where the seam of an arm lying against the body may start).

    The armpit is the first turn out of the side path that leads along a whole arm: a rib, a belt
    buckle or a hip plate turns out too, but comes back within a few centimetres.  And it lies on
    its own side of the body's middle: a gap between a chest and a pelvis built apart, open on one
    side, leads the side path across the waist and out again along the gap's top.  Of those, the
    first on the body's side is taken: at the far end of a notch (the gap between two ribs of a
    skeleton) the side path just below reaches far further out (``_NOTCH_DEPTH``); only where
    every one is in a notch (a skeleton's arm lowered over its ribcage) is the first taken.
    """
    turns = [point for _, point in _armpits(side, sign, -np.inf)]
    in_notch = None
    for i_armpit, point in _armpits(side, sign, crotch_y):
        if sign * (point[0] - center_x) <= 0:
            continue
        tip = _hand(sil, side, i_armpit, sign)
        if np.linalg.norm(tip - point) < _MIN_ARM_REACH:
            continue
        below = side[:i_armpit]
        below = below[(below[:, 1] >= point[1] - _NOTCH_BAND) & (below[:, 1] < point[1])]
        if len(below) and (sign * below[:, 0]).max() - sign * point[0] > _NOTCH_DEPTH:
            in_notch = in_notch or (point, tip)
            continue
        return (point, tip), turns
    return in_notch, turns


def _hand(sil: Silhouette, side: np.ndarray, i_armpit: int, sign: float) -> np.ndarray:
    """The arm's far end: of the outline loop from the armpit around the arm and back over the
    shoulder, the point farthest from the armpit (the tip in a T, the lowest point hanging down)."""
    loop = _arm_loop(side, i_armpit, sign)
    if len(loop) == 0:
        return side[i_armpit]
    return _farthest_along_arm(sil, loop, side[i_armpit])


def _farthest_along_arm(sil: Silhouette, loop: np.ndarray, armpit: np.ndarray) -> np.ndarray:
    """The loop point farthest from the armpit that the arm itself reaches.

    It lies within _ARM_CONE of the direction the underside leaves the armpit in, and the
    straight way to it from the armpit runs mostly through the silhouette (through the arm).  A
    staff held in the hand or a shield's rim joins the outline too and may reach further, but only
    across the empty space beside the arm.
    """
    step = np.linalg.norm(np.diff(loop, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    k = min(int(np.searchsorted(arc, _ARM_STRETCH)), len(loop) - 1)
    offsets = loop - armpit
    distance = np.linalg.norm(offsets, axis=1)
    heading = offsets[k] / max(distance[k], 1e-12)
    ok = offsets @ heading >= np.cos(np.radians(_ARM_CONE)) * distance
    # Share of the straight way armpit -> point that is filled: one batch of samples per point.
    t = np.linspace(0.0, 1.0, 24)
    samples = armpit + t[None, :, None] * offsets[:, None, :]
    r = np.clip(sil.row(samples[..., 1]), 0, sil.shape[0] - 1)
    c = np.clip(sil.col(samples[..., 0]), 0, sil.shape[1] - 1)
    ok &= sil.mask[r, c].mean(axis=1) >= _THROUGH_ARM
    if not ok.any():
        return loop[int(np.argmax(distance))]
    candidates = np.flatnonzero(ok)
    return loop[int(candidates[np.argmax(distance[candidates])])]


def _arm_loop(side: np.ndarray, i_armpit: int, sign: float) -> np.ndarray:
    """The outline from the armpit around the arm and back over the shoulder, up to the arm's
    thickness above the armpit."""
    armpit = side[i_armpit]
    rest = side[i_armpit:]
    back = np.flatnonzero((sign * (rest[:, 0] - armpit[0]) <= 0) & (rest[:, 1] > armpit[1]))
    loop = rest[: back[0]] if len(back) else rest
    # From T to hanging down, the hand is never above the armpit by more than the arm is thick;
    # a chibi head wider than the shoulders must not be taken for it.
    return loop[loop[:, 1] <= armpit[1] + _HAND_ABOVE_ARMPIT]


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


# How the seam between an arm and the body may run up from its lower end: per row of pixels, this
# many columns toward the body's middle (2: an arm 27 degrees below horizontal; -1: a forearm tilted
# 45 degrees out), changing by at most one column from row to row (the seam is a smooth curve).
# Going up an arm that hangs from the shoulder, its inner edge comes nearer the body's middle; a
# seam that turns out again runs over the top of the shoulder or round the head: a step out costs
# more than a row on a depth seam gains, and once the seam has turned in it never turns out again.
_SEAM_STEPS = np.array([2, 1, 0, -1])
_SEAM_STEP_COST = np.array([0.0, 0.0, 0.0, 0.5])
# A seam is looked for up to this far (fraction of height: an adult's whole arm is 0.44).
_SEAM_REACH = 0.45
# A seam must be at least this long (fraction of height: a chibi's arm is 0.06 thick; a contact
# shorter than that is a touch, not an arm lying along the body) ...
_SEAM_MIN = 0.05
# ... and run on depth seams along this share of it, at least (the rest: where the parts are flush).
_SEAM_SUPPORT = 0.6
# The outline shows a whole arm when armpit and hand tip are this far apart (fraction of height: a
# chibi's whole arm, shoulder to finger tip, is 0.2 to 0.25, an adult's 0.44); closer, it may show
# only the end of an arm whose upper part lies against the body.
_WHOLE_ARM = 0.24
# Degrees by which a limb's two edges may diverge: more, and it is no whole limb.
_EDGES_DIVERGE = 35.0
# A seam runs along the arm (within 45 degrees of its long axis), not across it: a T-pose arm's
# root shows the torso's side as a seam too.
_SEAM_ALONG_ARM = np.cos(np.radians(45.0))
# At most this many seams per side are cut to see whether they free an arm.
_SEAM_TRIALS = 6
# An arm hanging against the body from the shoulder reaches down to the hip: its hand tip lies in
# this lower share of the way from the crotch up to the armpit, at least (an adult's fingertips
# hang below the crotch, a chibi's hands to a third of the way up; an ear or a lock of hair that a
# seam in the head frees hangs from far above).
_HANG_REACH = 0.4
# A part lying in front of an arm's contact with the body (a belt wider than the torso) hides it over
# a band at most this tall (fraction of height: a chibi's belt is 0.05, an adult's 0.03).
_OCCLUDER_BAND = 0.08
# Past its first rows the seam stays this many pixels inside the silhouette: the cut opens to the
# outside only where it starts, and the arm stays joined to the body at the shoulder.
_SEAM_INSET = 3


def _arm_end_only(side: np.ndarray, arm, sign: float) -> bool:
    """Whether the outline's arm may be only the end of an arm whose upper part lies against the
    body: it is short (``_WHOLE_ARM``), and its two edges diverge (``_EDGES_DIVERGE``).

    A whole limb's underside (armpit -> tip) and top run nearly parallel, its width changing
    slowly; the end of an arm sticking out below a contact has an underside as steep as the
    contact's bottom allows and a top as steep as the arm.
    """
    armpit, tip = arm
    reach = np.linalg.norm(tip - armpit)
    if reach >= _WHOLE_ARM:
        return False
    i_tip = int(np.argmin(np.linalg.norm(side - tip, axis=1)))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(side[i_tip:], axis=0), axis=1))])
    top = side[i_tip + min(int(np.searchsorted(arc, 0.75 * reach)), len(arc) - 1)]

    def below_horizontal(v):  # degrees, for a direction out toward the hand
        return np.degrees(np.arctan2(-v[1], sign * v[0]))

    return below_horizontal(tip - top) - below_horizontal(tip - armpit) > _EDGES_DIVERGE


def _free_arm(sil: Silhouette, walk: _Walk, evidence: np.ndarray, tiers, side: str, crotch_y: float, hanging: bool):
    """Cut the first seam up from the starts (tier by tier) that frees an arm.

    Returns ((armpit, tip), the walk of the cut silhouette, the seam's lower end) with the cut
    left in ``sil.mask``; or None, the mask unchanged.
    """
    sign = SIGN[side]
    # Seams bridged behind a part in front of them are tried last: for an arm against the body
    # from the shoulder down, and only where no seam in plain view frees it.
    rounds = [(starts, False) for starts in tiers] + ([(starts, True) for starts in tiers] if hanging else [])
    for starts, bridged in rounds:  # four at most
        for seam in _seams(sil, evidence, starts, sign, crotch_y, walk.center_x, bridged):  # a few
            kept = sil.mask.copy()
            # The slit of an arm hanging against the body opens downward only (to the floor or the
            # notch under the hand): opened sideways from the arm's outer side it cuts across it.
            _cut(sil.mask, seam, sideways=not hanging)
            try:
                cut_walk = _walk(sil)
                freed = _arm_at(sil, cut_walk.side_path[side], seam, sign)
            except NotHumanoidError:
                freed = None
            if freed is not None and hanging and freed[1][1] > crotch_y + _HANG_REACH * (freed[0][1] - crotch_y):
                freed = None  # an arm against the body from the shoulder down hangs to the hip
            if freed is not None:
                return freed, cut_walk, sil.xy(seam[0][0], seam[1][0])
            sil.mask[...] = kept
    return None


def _touches(sil: Silhouette, side: np.ndarray, evidence: np.ndarray) -> list:
    """Points of the side path where a depth seam meets the outline, one per meeting."""
    near = ndimage.binary_dilation(evidence, structure=np.ones((3, 3)))
    r = np.clip(sil.row(side[:, 1]), 0, sil.shape[0] - 1)
    c = np.clip(sil.col(side[:, 0]), 0, sil.shape[1] - 1)
    hit = np.concatenate([[False], near[r, c], [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(hit)).reshape(-1, 2)
    return [side[(a + b - 1) // 2] for a, b in edges]


def _seams(sil: Silhouette, evidence: np.ndarray, starts, sign: float, crotch_y: float, center_x: float,
           bridged: bool = False) -> list:
    """The seams up from ``starts`` that end above the crotch, one per top (from its highest start:
    seams from lower starts that run into the same seam only add a cut along the leg), lowest
    first; or, ``bridged``, only those that go on behind a part lying in front of them
    (``_across_occluders``)."""
    by_top = {}
    seams = _arm_seams(sil, evidence, starts, sign, center_x)
    if bridged:
        seams = _across_occluders(sil, evidence, seams, sign, center_x)
    for seam in seams:
        if _seam_top(sil, seam)[1] <= crotch_y + _ARMPIT_ABOVE_CROTCH:
            continue
        top = (int(seam[0][-1]) // 3, int(seam[1][-1]) // 3)
        if top not in by_top or seam[0][0] > by_top[top][0][0]:
            by_top[top] = seam
    return sorted(by_top.values(), key=lambda seam: seam[0][0])[:_SEAM_TRIALS]


def _occluder_edges(sil: Silhouette):
    """Pixels just under and just over a part lying in front across the silhouette's rows (a belt):
    going up a column, the first shell's depth steps nearer (under) or back (over)."""
    k = SEAM_STEP * sil.spacing
    z = np.where(sil.mask, sil.shell[..., 0], np.nan)
    with np.errstate(invalid="ignore"):
        nearer_above = np.zeros(sil.shape, dtype=bool)
        nearer_above[:-1] = z[1:] - z[:-1] > k
        nearer_below = np.zeros(sil.shape, dtype=bool)
        nearer_below[1:] = z[:-1] - z[1:] > k
    return nearer_above, nearer_below


def _own_side(sil: Silhouette, sign: float, center_x: float) -> np.ndarray:
    """Per column, whether it lies on the ``sign`` side of the body's middle."""
    return sign * (sil.x0 + np.arange(sil.shape[1]) * sil.spacing - center_x) > 0


def _across_occluders(sil: Silhouette, evidence: np.ndarray, seams: list, sign: float, center_x: float) -> list:
    """The seams that stop under a part lying in front of the contact, carried on above it.

    A belt wider than the torso, or a forearm held across it, hides the seam between arm and body
    over a band of rows: under it the first shell is the occluder's, smooth across the contact.  A
    seam whose top lies just under such a band (its lower edge, ``_occluder_edges``) is joined by a
    straight bridge to the best seam that starts on the band's upper edge within ``_OCCLUDER_BAND``
    above and to either side (the arm's edge may step out behind the occluder, as where a slab
    hand is wider than the forearm).  Nothing else is bridged: with no band in front, a seam ends
    where its evidence does.
    """
    under, over = _occluder_edges(sil)
    h, w = sil.shape
    band = int(np.ceil(_OCCLUDER_BAND / sil.spacing))
    side_cols = _own_side(sil, sign, center_x)
    # Where a seam begins over the band: the upper edge with a depth seam within a few rows above.
    seam_above = np.zeros(sil.shape, dtype=bool)
    for d in range(_SEAM_INSET + 1):  # a few rows
        seam_above[: h - d] |= evidence[d:]
    seam_above = ndimage.binary_dilation(seam_above, structure=np.ones((1, 3)))
    begins = over & seam_above & side_cols[None, :]
    joined = []
    for rows, cols in seams:  # a few
        r, c = int(rows[-1]), int(cols[-1])
        lo_r, hi_r = r, min(r + 1 + 2 * _SEAM_INSET, h)
        if not under[lo_r:hi_r, max(c - 1, 0) : c + 2].any():
            continue
        rr, cc = np.nonzero(begins[lo_r : min(r + band, h), max(c - band, 0) : c + band + 1])
        if len(rr) == 0:
            continue
        rr, cc = rr + lo_r, cc + max(c - band, 0)
        above = _arm_seams(sil, evidence, sil.xy(rr, cc), sign, center_x)
        if not above:
            continue
        up_rows, up_cols = max(above, key=lambda seam: int(evidence[seam].sum()))
        gap = np.arange(r + 1, up_rows[0])
        bridge = np.rint(np.interp(gap, [r, up_rows[0]], [c, up_cols[0]])).astype(int)
        joined.append((np.concatenate([rows, gap, up_rows]), np.concatenate([cols, bridge, up_cols])))
    return joined


def _arm_seams(sil: Silhouette, evidence: np.ndarray, starts, sign: float, center_x: float) -> list:
    """The seams between an arm and the body that run up from ``starts``: per start, its best seam
    as (rows, cols), if it has one.

    One dynamic programme over the rows, from every start at once (each state remembers its
    start): the smooth curve (``_SEAM_STEPS``) inside the silhouette and on its own side of the
    body that runs on depth seams (``evidence``) for the longest stretch, each row off them counted
    against it.  A seam ends where the depth seams stop: the top of the contact, the armpit.
    """
    h, w = sil.shape
    if len(starts) == 0:
        return []
    pts = np.asarray(starts, dtype=float).reshape(-1, 2)
    r0 = np.clip(sil.row(pts[:, 1]), 0, h - 1)
    c0 = np.clip(sil.col(pts[:, 0]), 0, w - 1)
    reach = int(_SEAM_REACH / sil.spacing)
    first, last = int(r0.min()), int(min(h - 1, r0.max() + reach))
    steps = (-sign * _SEAM_STEPS).astype(int)  # columns per row, toward the middle first
    k = len(steps)
    inward = _SEAM_STEPS > 0
    inset = ndimage.distance_transform_cdt(sil.mask, metric="chessboard") >= _SEAM_INSET
    # An arm's seam stays on its own side of the body.
    inset &= _own_side(sil, sign, center_x)[None, :]
    # State: the last step, and whether the seam has turned toward the middle yet (after that it
    # never turns out again: going up, a seam that turns out runs round a shoulder or a head).
    value = np.full((2, k, w), -np.inf)
    origin = np.full((2, k, w), -1)
    came = np.full((last - first + 1, 2, k, w), -1, dtype=np.int8)  # previous state, turned * k + step
    best = np.zeros(len(pts))
    best_at = [None] * len(pts)
    for r in range(first, last + 1):  # rows of pixels, two hundred at most
        if r > first:
            gain = np.where(evidence[r], 1.0 - _SEAM_SUPPORT, -_SEAM_SUPPORT)
            new = np.full((2, k, w), -np.inf)
            new_origin = np.full((2, k, w), -1)
            for t in range(2):
                for j in range(k):
                    if t == 1 and _SEAM_STEPS[j] < 0:
                        continue
                    for tp in range(t + 1):
                        if tp == 0 and bool(inward[j]) != (t == 1):
                            continue  # turned is set by the first step toward the middle
                        for p in range(max(j - 1, 0), min(j + 2, k)):
                            moved = _shift_cols(value[tp, p], steps[j])
                            better = moved > new[t, j]
                            new[t, j][better] = moved[better]
                            new_origin[t, j][better] = _shift_cols(origin[tp, p], steps[j], -1)[better]
                            came[r - first, t, j][better] = tp * k + p
                    new[t, j] += gain - _SEAM_STEP_COST[j]
            since = r - r0[np.maximum(new_origin, 0)]
            allowed = sil.mask[r][None, None, :] & (inset[r][None, None, :] | (since <= _SEAM_INSET))
            allowed &= (new_origin >= 0) & (since <= reach)
            value = np.where(allowed, new, -np.inf)
            origin = np.where(allowed, new_origin, -1)
        for n in np.flatnonzero(r0 == r):  # the starts on this row
            cols = slice(max(c0[n] - 1, 0), c0[n] + 2)
            fresh = value[0, :, cols] < 0.0
            value[0, :, cols][fresh] = 0.0
            origin[0, :, cols][fresh] = n
            came[r - first, 0, :, cols][fresh] = -1
        live = np.flatnonzero((origin.ravel() >= 0) & (value.ravel() > 0))
        if len(live):
            order = live[np.lexsort((value.ravel()[live], origin.ravel()[live]))]
            ids = origin.ravel()[order]
            tops = order[np.r_[ids[1:] != ids[:-1], True]]
            for cell in tops:  # at most one per start
                n = origin.ravel()[cell]
                if value.ravel()[cell] > best[n]:
                    best[n] = value.ravel()[cell]
                    best_at[n] = (r,) + np.unravel_index(cell, value.shape)
    seams = []
    for n, at in enumerate(best_at):  # the starts, a handful to a few dozen
        if at is None or (at[0] - r0[n]) * sil.spacing < _SEAM_MIN:
            continue
        r, t, j, c = at
        rows, cols = [r], [c]
        while came[r - first, t, j, c] >= 0:
            prev = int(came[r - first, t, j, c])
            c, (t, j), r = c - steps[j], divmod(prev, k), r - 1
            rows.append(r)
            cols.append(c)
        if len(rows) > 1:
            seams.append((np.array(rows[::-1][1:]), np.array(cols[::-1][1:])))
    return seams


def _shift_cols(a: np.ndarray, d: int, fill=-np.inf) -> np.ndarray:
    """b[c] = a[c - d]: a value at column c moves to c + d."""
    out = np.full_like(a, fill)
    if d >= 0:
        out[d:] = a[: len(a) - d]
    else:
        out[:d] = a[-d:]
    return out


def _cut(mask: np.ndarray, seam, sideways: bool = True) -> None:
    """Clear the seam's pixels (in place), with the pixels between two a row apart, and from its
    lower end to the gap it starts from: a slit open to the outside.

    The gap is looked for straight down from the lower end (a seam up from a notch or the floor),
    else, ``sideways``, at the nearest empty pixel beside it (a seam from a touch where the
    outline runs up and down the body's side).
    """
    rows, cols = seam
    r, c = int(rows[0]), int(cols[0])
    reach = 2 * _SEAM_INSET
    r0, c0 = max(r - reach, 0), max(c - reach, 0)
    empty_near = ~mask[r0 : r + reach + 1, c0 : c + reach + 1]  # before the slit is cut
    for row, col, col_next in zip(rows[:-1], cols[:-1], cols[1:]):  # rows of the seam
        lo, hi = sorted((col, col_next))
        mask[row, lo : hi] = False  # the slit stays 4-connected where it moves sideways
    mask[rows, cols] = False
    below = mask[max(r - reach, 0) : r, c][::-1]
    if not below.all():
        mask[r - int(np.argmin(below)) : r, c] = False
        return
    er, ec = np.nonzero(empty_near)
    if len(er) == 0 or not sideways:
        return
    k = int(np.argmin((er + r0 - r) ** 2 + (ec + c0 - c) ** 2))
    n = max(abs(int(er[k]) + r0 - r), abs(int(ec[k]) + c0 - c)) + 1
    line_r = np.rint(np.linspace(r, er[k] + r0, n)).astype(int)
    line_c = np.rint(np.linspace(c, ec[k] + c0, n)).astype(int)
    mask[line_r, line_c] = False


def _seam_top(sil: Silhouette, seam) -> np.ndarray:
    rows, cols = seam
    return sil.xy(rows[-1], cols[-1])


def _arm_at(sil: Silhouette, side: np.ndarray, seam, sign: float):
    """The armpit at the top of a cut seam and its hand tip, or None if no whole arm hangs from it
    or the seam runs across the arm rather than along it."""
    top = _seam_top(sil, seam)
    near = np.flatnonzero(np.linalg.norm(side - top, axis=1) <= 2.0 * sil.spacing)
    if len(near) == 0:
        return None
    # The slit's top (the outline runs up one side of the slit and down the other).
    i = int(near[np.flatnonzero(side[near, 1] >= side[near, 1].max() - 1e-9)[-1]])
    loop = _arm_loop(side, i, sign)
    if len(loop) < 3:
        return None
    tip = _farthest_along_arm(sil, loop, side[i])
    if np.linalg.norm(tip - side[i]) < _MIN_ARM_REACH:
        return None
    # The arm's long axis: the principal axis of its outline.
    centred = loop - loop.mean(axis=0)
    axis = np.linalg.eigh(centred.T @ centred)[1][:, -1]
    along = sil.xy(seam[0][-1], seam[1][-1]) - sil.xy(seam[0][0], seam[1][0])
    if abs(axis @ along) < _SEAM_ALONG_ARM * np.linalg.norm(along):
        return None
    return side[i], tip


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
