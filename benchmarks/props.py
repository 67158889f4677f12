"""The shared characters with the things they could come with: a base, a shadow disc, a backpack, a
tail, a shield and a sword in the hands, a staff standing on the floor in the right hand, a hat
brim, a halo.  Issue 9's promise, probed: each copy
is rigged within 10 % of height of the artist's joints, or refused with a clear line; never a wrong
rig with exit 0.

Each prop is a closed box or disc placed in the character's normalised frame (x the character's
left, y up from the soles, z forward, height 1; the artist's forward), against the artist's joints
(the shield on the left forearm, the sword in the right hand) or the body's surface (the pack on
the back), and written as one more mesh under the character's default prim in a layer over the
untouched original.  The artist's joints score the copy as they score the original.

    python benchmarks/props.py [--props plinth backpack ...] [--out DIR] [names ...]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import common  # noqa: E402

# A rig within this of the artist's joints (mean over the scored roles, % of height) is right.
RIGHT_PCT = 10.0


def _box(extents, center):
    import trimesh

    b = trimesh.creation.box(extents=extents)
    b.apply_translation(center)
    return b


def _disc(radius, thickness, center):
    import trimesh

    d = trimesh.creation.cylinder(radius=radius, height=thickness, sections=48)
    d.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # axis along y
    d.apply_translation(center)
    return d


def _back(local, x, y, band=0.04):
    """The body's back (its least z) near (x, y)."""
    near = (np.abs(local[:, 0] - x) < 0.08) & (np.abs(local[:, 1] - y) < band)
    return float(local[near, 2].min()) if near.any() else float(local[:, 2].min())


# prop -> (what it needs of the artist's joints, builder(local vertices, local joints by role) -> meshes)
PROPS = {
    "plinth": ((), lambda v, j: [_disc(0.35, 0.03, (_feet(j)[0], -0.015, _feet(j)[1]))]),
    "disc": ((), lambda v, j: [_disc(0.6, 0.004, (_feet(j)[0], -0.002, _feet(j)[1]))]),
    "backpack": (("hips", "neck"), lambda v, j: [
        _box((0.26, 0.3, 0.14), (j["neck"][0], _mid(j), _back(v, j["neck"][0], _mid(j)) - 0.06))]),
    "tail": (("hips",), lambda v, j: [
        _box((0.06, 0.06, 0.35), (j["hips"][0], j["hips"][1] - 0.04, _back(v, j["hips"][0], j["hips"][1] - 0.04) - 0.165))]),
    "shield": (("l_elbow", "l_wrist"), lambda v, j: [
        _box((0.24, 0.28, 0.03), tuple(0.5 * (j["l_elbow"] + j["l_wrist"]) + np.array([0.0, 0.0, 0.07])))]),
    "sword": (("r_wrist",), lambda v, j: [_box((0.025, 0.025, 0.5), tuple(j["r_wrist"] + np.array([0.0, 0.0, 0.25])))]),
    "staff": (("r_wrist",), lambda v, j: [_box((0.025, 1.05, 0.025), (j["r_wrist"][0], 0.525, j["r_wrist"][2]))]),
    "brim": (("head",), lambda v, j: [_disc(0.3, 0.015, (j["head"][0], j["head"][1] + 0.06, j["head"][2]))]),
    "halo": (("head",), lambda v, j: [_disc(0.12, 0.01, (j["head"][0], 1.04, j["head"][2]))]),
}


def _feet(j):
    ankles = [j[r] for r in ("l_ankle", "r_ankle", "l_hip", "r_hip") if r in j][:2]
    mid = np.mean(ankles, axis=0) if ankles else np.zeros(3)
    return float(mid[0]), float(mid[2])


def _mid(j):
    return float(0.5 * (j["hips"][1] + j["neck"][1]))


def make_copy(asset: common.Asset, prop: str, out_dir: Path) -> common.Asset | None:
    """``asset`` with ``prop`` added (in a layer over the original), or None if the character lacks
    a joint the prop is placed by."""
    from pxr import Usd, UsdGeom, Vt

    from usd_autorig import frame, read

    joints = asset.joints()
    needs, build = PROPS[prop]
    roles = common.artist_roles(joints)
    if any(r not in roles for r in needs):
        return None
    source = read.open_stage(str(asset.usda))
    mesh = read.read_character(source)
    fr = frame.detect_frame(mesh.vertices, mesh.faces[mesh.shaping_faces], mesh.up_axis,
                            forward=common.forward_vector(joints))
    local_joints = {r: fr.to_local(np.asarray(p, dtype=float)[None])[0] for r, p in roles.items()}
    parts = build(fr.to_local(mesh.vertices), local_joints)
    name = f"{asset.name}_{prop}"
    usda = out_dir / f"{name}.usda"
    stage = Usd.Stage.CreateNew(str(usda))
    stage.GetRootLayer().subLayerPaths.append(str(asset.usda.resolve()))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.GetStageUpAxis(source))
    UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.GetStageMetersPerUnit(source))
    root = source.GetDefaultPrim().GetPath()
    stage.SetDefaultPrim(stage.GetPrimAtPath(root))
    to_root = np.array(UsdGeom.XformCache().GetLocalToWorldTransform(stage.GetPrimAtPath(root)).GetInverse())
    for k, part in enumerate(parts):
        world = fr.to_world(part.vertices)
        m = UsdGeom.Mesh.Define(stage, root.AppendChild(f"Prop_{prop}{k}"))
        m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy((np.c_[world, np.ones(len(world))] @ to_root)[:, :3].astype(np.float32)))
        m.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(part.faces)))
        m.CreateFaceVertexIndicesAttr(Vt.IntArray(part.faces.ravel().tolist()))
    stage.GetRootLayer().Save()
    joints_path = out_dir / f"{name}.joints.json"
    shutil.copyfile(asset.joints_json, joints_path)
    return common.Asset(name, usda, joints_path, variant_of=asset.name)


def verdict(row: dict) -> str:
    """right (rigged within RIGHT_PCT), refused (with its line), or WRONG (rigged further off: exit 0)."""
    if row["status"] != "ok":
        return "refused"
    return "right" if row["mean"] <= RIGHT_PCT else "WRONG"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Rig the shared characters with props added; none may be wrong with exit 0.")
    ap.add_argument("names", nargs="*", help="characters (default: every shared one)")
    ap.add_argument("--assets", default=None, help=f"ground-truth folder (default: {common.SHARED_ASSETS})")
    ap.add_argument("--props", nargs="+", choices=sorted(PROPS), default=sorted(PROPS))
    ap.add_argument("--out", default=None, help="keep the copies in this folder (default: a temporary one)")
    args = ap.parse_args(argv)
    assets = common.assets_for_run(args.assets)
    if assets is None or not common.pipeline_importable():
        return 2
    if args.names:
        assets = [a for a in assets if a.name in args.names]
    from benchmarks.accuracy import evaluate
    from benchmarks.accuracy_predictors import predict_rig

    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="usd-autorig-props-"))
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    print(f"{'character':34s} {'prop':9s} {'verdict':8s} {'mean %':>7s}  worst / reason")
    for asset in assets:
        for prop in args.props:
            copy = make_copy(asset, prop, out)
            if copy is None:
                continue
            row = evaluate(copy, predict_rig)
            row["prop"], row["verdict"] = prop, verdict(row)
            rows.append(row)
            detail = (f"{row['worst_role']} {row['worst_error']:.1f}" if row["status"] == "ok"
                      else row.get("error", "")[:110])
            mean = f"{row['mean']:.2f}" if row["status"] == "ok" else "-"
            print(f"{asset.name:34s} {prop:9s} {row['verdict']:8s} {mean:>7s}  {detail}", flush=True)
    print()
    for prop in args.props:
        mine = [r for r in rows if r["prop"] == prop]
        counts = {v: sum(r["verdict"] == v for r in mine) for v in ("right", "refused", "WRONG")}
        rigged = [r["mean"] for r in mine if r["verdict"] == "right"]
        mean = f", mean {np.mean(rigged):.2f}%" if rigged else ""
        print(f"{prop:9s}: {counts['right']} right{mean}, {counts['refused']} refused, {counts['WRONG']} wrong with exit 0 (of {len(mine)})")
    wrong = [r for r in rows if r["verdict"] == "WRONG"]
    right = sum(r["verdict"] == "right" for r in rows)
    print(f"all: {right} right, {sum(r['verdict'] == 'refused' for r in rows)} refused, {len(wrong)} wrong with exit 0 "
          f"(of {len(rows)})" + (": " + ", ".join(f"{r['name']} {r['mean']:.1f}%" for r in wrong) if wrong else ""))
    if args.out:
        (out / "props.json").write_text(json.dumps(common.json_safe(rows), indent=1))
    else:
        shutil.rmtree(out, ignore_errors=True)
    return 1 if wrong else 0


if __name__ == "__main__":
    sys.exit(main())
