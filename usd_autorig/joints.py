"""Body map + limb chains -> template joints (Lopez & Poirel 2013, sec. 3, last step).

Everything here is in the normalised frame (x left, y up, z forward, feet on y = 0, height 1).

- Arms: the march starts inside the arm just outside the armpit, goes out to the hand tip and back
  in to the armpit's cross-section; the first barycenter is the shoulder joint (Arm), and elbow and
  wrist split the chain by the template's bone-length ratios (the paper's method); a limb built
  of rigid parts bends between them (``joints_march.articulation``: elbows and knees).
- Legs: horizontal fans from just under the crotch down to the sole; the ankle where the slices
  start to reach forward into the foot (the instep), the knee halfway between hip and ankle (thigh
  and shank are of equal length: Drillis & Contini 0.245 H and 0.246 H).  The hip joint (UpLeg):
  on a body of realistic proportions (legs near half the height) at the femoral head, above the
  crotch by the share of the leg a real body has there (``template.HIP_JOINT`` over
  ``template.CROTCH``), and the Hips root at the pelvis centre above them; on a stylised body
  (short legs) where the leg meets the torso (the crotch, or where the legs meet under a skirt),
  the Hips root between the hip joints (lower, where the legs go on up inside the trunk's shell).
  See ``template.realism``.
- Torso, neck and head (the paper leaves them open): Hips between the hip joints; the neck is the
  narrowest stretch of the silhouette between the shoulders and the head top, its bottom the Neck
  joint (base of the neck) and its top the Head joint (base of the skull); Spine, Spine1 and Spine2
  evenly between Hips and Neck along the torso's centre (the middle of its depth).

Rooms: ``joints_arms`` (arm chains and wrists), ``joints_legs`` (leg chains, the hidden crotch and
the leg joints), ``joints_trunk`` (the trunk, neck and head band), ``joints_march`` (the march step
and the helpers the limb marches share).  Here: the joints put together in template order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import template
from .bodymap import SIDES, BodyMap
from .errors import RigFailure
from .joints_arms import _arm_chain, _wrist_from_slices, arm_region
from .joints_legs import _femoral_head, _hidden_crotch, _knee_between_parts, _leg_chain, _leg_joints
from .joints_march import BRIDGE, STEP, articulation
from .joints_trunk import _core_depth, _neck_band, _torso_depth
from .raycast import RayScene
from .silhouette import Silhouette
from .slices import Chain

__all__ = ["BRIDGE", "STEP", "Placement", "arm_region", "place_joints"]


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
        joints[f"{prefix}ForeArm"] = arm.at_length(articulation(scene, arm, ratios_arm.elbow_of_wrist * wrist, wrist))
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
        knee = _knee_between_parts(scene, leg, hip, knee, ankle)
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
    # On a stylised body whose legs go on up inside the trunk's shell (a coat's hem, a robot's hip
    # plates: a hidden crotch), the root carries the pelvis the legs turn inside: half way down
    # the hidden stretch of leg, and never further below the hip joints than a real pelvis' centre
    # lies above them (a long skirt's hem is no pelvis).  Measured: KayKit's roots 4.4-5.7 ->
    # 1.7-2.2 % of height from the artist's, Quaternius_Robot's and RobotExpressive's 4.1-6.7 ->
    # 2.0-5.1 %; the characters without a hidden crotch unchanged.
    hidden = crotch_y - float(bmap.crotch[1])
    hips[1] -= (1.0 - template.realism(crotch_y)) * min(0.5 * hidden, template.PELVIS_CENTRE - template.HIP_JOINT)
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
