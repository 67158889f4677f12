"""Skin-weight agreement with the artists' weights of the shared ground-truth characters, by body segment.

    python benchmarks/weights.py [--assets DIR] [--json OUT]

Rigs every character in the folder (default ``<repo>/../shared/assets``) that has a NAME.weights.npz
and compares our weights with the artist's.  The two skeletons differ, so both weight sets are first
summed into body segments (the semantic roles): the artist's joints through joints.json
``segment_of``, ours through :data:`OUR_JOINT_ROLE`.  A role the artist's weights never use (no
l_shoulder, no chest, ...) is merged into its parent in :data:`ROLE_PARENT` on both sides, so both
use the same segments.  Per vertex, with ``o`` and ``a`` our and the artist's segment weights:

- overlap: ``sum_s min(o_s, a_s)`` (1 = the same split, 0 = nothing in common);
- dominant: ``argmax o == argmax a``;
- gross: the two dominant segments lie on different body parts (:data:`BODY_PART`: trunk, head and
  neck, each arm, each leg) and are not parent and child in the merged hierarchy: a left hand
  weighted to the right arm, a thigh to the other leg, the chest to an arm's elbow.

Printed per character (means over its vertices), then the overall means (the mean of the
characters' means).  Exit code 1 if any character failed to rig or could not be compared.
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

# ------------------------------------------------------------------------------------ segments

# The fixed role hierarchy both sides are merged along.  Every role of FORMAT.md is here.
ROLE_PARENT: dict[str, str | None] = {"hips": None, "spine": "hips", "chest": "spine", "neck": "chest", "head": "neck"}
for _s in "lr":
    ROLE_PARENT.update({
        f"{_s}_shoulder": "chest", f"{_s}_upperarm": f"{_s}_shoulder", f"{_s}_elbow": f"{_s}_upperarm",
        f"{_s}_wrist": f"{_s}_elbow", f"{_s}_hip": "hips", f"{_s}_knee": f"{_s}_hip",
        f"{_s}_ankle": f"{_s}_knee", f"{_s}_toe": f"{_s}_ankle",
    })
ROLES: tuple[str, ...] = tuple(ROLE_PARENT)  # parents first

# The trunk from the root up: an absent root (an unweighted hips bone) merges into the first role
# up this chain the character has, since it has no parent to merge into.
TRUNK_CHAIN = ("hips", "spine", "chest", "neck", "head")

# Body parts for gross errors.  The head is apart from the trunk so that head weights on the belly
# count as gross, while neck-on-chest (parent and child) does not.
BODY_PART: dict[str, str] = {"hips": "trunk", "spine": "trunk", "chest": "trunk", "neck": "head", "head": "head"}
for _s in "lr":
    BODY_PART.update({f"{_s}_{r}": f"{_s}_arm" for r in ("shoulder", "upperarm", "elbow", "wrist")})
    BODY_PART.update({f"{_s}_{r}": f"{_s}_leg" for r in ("hip", "knee", "ankle", "toe")})

# Our template joints -> roles: ROLE_TO_JOINT inverted, plus the joints it leaves out, each given
# the segment it deforms (the end joints carry at most a sliver of weight next to their parent).
OUR_JOINT_ROLE: dict[str, str] = {joint: role for role, joint in template.ROLE_TO_JOINT.items()}
OUR_JOINT_ROLE.update({"Spine2": "chest", "HeadTop_End": "head"})
for _side, _s in (("Left", "l"), ("Right", "r")):
    OUR_JOINT_ROLE.update({f"{_side}Hand_End": f"{_s}_wrist", f"{_side}Toe_End": f"{_s}_toe"})
del _s, _side


def merge_map(present) -> dict[str, str]:
    """Every role -> the segment it is scored in: itself if ``present``, else its nearest present
    ancestor; an absent root goes up :data:`TRUNK_CHAIN` to the first present role."""
    present = set(present)
    if not present:
        raise ValueError("no segments: the artist's weights use no role")
    out: dict[str, str] = {}
    for role in ROLES:
        r = role
        while r is not None and r not in present:
            r = ROLE_PARENT[r]
        if r is None:  # no present ancestor: the root itself is absent
            r = next((t for t in TRUNK_CHAIN if t in present), None)
        if r is None:  # no trunk at all (never seen): any segment, so every weight is counted
            r = next(t for t in ROLES if t in present)
        out[role] = r
    return out


def segment_parents(segments, merged: dict[str, str]) -> dict[str, str | None]:
    """Each segment's parent segment in the merged hierarchy (None for the top)."""
    out = {}
    for seg in segments:
        p = ROLE_PARENT[seg]
        while p is not None and merged[p] == seg:  # walk past roles merged into seg itself
            p = ROLE_PARENT[p]
        out[seg] = None if p is None else merged[p]
    return out


def gross_table(segments, merged: dict[str, str]) -> np.ndarray:
    """(S, S) bool: dominant segments (ours, artist's) that make a gross error."""
    parent = segment_parents(segments, merged)
    part = np.array([BODY_PART[s] for s in segments])
    idx = {s: i for i, s in enumerate(segments)}
    adjacent = np.eye(len(segments), dtype=bool)
    for s, p in parent.items():
        if p is not None and p != s:
            adjacent[idx[s], idx[p]] = adjacent[idx[p], idx[s]] = True
    return (part[:, None] != part[None, :]) & ~adjacent


def segment_weights(indices, weights, segment_of_joint, n_segments: int) -> np.ndarray:
    """Sum (N, K) joint influences into (N, S) segment weights, rows renormalised to 1.

    ``segment_of_joint[j]`` is joint j's segment or -1 (its weight is dropped).  Rows left with no
    weight are NaN, so that they are left out rather than scored as zero.
    """
    indices = np.asarray(indices, dtype=np.int64)
    weights = np.asarray(weights, dtype=np.float64)
    n = len(indices)
    seg = np.asarray(segment_of_joint, dtype=np.int64)[indices]
    keep = (seg >= 0) & (weights > 0)
    rows = np.broadcast_to(np.arange(n)[:, None], indices.shape)
    flat = np.bincount((rows * n_segments + seg)[keep], weights=weights[keep], minlength=n * n_segments)
    out = flat.reshape(n, n_segments)
    total = out.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, out / total, np.nan)


def score(ours: np.ndarray, artist: np.ndarray, gross: np.ndarray) -> dict:
    """Per-vertex agreement of two (N, S) segment-weight arrays (NaN rows are left out)."""
    ok = ~(np.isnan(ours).any(axis=1) | np.isnan(artist).any(axis=1))
    o, a = ours[ok], artist[ok]
    overlap = np.minimum(o, a).sum(axis=1)
    od, ad = o.argmax(axis=1), a.argmax(axis=1)
    is_gross = gross[od, ad]
    nan = float("nan")
    return {
        "scored_vertices": int(ok.sum()),
        "overlap": float(overlap.mean()) if len(o) else nan,
        "dominant": float((od == ad).mean()) if len(o) else nan,
        "gross": float(is_gross.mean()) if len(o) else nan,
        "_overlap": overlap, "_artist_dominant": ad,  # per vertex, for the worst segment
    }


# ------------------------------------------------------------------------------ both weight sets


def artist_joint_roles(joints: dict, joint_names) -> list[str | None]:
    """Each artist joint's role: ``segment_of``, else (a joint it leaves out that still carries
    weight) its nearest ancestor's, else None."""
    seg_of, parents = joints.get("segment_of", {}), joints.get("parents", {})
    out = []
    for j in joint_names:
        seen = set()
        while j is not None and j not in seg_of and j not in seen:
            seen.add(j)
            j = parents.get(j)
        out.append(seg_of.get(j) if j is not None else None)
    return out


def artist_rows(npz, parts) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str], list[str]]:
    """The artist's (N, 8) indices and weights aligned with our parts by prim path.

    Returns ``(indices, weights, has_truth (N,) bool, our parts the npz lacks, npz prims we lack)``.
    """
    npz_paths = [str(p) for p in npz["prim_paths"]]
    our_paths = {p.path for p in parts}
    n = sum(p.point_count for p in parts)
    width = max((npz[f"{p}.indices"].shape[1] for p in npz_paths), default=1)
    idx = np.zeros((n, width), dtype=np.int64)
    wts = np.zeros((n, width), dtype=np.float64)
    has = np.zeros(n, dtype=bool)
    unmatched, start = [], 0
    for part in parts:
        stop = start + part.point_count
        key = f"{part.path}.indices"
        if key in npz.files:
            i8, w8 = npz[key], npz[f"{part.path}.weights"]
            if len(i8) != part.point_count:
                raise ValueError(f"{part.path}: {len(i8)} artist weight rows for {part.point_count} points")
            idx[start:stop, : i8.shape[1]] = i8
            wts[start:stop, : w8.shape[1]] = w8
            has[start:stop] = True
        else:
            unmatched.append(part.path)
        start = stop
    return idx, wts, has, unmatched, [p for p in npz_paths if p not in our_paths]


def our_joint_role(name: str) -> str:
    """Our joint's role, by its template (leaf) name, so a naming prefix or a path does not matter."""
    leaf = name.rsplit("/", 1)[-1].rsplit(":", 1)[-1]
    if leaf not in OUR_JOINT_ROLE:
        raise ValueError(f"our joint {name!r} has no role (add it to OUR_JOINT_ROLE)")
    return OUR_JOINT_ROLE[leaf]


def compare(result, joints: dict, npz) -> dict:
    """Score one rigged character (a pipeline Rig) against its artist's weights."""
    parts = result.character.parts
    a_idx, a_w, has_truth, unmatched, extra = artist_rows(npz, parts)
    a_roles = artist_joint_roles(joints, [str(n) for n in npz["joint_names"]])

    # The segments: the roles the artist's weights actually use on the vertices we score.
    used = np.unique(a_idx[has_truth][a_w[has_truth] > 0])
    present = {a_roles[j] for j in used if a_roles[j] is not None}
    merged = merge_map(present)
    segments = tuple(r for r in ROLES if r in present)
    sidx = {s: i for i, s in enumerate(segments)}

    a_seg = np.array([sidx[merged[r]] if r is not None else -1 for r in a_roles] or [-1])
    o_seg = np.array([sidx[merged[our_joint_role(n)]] for n in result.skeleton.names])
    ours = segment_weights(result.weights.indices, result.weights.weights, o_seg, len(segments))
    artist = segment_weights(a_idx, a_w, a_seg, len(segments))
    artist[~has_truth] = np.nan

    s = score(ours, artist, gross_table(segments, merged))
    # Worst segment: the artist's dominant segment whose vertices we overlap least (>= 1% of them).
    ov, ad = s.pop("_overlap"), s.pop("_artist_dominant")
    count = np.bincount(ad, minlength=len(segments))
    mean_ov = np.bincount(ad, weights=ov, minlength=len(segments)) / np.maximum(count, 1)
    big = count >= max(1, 0.01 * len(ad))
    worst = int(np.flatnonzero(big)[np.argmin(mean_ov[big])]) if big.any() else None
    return {
        **s,
        "vertices": int(len(ours)),
        "segments": list(segments),
        "merged": {r: m for r, m in merged.items() if r != m},
        "worst_segment": segments[worst] if worst is not None else None,
        "worst_segment_overlap": float(mean_ov[worst]) if worst is not None else float("nan"),
        "parts_without_truth": unmatched,
        "truth_prims_not_rigged": extra,
    }


# ------------------------------------------------------------------------------------------ running


def evaluate(asset: common.Asset) -> dict:
    """Rig and score one character; never raises: ``status`` is ok, failed (an AutoRigError) or
    crashed (anything else, traceback to stderr)."""
    from usd_autorig.pipeline import rig
    from usd_autorig.read import open_stage

    row: dict = {"name": asset.name}
    try:
        joints = asset.joints()
        row["pose"] = joints.get("pose")
        stage = open_stage(str(asset.usda))
        start = time.perf_counter()
        result = rig(stage)
        row["time_s"] = time.perf_counter() - start
        if result.weights is None:
            return {**row, "status": "failed", "error": "the rig has no weights"}
        with np.load(asset.weights, allow_pickle=False) as npz:
            row.update(compare(result, joints, npz))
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

    n = sum(r["scored_vertices"] for r in ok)
    pooled = {k: (sum(r[k] * r["scored_vertices"] for r in ok) / n if n else None) for k in ("overlap", "dominant", "gross")}
    worst = min(ok, key=lambda r: r["overlap"], default=None)
    return {
        "characters": len(rows), "scored": len(ok), "failed": len(rows) - len(ok),
        "failed_names": [r["name"] for r in rows if r["status"] != "ok"],
        "skipped_no_weights": skipped,
        "overlap": mean("overlap"), "dominant": mean("dominant"), "gross": mean("gross"),
        "pooled": pooled, "scored_vertices": n,
        "min_overlap": worst["overlap"] if worst else None, "min_overlap_name": worst["name"] if worst else None,
    }


def _fmt(x, spec=".3f") -> str:
    return common.fmt(x, spec)


def print_table(rows: list[dict], summary: dict, out=None) -> None:
    out = sys.stdout if out is None else out
    w = max([len("character")] + [len(r["name"]) for r in rows])
    head = (f"{'character':<{w}} {'pose':>4} {'verts':>6} {'segs':>4} {'overlap':>7} {'dominant':>8} "
            f"{'gross %':>7} {'worst segment':>19} {'time s':>6}")
    print("skin weights vs the artist's, by body segment (per-vertex means)", file=out)
    print(head, file=out)
    print("-" * len(head), file=out)
    for r in rows:
        lead = f"{r['name']:<{w}} {str(r.get('pose') or ''):>4} "
        if "overlap" not in r:
            print(lead + f"{r['status'].upper()}: {r['error']}", file=out)
            continue
        verts = r["scored_vertices"] if r["scored_vertices"] == r["vertices"] else f"{r['scored_vertices']}*"
        worst = f"{r['worst_segment'] or '-'} {_fmt(r['worst_segment_overlap'], '.2f')}"
        gross = _fmt(r["gross"] * 100 if r["gross"] is not None else None, ".2f")
        line = (f"{lead}{verts:>6} {len(r['segments']):>4} {_fmt(r['overlap']):>7} {_fmt(r['dominant']):>8} "
                f"{gross:>7} {worst:>19} {_fmt(r.get('time_s'), '.2f'):>6}")
        if r["status"] != "ok":
            line += f"  {r['status'].upper()}: {r['error']}"
        print(line, file=out)
    print(file=out)
    s, p = summary, summary["pooled"]
    print(f"mean of {s['scored']} character means: overlap {_fmt(s['overlap'])}, dominant {_fmt(s['dominant'])}, "
          f"gross {_fmt(s['gross'] * 100 if s['gross'] is not None else None, '.2f')}%", file=out)
    print(f"pooled over {s['scored_vertices']} vertices: overlap {_fmt(p['overlap'])}, dominant {_fmt(p['dominant'])}, "
          f"gross {_fmt(p['gross'] * 100 if p['gross'] is not None else None, '.2f')}%; "
          f"lowest overlap {_fmt(s['min_overlap'])} ({s['min_overlap_name'] or '-'}); failed {s['failed']}/{s['characters']}",
          file=out)
    if any(r.get("scored_vertices") != r.get("vertices") for r in rows if "overlap" in r):
        print("* some vertices unscored (a part with no artist weights, or no weight left on a segment)", file=out)
    if s["skipped_no_weights"]:
        print(f"skipped (no NAME.weights.npz): {', '.join(s['skipped_no_weights'])}", file=out)
    for r in rows:
        if r["status"] != "ok":
            print(f"{r['status'].upper()} {r['name']}: {r['error']}", file=out)


def run(assets: list[common.Asset]) -> tuple[list[dict], dict]:
    """Score every asset that has artist weights; the others are listed as skipped."""
    with_weights = [a for a in sorted(assets, key=lambda a: a.name) if a.weights is not None]
    skipped = [a.name for a in assets if a.weights is None]
    rows = [evaluate(a) for a in with_weights]
    return rows, summarise(rows, skipped)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Skin-weight agreement with the shared ground-truth characters' artist weights.")
    ap.add_argument("--assets", default=None, help=f"ground-truth folder (default: {common.SHARED_ASSETS})")
    ap.add_argument("--json", default=None, metavar="OUT", help="write every number to this JSON file")
    args = ap.parse_args(argv)

    directory = common.shared_assets_dir(args.assets)
    assets = common.assets_for_run(directory, with_weights=True)
    if assets is None or not common.pipeline_importable():
        return 2

    rows, summary = run(assets)
    print_table(rows, summary)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(common.json_safe({"assets": str(directory), "summary": summary, "characters": rows}), fh, indent=2)
    return 1 if summary["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
