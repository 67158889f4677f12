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
from dataclasses import dataclass, field

import numpy as np

from ..errors import NotHumanoidError
from ..silhouette import Silhouette, depth_seams
from .arms import _arm_end_only, _outline_arm
from .seams import _free_arm, _touches
from .walk import SIDES, SIGN, _walk, central_runs, outline

__all__ = ["BodyMap", "SIDES", "SIGN", "body_map", "central_runs", "outline", "readings"]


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

