"""Body map + limb chains -> template joints (Lopez & Poirel 2013, sec. 3, last step).

Everything here is in the normalised frame (x left, y up, z forward, feet on y = 0, height 1).

- Arms: the march starts inside the arm just outside the armpit, goes out to the hand tip and back
  in to the armpit's cross-section; the first barycenter is the shoulder joint (Arm), and elbow and
  wrist split the chain by the template's bone-length ratios (the paper's method).
- Legs: horizontal fans from just under the crotch down to the sole; the ankle where the slices
  start to reach forward into the foot (the instep), the knee halfway between hip and ankle (thigh
  and shank are of equal length: Drillis & Contini 0.245 H and 0.246 H).  The hip joint (UpLeg):
  on a body of realistic proportions (legs near half the height) at the femoral head, above the
  crotch by the share of the leg a real body has there (``template.HIP_JOINT`` over
  ``template.CROTCH``), and the Hips root at the pelvis centre above them; on a stylised body
  (short legs) where the leg meets the torso (the crotch, or where the legs meet under a skirt),
  the Hips root between the hip joints.  See ``template.realism``.
- Torso, neck and head (the paper leaves them open): Hips between the hip joints; the neck is the
  narrowest stretch of the silhouette between the shoulders and the head top, its bottom the Neck
  joint (base of the neck) and its top the Head joint (base of the skull); Spine, Spine1 and Spine2
  evenly between Hips and Neck along the torso's centre (the middle of its depth).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from skimage.draw import polygon

from . import template
from .bodymap import SIDES, SIGN, BodyMap, central_runs
from .errors import NotHumanoidError, RigFailure
from .raycast import RayScene
from .silhouette import Silhouette, nearest_run, row_runs
from .slices import Chain, cast_slice, find_inside, march

# March step, fraction of height: 120 slices over a T-pose arm span.
STEP = 0.008
# Widest gap between two parts of a limb the march steps over (a robot's knee), fraction of height.
BRIDGE = 0.06
# Pixels by which an arm's march may stray outside the arm's own region (its closing line at the
# armpit is straight, the barycenters of a round shoulder are not).
_REGION_MARGIN = 3
# The foot starts where a leg slice reaches this much further (forward-back extent) than the shin.
_FOOT_WIDENING = 1.35


@dataclass(frozen=True)
class Placement:
    positions: np.ndarray  # (J, 3) normalised frame, template order
    chains: dict  # "arm_left", "leg_right", ... -> Chain
    landmarks: dict  # named 3D points (entry points, ...) for the debug images
    notes: tuple[str, ...] = field(default=())


def place_joints(scene: RayScene, sil: Silhouette, bmap: BodyMap) -> Placement:
    joints: dict[str, np.ndarray] = {}
    chains: dict[str, Chain] = {}
    landmarks: dict[str, np.ndarray] = {}
    notes: list[str] = []
    ratios_arm = template.ArmRatios()
    crotch_heights = []

    for side in SIDES:
        prefix = "Left" if side == "left" else "Right"
        arm, entry = _arm_chain(scene, sil, bmap, side)
        chains[f"arm_{side}"] = arm
        landmarks[f"arm_entry_{side}"] = entry
        length = arm.arc_length()[-1]
        wrist = _wrist_from_slices(arm)
        if wrist is None:
            wrist = ratios_arm.wrist * length
            notes.append(f"{side} wrist: no hand widening seen, placed by the template ratio")
        joints[f"{prefix}Arm"] = arm.points[0]
        joints[f"{prefix}ForeArm"] = arm.at_length(ratios_arm.elbow_of_wrist * wrist)
        joints[f"{prefix}Hand"] = arm.at_length(wrist)
        joints[f"{prefix}Hand_End"] = arm.points[-1]

        leg, entry = _leg_chain(scene, sil, bmap, side)
        chains[f"leg_{side}"] = leg
        landmarks[f"leg_entry_{side}"] = entry
        crotch_y = _hidden_crotch(scene, entry, bmap.crotch[1])
        if crotch_y > bmap.crotch[1]:
            notes.append(f"{side} leg goes on {crotch_y - bmap.crotch[1]:.3f} above the silhouette's crotch "
                         "(a skirt or a coat hides it): hip placed where it meets the other leg")
        crotch_heights.append(crotch_y)
        hip, knee, ankle, toe, toe_end = _leg_joints(leg, crotch_y, _femoral_head(crotch_y))
        joints[f"{prefix}UpLeg"] = hip
        joints[f"{prefix}Leg"] = knee
        joints[f"{prefix}Foot"] = ankle
        joints[f"{prefix}ToeBase"] = toe
        joints[f"{prefix}Toe_End"] = toe_end

    # Between the hip joints, at the thighs' depth.  Not read along a frontal ray through the
    # pelvis: a belt worn as a ring round the waist, a cape or a robe's cloth make the shells
    # along it pair up wrongly (their "thickest shell" lies in the belt, behind the back), while
    # the leg chains are each inside a thigh.  Measured over the shared characters, the thighs'
    # depth is as near the artists' hips as the pelvis ray or nearer on every one.
    hips = 0.5 * (joints["LeftUpLeg"] + joints["RightUpLeg"])
    # On a realistic body the root is the pelvis centre, above the femoral heads.
    crotch_y = float(np.mean(crotch_heights))
    hips[1] += template.realism(crotch_y) * (template.PELVIS_CENTRE - template.HIP_JOINT) / template.CROTCH * crotch_y
    joints["Hips"] = hips

    neck_y, head_y, neck_x, head_x = _neck_band(sil, bmap)
    neck = np.array([neck_x, neck_y, _torso_depth(scene, sil, neck_x, neck_y)])
    head = np.array([head_x, head_y, _torso_depth(scene, sil, head_x, head_y)])
    joints["Neck"], joints["Head"] = neck, head
    joints["HeadTop_End"] = np.array([head[0], bmap.top[1], head[2]])
    for k, name in enumerate(("Spine", "Spine1", "Spine2"), start=1):
        t = k / 4.0
        x = (1 - t) * hips[0] + t * neck[0]
        y = (1 - t) * hips[1] + t * neck[1]
        joints[name] = np.array([x, y, _core_depth(scene, sil, x, y)])
    for side in SIDES:
        prefix = "Left" if side == "left" else "Right"
        arm = joints[f"{prefix}Arm"]
        # The clavicle starts near the neck's base, a third of the way out to the shoulder joint.
        shoulder = neck + 0.35 * (arm - neck)
        shoulder[1] = arm[1] + 0.5 * (neck[1] - arm[1])
        joints[f"{prefix}Shoulder"] = shoulder

    positions = np.array([joints[name] for name in template.JOINT_NAMES])
    if not np.isfinite(positions).all():
        raise RigFailure("a joint came out undefined (internal error)")
    return Placement(positions=positions, chains=chains, landmarks=landmarks, notes=tuple(notes))


def _arm_chain(scene, sil, bmap, side):
    """The paper's arm march: from an entry inside the arm, out to the tip, then back to the armpit."""
    armpit, tip = bmap.armpit[side], bmap.hand[side]
    out_dir = np.array([tip[0] - armpit[0], tip[1] - armpit[1], 0.0])
    out_dir /= np.linalg.norm(out_dir)
    # Entry: the middle of the arm; where that falls in a gap between parts, the nearest point
    # along the arm whose fan is inside.
    tries = []
    region = arm_region(sil, bmap, side)
    for t in (0.5, 0.4, 0.6, 0.3, 0.7, 0.25, 0.8):
        e2 = _across_center(sil, armpit + t * (tip - armpit), tip - armpit, region)
        tries.append([e2[0], e2[1], sil.mid_depth(*e2)])
    entry = find_inside(scene, np.array(tries), out_dir)
    if entry is None:
        raise NotHumanoidError(f"no inside point found in the {side} arm")
    own = ndimage.binary_dilation(region, iterations=_REGION_MARGIN)
    outward = march(scene, entry, out_dir, STEP, within=_within(sil), bridge=BRIDGE)
    if len(outward.points) == 0:
        # The first barycenter of an arm a few pixels wide may fall on the slit the body map cut
        # beside it: the arm's own region reaches over the slit.
        outward = march(scene, entry, out_dir, STEP, within=_within(sil, sil.mask | own), bridge=BRIDGE)
    if len(outward.points) == 0:
        raise NotHumanoidError(f"the {side} arm could not be followed from its entry point ({outward.stop_reason})")
    # A short march (a glove or a bracer of its own with a gap before it) is prolonged to the
    # hand tip below; the silhouette vouches for the arm's extent.
    anchor = np.array([armpit[0], armpit[1], entry[2]])
    # Back in toward the body the march stays in the arm's own part of the silhouette: where a
    # hanging arm runs into the torso's shells behind a belt, the fans reach into the torso and
    # the barycenters would walk off along the belt.
    in_arm = _within(sil, own)
    inward = march(scene, entry, -out_dir, STEP, until=lambda p: (p - anchor) @ out_dir < 0, within=in_arm, bridge=BRIDGE)
    # A march that turns back (a cuffed sleeve or a slab hand deflects the fans and the march
    # follows them round) ends where it turned: past it, the chain is extended straight.
    inward = _advancing(inward, entry, -out_dir)
    outward = _advancing(outward, entry, out_dir)
    points = np.concatenate([inward.points[::-1], outward.points])
    slices = tuple(inward.slices[::-1]) + tuple(outward.slices)
    # Where a march stopped short (a shoulder pad, a glove cuff widens the slice), the arm still
    # runs from the armpit's cross-section to the hand tip, as the silhouette shows: extend the
    # chain straight to both.
    tip3 = np.array([tip[0], tip[1], points[-1][2]])
    points = _extend(points, anchor, out_dir, at_start=True, min_gap=2 * STEP)
    points = _extend(points, tip3, out_dir, at_start=False, min_gap=2 * STEP)
    # The shoulder joint is not at the armpit's cross-section but inside the shoulder, about one
    # upper-arm radius further in (the humeral head sits medial to the axillary fold).
    radius = float(np.median([s.radius for s in slices[: max(3, len(slices) // 4)]]))
    points = np.vstack([points[0] - radius * out_dir, points])
    return Chain(points=points, slices=slices, stop_reason=outward.stop_reason), entry


def _advancing(chain: Chain, start, direction) -> Chain:
    """``chain`` up to where it stops advancing along ``direction`` from ``start``: where a point
    falls back more than a step behind the farthest so far (the march has turned round)."""
    if len(chain.points) == 0:
        return chain
    progress = (chain.points - np.asarray(start)) @ direction
    back = np.flatnonzero(progress < np.maximum.accumulate(progress) - STEP)
    if len(back) == 0:
        return chain
    k = int(back[0])
    return Chain(points=chain.points[:k], slices=chain.slices[:k], stop_reason=chain.stop_reason + "; turned back")


# The hand starts where the slice perimeter grows by this factor over _HAND_RISE_SPAN of the chain.
_HAND_RISE = 1.15
_HAND_RISE_SPAN = 0.08
# The wrist is looked for over this part of the shoulder-to-fingertip chain: stylised hands run
# from 20 % (mittens) to 45 % of it, a human's 33 % (Drillis & Contini).
_WRIST_WINDOW = (0.5, 0.92)


def _wrist_from_slices(arm: Chain) -> float | None:
    """Arc length of the wrist: the narrow point where the slices start to widen into the hand.

    The proportions of the hand differ too much between characters (mittens, claws, a human
    hand) for one ratio; the slices show where it begins.  None where they show no widening.
    """
    arc = arm.arc_length()
    length = arc[-1]
    if len(arm.slices) < 6 or length <= 0:
        return None
    bary = np.array([sl.barycenter for sl in arm.slices])
    at = arc[np.argmin(np.linalg.norm(arm.points[None] - bary[:, None], axis=2), axis=1)] / length
    perimeter = np.array([np.linalg.norm(np.roll(sl.polygon, -1, axis=0) - sl.polygon, axis=1).sum() for sl in arm.slices])
    # A 3-slice median: one slice grazing a cuff or a finger gap is not the hand.
    padded = np.concatenate([perimeter[:1], perimeter, perimeter[-1:]])
    smooth = np.median(np.stack([padded[:-2], padded[1:-1], padded[2:]]), axis=0)
    ahead = np.searchsorted(at, at + _HAND_RISE_SPAN)
    valid = (ahead < len(at)) & (at >= _WRIST_WINDOW[0]) & (at <= _WRIST_WINDOW[1])
    if not valid.any():
        return None
    rise = np.where(valid, smooth[np.minimum(ahead, len(at) - 1)] / np.maximum(smooth, 1e-12), 0.0)
    k = int(np.argmax(rise))
    if rise[k] < _HAND_RISE:
        return None
    return float(at[k] * length)


def _extend(points, target, direction, at_start, min_gap):
    """Prolong a chain along ``direction`` to the plane through ``target`` across it."""
    end = points[0] if at_start else points[-1]
    gap = (target - end) @ direction
    if (at_start and gap < -min_gap) or (not at_start and gap > min_gap):
        extra = end + gap * direction
        return np.vstack([extra, points]) if at_start else np.vstack([points, extra])
    return points


def arm_region(sil, bmap, side):
    """The arm's own part of the silhouette: inside the outline loop from the armpit round the hand
    and back over the shoulder to the armpit's side (closed by the straight line to the armpit).
    Where a cut seam parts an arm lying against the torso, the straight line armpit -> hand tip
    may run over the torso beside the arm; the arm's entry must be taken inside the arm."""
    path = bmap.side_path[side]
    i = int(np.argmin(np.linalg.norm(path - bmap.armpit[side], axis=1)))
    rest = path[i:]
    back = np.flatnonzero((SIGN[side] * (rest[:, 0] - path[i, 0]) <= 0) & (rest[:, 1] > path[i, 1]))
    loop = rest[: back[0] + 1] if len(back) else rest
    rr, cc = polygon((loop[:, 1] - sil.y0) / sil.spacing, (loop[:, 0] - sil.x0) / sil.spacing, sil.shape)
    region = np.zeros(sil.shape, bool)
    region[rr, cc] = True
    return region & sil.mask


def _across_center(sil, point, along, region=None):
    """Middle of the cross-section through ``point`` perpendicular to ``along`` (2D) of the
    silhouette, or of ``region`` where the cross-section meets it."""
    along = np.asarray(along, float) / np.linalg.norm(along)
    normal = np.array([-along[1], along[0]])
    t = np.arange(-0.3, 0.3, 0.5 * sil.spacing)
    samples = point + t[:, None] * normal
    r = np.clip(sil.row(samples[:, 1]), 0, sil.shape[0] - 1)
    c = np.clip(sil.col(samples[:, 0]), 0, sil.shape[1] - 1)
    inside = (sil.mask if region is None or not region[r, c].any() else region)[r, c]
    if not inside.any():
        return np.asarray(point, float)
    # The run of filled samples nearest to the point itself.
    edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(int), [0]])))
    runs = edges.reshape(-1, 2)
    a, b = nearest_run(runs, len(t) // 2)
    return point + 0.5 * (t[a] + t[b - 1]) * normal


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


def _within(sil, mask=None):
    mask = sil.mask if mask is None else mask

    def inside(point):
        r, c = int(sil.row(point[1])), int(sil.col(point[0]))
        return 0 <= r < sil.shape[0] and 0 <= c < sil.shape[1] and bool(mask[r, c])

    return inside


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


def _core_depth(scene, sil, x, y) -> float:
    """Middle of the thickest shell a frontal ray through (x, y) crosses.

    The trunk, the neck and the head are the thickest thing along the ray: a chin in front of
    the neck, a cape or a backpack behind the back are thinner shells and must not hold the
    centre.  Hits pair up as enter/leave in front-to-back order.
    """
    z_front = sil.front[np.isfinite(sil.front)].max() + 1.0
    ray, dist, _ = scene.all_hits(np.array([[x, y, z_front]]), np.array([[0.0, 0.0, -1.0]]))
    if len(dist) < 2:
        # Nothing solid along this ray (a gap, a lone sheet): the body's depth nearby.
        r, c = int(np.clip(sil.row(y), 0, sil.shape[0] - 1)), int(np.clip(sil.col(x), 0, sil.shape[1] - 1))
        mids = sil.shell[max(r - 3, 0) : r + 4, max(c - 3, 0) : c + 4].mean(axis=-1)
        mids = mids[np.isfinite(mids)]
        return float(np.median(mids)) if len(mids) else float(np.nanmedian(sil.front))
    z = z_front - dist
    enter, leave = z[0 : len(z) - 1 : 2], z[1::2]
    k = int(np.argmax(enter - leave))
    return float(0.5 * (enter[k] + leave[k]))


def _torso_depth(scene, sil, x, y) -> float:
    """Depth of the body's centre at (x, y): the barycenter of a horizontal fan from the middle of
    the body's core, else that middle itself."""
    z0 = _core_depth(scene, sil, x, y)
    sl = cast_slice(scene, np.array([x, y, z0]), np.array([0.0, 1.0, 0.0]), max_distance=0.25)
    if sl.hit_share < 0.85:
        return z0
    return float(sl.barycenter[2])


def _neck_band(sil: Silhouette, bmap: BodyMap):
    runs = central_runs(sil, bmap.center_x)
    widths = runs[:, 1] - runs[:, 0]
    ys = sil.y0 + np.arange(sil.shape[0]) * sil.spacing
    low = max(bmap.armpit["left"][1], bmap.armpit["right"][1]) + 2 * sil.spacing
    high = low + 0.6 * (bmap.top[1] - low)
    band = np.flatnonzero((ys >= low) & (ys <= high) & np.isfinite(widths))
    if len(band) == 0:
        raise NotHumanoidError("no head above the shoulders")
    i_min = band[int(np.argmin(widths[band]))]
    w_min = widths[i_min]
    narrow = widths <= w_min + max(2 * sil.spacing, 0.12 * w_min)
    lo = hi = i_min
    while lo - 1 >= band[0] and narrow[lo - 1]:
        lo -= 1
    while hi + 1 <= band[-1] and narrow[hi + 1]:
        hi += 1
    centers = runs.mean(axis=1)
    return float(ys[lo]), float(ys[hi]), float(centers[lo]), float(centers[hi])
