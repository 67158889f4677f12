"""Checks of a placed skeleton against the body, before anything is written.

Each check is a plain function over the joints in the normalised frame (x left, y up, z forward,
feet on y = 0, height 1), the ray scene, and the body map and silhouette the joints were placed in.
Each returns a :class:`Check`: its name, whether it passed, its measure and the bound the measure
must keep.  A skeleton that fails any check is not written: the pipeline tries the body map's next
reading, and refuses the character naming the check when no reading passes.

The bounds were measured on the 20 shared characters and their arms-lowered copies (45, 70 and 80
degrees): each bound lies beyond the worst of them by the margin written beside it, because the
same checks run on characters nobody has seen.  What each bound guards against is a skeleton no
animator could use (an arm chain found in a hat brim, folded back on itself, a hand in the chest).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import template, welding
from .bodymap import SIDES, BodyMap
from .raycast import RayScene
from .silhouette import Silhouette

_I = template.INDEX


@dataclass(frozen=True)
class Check:
    name: str
    passed: bool
    measure: float
    bound: float  # the measure must stay on the right side of it (see ``at_most``)
    at_most: bool  # True: measure <= bound passes; False: measure >= bound passes
    detail: str = ""  # where the measure was worst (a bone, a side)

    @property
    def margin(self) -> float:
        """How far inside its bound the measure is, as a fraction of the bound (negative: failed)."""
        scale = max(abs(self.bound), 1e-9)
        return (self.bound - self.measure) / scale if self.at_most else (self.measure - self.bound) / scale

    def describe(self) -> str:
        rel = "<=" if self.at_most else ">="
        verdict = "passed" if self.passed else "FAILED"
        where = f" ({self.detail})" if self.detail else ""
        return f"{self.name} {verdict}: {self.measure:.3g} (must be {rel} {self.bound:.3g}){where}"


def refusal(bad) -> str:
    """One line naming the failed checks, the first with its measure."""
    first = bad[0]
    rel = "<=" if first.at_most else ">="
    where = f": {first.detail}" if first.detail else ""
    line = f"its skeleton fails the check '{first.name}' ({first.measure:.3g}, must be {rel} {first.bound:.3g}{where})"
    if len(bad) > 1:
        line += "; also " + ", ".join(f"'{c.name}'" for c in bad[1:])
    return line


def _check(name, measure, bound, at_most, detail="") -> Check:
    measure = float(measure)
    passed = bool(np.isfinite(measure) and (measure <= bound if at_most else measure >= bound))
    return Check(name, passed, measure, float(bound), at_most, detail)


# ------------------------------------------------------------------------------ inside the surface

# Directions each sample is tested along: a Fibonacci sphere, so that no axis is favoured (a
# point between the legs sees the legs sideways but escapes forward, back and down).
_INSIDE_DIRECTIONS = 16
# A sample is inside when at least this share of its directions meets a surface from its inside
# (by the normal of its part, oriented by the part's signed volume) ...
_INSIDE_VOTE = 0.5
# ... or when nearly every direction meets a surface at all: characters of interpenetrating parts
# (a neck stuck into a torso, a limb into a sleeve) show the outside of an inner part to a point
# inside the outer one.  A point outside the body escapes along half the sphere or more (measured
# in the gap between a hanging arm and the torso: 0.6 to 0.75 of directions hit).
_ENCLOSED_SHARE = 0.85
# A surface further than this (fraction of height) does not enclose the point: a point outside
# the body in front of the chest still sees the legs and the floor of its own scene far off.  A
# chibi's head measures 0.2 from its centre to its crown.
_INSIDE_REACH = 0.3
# Points along each bone tested (fractions of its length; its ends are joints, tested as joints).
_BONE_SAMPLES = np.linspace(0.15, 0.85, 5)
def sphere_directions(n: int = _INSIDE_DIRECTIONS) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = k * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), z, r * np.sin(phi)], axis=1)


def face_orientation(scene: RayScene) -> np.ndarray:
    """+1 for each triangle whose part (connected component) encloses a positive volume, else -1.

    Ray parity is not trusted, and neither is every file's winding: a part modelled inside out
    has its normals flipped as a whole, which its signed volume shows.
    """
    f = scene.faces
    n_v = len(scene.vertices)
    if len(f) == 0:
        return np.zeros(0)
    # Flat-shaded meshes split every corner: parts are welded by position first.
    weld = welding.weld_rounded(scene.vertices, 6)
    f = weld[f]
    rows = np.repeat(f[:, 0], 2)
    cols = f[:, 1:].ravel()
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_v, n_v))
    _, label = connected_components(graph, directed=False)
    v = scene.vertices - scene.vertices.mean(axis=0)
    g = scene.faces
    vol = np.einsum("ij,ij->i", v[g[:, 0]], np.cross(v[g[:, 1]], v[g[:, 2]]))
    part = label[f[:, 0]]
    per_part = np.bincount(part, weights=vol, minlength=label.max() + 1)
    return np.where(per_part[part] >= 0, 1.0, -1.0)


def inside_share(scene: RayScene, points: np.ndarray, orientation: np.ndarray | None = None) -> np.ndarray:
    """Per point, the share of directions whose first hit meets a surface from its inside (one
    batched Embree call over every point and direction)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros(0)
    if orientation is None:
        orientation = face_orientation(scene)
    dirs = sphere_directions()
    origins = np.repeat(points, len(dirs), axis=0)
    rays = np.tile(dirs, (len(points), 1))
    hits = scene.first_hits(origins, rays, max_distance=_INSIDE_REACH)
    tri = np.where(hits.hit, hits.triangle, 0)
    facing = np.einsum("ij,ij->i", hits.normal, rays) * orientation[tri]
    from_inside = (hits.hit & (facing > 0)).reshape(len(points), len(dirs)).mean(axis=1)
    enclosed = hits.hit.reshape(len(points), len(dirs)).mean(axis=1)
    # One figure per point: 1 where either test finds it inside, else the share of directions
    # that meet a surface at all (a point outside escapes along half the sphere or more).
    return np.where((from_inside >= _INSIDE_VOTE) | (enclosed >= _ENCLOSED_SHARE), 1.0, enclosed)


def _bones(names=template.JOINT_NAMES, parents=template.PARENT_INDEX):
    return [(p, j) for j, p in enumerate(parents) if p >= 0]


# A bone's measure is the mean of its samples' inside figures (1 inside, else the share of
# directions that meet a surface near); the bones that end at the surface (the hand's, the toe's
# and the head's tips) are left out.  The shared rigs and their variants keep 0.56 at worst (a
# forearm of the 80-degree mannequin, half of it against the hip); a bone pushed out of the body
# scores under 0.4 (a Kenney mini's feet, placed in the air under a leg chain that went wrong, 0.13).
BONE_INSIDE_MIN = 0.42
_TIPS = {template.INDEX[n] for n in template.JOINT_NAMES if n.endswith("_End")}


def bone_inside_scores(positions: np.ndarray, scene: RayScene, orientation=None) -> tuple[list, np.ndarray]:
    """Every bone (parent, child) and its inside measure, one batched ray call for all of them."""
    bones = _bones()
    a = positions[[p for p, _ in bones]]
    b = positions[[j for _, j in bones]]
    samples = a[:, None] + _BONE_SAMPLES[None, :, None] * (b - a)[:, None]
    share = inside_share(scene, samples.reshape(-1, 3), orientation).reshape(len(bones), -1)
    return bones, share.mean(axis=1)


def bones_inside(positions: np.ndarray, scene: RayScene, orientation=None) -> Check:
    """Every bone inside the surface along its length."""
    bones, per_bone = bone_inside_scores(positions, scene, orientation)
    scored = np.array([j not in _TIPS for _, j in bones])
    per_bone = np.where(scored, per_bone, np.inf)
    k = int(np.argmin(per_bone))
    names = template.JOINT_NAMES
    return _check("bones inside the surface", per_bone[k], BONE_INSIDE_MIN, at_most=False,
                  detail=f"worst bone {names[bones[k][0]]} -> {names[bones[k][1]]}")


# ------------------------------------------------------------------------------ chains advance

LIMB_CHAINS = {
    **{f"{s} arm": [f"{p}Arm", f"{p}ForeArm", f"{p}Hand", f"{p}Hand_End"] for s, p in (("left", "Left"), ("right", "Right"))},
    **{f"{s} leg": [f"{p}UpLeg", f"{p}Leg", f"{p}Foot"] for s, p in (("left", "Left"), ("right", "Right"))},
    "spine": ["Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "HeadTop_End"],
}
# Each bone of a chain must make less than this angle with the chain's root-to-tip line (cosine
# bound, -0.25: 105 degrees).  The shared set keeps 0.10 at worst (a mannequin's neck leaning
# forward of its head), an elbow bent at right angles 0.7; a chain folded back on itself (the elbow
# beyond the hand's tip) has a bone turned more than 120 degrees from it (-0.61 measured on a
# cuffed chibi, KenneyMini_male-a_arms45).
CHAIN_COS_MIN = -0.25


def chains_advance(positions: np.ndarray) -> Check:
    """Each limb chain advancing from root to tip: no bone turns back against the chain."""
    worst, where = np.inf, ""
    for chain, names in LIMB_CHAINS.items():
        p = positions[[_I[n] for n in names]]
        overall = p[-1] - p[0]
        length = np.linalg.norm(overall)
        bones = np.diff(p, axis=0)
        lengths = np.linalg.norm(bones, axis=1)
        if length < 1e-9:
            return _check("limb chains advance", -1.0, CHAIN_COS_MIN, at_most=False, detail=f"{chain} has no length")
        ok = lengths > 1e-9
        cos = np.full(len(bones), 1.0)
        cos[ok] = bones[ok] @ (overall / length) / lengths[ok]
        k = int(np.argmin(cos))
        if cos[k] < worst:
            worst, where = cos[k], f"{chain}: {names[k]} -> {names[k + 1]}"
    return _check("limb chains advance", worst, CHAIN_COS_MIN, at_most=False, detail=where)


# ------------------------------------------------------------------------------ left and right alike

def _chain_length(positions, names):
    p = positions[[_I[n] for n in names]]
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


_ARM = ["Arm", "ForeArm", "Hand", "Hand_End"]
_LEG = ["UpLeg", "Leg", "Foot"]
# Longer limb over shorter one: a real body's limbs differ by a few per cent; the shared set keeps
# 1.47 at worst (the skeleton's lowered arms, one chain running on into its hip bone); bound 1.8.
LIMB_LENGTH_RATIO_MAX = 1.8
# Height difference of the two shoulder joints, and of the two hip joints (fraction of height):
# the shared set keeps 0.10 at worst (the same skeleton), a leg chain found in a robot's
# hanging hand 0.23; bound 0.15.
LIMB_HEIGHT_DIFF_MAX = 0.15


def limbs_symmetric(positions: np.ndarray) -> tuple[Check, Check]:
    """Left and right limbs alike in length, and their roots at the same height."""
    ratios = {}
    for limb, parts in (("arm", _ARM), ("leg", _LEG)):
        left = _chain_length(positions, ["Left" + n for n in parts])
        right = _chain_length(positions, ["Right" + n for n in parts])
        ratios[limb] = max(left, right) / max(min(left, right), 1e-9)
    limb = max(ratios, key=ratios.get)
    length = _check("left and right limbs alike in length", ratios[limb], LIMB_LENGTH_RATIO_MAX, at_most=True,
                    detail=f"{limb}s, longer over shorter")
    diffs = {root: abs(positions[_I["Left" + root], 1] - positions[_I["Right" + root], 1]) for root in ("Arm", "UpLeg")}
    root = max(diffs, key=diffs.get)
    height = _check("left and right limbs at one height", diffs[root], LIMB_HEIGHT_DIFF_MAX, at_most=True,
                    detail=f"{'shoulder' if root == 'Arm' else 'hip'} joints")
    return length, height


# ------------------------------------------------------------------------------ segment ratios

# Segment -> (from, to, the anthropometric table's length as a fraction of stature).
SEGMENTS = {
    "upper arm": ("Arm", "ForeArm", template.UPPER_ARM),
    "forearm": ("ForeArm", "Hand", template.FOREARM),
    "hand": ("Hand", "Hand_End", template.HAND),
    "thigh": ("UpLeg", "Leg", template.THIGH),
    "shank": ("Leg", "Foot", template.SHANK),
}
# Each segment's length over the table's, per side: the shared set and its variants span 0.30
# (KayKit's stubby thighs) to 2.05 (a robot's long hand chain); a folded chibi arm has a forearm
# of 0.13 and a hand of 2.6.  Bounds at half and 1.5 times the span's ends: 0.15 and 3.0.
SEGMENT_RATIO_RANGE = (0.15, 3.0)


def segment_ratios(positions: np.ndarray) -> tuple[Check, Check]:
    """Segment lengths within the widened range of the anthropometric tables."""
    ratios = {}
    for side in ("Left", "Right"):
        for seg, (a, b, table) in SEGMENTS.items():
            ratios[f"{side.lower()} {seg}"] = float(np.linalg.norm(positions[_I[side + b]] - positions[_I[side + a]])) / table
    lo, hi = min(ratios, key=ratios.get), max(ratios, key=ratios.get)
    return (_check("segments not too short", ratios[lo], SEGMENT_RATIO_RANGE[0], at_most=False,
                   detail=f"{lo}, length over Drillis & Contini's"),
            _check("segments not too long", ratios[hi], SEGMENT_RATIO_RANGE[1], at_most=True,
                   detail=f"{hi}, length over Drillis & Contini's"))


# ------------------------------------------------------------------------------ body proportions

# The trunk's proportions (fractions of height), widened from Drillis & Contini's adult figures
# (hip joint 0.53, shoulder 0.82, neck base 0.87) for stylised bodies.  The shared set and its
# variants span: hips 0.21 (KayKit's stubby legs) to 0.49; shoulders above hips by 0.14 at least
# (a chibi's short trunk); head top above the neck by 0.15 to 0.57 (a chibi's head).  Bounds: hips
# 0.10 to 0.75, trunk at least 0.07, head at least 0.07.  A flower read as a body has its "hips"
# at 0.86 and a trunk of 0.03.  The trunk over the legs (shoulders above hips over hip height):
# 0.55 on Drillis & Contini's adult, 1.64 at most on the shared set (a knight whose hips were
# placed low); 2.57 where a hat brim 3 % of height thick, wider than the shoulders, was taken for
# the arms of a chibi knight with its arms lowered 70 degrees.  Bound 2.3.
HIP_HEIGHT_RANGE = (0.10, 0.75)
TRUNK_MIN = 0.07
HEAD_MIN = 0.07
TRUNK_OVER_LEGS_MAX = 2.3


def body_proportions(positions: np.ndarray) -> Check:
    """Legs, trunk and head in a humanoid's proportions (each figure over its bound, the worst)."""
    hip = 0.5 * (positions[_I["LeftUpLeg"], 1] + positions[_I["RightUpLeg"], 1])
    shoulder = 0.5 * (positions[_I["LeftArm"], 1] + positions[_I["RightArm"], 1])
    head = positions[_I["HeadTop_End"], 1] - positions[_I["Neck"], 1]
    terms = {
        f"hips {hip:.2f} high": max(HIP_HEIGHT_RANGE[0] / max(hip, 1e-9), hip / HIP_HEIGHT_RANGE[1]),
        f"trunk {shoulder - hip:.2f} long": TRUNK_MIN / max(shoulder - hip, 1e-9),
        f"head {head:.2f} tall": HEAD_MIN / max(head, 1e-9),
        f"trunk {(shoulder - hip) / max(hip, 1e-9):.2f} times the legs": (shoulder - hip) / max(hip, 1e-9) / TRUNK_OVER_LEGS_MAX,
    }
    worst = max(terms, key=terms.get)
    return _check("legs, trunk and head in proportion", terms[worst], 1.0, at_most=True, detail=worst)


# ------------------------------------------------------------------------------ arms, not sheets

# An arm's region of the silhouette, its area over its armpit-to-tip length, is as wide as an arm
# (fraction of height): the shared set keeps 0.032 at worst (a slim woman's bare arms in T-pose);
# a hat brim wider than the shoulders, where a character's lowered arms were looked for (issue 9's
# mage), is a strip as thin as the brim (0.012 measured with a 2 cm brim on KayKit_Knight with its
# arms lowered 70 degrees); bound 0.02.
ARM_WIDTH_MIN = 0.02


def arms_wide_enough(sil: Silhouette, bmap: BodyMap, arm_region) -> Check:
    """Each arm's region of the silhouette as wide as an arm, not a sheet's edge."""
    widths = {}
    for side in SIDES:
        length = float(np.linalg.norm(bmap.hand[side] - bmap.armpit[side]))
        widths[side] = float(arm_region(sil, bmap, side).sum()) * sil.spacing ** 2 / max(length, 1e-9)
    side = min(widths, key=widths.get)
    return _check("arms as wide as arms", widths[side], ARM_WIDTH_MIN, at_most=False,
                  detail=f"{side} arm's region, area over length")


# ------------------------------------------------------------------------------ hands and feet

# The wrist's distance from the hand tip, over the armpit-to-tip distance: the wrist sits at the
# far end of the arm (shared set at most 0.63, KayKit_Knight's mitten; bound 0.85).
HAND_REACH_MAX = 0.85
# How far (fraction of height) the wrist may lie outside its arm's region of the silhouette: the
# barycentres of a hand hanging against the thigh stray off the region's outline (shared set at
# most 0.004; bound 0.04, a wrist's width; a Kenney mini's wrist found in its hip, 0.056-0.086).
HAND_OFF_REGION_MAX = 0.04


def hands_at_arm_ends(positions: np.ndarray, sil: Silhouette, bmap: BodyMap, arm_region) -> Check:
    """Each hand in its arm's region of the silhouette, near the far end of the arm.

    ``arm_region(sil, bmap, side) -> (H, W) bool`` is the joints stage's own arm region.
    """
    worst, where = -np.inf, ""
    for side in SIDES:
        prefix = "Left" if side == "left" else "Right"
        hand = positions[_I[prefix + "Hand"]]
        tip, armpit = bmap.hand[side], bmap.armpit[side]
        reach = float(np.linalg.norm(hand[:2] - tip) / max(np.linalg.norm(tip - armpit), 1e-9))
        region = arm_region(sil, bmap, side)
        r = int(np.clip(sil.row(hand[1]), 0, sil.shape[0] - 1))
        c = int(np.clip(sil.col(hand[0]), 0, sil.shape[1] - 1))
        off = float(ndimage.distance_transform_edt(~region)[r, c] * sil.spacing) if region.any() else np.inf
        # Both measures on one scale: each over its own bound.
        measure = max(reach / HAND_REACH_MAX, off / HAND_OFF_REGION_MAX)
        if measure > worst:
            worst, where = measure, f"{side} hand {reach:.2f} of the arm from its tip, {off:.3f} outside the arm's region"
    return _check("hands at the ends of the arms", worst, 1.0, at_most=True, detail=where)


# The lowest joint of each foot above that foot's sole, and the ankle's height (fractions of
# height): the shared set keeps 0.027 and 0.073 at worst (GodotPlatformerRobot's stump feet);
# bounds 0.06 and 0.16 (a real ankle is 0.039 high).
FOOT_ABOVE_SOLE_MAX = 0.06
ANKLE_HEIGHT_MAX = 0.16


def feet_on_floor(positions: np.ndarray, bmap: BodyMap) -> Check:
    """Each foot on the floor: its lowest joint near its sole, and the ankle low."""
    worst, where = -np.inf, ""
    for side in SIDES:
        prefix = "Left" if side == "left" else "Right"
        foot = positions[[_I[prefix + n] for n in ("Foot", "ToeBase", "Toe_End")]]
        above = float(foot[:, 1].min() - bmap.foot[side][1])
        ankle = float(positions[_I[prefix + "Foot"], 1] - bmap.foot[side][1])
        # Both measures on one scale: each over its own bound.
        measure = max(above / FOOT_ABOVE_SOLE_MAX, ankle / ANKLE_HEIGHT_MAX)
        if measure > worst:
            worst, where = measure, f"{side} foot {above:.3f} above its sole, ankle {ankle:.3f} high"
    return _check("feet on the floor", worst, 1.0, at_most=True, detail=where)


# ------------------------------------------------------------------------------ all of them

def check_skeleton(positions: np.ndarray, scene: RayScene, sil: Silhouette, bmap: BodyMap, arm_region,
                   orientation=None) -> tuple[Check, ...]:
    """Every check, in a fixed order."""
    positions = np.asarray(positions, dtype=np.float64)
    return (
        bones_inside(positions, scene, orientation),
        chains_advance(positions),
        *limbs_symmetric(positions),
        *segment_ratios(positions),
        body_proportions(positions),
        hands_at_arm_ends(positions, sil, bmap, arm_region),
        arms_wide_enough(sil, bmap, arm_region),
        feet_on_floor(positions, bmap),
    )


def failed(checks) -> list[Check]:
    return [c for c in checks if not c.passed]

