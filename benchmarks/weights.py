"""Skin weights scored against the shared characters' artist weights (issue 12's scorer).

    python benchmarks/weights.py [--assets DIR] [--method heat] [--skin-only] [--only NAME ...] [--json OUT]

Rigs every character that has a NAME.weights.npz (or, with ``--skin-only``, binds to the artist's own
joints instead of ours), computes weights with ``--method`` and scores them
(benchmarks/weights_score.py): coarse agreement of the dominant bone's segment, area-weighted; the
deformation error in six poses (mean, 95th percentile, % of height; and split by cause,
deformation_split: the weights' share, the joints'); the seam gap between shells
that touch at rest (ours, and the artist's own for reference); unweighted vertices.  Also the older
fine-segment overlap (benchmarks/weights_overlap.py).  Exit code 1 if a character failed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from usd_autorig import template  # noqa: E402
from usd_autorig.errors import AutoRigError  # noqa: E402

from benchmarks import common  # noqa: E402
from benchmarks import weights_score as S  # noqa: E402
from benchmarks.weights_overlap import (  # noqa: E402,F401  (re-exported for the tests)
    BODY_PART, OUR_JOINT_ROLE, ROLE_PARENT, ROLES, TRUNK_CHAIN, artist_joint_roles, artist_rows, compare,
    gross_table, merge_map, our_joint_role, score, segment_parents, segment_weights,
)

# The acceptance of issue 12.
ACCEPT_COARSE_MEAN, ACCEPT_COARSE_MIN = 0.90, 0.80
ACCEPT_DEFORM_MEAN, ACCEPT_DEFORM_P95 = 0.45, 2.5
ACCEPT_SEAM_GAP = 0.5


def _method(name: str):
    """The weight function a --method name stands for (all share compute_weights' signature)."""
    from usd_autorig import weights

    table = {"heat": weights.compute_weights}
    table.update(getattr(weights, "METHODS", {}))
    if name not in table:
        raise SystemExit(f"error: --method {name!r}: one of {', '.join(sorted(table))}")
    return table[name]


def _scene(character, fr):
    """The pipeline's normalised vertices and ray scene over the shaping geometry."""
    from usd_autorig.raycast import RayScene

    local = fr.to_local(character.vertices)
    shaping = character.faces[character.shaping_faces]
    used = np.unique(shaping)
    remap = np.full(len(local), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return local, RayScene(local[used], remap[shaping])


def our_side(skel) -> S.RigSide:
    roles = tuple(our_joint_role(n) for n in skel.names)
    leaf = [n.rsplit("/", 1)[-1].rsplit(":", 1)[-1] for n in skel.names]
    role_joint = {r: leaf.index(j) for r, j in template.ROLE_TO_JOINT.items() if j in leaf}
    return S.RigSide(tuple(skel.names), np.asarray(skel.parents), np.asarray(skel.positions, float), roles, role_joint)


def prepare(asset: common.Asset, joints: dict, skin_only: bool):
    """(character, frame, our side, our joints in the normalised frame, seconds to place them)."""
    from usd_autorig import read
    from usd_autorig.pipeline import RigOptions, rig

    stage = read.open_stage(str(asset.usda))
    start = time.perf_counter()
    if not skin_only:
        result = rig(stage, RigOptions(weights=False))
        return result.character, result.frame, our_side(result.skeleton), result.frame.to_local(
            result.skeleton.positions), time.perf_counter() - start
    # As a user runs it: the stage carries the artist's Skeleton, the pipeline binds to it.
    import tempfile

    from benchmarks.given_skeleton import joint_order, write_stage_with_skeleton

    with tempfile.TemporaryDirectory() as tmp:
        path = write_stage_with_skeleton(asset.usda, joints, Path(tmp) / f"{asset.name}.skel.usda")
        result = rig(read.open_stage(path), RigOptions(skin_only=True, weights=False))
    side = S.artist_side(joints, joint_order(joints))
    if len(result.skeleton.names) != len(side.names):
        raise ValueError(f"the pipeline read {len(result.skeleton.names)} joints of {len(side.names)}")
    return (result.character, result.frame, side, result.frame.to_local(result.skeleton.positions),
            time.perf_counter() - start)


def deformation_split(vertices, height, up, forward, ours: S.RigSide, o_idx, o_w, artist: S.RigSide, a_idx, a_w,
                      scored) -> dict:
    """Where the deformation error comes from, in the scorer's poses (% of height, means over poses and
    vertices): ``deform_weights``, both rigs' weights turned about the artist's joint (the weights
    alone), also by body part (weights_score.moved_share_by_role); ``deform_joints``, the artist's
    weights turned about each rig's own joint (the joints' positions alone)."""
    out = {"weights": [], "weights_role": [], "joints": []}
    for _, role, degrees, kind, toward in S.POSES:
        axis = S.pose_axis(artist, role, kind, toward, up, forward)
        if axis is None or role not in ours.role_joint:
            continue
        rot = S._rotation(axis, degrees)
        theirs, mine = artist.positions[artist.role_joint[role]], ours.positions[ours.role_joint[role]]

        def apart(a_share, b_share, a_pivot, b_pivot):
            a = S.pose_points(vertices, a_share, rot, a_pivot)
            return np.linalg.norm(a - S.pose_points(vertices, b_share, rot, b_pivot), axis=1)[scored] / height * 100

        art = S.moved_share(artist, role, a_idx, a_w)
        out["weights"].append(apart(S.moved_share(ours, role, o_idx, o_w), art, theirs, theirs))
        out["weights_role"].append(apart(S.moved_share_by_role(ours, role, o_idx, o_w),
                                         S.moved_share_by_role(artist, role, a_idx, a_w), theirs, theirs))
        out["joints"].append(apart(art, art, mine, theirs))
    return {f"deform_{k}": float(np.concatenate(v).mean()) if v else float("nan") for k, v in out.items()}


def evaluate(asset: common.Asset, method: str = "heat", skin_only: bool = False) -> dict:
    """Weight and score one character; never raises: ``status`` is ok, failed (an AutoRigError) or
    crashed (anything else, traceback to stderr)."""
    row: dict = {"name": asset.name}
    try:
        joints = asset.joints()
        row["pose"] = joints.get("pose")
        character, fr, ours, local_joints, row["rig_s"] = prepare(asset, joints, skin_only)
        local, scene = _scene(character, fr)
        start = time.perf_counter()
        sw = _method(method)(local, character.faces, local_joints, ours.parents, ours.names, scene=scene,
                             max_influences=4)
        row["time_s"] = time.perf_counter() - start
        with np.load(asset.weights, allow_pickle=False) as npz:
            row.update(compare(character.parts, ours.names, sw, joints, npz, roles=list(ours.joint_role)))
            a_idx, a_w, has_truth, _, _ = artist_rows(npz, character.parts)
            artist = S.artist_side(joints, [str(n) for n in npz["joint_names"]])
        verts, faces = character.vertices, character.faces
        height = float(joints["height"])
        area = S.vertex_areas(verts, faces)
        row.update(S.coarse_agreement(ours, sw.indices, sw.weights, artist, a_idx, a_w, area, has_truth))
        touch = S.touching_pairs(verts, faces, S.shells(verts, faces, height), height)
        row.update(S.deformation(verts, faces, height, common.up_vector(joints), common.forward_vector(joints),
                                 ours, sw.indices, sw.weights, artist, a_idx, a_w, has_truth, touch))
        row.update(deformation_split(verts, height, common.up_vector(joints), common.forward_vector(joints), ours,
                                     sw.indices, sw.weights, artist, a_idx, a_w, has_truth))
        row["unweighted"] = S.unweighted(sw.indices, sw.weights)
    except AutoRigError as exc:
        return {**row, "status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    except Exception as exc:  # noqa: BLE001 - one character's bug must not stop the benchmark
        print(f"--- {asset.name}: crashed ---", file=sys.stderr)
        traceback.print_exc(file=sys.stderr)
        return {**row, "status": "crashed", "error": f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}"}
    if row["scored_vertices"] == 0:
        return {**row, "status": "failed", "error": "no vertex has both weight sets (prim paths do not match)"}
    return {**row, "status": "ok"}


def summarise(rows: list[dict], skipped: list[str]) -> dict:
    ok = [r for r in rows if r["status"] == "ok"]

    def mean(key):
        return float(np.mean([r[key] for r in ok])) if ok else None

    def extreme(key, fn):
        return float(fn([r[key] for r in ok])) if ok else None

    out = {
        "characters": len(rows), "scored": len(ok), "failed": len(rows) - len(ok),
        "failed_names": [r["name"] for r in rows if r["status"] != "ok"], "skipped_no_weights": skipped,
        "coarse": mean("coarse"), "coarse_min": extreme("coarse", np.min),
        "coarse_min_name": min(ok, key=lambda r: r["coarse"])["name"] if ok else None,
        "deform_mean": mean("deform_mean"), "deform_p95": mean("deform_p95"),
        "deform_role_mean": mean("deform_role_mean"), "deform_role_p95": mean("deform_role_p95"),
        "deform_weights": mean("deform_weights"), "deform_weights_role": mean("deform_weights_role"),
        "deform_joints": mean("deform_joints"),
        "seam_gap_max": extreme("seam_gap", np.max), "artist_seam_gap_max": extreme("artist_seam_gap", np.max),
        "kept_seam_gap_max": extreme("kept_seam_gap", np.max),
        "kept_seam_gap_max_name": max(ok, key=lambda r: r["kept_seam_gap"])["name"] if ok else None,
        "unweighted": int(sum(r["unweighted"] for r in ok)),
        "overlap": mean("overlap"), "gross": mean("gross"), "time_s": mean("time_s"),
    }
    out["accepted"] = {
        "coarse mean >= 90 %": bool(ok) and out["coarse"] >= ACCEPT_COARSE_MEAN,
        "coarse none below 80 %": bool(ok) and out["coarse_min"] >= ACCEPT_COARSE_MIN,
        "deformation mean <= 0.45 %": bool(ok) and out["deform_mean"] <= ACCEPT_DEFORM_MEAN,
        "deformation p95 <= 2.5 %": bool(ok) and out["deform_p95"] <= ACCEPT_DEFORM_P95,
        "seam gap <= 0.5 % everywhere": bool(ok) and out["seam_gap_max"] <= ACCEPT_SEAM_GAP,
        "kept seam gap <= 0.5 % everywhere": bool(ok) and out["kept_seam_gap_max"] <= ACCEPT_SEAM_GAP,
        "every vertex weighted": bool(ok) and out["unweighted"] == 0,
        "no character failed": out["failed"] == 0,
    }
    return out


def print_table(rows: list[dict], summary: dict, title: str = "", out=None) -> None:
    out = sys.stdout if out is None else out
    fmt = common.fmt
    w = max([len("character")] + [len(r["name"]) for r in rows])
    head = (f"{'character':<{w}} {'pose':>4} {'verts':>6} {'coarse %':>8} {'deform %':>8} {'p95 %':>6} "
            f"{'seam %':>6} {'artist seam %':>13} {'kept seam %':>11} {'unwtd':>5} {'overlap':>7} {'time s':>6}")
    print(f"skin weights vs the artist's{': ' + title if title else ''}", file=out)
    print(head, file=out)
    print("-" * len(head), file=out)
    for r in rows:
        lead = f"{r['name']:<{w}} {str(r.get('pose') or ''):>4} "
        if r["status"] != "ok":
            print(lead + f"{r['status'].upper()}: {r['error']}", file=out)
            continue
        print(f"{lead}{r['scored_vertices']:>6} {fmt(r['coarse'] * 100):>8} {fmt(r['deform_mean'], '.3f'):>8} "
              f"{fmt(r['deform_p95'], '.2f'):>6} {fmt(r['seam_gap'], '.2f'):>6} {fmt(r['artist_seam_gap'], '.2f'):>13} {fmt(r['kept_seam_gap'], '.2f'):>11} "
              f"{r['unweighted']:>5} {fmt(r['overlap'], '.3f'):>7} {fmt(r['time_s'], '.2f'):>6}"
              + (f"  (skipped poses: {', '.join(r['poses_skipped'])})" if r["poses_skipped"] else ""), file=out)
    s = summary
    print(file=out)
    if s["scored"]:
        print(f"{s['scored']} characters: coarse mean {fmt(s['coarse'] * 100)} %, min {fmt(s['coarse_min'] * 100)} % "
              f"({s['coarse_min_name']}); deformation mean {fmt(s['deform_mean'], '.3f')} %, p95 {fmt(s['deform_p95'], '.2f')} % "
              f"(by body part {fmt(s['deform_role_mean'], '.3f')} %, {fmt(s['deform_role_p95'], '.2f')} %; from the weights "
              f"{fmt(s['deform_weights'], '.3f')} %, by body part {fmt(s['deform_weights_role'], '.3f')} %, from the joints "
              f"{fmt(s['deform_joints'], '.3f')} %); "
              f"seam gap max {fmt(s['seam_gap_max'], '.2f')} % (artist's {fmt(s['artist_seam_gap_max'], '.2f')} %), "
              f"kept seams {fmt(s['kept_seam_gap_max'], '.2f')} % ({s['kept_seam_gap_max_name']}); "
              f"unweighted {s['unweighted']}; overlap {fmt(s['overlap'], '.3f')}; weights {fmt(s['time_s'], '.2f')} s mean", file=out)
    print("acceptance: " + "; ".join(f"{k} {'PASS' if v else 'FAIL'}" for k, v in s["accepted"].items()), file=out)
    if s["skipped_no_weights"]:
        print(f"skipped (no NAME.weights.npz): {', '.join(s['skipped_no_weights'])}", file=out)


def run(assets: list[common.Asset], method: str = "heat", skin_only: bool = False) -> tuple[list[dict], dict]:
    """Score every asset that has artist weights; the others are listed as skipped."""
    with_weights = [a for a in sorted(assets, key=lambda a: a.name) if a.weights is not None]
    skipped = [a.name for a in assets if a.weights is None]
    rows = [evaluate(a, method, skin_only) for a in with_weights]
    return rows, summarise(rows, skipped)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Skin weights scored against the shared characters' artist weights (issue 12).")
    ap.add_argument("--assets", default=None, help=f"ground-truth folder (default: {common.SHARED_ASSETS})")
    ap.add_argument("--method", default="heat", help="weight method (heat, or one of usd_autorig.weights.METHODS)")
    ap.add_argument("--skin-only", action="store_true",
                    help="bind to the artist's own skeleton put on the stage (the pipeline's --skin-only) instead of ours")
    ap.add_argument("--only", nargs="*", default=None, metavar="NAME", help="score only these characters")
    ap.add_argument("--json", default=None, metavar="OUT", help="write every number to this JSON file")
    args = ap.parse_args(argv)

    directory = common.shared_assets_dir(args.assets)
    assets = common.assets_for_run(directory, with_weights=True)
    if assets is None or not common.pipeline_importable():
        return 2
    _method(args.method)
    if args.only:
        assets = [a for a in assets if a.name in set(args.only)]
    if args.skin_only and args.method == "heat":  # what --skin-only computes: bone heat on a rigger's bones
        args.method = "heat-rigger"
    rows, summary = run(assets, args.method, args.skin_only)
    print_table(rows, summary, f"method {args.method}{', on the artist skeleton' if args.skin_only else ''}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(common.json_safe({"assets": str(directory), "method": args.method, "skin_only": args.skin_only,
                                        "summary": summary, "characters": rows}), fh, indent=2)
    return 1 if summary["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
