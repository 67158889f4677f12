"""Per-joint confidence from the method's own evidence, for a supervisor to review only what needs it.

Nothing here knows the right answer; each joint's confidence is a product of factors in (0, 1],
each saying how well one piece of the method's own evidence held where the joint was placed:

* the slices it stands on (the arm's joints): did the fans near it agree -- their barycentres on
  a smooth line (spread), their radii without jumps -- and is there a slice near it at all, or
  was the chain prolonged straight past where the march stopped (gap);  (every fan of a chain hit
  with 85 % of its rays or more, or the march would have stopped: the hits share says nothing);
* the surface: the joint, and the bones it ends, inside it (``checks.inside_share``);
* symmetry: a sided joint against the mirror image of the other side's (the centre joints
  against the body's middle);
* how far the body map had to reach: an arm cut free of the body along a depth seam, a crotch
  hidden under a skirt, a wrist placed by the template's ratio because the slices showed no hand,
  readings tried before one passed;
* the checks' margins: a skeleton passing one check narrowly is less sure everywhere.

Each factor is ``exp(-x / scale)`` of its evidence ``x`` (0 when the evidence is perfect); the
scales are written beside them and say what counts as a clear doubt.  ``benchmarks/accuracy.py``
measures how well the result predicts error on the shared characters (rank correlation), and
chose ``REVIEW_BELOW``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import checks, template
from .bodymap import SIDES, BodyMap
from .raycast import RayScene

_I = template.INDEX
NAMES = template.JOINT_NAMES

# A rig whose overall confidence (the mean of its joints') is below this is flagged for review, and
# so is each joint below JOINT_REVIEW_BELOW (warnings).  Chosen with benchmarks/accuracy.py on the
# shared characters and their arms-lowered copies: the 7 of 60 rigs under 0.65 average 4.5 % of
# height error against 3.2 % for the rest; the 6 % of joints under 0.1 average 5.4 % against 3.1 %.
REVIEW_BELOW = 0.65
JOINT_REVIEW_BELOW = 0.1

# Evidence scales (what makes a factor exp(-1) = 0.37).
_SPREAD_SCALE = 0.5  # barycentre wobble over the slices' radius
_JUMP_SCALE = 1.4  # |log| of the largest radius ratio between neighbouring slices (a cuff: 0.7)
_GAP_SCALE = 0.06  # distance (fraction of height) from the joint to the nearest slice
_OUTSIDE_SCALE = 0.35  # 1 - the joint's (or its bones') inside figure
_ASYMMETRY_SCALE = 0.06  # distance (fraction of height) from the other side's mirror image
_MARGIN_SCALE = 0.25  # a check passed with less margin than this lowers every joint
# Fixed factors for how far the body map had to reach.
_SEAM_CUT = 0.8
_HIDDEN_CROTCH = 0.8
_WRIST_BY_RATIO = 0.75
_PER_EXTRA_READING = 0.85
_LEG_UNDER_ROBE = 0.8

# Slices within this distance (fraction of height) of a joint are its evidence.
_WINDOW = 0.03

# The chain each joint placed from slices stands on.  Only the arms': their joints are read off
# the barycentres around them (the shoulder from the first, the wrist where the slices widen).  A
# leg's joints are not: the hip is at the crotch's height, the knee splits the chain by a ratio,
# and the leg's horizontal fans follow a boot or a knee pad whatever the joints are -- measured on
# the shared characters, their agreement ranks the leg joints' errors backwards.  The tips lie on
# the silhouette's extremes, where a march ends in whatever the fingers do.
_CHAIN_OF = {f"{p}{n}": f"arm_{s}" for s, p in (("left", "Left"), ("right", "Right")) for n in ("Arm", "ForeArm", "Hand")}


@dataclass(frozen=True)
class Confidence:
    values: np.ndarray  # (J,) in [0, 1], template order
    factors: dict  # factor name -> (J,) its value per joint, for the report
    evidence: dict  # evidence name -> (J,) the raw measure each factor was made from
    warnings: tuple[str, ...]

    @property
    def overall(self) -> float:
        return overall(self.values)

    def weakest(self) -> tuple[str, float]:
        k = int(np.argmin(self.values))
        return NAMES[k], float(self.values[k])


def overall(values) -> float:
    """One figure per rig: the mean of its joints' confidences (the weakest joint alone is one
    doubtful slice; the mean ranks rigs by their mean error better, Spearman -0.51 against -0.43)."""
    return float(np.mean(values))


def _slice_evidence(positions: np.ndarray, chains: dict) -> dict:
    """Per joint: spread, jump, miss and gap of the slices near it (zeros for joints on no chain)."""
    out = {k: np.zeros(len(NAMES)) for k in ("spread", "jump", "gap")}
    for name, chain_key in _CHAIN_OF.items():
        chain = chains.get(chain_key)
        j = _I[name]
        if chain is None or not chain.slices:
            out["gap"][j] = 1.0
            continue
        bary = np.array([s.barycenter for s in chain.slices])
        radius = np.array([s.radius for s in chain.slices])
        dist = np.linalg.norm(bary - positions[j], axis=1)
        out["gap"][j] = float(dist.min())
        near = np.flatnonzero(dist <= max(_WINDOW, dist.min() + 1e-9))
        lo, hi = max(int(near.min()) - 1, 0), min(int(near.max()) + 2, len(bary))
        window = slice(lo, hi)
        b, r = bary[window], radius[window]
        if len(b) >= 3:
            wobble = np.linalg.norm(b[:-2] - 2 * b[1:-1] + b[2:], axis=1)
            out["spread"][j] = float(np.median(wobble) / max(float(np.median(r)), 1e-9))
        if len(r) >= 2:
            out["jump"][j] = float(np.abs(np.diff(np.log(np.maximum(r, 1e-9)))).max())
    return out


def _asymmetry(positions: np.ndarray, center_x: float) -> np.ndarray:
    out = np.zeros(len(NAMES))
    for j, name in enumerate(NAMES):
        if name.startswith("Left") or name.startswith("Right"):
            other = ("Right" + name[4:]) if name.startswith("Left") else ("Left" + name[5:])
            mirror = positions[_I[other]].copy()
            mirror[0] = 2 * center_x - mirror[0]
            out[j] = float(np.linalg.norm(positions[j] - mirror))
        else:
            out[j] = abs(float(positions[j, 0]) - center_x)
    return out


def _outside(positions: np.ndarray, scene: RayScene, orientation) -> np.ndarray:
    """Per joint: 1 - the worst of its own inside figure and its bones' (tips: their bone's only)."""
    own = checks.inside_share(scene, positions, orientation)
    bones, per_bone = checks.bone_inside_scores(positions, scene, orientation)
    worst = np.where([n.endswith("_End") for n in NAMES], 1.0, own)
    for (p, c), score in zip(bones, per_bone):
        worst[p] = min(worst[p], score)
        worst[c] = min(worst[c], score)
    return 1.0 - worst


def _reach(bmap: BodyMap, notes, readings_tried: int, chains=None) -> tuple[np.ndarray, list[str]]:
    factor = np.ones(len(NAMES))
    said = []
    text = list(bmap.notes) + list(notes)
    for side in SIDES:
        prefix = "Left" if side == "left" else "Right"
        leg = (chains or {}).get(f"leg_{side}")
        if leg is not None and "inside a robe" in leg.stop_reason:
            factor[[_I[prefix + n] for n in ("UpLeg", "Leg", "Foot")]] *= _LEG_UNDER_ROBE
            said.append(f"{side} leg followed up inside a robe that hides it")
        arm = [j for j, n in enumerate(NAMES) if n.startswith(prefix) and _CHAIN_OF.get(n, "").startswith("arm")]
        if any(t.startswith(f"{side} arm cut free") for t in text):
            factor[arm] *= _SEAM_CUT
            factor[_I[prefix + "Shoulder"]] *= _SEAM_CUT
            said.append(f"{side} arm was cut free of the body along a depth seam")
        if any(t.startswith(f"{side} leg goes on") for t in text):
            factor[[_I[prefix + "UpLeg"], _I["Hips"]]] *= _HIDDEN_CROTCH
            said.append(f"{side} hip placed at a crotch hidden under clothing")
        if any(t.startswith(f"{side} wrist: no hand widening") for t in text):
            factor[[_I[prefix + "Hand"], _I[prefix + "ForeArm"]]] *= _WRIST_BY_RATIO
            said.append(f"{side} wrist placed by the template's ratio (the slices showed no hand)")
    if readings_tried > 1:
        factor *= _PER_EXTRA_READING ** (readings_tried - 1)
        said.append(f"{readings_tried} readings of the body map tried before one passed the checks")
    return factor, said


def joint_confidence(positions: np.ndarray, scene: RayScene, bmap: BodyMap, placement, verdict,
                     readings_tried: int = 1, orientation=None) -> Confidence:
    """Confidence per joint (template order) and the warnings a supervisor should read."""
    positions = np.asarray(positions, dtype=np.float64)
    ev = _slice_evidence(positions, placement.chains)
    asym = _asymmetry(positions, float(bmap.center_x))
    outside = _outside(positions, scene, orientation)
    reach, said = _reach(bmap, placement.notes, readings_tried, placement.chains)
    margin = min((c.margin for c in verdict), default=1.0)
    factors = {
        "slices agree": np.exp(-ev["spread"] / _SPREAD_SCALE) * np.exp(-ev["jump"] / _JUMP_SCALE),
        "slice near": np.exp(-ev["gap"] / _GAP_SCALE),
        "inside the surface": np.exp(-outside / _OUTSIDE_SCALE),
        "symmetric": np.exp(-asym / _ASYMMETRY_SCALE),
        "body map reach": reach,
        "checks' margins": np.full(len(NAMES), float(np.exp(-max(0.0, _MARGIN_SCALE - margin) / _MARGIN_SCALE))),
    }
    values = np.clip(np.prod(np.stack(list(factors.values())), axis=0), 0.0, 1.0)
    warnings = list(said)
    narrow = [c for c in verdict if c.passed and c.margin < _MARGIN_SCALE]
    warnings += [f"check '{c.name}' passed narrowly ({c.measure:.3g} against {c.bound:.3g})" for c in narrow]
    if overall(values) < REVIEW_BELOW:
        warnings.append(f"review: overall confidence {overall(values):.2f} is below {REVIEW_BELOW:g}")
    low = np.flatnonzero(values < JOINT_REVIEW_BELOW)
    if len(low):
        doubts = []
        for j in sorted(low, key=lambda j: values[j])[:4]:
            factor = min(factors, key=lambda f: factors[f][j])
            doubts.append(f"{NAMES[j]} {values[j]:.2f} ({factor})")
        warnings.append(f"review: {len(low)} joints below confidence {JOINT_REVIEW_BELOW:g}: " + ", ".join(doubts))
    evidence = {**ev, "outside": outside, "asymmetry": asym}
    return Confidence(values=values, factors=factors, evidence=evidence, warnings=tuple(warnings))
