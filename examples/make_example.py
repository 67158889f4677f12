#!/usr/bin/env python3
"""Build the example character CapsuleHero: an unrigged humanoid USD mesh and its exact joints.

The character is made FROM a skeleton: every body part is an implicit primitive (round cones, i.e.
capsules with a radius at each end, and ellipsoids) laid along the bones of a hand-placed skeleton,
the parts joined by a polynomial smooth union into one signed-distance-like field, and the field
meshed by marching cubes (skimage.measure.marching_cubes) on a fixed grid.  The joint centres are
therefore known exactly: they are the capsule end points, and they are written as the ground truth
(``capsule_hero.joints.json``, the format of the shared ground-truth assets).

Proportions follow Drillis & Contini (1966) as tabled by Winter (2009), in fractions of stature
H = 1.75 m: upper arm 0.186, forearm 0.146, hand 0.108, thigh 0.245, shank 0.246, ankle height
0.039, foot length 0.152, shoulder (acromion) height 0.818, chin 0.870.  The breadths 0.259
(shoulders) and 0.191 (hips) are body breadths, surface to surface; the joint centres sit inside
them (shoulder joints 0.194 H apart, hip joints 0.100 H apart, as in adults).

Output is deterministic: fixed grid, no randomness, coordinates rounded to 5 decimals, the USDA text
written by this script (not by a USD exporter whose formatting may change), the JSON with sorted
keys.  ``python examples/make_example.py`` rewrites both files in place; ``--check`` regenerates
them into a temporary directory and exits 1 if the committed files differ.

Needs numpy and scikit-image only (both dependencies of usd-autorig).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile

import numpy as np
from skimage.measure import marching_cubes

HERE = os.path.dirname(os.path.abspath(__file__))
STEM = "capsule_hero"
ROOT = "CapsuleHero"
FILES = (f"{STEM}.usda", f"{STEM}.joints.json")

H = 1.75  # stature, metres
GRID_BODY = 0.017  # marching-cubes cell sizes, metres (about 15k + 2k triangles)
GRID_HEAD = 0.0125
DECIMALS = 5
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


# --------------------------------------------------------------------------------------------
# Meshing
# --------------------------------------------------------------------------------------------

def mesh_field(field, lo, hi, h):
    """Marching cubes of ``field`` on the grid x = i h, y = (j + 1/2) h, z = k h covering [lo, hi].

    The grid contains the planes x = 0 and z = 0 (the head's top is then met exactly) and never
    the floor y = 0.  Samples within h/100 of zero are pushed off it, so that no marching-cubes
    vertex lands on a grid point: no two vertices collapse when rounded, no face degenerates.
    Returns points (n, 3) rounded to DECIMALS and outward-wound triangles (m, 3).
    """
    ix = np.arange(math.floor(lo[0] / h), math.ceil(hi[0] / h) + 1)
    iy = np.arange(math.floor(lo[1] / h - 0.5), math.ceil(hi[1] / h - 0.5) + 1)
    iz = np.arange(math.floor(lo[2] / h), math.ceil(hi[2] / h) + 1)
    xs, ys, zs = ix * h, (iy + 0.5) * h, iz * h
    gx, gy, gz = np.meshgrid(xs, ys, zs, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    vol = field(pts).reshape(gx.shape)
    eps = 0.01 * h
    vol = np.where(np.abs(vol) < eps, np.where(vol < 0, -eps, eps), vol)
    border = np.concatenate([vol[[0, -1]].ravel(), vol[:, [0, -1]].ravel(), vol[:, :, [0, -1]].ravel()])
    if (border <= 0).any():
        raise RuntimeError("the surface reaches the edge of the sampling grid")
    verts, faces, _, _ = marching_cubes(vol, level=0.0, spacing=(h, h, h), allow_degenerate=False)
    verts = verts + np.array([xs[0], ys[0], zs[0]])
    verts = np.round(verts, DECIMALS) + 0.0  # + 0.0: no negative zeros
    faces = faces.astype(np.int64)
    if signed_volume(verts, faces) < 0:
        faces = faces[:, ::-1]
    _check_mesh(verts, faces)
    return verts, faces


def signed_volume(verts, faces):
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _check_mesh(verts, faces):
    """Closed, consistently wound, no degenerate faces, no duplicate points."""
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    if not (np.linalg.norm(np.cross(b - a, c - a), axis=1) > 0).all():
        raise RuntimeError("degenerate face after rounding")
    if len(np.unique(verts, axis=0)) != len(verts):
        raise RuntimeError("two points coincide after rounding")
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    if len(np.unique(directed, axis=0)) != len(directed):
        raise RuntimeError("a directed edge is used twice: winding inconsistent or non-manifold")
    reverse = set(map(tuple, directed[:, ::-1].tolist()))
    if any(tuple(e) not in reverse for e in directed.tolist()):
        raise RuntimeError("the mesh is not closed")


def vertex_normals(verts, faces):
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    fn = np.cross(b - a, c - a)  # area-weighted
    vn = np.zeros_like(verts)
    for i in range(3):
        np.add.at(vn, faces[:, i], fn)
    vn /= np.linalg.norm(vn, axis=1, keepdims=True)
    return np.round(vn, 4) + 0.0


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------

def _num(x: float, decimals: int = DECIMALS) -> str:
    s = f"{x:.{decimals}f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _vec3_array(a, decimals=DECIMALS) -> str:
    return "[" + ", ".join(
        f"({_num(x, decimals)}, {_num(y, decimals)}, {_num(z, decimals)})" for x, y, z in a.tolist()
    ) + "]"


def _int_array(a) -> str:
    return "[" + ", ".join(str(int(i)) for i in a) + "]"


def _mesh_usda(name, verts, faces, indent="        ") -> str:
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    lines = [
        f'def Mesh "{name}"',
        "{",
        "    uniform bool doubleSided = 0",
        f"    float3[] extent = {_vec3_array(np.stack([lo, hi]))}",
        f"    int[] faceVertexCounts = {_int_array(np.full(len(faces), 3))}",
        f"    int[] faceVertexIndices = {_int_array(faces.ravel())}",
        f"    normal3f[] normals = {_vec3_array(vertex_normals(verts, faces), 4)} (",
        '        interpolation = "vertex"',
        "    )",
        '    uniform token orientation = "rightHanded"',
        f"    point3f[] points = {_vec3_array(verts)}",
        '    uniform token subdivisionScheme = "none"',
        "}",
    ]
    return "".join(indent + line + "\n" for line in lines)


def build():
    """-> (usda text, joints.json text, summary dict)."""
    joints, parents = build_skeleton()
    body = mesh_field(lambda p: body_field(p, joints), (-0.86, -0.03, -0.16), (0.86, 1.66, 0.24), GRID_BODY)
    head = mesh_field(head_field, (-0.11, 1.48, -0.13), (0.11, 1.78, 0.15), GRID_HEAD)

    all_y = np.concatenate([body[0][:, 1], head[0][:, 1]])
    height = round(float(all_y.max() - all_y.min()), DECIMALS)

    doc = (
        f"{ROOT}: example humanoid for usd-autorig, unrigged (no UsdSkel). Implicit capsules and "
        "ellipsoids laid along a skeleton, smooth-unioned and meshed by marching cubes; written by "
        f"examples/make_example.py. Ground-truth joints: {STEM}.joints.json. Y up, metres, faces +Z, A-pose."
    )
    usda = (
        "#usda 1.0\n(\n"
        f'    defaultPrim = "{ROOT}"\n'
        f'    doc = "{doc}"\n'
        "    metersPerUnit = 1\n"
        '    upAxis = "Y"\n'
        ")\n\n"
        f'def Xform "{ROOT}"\n{{\n'
        '    def Xform "Geo"\n    {\n'
        + _mesh_usda("Body", *body)
        + "\n"
        + _mesh_usda("Head", *head)
        + "    }\n}\n"
    )

    gt = {
        "name": STEM,
        "source": {
            "repo": "usd-autorig",
            "commit": None,
            "path": "examples/make_example.py",
            "licence": "Apache-2.0",
            "author": "usd-autorig",
        },
        "up_axis": "Y",
        "meters_per_unit": 1.0,
        "forward": [0.0, 0.0, 1.0],
        "height": height,
        "joints": {n: [round(float(c), DECIMALS) + 0.0 for c in p] for n, p in joints.items()},
        "parents": parents,
        "semantic": dict(ROLES),
        "segment_of": dict(SEGMENT_OF),
        "pose": "A",
        "exclude": {},
        "checks": {
            "joints": "exact: the centres of the capsules and ellipsoids the surface was built from",
            "left_axis": "+X",
            "arms_below_horizontal_deg": ARM_DROP_DEG,
        },
        "made_by": "examples/make_example.py (implicit capsules, skimage marching cubes)",
    }
    json_text = json.dumps(gt, indent=2, sort_keys=True) + "\n"
    summary = {
        "Body": (len(body[0]), len(body[1])),
        "Head": (len(head[0]), len(head[1])),
        "height": height,
    }
    return usda, json_text, summary


def write(out_dir: str) -> dict:
    usda, json_text, summary = build()
    os.makedirs(out_dir, exist_ok=True)
    for name, text in zip(FILES, (usda, json_text)):
        with open(os.path.join(out_dir, name), "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    return summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=HERE, help="directory to write into (default: this script's)")
    ap.add_argument(
        "--check", action="store_true",
        help="regenerate into a temporary directory and exit 1 if the files in --out differ",
    )
    args = ap.parse_args(argv)
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            write(tmp)
            stale = []
            for name in FILES:
                mine = os.path.join(args.out, name)
                with open(os.path.join(tmp, name), "rb") as f:
                    fresh = f.read()
                if not os.path.exists(mine):
                    stale.append(f"{name} (missing)")
                    continue
                with open(mine, "rb") as f:
                    if f.read() != fresh:
                        stale.append(name)
        if stale:
            print(f"out of date in {args.out}: {', '.join(stale)}; run examples/make_example.py", file=sys.stderr)
            return 1
        print(f"{args.out}: {', '.join(FILES)} up to date")
        return 0
    summary = write(args.out)
    for part in ("Body", "Head"):
        points, faces = summary[part]
        print(f"{part}: {points} points, {faces} triangles")
    print(f"height {summary['height']} m; wrote {', '.join(os.path.join(args.out, n) for n in FILES)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
