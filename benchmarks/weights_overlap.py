"""The per-segment overlap of our weights with the artist's (fine roles, the older measure kept beside
issue 12's coarse scorer in benchmarks/weights_score.py).

Both weight sets are summed into body segments (the semantic roles): the artist's joints through
joints.json ``segment_of``, ours through :data:`OUR_JOINT_ROLE`.  A role the artist's weights never
use is merged into its parent in :data:`ROLE_PARENT` on both sides.  Per vertex, with ``o`` and ``a``
our and the artist's segment weights:

- overlap: ``sum_s min(o_s, a_s)`` (1 = the same split, 0 = nothing in common);
- dominant: ``argmax o == argmax a``;
- gross: the two dominant segments lie on different body parts (:data:`BODY_PART`: trunk, head and
  neck, each arm, each leg) and are not parent and child in the merged hierarchy.
"""

from __future__ import annotations

import numpy as np

from usd_autorig import template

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


def compare(parts, names, sw, joints: dict, npz, roles=None) -> dict:
    """Score weights ``sw`` over the joints ``names`` of a character's ``parts`` against its artist's;
    ``roles`` gives our joints' roles (default: by template name)."""
    a_idx, a_w, has_truth, unmatched, extra = artist_rows(npz, parts)
    a_roles = artist_joint_roles(joints, [str(n) for n in npz["joint_names"]])

    # The segments: the roles the artist's weights actually use on the vertices we score.
    used = np.unique(a_idx[has_truth][a_w[has_truth] > 0])
    present = {a_roles[j] for j in used if a_roles[j] is not None}
    merged = merge_map(present)
    segments = tuple(r for r in ROLES if r in present)
    sidx = {s: i for i, s in enumerate(segments)}

    a_seg = np.array([sidx[merged[r]] if r is not None else -1 for r in a_roles] or [-1])
    roles = [our_joint_role(n) for n in names] if roles is None else roles
    o_seg = np.array([sidx[merged[r]] if r is not None else -1 for r in roles])
    ours = segment_weights(sw.indices, sw.weights, o_seg, len(segments))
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
