"""Arm chains and wrists: the paper's march from inside the arm out to the hand tip and back to the
armpit's cross-section, the shoulder joint inside the shoulder, the wrist where the slices widen
into the hand (else the template's ratio)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from skimage.draw import polygon

from .bodymap import SIGN
from .errors import NotHumanoidError
from .inside import face_orientation, sphere_directions
from .joints_march import _SPREAD, BRIDGE, STEP, _extend, _within, parallel_hits, seen_by_several
from .silhouette import nearest_run
from .slices import _MIN_HIT_SHARE, Chain, cast_slice, find_inside, march

# Pixels by which an arm's march may stray outside the arm's own region (its closing line at the
# armpit is straight, the barycenters of a round shoulder are not).
_REGION_MARGIN = 3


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
    if side in bmap.hidden:
        entry = _hidden_entry(scene, np.array(tries), out_dir)
    else:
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
    if side in bmap.freed and (points[0] - anchor) @ out_dir > 2 * STEP:
        # An arm cut free along its seam ends at the seam's top, and its own region of the
        # silhouette says where across it: a march stopped short (at a cuff, a sleeve's edge) is
        # joined to the middle of the region's cross-section there, at the middle of the first
        # shell a march step below it (the seam parted that shell from the body; at the top
        # itself the cross-section across a tilted arm reaches over the torso's shoulder; for an
        # arm hidden behind the torso's front, the entry's depth), not prolonged along the chain's
        # own line and depth: a mitten or a cuff the march stopped at may reach forward of the
        # upper arm.
        top = _across_center(sil, armpit, tip - armpit, region)
        below = _across_center(sil, armpit + STEP * out_dir[:2], tip - armpit, region)
        depth = entry[2] if side in bmap.hidden else sil.mid_depth(*below)
        points = np.vstack([[top[0], top[1], depth], points])
    points = _extend(points, anchor, out_dir, at_start=True, min_gap=2 * STEP)
    points = _extend(points, tip3, out_dir, at_start=False, min_gap=2 * STEP)
    # The shoulder joint is not at the armpit's cross-section but further in, by up to one
    # upper-arm radius.  Where the arm lies against the body and a seam cut it free, the seam's top
    # is no fold under the arm but where the contact ends, and lowered, the contact climbs the arm's
    # inner side up to the joint: there the joint is the top's own cross-section.  Measured on the
    # shared set's lowered copies whose arms were cut free (36 arms at 45, 70 and 80 degrees): the
    # upper-arm joint 6.4 % of height from the artist's with the radius, 5.4 % without, 6.1 % a
    # radius the other way.
    # The arm's radius at its root: of its first slices, or over its first quarter where that is
    # less (a slice at the armpit grazing the torso reads wide), not a cuff's or a sleeve block's
    # further out (KenneyMini_female-a's upper arms 6.1-6.9 -> 5.3-5.5 %, the robots' 0.1-1.2 %
    # nearer).
    radius = min(float(np.median([s.radius for s in slices[: max(3, len(slices) // 4)]])),
                 float(np.median([s.radius for s in slices[:_ROOT_SLICES]])))
    if side not in bmap.freed:
        inward, walled = _shoulder_depth(scene, entry, anchor, out_dir, radius)
        joint = points[0] - inward * out_dir
        if walled:
            joint[2] = _block_middle(scene, sil, joint)
        points = np.vstack([joint, points])
    elif side not in bmap.hidden and _shoulder_depth(scene, entry, anchor, out_dir, radius)[1]:
        # Cut free and pushed into a torso block (a wall across its root, as in a T): the joint a
        # radius inside the block from the seam's top, toward the body's middle.  Not for an arm
        # sunk into the torso's shell (``hidden``): every ray along it meets the shell's walls.
        # Measured: KenneyMini_male-a's upper arms at 45-80 degrees 3.2-5.8 -> 0.9-4.9 %, all the
        # lowered copies 3.24 -> 3.19 % (KayKit's mixed: Barbarian at 45 5.3 -> 2.3 %, Knight at 45
        # 0.5 -> 3.3 %).
        points = points.copy()
        points[0, 0] -= SIGN[side] * radius
    return Chain(points=points, slices=slices, stop_reason=outward.stop_reason), entry


# Slices at the arm's root its radius is read from (3 march steps: 0.024 of height).
_ROOT_SLICES = 3


def _shoulder_depth(scene, entry, anchor, out_dir, radius) -> tuple[float, bool]:
    """How far in from the armpit's cross-section, along the arm, the shoulder joint lies, and
    whether a wall crosses the arm's root (the arm is pushed into the torso's block).

    On one skin, the arm's inside opens into the torso's and the arm turns about a point on the
    torso's side: an arm of radius r lowered by an angle a from a T touches the side wall, its fold
    (the armpit) r tan(a) out along the arm from that point (0 in a T, r at 45 degrees; lowered
    further the arm lies against the body and the fold is where the contact ends: at most r).
    Where the torso's wall runs across the arm's root instead (a surface met by rays along the
    arm's axis within a radius of the armpit's cross-section, by several side by side: a tube pushed into a block, the blocky chibis'
    and the robots' arms), the arm turns about a point inside the block, a radius in, so that its
    root stays inside the wall as it swings (and at the block's middle depth: ``_block_middle``).
    Measured on the 20 shared characters (in a T or an
    A): a radius in everywhere 3.10 % mean error, this 2.99 % (Quaternius_Alien's upper arms 6.3 ->
    2.0 %, _Female_Casual's 5.5 -> 2.1 %, the walled KayKit, Kenney and robot arms unchanged); the
    lowered copies, at 45 degrees and below already a radius in, unchanged.
    """
    ray, dist, _, _ = parallel_hits(scene, entry, -out_dir, _SPREAD * radius)
    root = float((np.asarray(entry[:2]) - np.asarray(anchor[:2])) @ out_dir[:2])
    wall = np.abs(dist - root) <= radius
    if wall.any() and seen_by_several(dist[wall], ray[wall], radius).any():
        return radius, True
    lowered = max(-float(out_dir[1]), 0.0) / max(float(np.hypot(out_dir[0], out_dir[2])), 1e-6)
    return radius * min(lowered, 1.0), False


def _block_middle(scene, sil, joint) -> float:
    """Depth of the middle of the body along the frontal ray through the joint's (x, y): from the
    first surface to the last.  An arm pushed into a torso block turns in a socket at the block's
    middle, wherever on the block's side the arm's tube is set (KenneyMini_male-a's sit in its
    front half: the upper arms 6.9-7.2 -> 2.1-2.3 % of height from the artist's).  The first and
    the last surface, not the shells' pairing: the tube's walls inside the block would pair wrong.
    """
    z_front = float(np.nanmax(sil.front)) + 1.0
    _, dist, _ = scene.all_hits(np.array([[joint[0], joint[1], z_front]]), np.array([[0.0, 0.0, -1.0]]))
    if len(dist) < 2:
        return float(joint[2])
    return z_front - 0.5 * float(dist[0] + dist[-1])


# Surfaces looked through along a ray for an arm hidden behind the torso's front (torso, arm, torso
# again, a cape: a handful).
_LAYERS = 6


def _hidden_entry(scene, tries: np.ndarray, out_dir: np.ndarray):
    """An entry inside an arm that lies inside or behind the torso's front shell (``BodyMap.hidden``).

    Along the ray through each try, the middle between each two surfaces it passes is a candidate.
    Inside a part, rays in every direction leave it through its surface from inside; between the
    torso's front and an arm sunk into it, half of them meet the arm from outside.  Of the
    candidates most inside whose fan across is a limb's (not a plate's: ``_ROUND``), the arm is the
    one whose fan is narrowest (an arm behind the torso: the torso's own middle is inside too, but
    its fan spans the torso).  Tries in order, the first that has one; None where none does.
    """
    which, points = layer_middles(scene, tries)
    inside = _from_inside(scene, points)
    for n in range(len(tries)):  # a handful of tries, a few fans each
        mine = np.flatnonzero((which == n) & (inside >= inside[which == n].max(initial=0.0) - _INSIDE_SLACK))
        best, best_radius = None, np.inf
        for point in points[mine]:
            sl = cast_slice(scene, point, out_dir)
            if sl.hit_share >= _MIN_HIT_SHARE and _roundness(sl.polygon) >= _ROUND and sl.radius < best_radius:
                best, best_radius = point, sl.radius
        if best is not None:
            return best
    return None


def layer_middles(scene, tries: np.ndarray):
    """Along the frontal ray through each try's (x, y), the middles between each two surfaces it
    passes (up to ``_LAYERS``), front first: (which try each is of, (k, 3) points)."""
    origin_z = float(np.max(tries[:, 2])) + 1.0
    hits = np.full((len(tries), _LAYERS), np.nan)
    z = np.full(len(tries), origin_z)
    live = np.arange(len(tries))
    down = np.array([0.0, 0.0, -1.0])
    for k in range(_LAYERS):  # one batched cast per surface passed
        found = scene.first_hits(np.column_stack([tries[live, :2], z[live]]), np.tile(down, (len(live), 1)))
        live, dist = live[found.hit], found.distance[found.hit]
        z[live] -= dist
        hits[live, k] = z[live]
        z[live] -= 1e-5
        if len(live) == 0:
            break
    mids = 0.5 * (hits[:, :-1] + hits[:, 1:])
    which, layer = np.nonzero(np.isfinite(mids))
    return which, np.column_stack([tries[which, :2], mids[which, layer]])


def _roundness(polygon: np.ndarray) -> float:
    """The slice's narrow spread over its wide one (1 for a round limb, near 0 for a plate)."""
    spread = np.linalg.eigvalsh(np.cov((polygon - polygon.mean(axis=0)).T))
    return float(np.sqrt(max(spread[-2], 0.0) / max(spread[-1], 1e-18)))


# A limb's cross-section is at most this flat (narrow over wide spread; a chibi's slab forearm is
# 1:2): flatter, the fan lies in a plate of armour or the wall of a sleeve.
_ROUND = 0.3
# Candidates whose share of rays leaving from inside is this near the best one's count as inside (of
# 16 directions, one or two may graze a neighbouring part: the crescent between the torso's front
# and an arm sunk into it scores 0.6-0.75, inside a part 0.9-1).
_INSIDE_SLACK = 0.1


def _from_inside(scene, points: np.ndarray) -> np.ndarray:
    """Per point, the share of directions whose first hit leaves a part through its surface (one
    batched cast; each part's winding as its signed volume says)."""
    dirs = sphere_directions()
    rays = np.tile(dirs, (len(points), 1))
    hits = scene.first_hits(np.repeat(points, len(dirs), axis=0), rays)
    tri = np.where(hits.hit, hits.triangle, 0)
    facing = np.einsum("ij,ij->i", hits.normal, rays) * face_orientation(scene)[tri]
    return (hits.hit & (facing > 0)).reshape(len(points), len(dirs)).mean(axis=1)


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
