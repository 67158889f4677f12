"""Leg chains, the hidden crotch and the leg joints: fans from under the crotch down to the sole (or up
inside a robe), the crotch a skirt or a coat hides found from inside the thigh, and hip, knee,
ankle and toes along the chain."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from . import template
from .errors import NotHumanoidError
from .joints_march import BRIDGE, STEP, _extend, _within, articulation
from .silhouette import nearest_run, row_runs
from .slices import Chain, cast_slice, find_inside, march

# The foot starts where a leg slice reaches this much further (forward-back extent) than the shin.
_FOOT_WIDENING = 1.35


def _leg_chain(scene, sil, bmap, side):
    crotch = bmap.crotch
    x = _leg_column(sil, bmap.foot[side], crotch[1] - 3 * sil.spacing)
    down_dir = np.array([0.0, -1.0, 0.0])
    # Entry just under the crotch; on a character of parts that may be a gap between the torso
    # piece and the thigh piece, so look further down for the first inside point.
    ys = crotch[1] - np.arange(3, 40) * sil.spacing
    tries = np.array([[_run_center(sil, x, y), y, sil.mid_depth(_run_center(sil, x, y), y)] for y in ys])
    entry = find_inside(scene, tries, down_dir)
    if entry is None:
        raise NotHumanoidError(f"no inside point found in the {side} leg")
    # A seam cut for an arm hanging beside the leg may run over the thigh's edge: the leg goes on
    # across a slit one pixel wide (the silhouette as cast has none).
    down = march(scene, entry, down_dir, STEP, follow=False, within=_within(sil, _slits_closed(sil.mask)), bridge=BRIDGE)
    if len(down.points) < _FEET_ONLY:
        up = _leg_up_inside(scene, sil, entry)
        if up is not None:
            down = Chain(points=np.concatenate([up.points[::-1], down.points]).reshape(-1, 3),
                         slices=tuple(up.slices[::-1]) + tuple(down.slices), stop_reason="followed up inside a robe")
            # Above the foot, whose shell overlaps the ankle's: the hidden crotch is looked for from there.
            entry = up.points[min(3, len(up.points) - 1)]
    if len(down.points) < 4:
        raise NotHumanoidError(f"the {side} leg could not be followed down from the crotch ({down.stop_reason})")
    sole = np.array([down.points[-1][0], bmap.foot[side][1], down.points[-1][2]])
    points = _extend(down.points, sole, down_dir, at_start=False, min_gap=2 * STEP)
    if len(points) > len(down.points):
        # Keep one slice per point: the sole's is the last one that was cast.
        slices = down.slices + (down.slices[-1],)
        down = Chain(points=points, slices=slices, stop_reason=down.stop_reason + "; extended to the sole")
    return down, entry


def _leg_up_inside(scene, sil, entry):
    """A robe to the ankles leaves only the feet in view: the leg followed up inside it from just
    above the foot, to where the slices widen across both legs; None if no shin is found there.

    The silhouette's depth at the entry is the foot's, ahead of the shin: the shin is looked for
    over the foot's whole length.
    """
    r = int(np.clip(sil.row(entry[1]), 0, sil.shape[0] - 1))
    c = int(np.clip(sil.col(entry[0]), 0, sil.shape[1] - 1))
    z_lo, z_hi = sil.back[r, c], sil.front[r, c]
    zs = np.linspace(z_lo, z_hi, 9)[1:-1] if np.isfinite(z_lo + z_hi) else np.array([entry[2]])
    yy, zz = np.meshgrid(entry[1] + STEP * np.arange(1, 7), zs, indexing="ij")
    tries = np.stack([np.full(yy.size, entry[0]), yy.ravel(), zz.ravel()], axis=1)
    up_dir = np.array([0.0, 1.0, 0.0])
    start = find_inside(scene, tries, up_dir)
    if start is None:
        return None
    up = march(scene, start, up_dir, STEP, follow=False, max_steps=int(_HIDDEN_LEG / STEP), within=_within(sil), bridge=BRIDGE)
    return up if len(up.points) >= 4 else None


# A leg followed down for fewer slices than this (5 % of height) shows only its foot under the hem.
_FEET_ONLY = 7
# A leg hidden under a skirt, a coat or a robe can go on this far above the silhouette's crotch
# (fraction of height): a knee-length skirt hides ~0.2, a robe to the ankles ~0.45.  The march
# stops where the slice widens across both legs; one that never widens is no hidden crotch.
_HIDDEN_LEG = 0.55
# The legs meet where a horizontal slice of the thigh suddenly grows this much wider than the
# thigh just below (a leg widens slowly from shin to thigh).
_LEGS_MEET = 1.5


def _hidden_crotch(scene, entry, crotch_y) -> float:
    """The crotch height, looking up the leg from inside it (the paper's upward march).

    The silhouette's crotch is the top of the visible gap between the legs; a skirt, a robe or a
    long coat ends that gap at its hem.  From inside the thigh, horizontal fans see the leg's own
    skin whatever hangs around it; the legs meet where the slice suddenly widens across both.
    Only a crotch clearly above the silhouette's is taken: elsewhere the two agree.
    """
    up = np.array([0.0, 1.0, 0.0])
    center = np.asarray(entry, dtype=np.float64).copy()
    widths: list[float] = []
    top = center[1]
    for _ in range(int((crotch_y + _HIDDEN_LEG - center[1]) / STEP)):  # march steps
        sl = cast_slice(scene, center, up, clip=np.inf)
        if sl.hit_share < 0.85:
            return crotch_y
        if len(widths) >= 3 and sl.extent[0] > _LEGS_MEET * float(np.median(widths[-6:])):
            # Where the width crosses the threshold between the last slice of one leg and the
            # first across both: a hair's breadth of width must not move the hips a whole step.
            t = _crossing(widths[-1], float(sl.extent[0]), _LEGS_MEET * float(np.median(widths[-6:])))
            top = top + t * (center[1] - top)
            break
        widths.append(float(sl.extent[0]))
        top = center[1]
        center = np.array([sl.barycenter[0], center[1] + STEP, sl.barycenter[2]])
    else:
        return crotch_y  # never met the other leg: a torso, not a hidden crotch
    return float(top) if top > crotch_y + _HIDDEN_MARGIN else crotch_y


# Below this (fraction of height) above the silhouette's crotch, the legs' meeting point is the
# crotch the silhouette shows.
_HIDDEN_MARGIN = 0.03


def _leg_column(sil, foot, y_top) -> float:
    """x of the leg's middle at height y_top, found by following the leg's run up from its foot.

    Under the crotch the row may cross a codpiece, a tassel or a hanging hand as well: only the
    run that connects down to the foot is the leg.
    """
    r0 = int(np.clip(sil.row(foot[1]), 0, sil.shape[0] - 1))
    r1 = int(np.clip(sil.row(y_top), r0, sil.shape[0] - 1))
    c = (foot[0] - sil.x0) / sil.spacing
    lo, hi = c - 1, c + 1
    for r in range(r0, r1 + 1):  # rows of pixels from the sole to the crotch, a few dozen
        runs = row_runs(sil.mask[r])
        if len(runs) == 0:
            continue
        overlap = np.minimum(runs[:, 1], hi + 1) - np.maximum(runs[:, 0], lo)
        if overlap.max() <= 0:
            continue
        lo, hi = runs[int(np.argmax(overlap))]
    return float(sil.x0 + 0.5 * (lo + hi - 1) * sil.spacing)

def _slits_closed(mask):
    """``mask`` with slits one pixel wide filled (the cuts the body map makes along seams)."""
    return mask | ndimage.binary_closing(mask, structure=np.ones((3, 3)))

def _run_center(sil, x, y) -> float:
    """x of the middle of the silhouette run at height y that contains (or is nearest) x."""
    r = int(np.clip(sil.row(y), 0, sil.shape[0] - 1))
    runs = row_runs(sil.mask[r])
    if len(runs) == 0:
        return float(x)
    a, b = nearest_run(runs, (x - sil.x0) / sil.spacing)
    return float(sil.x0 + 0.5 * (a + b - 1) * sil.spacing)


def _femoral_head(crotch_y: float) -> float:
    """Height of the hip joint over a crotch at ``crotch_y``.

    On a realistic body the femoral head sits above the crotch (Drillis & Contini: 0.530 H against a
    crotch at 0.48 H), where the humanoid standards put the upper-leg joint; on a stylised body,
    whose legs are blocks or tubes, the leg turns where it meets the torso: at the crotch.
    """
    return crotch_y * (1.0 + template.realism(crotch_y) * (template.HIP_JOINT / template.CROTCH - 1.0))


def _leg_joints(leg: Chain, crotch_y: float, hip_y: float | None = None):
    pts = leg.points
    sole = float(pts[-1, 1])
    top = pts[0]
    hip_y = crotch_y if hip_y is None else hip_y
    hip = np.array([top[0], hip_y, top[2]])
    span = crotch_y - sole
    depth = np.array([s.extent[2] for s in leg.slices])
    y = pts[:, 1]
    shin = (y > sole + 0.3 * span) & (y < sole + 0.6 * span)
    if shin.sum() < 3:
        # A long skirt or a robe hides the shin: the upper half of the leg it leaves in view.
        shin = y > sole + 0.5 * (y.max() - sole)
    ref = np.median(depth[shin]) if shin.any() else np.median(depth)
    widened = _FOOT_WIDENING * ref
    foot = depth > widened
    # The foot is the block of widened slices at the bottom of the chain.
    k = len(pts) - 1
    while k > 0 and foot[k - 1] and y[k - 1] < sole + 0.4 * span:
        k -= 1
    if foot[-1]:
        # Where the depth crosses the threshold between the last shin slice and the first foot
        # slice, not at the foot slice itself: a slice further or nearer by a hair's breadth of
        # depth must not move the ankle by a whole march step.
        ankle_y = float(y[k])
        if k > 0:
            ankle_y = float(y[k - 1] + _crossing(depth[k - 1], depth[k], widened) * (y[k] - y[k - 1]))
    else:
        ankle_y = sole + (template.ANKLE_HEIGHT / 0.53) * span
    ankle_y = float(np.clip(ankle_y, sole + 0.03 * span, sole + 0.3 * span))
    ankle = _chain_at_height(pts, ankle_y)
    # Thigh and shank measured from the hip joint, as the table measures them (measured: from the
    # femoral head the Quaternius humans' knees come 1-2 % of height nearer the artist's, CesiumMan's
    # and CryptovoxelsAvatar's 1.3-2.5 % further; all 4.11 -> 4.09 %).
    knee = _chain_at_height(pts, hip_y - template.LegRatios().knee * (hip_y - ankle_y))
    sole_slice = leg.slices[-1]
    z_front, z_back = sole_slice.polygon[:, 2].max(), sole_slice.polygon[:, 2].min()
    toe_y = sole + 0.3 * (ankle_y - sole)
    toe = np.array([sole_slice.barycenter[0], toe_y, z_back + 0.72 * (z_front - z_back)])
    toe_end = np.array([toe[0], toe_y, z_front])
    return hip, knee, ankle, toe, toe_end


def _knee_between_parts(scene, leg: Chain, hip, knee, ankle) -> np.ndarray:
    """The knee moved to the joint between the thigh's and the shin's parts of a leg built of rigid
    parts (``articulation``), at the chain's point at that height; ``knee`` itself elsewhere."""
    arc, ys = leg.arc_length(), leg.points[:, 1]

    def at_height(y):  # the chain runs downward
        return float(np.interp(-y, -ys, arc))

    at = at_height(knee[1])
    moved = articulation(scene, leg, at, max(at_height(ankle[1]) - at_height(hip[1]), 1e-6))
    return knee if moved == at else _chain_at_height(leg.points, float(leg.at_length(moved)[1]))


def _crossing(before: float, after: float, threshold: float) -> float:
    """Where, between two samples (0 at ``before``, 1 at ``after``), a value going from one to the
    other linearly first exceeds ``threshold``."""
    if after <= before:
        return 0.0 if before >= threshold else 1.0
    return float(np.clip((threshold - before) / (after - before), 0.0, 1.0))


def _chain_at_height(points: np.ndarray, y: float) -> np.ndarray:
    """The chain's point at height ``y``; above or below the chain (a knee under a robe whose
    hem the leg chain starts at), straight above or below its end."""
    order = np.argsort(points[:, 1])
    ys = points[order, 1]
    return np.array([np.interp(y, ys, points[order, 0]), y, np.interp(y, ys, points[order, 2])])
