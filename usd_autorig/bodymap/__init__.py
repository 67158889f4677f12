"""Silhouette outline -> body map (Lopez & Poirel 2013, sec. 2, fig. 1b).

The outline of the silhouette is walked as one closed path, counter-clockwise from the top of the
head.  On it: the hand tips (the lateral extremes), the feet (the lowest points on each side), the
*crotch arch* (the stretch of outline between the two feet; its highest point is the crotch) and
the two *side paths* (foot -> hand tip along the body's outer side; where a side path stops
climbing and turns out along the underside of the arm is the armpit).  The paper leaves these
searches open; each is defined below where it is made.

Where an arm lies against the body, the outline cannot part them; the depth seams between them
are cut into the mask and the outline walked again (``seams``).

Rooms: ``walk`` (the outline walk, crotch and feet), ``arms`` (armpits and hands on the
outline), ``seams`` (depth seams that free arms lying against the body).
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass, field

import numpy as np

from ..errors import NotHumanoidError
from ..silhouette import Silhouette, depth_seams
from .arms import _WHOLE_ARM_REALISTIC, _arm_end_only, _outline_arms
from .seams import _free_arms, _touches
from .walk import SIDES, SIGN, NoReading, _walk, central_runs, outline

__all__ = ["BodyMap", "NoReading", "SIDES", "SIGN", "body_map", "central_runs", "outline", "readings"]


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
    # The sides whose arm lies against the body and was cut free along a depth seam: its armpit is
    # the top of the contact, not a fold under an arm clear of the body.
    freed: frozenset = field(default=frozenset())
    # The freed sides whose seam was seen on the first shell's far face only: the arm lies inside
    # or behind the torso's front shell, not in it (the joints look for it deeper along the ray).
    hidden: frozenset = field(default=frozenset())


def body_map(sil: Silhouette, where: str = "", choice: dict | None = None) -> BodyMap:
    """Walk the outline: crotch, then each leg down to its foot, then each side path up to the head.

    The walk starts from the crotch, not from the body's lateral extremes, so that it holds for
    any arm pose from T to arms hanging down: hands may hang lower or reach further out than
    anything else.  Where an arm lies against the body, the seam between them is found in depth
    and cut into ``sil.mask`` (in place: the joints must see the arm apart from the torso), and the
    walk is made again (see the module's docstring).

    ``choice`` picks another reading than the most likely: ``{"crotch": k}`` the k-th next lower
    crotch, ``{"left": k}`` / ``{"right": k}`` the k-th next arm on that side (``_side_arms``'
    order).  A choice the silhouette does not allow raises ``NoReading``.
    """
    choice = choice or {}
    walk = _walk(sil, choice.get("crotch", 0))
    crotch_y = walk.path[walk.i_crotch][1]
    evidence = depth_seams(sil)
    arms, notes, freed, hidden = {}, [], set(), set()
    for side in SIDES:
        wanted = choice.get(side, 0)
        for k, (arm, cut_walk, mask, note, behind) in enumerate(_layered_arms(sil, walk, evidence, side, crotch_y)):
            if k == wanted:
                arms[side] = arm
                if mask is not None:
                    sil.mask[...] = mask
                    walk = cut_walk
                    freed.add(side)
                if behind:
                    hidden.add(side)
                if note:
                    notes.append(note)
                break
        if side not in arms:
            if wanted:
                raise NoReading(f"no arm on the character's {side} side other than the {wanted} found")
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
        freed=frozenset(freed),
        hidden=frozenset(hidden),
    )


def _layered_arms(sil: Silhouette, walk, evidence: np.ndarray, side: str, crotch_y: float):
    """``_side_arms`` with the seams seen in front, then, less likely, those seen on the first
    shell's far face too (an arm sunk into the torso or lying behind it, which the front shows as
    torso: ``depth_seams(face=1)``); each with whether it came from the far face.

    Where the most likely arm in front was cut free along a seam but is shorter than a whole arm
    (``_arm_end_only``: the forearm of an arm that goes on behind the torso's front), the arms from
    the far face that reach higher come first.  The same arm found again is no other reading.
    """
    front = ((*arm, False) for arm in _side_arms(sil, walk, evidence, side, crotch_y))
    first = next(front, None)
    ahead = [] if first is None else [first]
    if first is not None and first[2] is not None and _arm_end_only(walk.side_path[side], first[0], SIGN[side], crotch_y):
        ahead = [h for h in _behind(sil, walk, evidence, side, crotch_y) if h[0][0][1] > first[0][0][1]] + ahead
    seen = set()
    for reading in itertools.chain(ahead, front, _behind(sil, walk, evidence, side, crotch_y)):
        key = _arm_key(reading[0], sil.spacing)
        if key not in seen:
            seen.add(key)
            yield reading


def _behind(sil: Silhouette, walk, evidence: np.ndarray, side: str, crotch_y: float):
    """The arms cut free along seams seen in front or on the first shell's far face (the outline's
    own arms left out: they were offered already)."""
    behind = evidence | depth_seams(sil, face=1)
    for arm, cut_walk, mask, note in _side_arms(sil, walk, behind, side, crotch_y):
        if mask is not None:
            yield arm, cut_walk, mask, f"{note} (seen behind the torso's front)", True


def _arm_key(arm, spacing: float) -> tuple:
    return tuple(np.rint(np.concatenate(arm) / spacing).astype(int))


def _side_arms(sil: Silhouette, walk, evidence: np.ndarray, side: str, crotch_y: float):
    """The arms one side allows, most likely first, lazily: each (armpit, tip), the walk and the
    mask with its seam cut (None for an arm the outline shows), and a note.

    Where the outline shows an arm whose upper part may lie against the body (``_arm_end_only``,
    or an arm shorter than a realistic one on a stylised body), the seams that carry it on above
    the armpit come first, then the outline's armpits in order;
    where it shows none, the seams from the side path's turns (the notch under a hand hanging
    free), else from where a depth seam meets the outline (a hand that reaches the floor).
    """
    sign = SIGN[side]
    outline_arms, turns = _outline_arms(sil, walk.side_path[side], sign, crotch_y, walk.center_x)
    if outline_arms and all(abs(arm[0][0] - walk.center_x) < _NECK_HALF_WIDTH for arm in outline_arms):
        # Every armpit the outline shows is at a neck (a head wider than the shoulders over arms
        # lying against the body): the arms hanging against the body come first.
        for arm, cut_walk, start, mask in _free_arms(sil, walk, evidence, [turns, _touches(sil, walk.side_path[side], evidence)],
                                                     side, crotch_y, hanging=True):
            yield arm, cut_walk, mask, (f"{side} arm cut free of the body along a depth seam from height "
                                        f"{start[1]:.2f} up to the armpit at {arm[0][1]:.2f} (the outline's "
                                        "armpit is at the neck)")
        for k, arm in enumerate(outline_arms):
            yield arm, walk, None, f"{side} armpit: the outline's candidate {k + 1} up the side path, at the neck"
        return
    if outline_arms:
        tiers = [[outline_arms[0][0]]] if _arm_end_only(walk.side_path[side], outline_arms[0], sign, crotch_y) else []
    else:
        tiers = [turns, _touches(sil, walk.side_path[side], evidence)]
    if tiers:
        for arm, cut_walk, start, mask in _free_arms(sil, walk, evidence, tiers, side, crotch_y,
                                                     hanging=not outline_arms):
            yield arm, cut_walk, mask, (f"{side} arm cut free of the body along a depth seam from height "
                                        f"{start[1]:.2f} up to the armpit at {arm[0][1]:.2f}")
    if outline_arms and not tiers and np.linalg.norm(outline_arms[0][1] - outline_arms[0][0]) < _WHOLE_ARM_REALISTIC:
        # An arm shorter than a realistic body's, on a body of stylised proportions, that a seam
        # along it carries on above the outline's armpit: the arm lies against the body up there
        # (a goblin's long arms hanging straight down), and the contact's top is the armpit.  A
        # true armpit under an arm clear of the body has no seam along the arm above it (the
        # torso's side there runs across a T-pose arm, and the seam must run along the arm).
        for arm, cut_walk, start, mask in _free_arms(sil, walk, evidence, [[outline_arms[0][0]]], side, crotch_y,
                                                     hanging=False):
            yield arm, cut_walk, mask, (f"{side} arm carried on above the outline's armpit along a depth seam "
                                        f"from height {start[1]:.2f} up to {arm[0][1]:.2f}")
    for k, arm in enumerate(outline_arms):
        yield arm, walk, None, (f"{side} armpit: the outline's candidate {k + 1} up the side path" if k else None)
    if outline_arms:
        # Less likely: what the outline shows is no arm (a hat brim wider than the shoulders, a
        # cape's hem) and the arm hangs against the body below it, parted by a seam.
        for arm, cut_walk, start, mask in _free_arms(sil, walk, evidence, [turns, _touches(sil, walk.side_path[side], evidence)],
                                                     side, crotch_y, hanging=True):
            yield arm, cut_walk, mask, (f"{side} arm taken hanging against the body below what the outline shows, "
                                        f"cut free along a depth seam from height {start[1]:.2f} up to {arm[0][1]:.2f}")


# An armpit this near the body's middle (fraction of height) is at a neck, not at a torso's side: a
# neck is 0.07 across (Drillis & Contini's head and neck), the slimmest torso here 0.13 between its
# armpits (CesiumMan; a realistic chest 0.15-0.17).
_NECK_HALF_WIDTH = 0.05


# Readings tried at most (the most likely and this many alternatives less one): each costs a walk
# of the outline and a few seam searches, a tenth of a second.
_MAX_READINGS = 8


def readings(sil: Silhouette, where: str = ""):
    """The body maps the silhouette allows, most likely first, each as ``(cut, body_map)``: ``cut``
    is a copy of ``sil`` with that reading's seams cut into its mask (the joints must see them).

    The skeleton checks take the first reading whose skeleton passes; a generator, so that the
    alternatives are only worked out when the first reading fails.  Raises the first reading's
    error when the silhouette allows none.  After the first: the next arm on one side, on the
    other, on both (another seam; the next armpit up the side path, over a notch or under a hat
    brim; an arm hanging against the body below what the outline took for one), then the next
    lower crotch; each keeps the other choices most likely.
    """
    cut = dataclasses.replace(sil, mask=sil.mask.copy())
    first = body_map(cut, where)
    yield cut, first
    seen = {_key(first, sil.spacing)}
    # One side at a time, then both alike (a symmetric costume misleads both sides alike).
    choices = [c for k in range(1, _MAX_READINGS) for c in ({"left": k}, {"right": k}, {"left": k, "right": k})]
    choices += [{"crotch": k} for k in (1, 2)]
    given, dry = 1, set()
    for choice in choices:  # a few dozen at most, each worked out only when asked for
        if dry & set(choice) or given >= _MAX_READINGS:
            continue
        cut = dataclasses.replace(sil, mask=sil.mask.copy())
        try:
            bmap = body_map(cut, where, choice)
        except NoReading:
            if len(choice) == 1:
                dry.update(choice)  # no k-th: no (k+1)-th either
            continue
        except NotHumanoidError:
            continue  # this choice leaves the other side or the legs without a reading
        key = _key(bmap, sil.spacing)
        if key in seen:
            continue
        seen.add(key)
        given += 1
        yield cut, bmap


def _key(bmap: BodyMap, spacing: float) -> tuple:
    """What tells two readings apart, to the pixel: the crotch, the armpits and the hands."""
    points = [bmap.crotch] + [bmap.armpit[s] for s in SIDES] + [bmap.hand[s] for s in SIDES]
    return tuple(np.rint(np.concatenate(points) / spacing).astype(int))
