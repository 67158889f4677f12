"""Depth seams that free arms lying against the body.

Where an arm hangs close to the body, the front silhouette shows no gap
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
  end of an arm (``_arm_end_only``: shorter than a whole arm): at that armpit.  Faces, belts,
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

import numpy as np
from scipy import ndimage

from ..errors import NotHumanoidError
from ..silhouette import SEAM_STEP, Silhouette
from .arms import _ARMPIT_ABOVE_CROTCH, _MIN_ARM_REACH, _arm_loop, _farthest_along_arm
from .walk import SIGN, _Walk, _walk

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


def _free_arms(sil: Silhouette, walk: _Walk, evidence: np.ndarray, tiers, side: str, crotch_y: float, hanging: bool):
    """Every seam up from the starts (tier by tier) that frees an arm, in the order tried: per
    seam ((armpit, tip), the walk of the cut silhouette, the seam's lower end, the cut mask).
    ``sil.mask`` is as it was between and after them."""
    sign = SIGN[side]
    # Seams bridged behind a part in front of them are tried last: for an arm against the body
    # from the shoulder down, and only where no seam in plain view frees it.
    # The slit of an arm hanging against the body opens downward only (to the floor or the notch
    # under the hand): opened sideways from the arm's outer side it may cut across the arm.  Only
    # where nothing else frees it is a seam from where it meets the outline opened sideways (an arm
    # hanging straight down flush with the leg's outer side leaves no notch under its hand).
    rounds = [(starts, False, not hanging) for starts in tiers]
    if hanging:
        rounds += [(starts, True, False) for starts in tiers] + [(tiers[-1], False, True)]
    seen = set()
    for starts, bridged, sideways in rounds:  # five at most
        for seam in _seams(sil, evidence, starts, sign, crotch_y, walk.center_x, bridged):  # a few
            kept = sil.mask.copy()
            _cut(sil.mask, seam, sideways=sideways)
            try:
                cut_walk = _walk(sil, walk.crotch_rank)
                freed = _arm_at(sil, cut_walk.side_path[side], seam, sign)
            except NotHumanoidError:
                freed = None
            if freed is not None and hanging and freed[1][1] > crotch_y + _HANG_REACH * (freed[0][1] - crotch_y):
                freed = None  # an arm against the body from the shoulder down hangs to the hip
            mask = sil.mask.copy()
            sil.mask[...] = kept
            if freed is not None:
                key = tuple(np.round(np.concatenate(freed) / sil.spacing).astype(int))
                if key not in seen:  # the same arm freed by another seam is no other reading
                    seen.add(key)
                    yield freed, cut_walk, sil.xy(seam[0][0], seam[1][0]), mask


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
        by_top.setdefault((int(seam[0][-1]) // 3, int(seam[1][-1]) // 3), []).append(seam)
    highest = [max(group, key=lambda seam: seam[0][0]) for group in by_top.values()]
    # Less likely, after them: the seams from lower starts to the same tops, lowest start first.
    # Where the hand hangs below the notch over it (down to the floor beside a short leg), the
    # seam from the notch frees only the arm above it; the one from the sole's end frees the hand.
    lower = sorted((seam for group in by_top.values() for seam in group if not any(seam is h for h in highest)),
                   key=lambda seam: seam[0][0])
    return (sorted(highest, key=lambda seam: seam[0][0]) + lower)[:_SEAM_TRIALS]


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
    inset = ndimage.distance_transform_cdt(sil.mask, metric="chessboard") >= _SEAM_INSET
    # An arm's seam stays on its own side of the body.
    inset &= _own_side(sil, sign, center_x)[None, :]
    # State: the last step, and whether the seam has turned toward the middle yet (after that it
    # never turns out again: going up, a seam that turns out runs round a shoulder or a head).
    value = np.full((2, k, w), -np.inf)
    origin = np.full((2, k, w), -1)
    plan = _seam_plan(k, w, steps)
    came = np.full((last - first + 1, 2, k, w), -1, dtype=np.int8)  # previous state, turned * k + step
    best = np.zeros(len(pts))
    best_at = [None] * len(pts)
    for r in range(first, last + 1):  # rows of pixels, two hundred at most
        if r > first:
            gain = np.where(evidence[r], 1.0 - _SEAM_SUPPORT, -_SEAM_SUPPORT)
            new, new_origin, came[r - first] = _seam_step(value, origin, plan, gain)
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


def _seam_plan(k: int, w: int, steps: np.ndarray) -> dict:
    """The dynamic programme's moves over states ``turned * k + step``, as index arrays made once
    per programme: a seam's step changes by at most one a row, and once turned toward the middle
    it stays so.  The moves into one state are side by side in a table row of slots, in the order
    the seam prefers them on a tie; a slot no move fills is never chosen."""
    inward = _SEAM_STEPS > 0
    target, source = [], []
    for t in range(2):
        for j in range(k):
            if t == 1 and _SEAM_STEPS[j] < 0:
                continue
            for tp in range(t + 1):
                if tp == 0 and bool(inward[j]) != (t == 1):
                    continue  # turned is set by the first step toward the middle
                for p in range(max(j - 1, 0), min(j + 2, k)):
                    target.append(t * k + j)
                    source.append(tp * k + p)
    target, source = np.array(target), np.array(source)
    slot = np.arange(len(target)) - np.searchsorted(target, target)
    slots = int(slot.max()) + 1
    from_col = np.arange(w)[None, :] - steps[target % k][:, None]  # a move into step j shifts by steps[j]
    outside = (from_col < 0) | (from_col >= w)
    move = np.full((2 * k, slots), -1)
    move[target, slot] = np.arange(len(target))
    return {"source": source, "take": source[:, None] * w + np.clip(from_col, 0, w - 1), "outside": outside,
            "row": target * slots + slot, "slots": slots, "move": move,
            "cost": _SEAM_STEP_COST[np.arange(2 * k) % k][:, None]}


def _seam_step(value: np.ndarray, origin: np.ndarray, plan: dict, gain: np.ndarray):
    """One row of :func:`_arm_seams`' programme, every move at once: per state ``(2, k, w)`` the
    best move into it (the first of equals), its start and the state it came from (-1: none)."""
    shape = value.shape
    states, w = shape[0] * shape[1], shape[2]
    moved = value.ravel()[plan["take"]]
    moved[plan["outside"]] = -np.inf
    table = np.full((states * plan["slots"], w), -np.inf)
    table[plan["row"]] = moved
    table = table.reshape(states, plan["slots"], w)
    pick = table.argmax(axis=1)
    cols = np.arange(w)[None, :]
    chosen = plan["move"][np.arange(states)[:, None], pick]  # (states, w) move index, -1: an empty slot
    found = (table.max(axis=1) > -np.inf) & (chosen >= 0)
    chosen = np.maximum(chosen, 0)
    new = np.where(found, moved[chosen, cols], -np.inf) + (gain[None, :] - plan["cost"])
    new_origin = np.where(found, origin.ravel()[plan["take"][chosen, cols]], -1)
    came = np.where(found, plan["source"][chosen], -1).astype(np.int8)
    return new.reshape(shape), new_origin.reshape(shape), came.reshape(shape)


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


