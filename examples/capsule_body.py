"""CapsuleHero's body, built by examples/make_example.py: a hand-placed skeleton and the implicit
field laid along its bones (round cones and ellipsoids, smooth-unioned; negative inside).

Proportions follow Drillis & Contini (1966) as tabled by Winter (2009); make_example.py's docstring
gives the figures.  The joint centres are the primitives' end points, so they are the exact ground
truth.
"""

from __future__ import annotations

import math

import numpy as np


H = 1.75  # stature, metres
ARM_DROP_DEG = 35.0  # A-pose: arms this far below horizontal

# Smooth-union radii (metres): how far the blend between two parts reaches.
K_TORSO = 0.06  # pelvis, abdomen, chest and shoulder girdle into one trunk
K_LIMB = 0.02  # the parts of one limb
K_ATTACH = 0.03  # limbs and neck onto the trunk
K_HEAD = 0.03  # cranium, jaw, nose


# --------------------------------------------------------------------------------------------
# Skeleton (world space, metres; Y up, the character faces +Z, its own left is +X)
# --------------------------------------------------------------------------------------------

def _v(*c):
    return np.array(c, dtype=np.float64)


def build_skeleton() -> tuple[dict[str, np.ndarray], dict[str, str | None]]:
    """Joint centres and parents.  Names are the usd-autorig template's (Mixamo without prefix)."""
    j: dict[str, np.ndarray] = {}
    parents: dict[str, str | None] = {}

    def add(name, pos, parent):
        j[name] = np.asarray(pos, dtype=np.float64)
        parents[name] = parent

    hip_y = (0.245 + 0.246 + 0.039) * H  # 0.530 H: thigh + shank + ankle height
    knee_y = (0.246 + 0.039) * H
    ankle_y = 0.039 * H
    foot_len = 0.152 * H
    heel_back = -0.065  # z of the back of the heel
    ball_z = heel_back + 0.73 * foot_len  # ball of the foot, 73 % of the foot from the heel

    add("Hips", _v(0.0, 0.960, 0.0), None)
    add("Spine", _v(0.0, 1.060, -0.005), "Hips")
    add("Spine1", _v(0.0, 1.170, -0.010), "Spine")
    add("Spine2", _v(0.0, 1.290, -0.010), "Spine1")
    add("Neck", _v(0.0, 0.818 * H, -0.020), "Spine2")
    add("Head", _v(0.0, 1.545, -0.015), "Neck")
    add("HeadTop_End", _v(0.0, H - 0.015, 0.0), "Head")

    drop = math.radians(ARM_DROP_DEG)
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        d = _v(sx * math.cos(drop), -math.sin(drop), 0.0)
        shoulder = _v(sx * 0.170, 1.400, -0.010)
        elbow = shoulder + 0.186 * H * d
        wrist = elbow + 0.146 * H * d
        add(f"{side}Shoulder", _v(sx * 0.040, 1.410, -0.010), "Spine2")
        add(f"{side}Arm", shoulder, f"{side}Shoulder")
        add(f"{side}ForeArm", elbow, f"{side}Arm")
        add(f"{side}Hand", wrist, f"{side}ForeArm")
        add(f"{side}Hand_End", wrist + (0.108 * H - 0.014) * d, f"{side}Hand")

    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        add(f"{side}UpLeg", _v(sx * 0.0875, hip_y, 0.0), "Hips")
        add(f"{side}Leg", _v(sx * 0.100, knee_y, 0.012), f"{side}UpLeg")
        add(f"{side}Foot", _v(sx * 0.110, ankle_y, -0.010), f"{side}Leg")
        add(f"{side}ToeBase", _v(sx * 0.110, 0.025, ball_z), f"{side}Foot")
        add(f"{side}Toe_End", _v(sx * 0.110, 0.025, heel_back + foot_len - 0.016), f"{side}ToeBase")
    return j, parents


ROLES = {
    "hips": "Hips", "spine": "Spine", "chest": "Spine1", "neck": "Neck", "head": "Head",
    "l_shoulder": "LeftShoulder", "r_shoulder": "RightShoulder",
    "l_upperarm": "LeftArm", "r_upperarm": "RightArm",
    "l_elbow": "LeftForeArm", "r_elbow": "RightForeArm",
    "l_wrist": "LeftHand", "r_wrist": "RightHand",
    "l_hip": "LeftUpLeg", "r_hip": "RightUpLeg",
    "l_knee": "LeftLeg", "r_knee": "RightLeg",
    "l_ankle": "LeftFoot", "r_ankle": "RightFoot",
    "l_toe": "LeftToeBase", "r_toe": "RightToeBase",
}
# Joints that would skin vertices -> the role whose segment they deform (end joints skin nothing).
SEGMENT_OF = {**{joint: role for role, joint in ROLES.items()}, "Spine2": "chest"}


# --------------------------------------------------------------------------------------------
# Implicit primitives (negative inside), vectorised over points p (n, 3)
# --------------------------------------------------------------------------------------------

def round_cone(p, a, b, r1, r2):
    """Exact distance to the convex hull of sphere(a, r1) and sphere(b, r2) (I. Quilez)."""
    ba = b - a
    l2 = float(ba @ ba)
    rr = r1 - r2
    a2 = l2 - rr * rr
    il2 = 1.0 / l2
    pa = p - a
    y = pa @ ba
    z = y - l2
    q = pa * l2 - y[:, None] * ba
    x2 = np.einsum("ij,ij->i", q, q)
    y2 = y * y * l2
    z2 = z * z * l2
    k = math.copysign(1.0, rr) * rr * rr * x2 if rr != 0 else np.zeros_like(x2)
    d = (np.sqrt(x2 * a2 * il2) + y * rr) * il2 - r1
    d = np.where(np.sign(y) * a2 * y2 < k, np.sqrt(x2 + y2) * il2 - r1, d)
    d = np.where(np.sign(z) * a2 * z2 > k, np.sqrt(x2 + z2) * il2 - r2, d)
    return d


def ellipsoid(p, c, radii, axes=None):
    """Ellipsoid distance bound (I. Quilez), exact along the principal axes.

    ``axes``: 3x3 whose rows are the ellipsoid's axes in world space (default: world axes).
    """
    q = p - c
    if axes is not None:
        q = q @ np.asarray(axes).T
    r = np.asarray(radii, dtype=np.float64)
    k0 = np.linalg.norm(q / r, axis=1)
    k1 = np.linalg.norm(q / (r * r), axis=1)
    safe = np.where(k1 > 0, k1, 1.0)
    return np.where(k1 > 0, k0 * (k0 - 1.0) / safe, -float(r.min()))


def smin(a, b, k):
    """Polynomial smooth minimum: the smooth union of two fields, blending within k."""
    h = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - h * h * k * 0.25


def smin_all(fields, k):
    out = fields[0]
    for f in fields[1:]:
        out = smin(out, f, k)
    return out


def body_field(p, j):
    """Torso, neck, arms and legs as one smooth union, cut flat at the floor (the soles)."""
    trunk = smin_all([
        ellipsoid(p, _v(0.0, 0.950, -0.005), (0.167, 0.120, 0.110)),  # pelvis: 0.191 H wide
        ellipsoid(p, _v(0.070, 0.890, -0.055), (0.075, 0.080, 0.065)),  # buttocks
        ellipsoid(p, _v(-0.070, 0.890, -0.055), (0.075, 0.080, 0.065)),
        ellipsoid(p, _v(0.0, 1.090, 0.000), (0.140, 0.130, 0.100)),  # abdomen
        ellipsoid(p, _v(0.0, 1.270, 0.010), (0.165, 0.160, 0.115)),  # rib cage
        round_cone(p, _v(0.0, 1.425, -0.020), _v(0.165, 1.400, -0.015), 0.060, 0.050),  # shoulders
        round_cone(p, _v(0.0, 1.425, -0.020), _v(-0.165, 1.400, -0.015), 0.060, 0.050),
    ], K_TORSO)
    neck = round_cone(p, _v(0.0, 1.400, -0.020), _v(0.0, 1.580, -0.008), 0.058, 0.050)
    body = smin(trunk, neck, K_ATTACH)

    drop = math.radians(ARM_DROP_DEG)
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        arm, elbow, wrist = j[f"{side}Arm"], j[f"{side}ForeArm"], j[f"{side}Hand"]
        d = _v(sx * math.cos(drop), -math.sin(drop), 0.0)
        palm_normal = _v(sx * math.sin(drop), math.cos(drop), 0.0)  # palms face down
        hand_axes = np.stack([d, palm_normal, _v(0.0, 0.0, 1.0)])
        limb = smin_all([
            round_cone(p, arm + _v(sx * 0.005, -0.005, 0.0), arm, 0.056, 0.056),  # deltoid
            round_cone(p, arm, elbow, 0.050, 0.038),
            round_cone(p, elbow, wrist, 0.040, 0.027),
            ellipsoid(p, wrist + 0.085 * d, (0.105, 0.023, 0.045), hand_axes),  # hand
        ], K_LIMB)
        body = smin(body, limb, K_ATTACH)

    for side in ("Left", "Right"):
        hip, knee, ankle = j[f"{side}UpLeg"], j[f"{side}Leg"], j[f"{side}Foot"]
        x = ankle[0]
        limb = smin_all([
            round_cone(p, hip, knee, 0.078, 0.052),
            round_cone(p, knee, ankle, 0.050, 0.035),
            ellipsoid(p, _v(knee[0] + 0.003 * np.sign(x), 0.390, -0.012), (0.046, 0.120, 0.048)),  # calf
            ellipsoid(p, _v(x, 0.030, 0.068), (0.045, 0.036, 0.133)),  # foot, heel to toe tip
        ], K_LIMB)
        body = smin(body, limb, K_ATTACH)
    return np.maximum(body, -p[:, 1])  # flat soles on y = 0


def head_field(p):
    """Cranium and jaw ellipsoids and a nose; the cranium's top is the top of the character."""
    return smin_all([
        ellipsoid(p, _v(0.0, H - 0.095, 0.0), (0.078, 0.095, 0.098)),  # cranium, top at y = H
        ellipsoid(p, _v(0.0, 1.575, 0.030), (0.058, 0.055, 0.065)),  # jaw, chin at ~0.870 H
        round_cone(p, _v(0.0, 1.640, 0.088), _v(0.0, 1.605, 0.106), 0.010, 0.015),  # nose
    ], K_HEAD)
