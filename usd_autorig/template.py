"""The template skeleton: joint names, hierarchy, the bone-length ratios and naming profiles.

Default names are Mixamo's without the ``mixamorig:`` prefix.  Joints are written to USD as
parents-first path tokens (``Hips/Spine/Spine1``), so a joint's leaf name is its template name.

Segment-length ratios come from Drillis & Contini (1966), "Body segment parameters", as tabled in
D. A. Winter, *Biomechanics and Motor Control of Human Movement* (4th ed., 2009), fig. 4.1, in
fractions of stature H: upper arm 0.186, forearm 0.146, hand 0.108, thigh 0.245 (hip to knee),
shank 0.246 (knee to ankle), ankle height 0.039, foot length 0.152.  The chains found in the mesh
decide the lengths; the ratios only split each chain (the paper's last step).
"""

from __future__ import annotations

from dataclasses import dataclass

# (name, parent) parents first.  "Left" is the character's own left.
JOINTS: tuple[tuple[str, str | None], ...] = (
    ("Hips", None),
    ("Spine", "Hips"),
    ("Spine1", "Spine"),
    ("Spine2", "Spine1"),
    ("Neck", "Spine2"),
    ("Head", "Neck"),
    ("HeadTop_End", "Head"),
    ("LeftShoulder", "Spine2"),
    ("LeftArm", "LeftShoulder"),
    ("LeftForeArm", "LeftArm"),
    ("LeftHand", "LeftForeArm"),
    ("LeftHand_End", "LeftHand"),
    ("RightShoulder", "Spine2"),
    ("RightArm", "RightShoulder"),
    ("RightForeArm", "RightArm"),
    ("RightHand", "RightForeArm"),
    ("RightHand_End", "RightHand"),
    ("LeftUpLeg", "Hips"),
    ("LeftLeg", "LeftUpLeg"),
    ("LeftFoot", "LeftLeg"),
    ("LeftToeBase", "LeftFoot"),
    ("LeftToe_End", "LeftToeBase"),
    ("RightUpLeg", "Hips"),
    ("RightLeg", "RightUpLeg"),
    ("RightFoot", "RightLeg"),
    ("RightToeBase", "RightFoot"),
    ("RightToe_End", "RightToeBase"),
)

JOINT_NAMES: tuple[str, ...] = tuple(name for name, _ in JOINTS)
PARENT: dict[str, str | None] = dict(JOINTS)
INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}
PARENT_INDEX: tuple[int, ...] = tuple(-1 if p is None else INDEX[p] for _, p in JOINTS)

# Where a joint has several children, the one its +Y axis aims at (the chain it continues).
MAIN_CHILD: dict[str, str] = {"Hips": "Spine", "Spine2": "Neck"}

# Semantic roles (the assets' vocabulary) -> template joints.
ROLE_TO_JOINT: dict[str, str] = {
    "hips": "Hips",
    "spine": "Spine",
    "chest": "Spine1",
    "neck": "Neck",
    "head": "Head",
    "l_shoulder": "LeftShoulder",
    "r_shoulder": "RightShoulder",
    "l_upperarm": "LeftArm",
    "r_upperarm": "RightArm",
    "l_elbow": "LeftForeArm",
    "r_elbow": "RightForeArm",
    "l_wrist": "LeftHand",
    "r_wrist": "RightHand",
    "l_hip": "LeftUpLeg",
    "r_hip": "RightUpLeg",
    "l_knee": "LeftLeg",
    "r_knee": "RightLeg",
    "l_ankle": "LeftFoot",
    "r_ankle": "RightFoot",
    "l_toe": "LeftToeBase",
    "r_toe": "RightToeBase",
}

CORE_ROLES: tuple[str, ...] = (
    "hips", "neck", "head",
    "l_upperarm", "r_upperarm", "l_elbow", "r_elbow", "l_wrist", "r_wrist",
    "l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle",
)

# Drillis & Contini segment lengths, fractions of stature (see module docstring).
UPPER_ARM = 0.186
FOREARM = 0.146
HAND = 0.108
THIGH = 0.245
SHANK = 0.246
ANKLE_HEIGHT = 0.039
FOOT_LENGTH = 0.152
# The hip joint (the femoral head) stands at thigh + shank + ankle height = 0.530 H; the crotch of a
# real body 0.48 H (the femoral head about 5 % of height above it, as the humanoid standards put
# the upper-leg joint); the pelvis centre, where Mixamo, VRM, UE5 and Unity Humanoid root the
# skeleton, 0.045 H above the femoral heads (halfway up to the iliac crests).
HIP_JOINT = THIGH + SHANK + ANKLE_HEIGHT
CROTCH = 0.48
PELVIS_CENTRE = HIP_JOINT + 0.045
# Shoulder to finger tip.
ARM = UPPER_ARM + FOREARM + HAND
# The crotch height (fraction of height) over which a body goes from stylised to realistic
# proportions: a real adult's crotch is at 0.45-0.49 of the height; a chibi's, a cartoon's or a
# robot's at 0.15-0.36 (where its legs meet).
STYLISED_CROTCH = 0.36
REALISTIC_CROTCH = 0.42


def realism(crotch_y: float) -> float:
    """0 for a body of stylised proportions (short legs), 1 for a realistic one, linear between."""
    return min(max((crotch_y - STYLISED_CROTCH) / (REALISTIC_CROTCH - STYLISED_CROTCH), 0.0), 1.0)


@dataclass(frozen=True)
class ArmRatios:
    """Fractions of the shoulder-to-fingertip chain at which the elbow and the wrist sit."""

    elbow: float = UPPER_ARM / (UPPER_ARM + FOREARM + HAND)
    wrist: float = (UPPER_ARM + FOREARM) / (UPPER_ARM + FOREARM + HAND)
    # Where the wrist is seen in the mesh, the elbow splits shoulder-to-wrist by this.
    elbow_of_wrist: float = UPPER_ARM / (UPPER_ARM + FOREARM)


@dataclass(frozen=True)
class LegRatios:
    """Fraction of the hip-to-ankle chain at which the knee sits."""

    knee: float = THIGH / (THIGH + SHANK)


def joint_path(name: str) -> str:
    """The parents-first path token of a joint (``Hips/Spine/Spine1``)."""
    parts = [name]
    while (parent := PARENT[parts[-1]]) is not None:
        parts.append(parent)
    return "/".join(reversed(parts))


def joint_paths() -> tuple[str, ...]:
    return tuple(joint_path(name) for name in JOINT_NAMES)
