"""Arms, armpits and hands as the outline shows them: where a side path stops climbing and turns
out along a whole arm (the armpit), and the arm's far end (the hand tip).
"""

from __future__ import annotations

import numpy as np

from .. import template
from ..silhouette import Silhouette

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
# The armpit must sit this far above the crotch (a hem or a belt lower down is not an armpit; nor
# does it lead along a whole arm, which is checked too).  A chibi's torso is short: KenneyMini_male-a's
# armpit lies 0.047 above its crotch, under the 0.05 this was, and its arm was taken from the
# forearm's underside, 0.11 further out.
_ARMPIT_ABOVE_CROTCH = 0.03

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
# The outline shows a whole arm when armpit and hand tip are this far apart (fraction of height: a
# chibi's whole arm, shoulder to finger tip, is 0.2 to 0.25, an adult's 0.44); closer, it may show
# only the end of an arm whose upper part lies against the body.
_WHOLE_ARM = 0.24
# ... on a body of realistic proportions, nine tenths of Drillis & Contini's 0.44 (the armpit lies
# a little out from the shoulder): an arm lowered 80 degrees shows 0.26-0.36 below its contact.
_WHOLE_ARM_REALISTIC = 0.9 * template.ARM


def _outline_arms(sil: Silhouette, side: np.ndarray, sign: float, crotch_y: float, center_x: float):
    """Every armpit the outline shows with its hand tip, most likely first; and every turn out of
    the side path, at any height (where the seam of an arm lying against the body may start).

    An armpit is a turn out of the side path that leads along a whole arm: a rib, a belt buckle or
    a hip plate turns out too, but comes back within a few centimetres.  And it lies on its own
    side of the body's middle: a gap between a chest and a pelvis built apart, open on one side,
    leads the side path across the waist and out again along the gap's top.  Most likely first:
    those on the body's side in order up the side path; then those at the far end of a notch (the
    gap between two ribs of a skeleton), where the side path just below reaches far further out
    (``_NOTCH_DEPTH``), a skeleton's arm lowered over its ribcage.
    """
    turns = [point for _, point in _armpits(side, sign, -np.inf)]
    clear, in_notch = [], []
    for i_armpit, point in _armpits(side, sign, crotch_y):
        if sign * (point[0] - center_x) <= 0:
            continue
        tip = _hand(sil, side, i_armpit, sign)
        if np.linalg.norm(tip - point) < _MIN_ARM_REACH:
            continue
        below = side[:i_armpit]
        below = below[(below[:, 1] >= point[1] - _NOTCH_BAND) & (below[:, 1] < point[1])]
        if len(below) and (sign * below[:, 0]).max() - sign * point[0] > _NOTCH_DEPTH:
            in_notch.append((point, tip))
        else:
            clear.append((point, tip))
    return clear + in_notch, turns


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


def _arm_end_only(side: np.ndarray, arm, sign: float, crotch_y: float) -> bool:
    """Whether the outline's arm may be only the end of an arm whose upper part lies against the
    body: it is shorter than a whole arm (``_WHOLE_ARM`` on a stylised body, ``_WHOLE_ARM_REALISTIC``
    on a realistic one, linear between: ``template.realism`` of the crotch height).  The seams then
    decide: one that carries a whole arm on above the armpit frees it; where none does, the
    outline's arm stands.

    Not chosen: telling an arm's end from a whole arm by its two edges diverging (the end of an arm
    sticking out below a contact has an underside as steep as the contact's bottom allows): the
    shared characters' whole arms diverge by 6 to 29 degrees (a chibi's big hand and shoulder), an
    arm's end by 27 to 57, and where they overlap the seams tell them apart anyway.
    """
    armpit, tip = arm
    whole = _WHOLE_ARM + template.realism(crotch_y) * (_WHOLE_ARM_REALISTIC - _WHOLE_ARM)
    return bool(np.linalg.norm(tip - armpit) < whole)


