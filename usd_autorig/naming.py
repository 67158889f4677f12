"""Naming profiles: the joint names written to USD, in a convention a studio's tools already know.

``mixamo`` (the default) writes the template's names (Mixamo's without the ``mixamorig:`` prefix);
``vrm`` the VRM 1.0 humanoid bone names (VRMC_vrm-1.0, humanoid.humanBones); ``ue5`` the Unreal
mannequin's bone names; or a JSON file maps the template's joints to a studio's names.

A name goes to the Skeleton's ``jointNames`` as it is; the ``joints`` paths need valid prim-name
tokens, so a name that is not one (``mixamorig:Hips``) is made one there (``mixamorig_Hips``),
unique among the joints.

The ``*_End`` leaves (head top, hand tip, toe tip) are no bones in VRM's or Unreal's standard sets:
they are named in each convention's style with an ``End``/``_end`` ending, so that no tool mistakes
one for a standard bone.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

from . import template
from .errors import UsageError

# VRM 1.0 humanoid bones.  Our three spine joints are VRM's spine, chest and upperChest (the one
# the shoulders hang from, as in VRM's hierarchy).
VRM = {
    "Hips": "hips", "Spine": "spine", "Spine1": "chest", "Spine2": "upperChest",
    "Neck": "neck", "Head": "head", "HeadTop_End": "headEnd",
    "LeftShoulder": "leftShoulder", "LeftArm": "leftUpperArm", "LeftForeArm": "leftLowerArm",
    "LeftHand": "leftHand", "LeftHand_End": "leftHandEnd",
    "RightShoulder": "rightShoulder", "RightArm": "rightUpperArm", "RightForeArm": "rightLowerArm",
    "RightHand": "rightHand", "RightHand_End": "rightHandEnd",
    "LeftUpLeg": "leftUpperLeg", "LeftLeg": "leftLowerLeg", "LeftFoot": "leftFoot",
    "LeftToeBase": "leftToes", "LeftToe_End": "leftToesEnd",
    "RightUpLeg": "rightUpperLeg", "RightLeg": "rightLowerLeg", "RightFoot": "rightFoot",
    "RightToeBase": "rightToes", "RightToe_End": "rightToesEnd",
}

# The Unreal mannequin's bones.  UE5's Manny has five spine joints and two neck joints, UE4's
# mannequin three and one: our three spine joints and one neck take spine_01..03 and neck_01,
# names both skeletons have, so that Unreal's retargeting finds every one of them.
UE5 = {
    "Hips": "pelvis", "Spine": "spine_01", "Spine1": "spine_02", "Spine2": "spine_03",
    "Neck": "neck_01", "Head": "head", "HeadTop_End": "head_end",
    "LeftShoulder": "clavicle_l", "LeftArm": "upperarm_l", "LeftForeArm": "lowerarm_l",
    "LeftHand": "hand_l", "LeftHand_End": "hand_end_l",
    "RightShoulder": "clavicle_r", "RightArm": "upperarm_r", "RightForeArm": "lowerarm_r",
    "RightHand": "hand_r", "RightHand_End": "hand_end_r",
    "LeftUpLeg": "thigh_l", "LeftLeg": "calf_l", "LeftFoot": "foot_l",
    "LeftToeBase": "ball_l", "LeftToe_End": "ball_end_l",
    "RightUpLeg": "thigh_r", "RightLeg": "calf_r", "RightFoot": "foot_r",
    "RightToeBase": "ball_r", "RightToe_End": "ball_end_r",
}

BUILT_IN = {"mixamo": {name: name for name in template.JOINT_NAMES}, "vrm": VRM, "ue5": UE5}
DEFAULT = "mixamo"


@dataclass(frozen=True)
class Profile:
    label: str  # what the rig records as its profile: mixamo, vrm, ue5, or the mapping file's name
    names: dict  # template joint -> the name a studio's tools know it by

    def joint_names(self, ours) -> tuple[str, ...]:
        """The names for ``ours`` (template names; a joint the profile does not know keeps its own)."""
        return tuple(self.names.get(name, name) for name in ours)

    def joint_tokens(self, ours) -> tuple[str, ...]:
        """Valid, unique prim-name tokens for the ``joints`` paths of ``ours``."""
        return path_tokens(self.joint_names(ours))


def load(spec: str | Profile | None) -> Profile:
    """``mixamo``, ``vrm``, ``ue5`` or a JSON file's path -> Profile; a bad one is a UsageError."""
    if isinstance(spec, Profile):
        return spec
    spec = DEFAULT if spec is None else str(spec)
    if spec.lower() in BUILT_IN:
        return Profile(label=spec.lower(), names=dict(BUILT_IN[spec.lower()]))
    if not os.path.isfile(spec):
        raise UsageError(f"--profile {spec!r}: neither a built-in profile ({', '.join(BUILT_IN)}) nor a JSON file")
    return Profile(label=os.path.basename(spec), names=_read_mapping(spec))


def _read_mapping(path: str) -> dict:
    """A studio's mapping ``{"Hips": "mixamorig:Hips", ...}``; joints it leaves out keep our names."""
    try:
        with open(path, encoding="utf-8") as f:
            mapping = json.load(f)
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: cannot read the naming profile: {exc}") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"{path}: the naming profile is not JSON: {exc}") from None
    if not isinstance(mapping, dict):
        raise UsageError(f"{path}: the naming profile must be a JSON object mapping our joint names to yours")
    unknown = [k for k in mapping if k not in template.INDEX]
    if unknown:
        raise UsageError(f"{path}: the naming profile names joints the template does not have: "
                         f"{', '.join(map(repr, unknown[:5]))} (ours are Mixamo's without the prefix: Hips, "
                         "Spine1, LeftArm, LeftForeArm, LeftUpLeg, LeftToe_End, ...)")
    bad = [k for k, v in mapping.items() if not isinstance(v, str) or not v.strip() or v != v.strip()]
    if bad:
        raise UsageError(f"{path}: the naming profile gives {bad[0]!r} no usable name "
                         "(a non-empty string without surrounding spaces)")
    names = [mapping.get(name, name) for name in template.JOINT_NAMES]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise UsageError(f"{path}: the naming profile gives two joints the same name: {', '.join(duplicates[:5])}")
    return dict(mapping)


def path_tokens(names) -> tuple[str, ...]:
    """Each name as a valid prim-name token, unique over ``names`` (UsdSkel joint paths)."""
    from pxr import Sdf, Tf

    tokens: list[str] = []
    taken: set[str] = set()
    for name in names:
        token = name if Sdf.Path.IsValidIdentifier(name) else Tf.MakeValidIdentifier(name)
        unique, n = token, 1
        while unique in taken:
            unique = f"{token}_{n}"
            n += 1
        taken.add(unique)
        tokens.append(unique)
    return tuple(tokens)


def joint_paths(tokens, parents) -> tuple[str, ...]:
    """Parents-first joint paths (``hips/spine/chest``) from each joint's token and parent index."""
    out: list[str] = []
    for token, parent in zip(tokens, parents):
        out.append(token if parent < 0 else f"{out[parent]}/{token}")
    return tuple(out)
