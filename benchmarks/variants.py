"""Lowered-arm variants of the T-pose ground-truth characters (issue 3: A-pose robustness).

For a T-pose character NAME and an angle D (45 or 70), ``make_variant`` writes NAME_armsD.usda and
NAME_armsD.joints.json: each arm lowered until its direction points D degrees below horizontal.

* The arm: the upper-arm joint (semantic ``l_upperarm`` / ``r_upperarm``) and every joint below it
  (``parents``).  Its direction runs upper arm -> wrist, or -> elbow where there is no wrist, or,
  where the character has neither (Kenney's minis), -> the centroid of the vertices the artist
  skinned to the arm.  The current elevation is measured, not assumed (T-pose arms may be off
  horizontal by some degrees), so the result is the target angle whatever the start.
* The rotation: about the character's forward axis (``forward``) through the upper-arm joint, in the
  sense that lowers each arm (left = up x forward; lowering turns the hand toward -up).  A rotation
  about forward keeps the arm's forward component, so the angle is solved in 3-D: the direction
  ends exactly D degrees below the horizontal plane.
* The mesh follows by linear blend skinning with the artist's own weights (NAME.weights.npz): a
  joint's transform is the arm's rotation if it is in the arm, identity otherwise; a vertex moves to
  sum_j w_j T_j(p).  The points in the usda are each prim's local space, so they are taken to world
  space (UsdGeom.XformCache), skinned, and taken back.
* Every joint in the arm moves with it in the joints.json; ``pose`` becomes "A45" / "A70", and
  ``variant`` records what was done.  ``height`` stays the source's (the unit errors are divided by,
  so a variant's errors compare with its source's); ``mesh_height`` is the new mesh's extent, and
  ``variant.mesh_below_floor_pct`` how far a long arm lowered far now reaches below the feet.

shared/ is read-only: variants go to a cache under the temp dir, keyed by a hash of the inputs and
of the code that makes them (``cached_variant``).  ``check_variant`` measures that a variant is sane.

CLI: ``python benchmarks/variants.py [--assets DIR] [--out DIR] [--degrees 45 70] [--check]
[--png DIR] [NAME ...]`` (default: every T-pose character, into the cache).
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pxr import Usd, UsdGeom, Vt  # noqa: E402

from benchmarks import common, variants_lowering  # noqa: E402
# The rooms of this script, their names re-exported from here (the tests and benchmarks use them):
# variants_lowering the arms' rotation and the skinning, variants_check the measures and the picture.
from benchmarks.variants_check import BODY_ROLES, TORN_EDGE_GROWTH_PCT, check_variant, render_front  # noqa: E402,F401
from benchmarks.variants_lowering import (  # noqa: E402,F401
    SIDES,
    ArmMove,
    Skin,
    _asset,
    arm_direction,
    elevation_below_horizontal,
    lowering_move,
    plan_moves,
    read_skin,
    rotation_matrix,
    skin_points,
    variant_name,
)

VARIANT_DEGREES: tuple[float, ...] = (45.0, 70.0)
CACHE_ROOT = Path(tempfile.gettempdir()) / "usd-autorig-variants"

# ------------------------------------------------------------------------------------------ variants


def make_variant(asset_dir, name: str, degrees: float, out_dir) -> tuple[Path, Path]:
    """Write NAME_armsD.usda and NAME_armsD.joints.json into ``out_dir``; return their paths."""
    asset = _asset(asset_dir, name)
    joints = asset.joints()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    vname = variant_name(name, degrees)

    stage = Usd.Stage.Open(str(asset.usda))
    skin = read_skin(stage, asset.weights)
    moves = plan_moves(joints, degrees, skin)
    world = skin_points(skin, moves)

    layer = stage.Flatten()
    out_stage = Usd.Stage.Open(layer)
    for i, path in enumerate(skin.prim_paths):
        m = skin.local_to_world[i]
        local = (world[skin.part(i)] - m[3, :3]) @ np.linalg.inv(m[:3, :3])
        mesh = UsdGeom.Mesh(out_stage.GetPrimAtPath(path))
        if mesh.GetPrim().IsInstanceProxy():
            raise ValueError(f"{asset.usda}: {path} is an instance proxy; cannot pose it")
        points = Vt.Vec3fArray.FromNumpy(local.astype(np.float32))
        mesh.GetPointsAttr().Set(points)
        mesh.GetExtentAttr().Set(UsdGeom.Mesh.ComputeExtent(points))
        for attr_name in ("normals", "primvars:normals"):  # none in the shared assets; stale if present
            if mesh.GetPrim().HasAttribute(attr_name):
                mesh.GetPrim().RemoveProperty(attr_name)
    layer.documentation = (
        f"{vname}: {name} with the arms lowered to {degrees:g} degrees below horizontal by "
        f"benchmarks/variants.py (linear blend skinning with the artist's weights). {layer.documentation}"
    ).strip()
    usda_path = out_dir / f"{vname}.usda"
    layer.Export(str(usda_path))

    new = copy.deepcopy(joints)
    new["name"] = vname
    new["pose"] = f"A{degrees:g}"
    for move in moves:
        for j in move.joints:
            new["joints"][j] = [float(c) for c in move.apply(np.asarray(joints["joints"][j]))]
    # "height" stays the source's (the stature errors are divided by, so a variant's errors compare
    # with its source's); the lowered mesh's own extent is recorded beside it.  Long arms lowered far
    # can reach below the feet (Kenney's minis): mesh_below_floor_pct says by how much.
    up = common.up_vector(joints)
    floor = float((skin.points_world @ up).min())
    heights = world @ up
    new["height"] = float(joints["height"])
    new["mesh_height"] = float(heights.max() - heights.min())
    new["variant"] = {
        "of": name,
        "degrees": float(degrees),
        "generator": "benchmarks/variants.py",
        "mesh_below_floor_pct": max(0.0, float(floor - heights.min()) / float(joints["height"]) * 100),
        "arms": {
            m.side: {
                "upperarm": m.upperarm,
                "measured_to": m.end,
                "elevation_before_deg": m.elevation_before,
                "elevation_after_deg": m.elevation_after,
                "rotation_deg": m.angle_deg,
                "axis": [float(c) for c in m.axis],
                "moved_joints": sorted(m.joints),
            }
            for m in moves
        },
    }
    joints_path = out_dir / f"{vname}.joints.json"
    with open(joints_path, "w", encoding="utf-8") as fh:
        json.dump(new, fh, indent=1)
    return usda_path, joints_path


def eligible(joints: dict) -> bool:
    """A T-pose character with at least one upper arm."""
    semantic = joints.get("semantic", {})
    return joints.get("pose") == "T" and any(f"{s}_upperarm" in semantic for s in SIDES)


def _input_hash(asset: common.Asset, degrees: float) -> str:
    h = hashlib.sha256()
    h.update(Path(__file__).read_bytes())
    h.update(Path(variants_lowering.__file__).read_bytes())
    h.update(Path(common.__file__).read_bytes())
    h.update(f"{degrees:g}".encode())
    for p in (asset.usda, asset.joints_json, asset.weights):
        h.update(Path(p).read_bytes())
    return h.hexdigest()[:16]


def cached_variant(asset: common.Asset, degrees: float, cache_root: str | Path | None = None) -> common.Asset:
    """The variant of ``asset`` at ``degrees``, made once per content hash under the temp dir."""
    root = Path(cache_root) if cache_root is not None else CACHE_ROOT
    vname = variant_name(asset.name, degrees)
    final = root / f"{vname}-{_input_hash(asset, degrees)}"
    usda, joints = final / f"{vname}.usda", final / f"{vname}.joints.json"
    if not (usda.is_file() and joints.is_file()):
        root.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=f".{vname}-", dir=root))
        make_variant(asset.usda.parent, asset.name, degrees, work)
        try:
            os.replace(work, final)  # atomic; a concurrent maker may have won the race
        except OSError:
            shutil.rmtree(work, ignore_errors=True)
    return common.Asset(vname, usda, joints, None, variant_of=asset.name)


def variant_assets(assets, degrees=VARIANT_DEGREES, cache_root=None) -> list[common.Asset]:
    out = []
    for asset in assets:
        if asset.weights is None or not eligible(asset.joints()):
            continue
        for d in degrees:
            out.append(cached_variant(asset, d, cache_root))
    return out


# ----------------------------------------------------------------------------------------------- CLI


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Make lowered-arm variants of the T-pose ground-truth characters.")
    ap.add_argument("names", nargs="*", help="characters (default: every T-pose character)")
    ap.add_argument("--assets", default=None, help=f"ground-truth folder (default: {common.SHARED_ASSETS})")
    ap.add_argument("--out", default=None, help=f"output folder (default: the cache under {CACHE_ROOT})")
    ap.add_argument("--degrees", type=float, nargs="+", default=list(VARIANT_DEGREES))
    ap.add_argument("--check", action="store_true", help="measure each variant and report problems")
    ap.add_argument("--png", default=None, help="also render a front view of each variant into this folder")
    args = ap.parse_args(argv)

    assets = common.find_assets(args.assets)
    if args.names:
        known = {a.name for a in assets}
        missing = [n for n in args.names if n not in known]
        if missing:
            print(f"error: no such character(s): {', '.join(missing)}", file=sys.stderr)
            return 2
        assets = [a for a in assets if a.name in args.names]
    else:
        assets = [a for a in assets if a.weights is not None and eligible(a.joints())]
    bad = 0
    for asset in assets:
        for d in args.degrees:
            if args.out is not None:
                usda, jpath = make_variant(asset.usda.parent, asset.name, d, args.out)
            else:
                v = cached_variant(asset, d)
                usda, jpath = v.usda, v.joints_json
            line = f"{variant_name(asset.name, d):40s} {usda}"
            if args.check:
                res = check_variant(asset.usda.parent, asset.name, d, usda, jpath)
                arms = " ".join(
                    f"{s}:{i.get('elevation_deg', float('nan')):.2f}deg" for s, i in res["arms"].items()
                )
                below = common.load_joints(jpath)["variant"]["mesh_below_floor_pct"]
                line += f"  [{arms}; edge growth max {res['edge_growth_max_pct']:.1f}%"
                line += f"; below floor {below:.1f}%] " if below > 0 else "] "
                line += "OK" if not res["problems"] else "PROBLEMS: " + "; ".join(res["problems"])
                bad += bool(res["problems"])
            if args.png:
                render_front(usda, jpath, Path(args.png) / f"{variant_name(asset.name, d)}.png")
            print(line)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
