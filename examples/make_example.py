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
if HERE not in sys.path:  # imported from elsewhere than a run of this script: find its sibling
    sys.path.insert(0, HERE)

# The body (its skeleton and field) is capsule_body.py; this script meshes it and writes the files.
from capsule_body import ARM_DROP_DEG, ROLES, SEGMENT_OF, body_field, build_skeleton, head_field  # noqa: E402

STEM = "capsule_hero"
ROOT = "CapsuleHero"
FILES = (f"{STEM}.usda", f"{STEM}.joints.json")

GRID_BODY = 0.017  # marching-cubes cell sizes, metres (about 15k + 2k triangles)
GRID_HEAD = 0.0125
DECIMALS = 5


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
