"""Which way the character faces: cues read from the surface along a candidate forward axis.

Each cue returns a signed measure (fraction of height): positive says the character faces along
``fwd``, negative against it, near zero says nothing.  ``frame.detect_frame`` takes the feet
first (toes reach further ahead of the shins than heels behind them), then the face's separate
parts (eyes, brows, a nose, a mouth modelled apart lie on the front of the head), then the throat
(under the head the front of the profile dips in under a chin or a jaw and out again over a chest;
the back of the head runs down into the neck and the back with a shallower nape), and says in
``Frame.forward_source`` which cue decided and whether the others agree.

Measured on the shared characters (their own facing): the feet decide 17 of 20; the face parts
speak on 9 (chibis' eyes, the Quaternius faces) and agree with the feet wherever both speak, two
robots' bolts front and back say nothing; the throat speaks on 12 and is wrong on 2 (chibis whose
hair hangs down the back of the head is deeper than the chin), so it comes last.  It decides
Quaternius_Alien and _Skeleton, the face parts _Goblin.
"""

from __future__ import annotations

import numpy as np

from . import welding

# Bands of height (fractions) where the feet and the shins are sampled to read the facing.
_FOOT_BAND = (0.0, 0.04)
_SHIN_BAND = (0.04, 0.12)

# A part of the face: a separate piece of surface this small (fraction of height, its extent)...
_FACE_PART = 0.12
# ... above this height (a chibi's eyes sit at 0.6 of the height, an adult's at 0.93) ...
_FACE_LOW = 0.55
# ... and this near the body's middle sideways (a chibi's eyes 0.1 of the height apart from it).
_FACE_WIDE = 0.12
# Of the face parts' area, this share must lie on one side of the head's middle for them to say
# which side is the front (bolts or rivets front and back say nothing).
_FACE_ONE_SIDE = 0.8

# Surface samples for the throat's profile: enough for a profile a hundredth of the height fine.
_SAMPLES = 20000
# The head's profile is read this near the middle sideways (fraction of height): arms held out or
# hanging beside the body stay out of it.
_CORE_WIDE = 0.08
_PROFILE_ROWS = np.linspace(0.3, 1.0, 71)
# The head's deepest row lies above this height; the neck within this much below it, the chest
# within this much below the neck.
_HEAD_LOW = 0.65
_NECK_SPAN = 0.3
_CHEST_SPAN = 0.25


def feet(centroids, areas, heights, low, height, fwd, up) -> float:
    """How much further the feet reach ahead of the shins than behind them."""
    t = (heights - low) / height
    foot = (t >= _FOOT_BAND[0]) & (t <= _FOOT_BAND[1])
    if foot.sum() < 3:
        return 0.0
    lateral = centroids @ np.cross(up, fwd)
    lo, hi = np.percentile(lateral[foot], [5, 95])
    # Only shins straight above the feet: hands hanging at shin height must not move the reference.
    shin = (t > _SHIN_BAND[0]) & (t < _SHIN_BAND[1]) & (lateral > lo) & (lateral < hi)
    if shin.sum() < 3:
        return 0.0
    along = centroids @ fwd
    foot_along = along[foot] - np.average(along[shin], weights=areas[shin])
    return float(np.percentile(foot_along, 98) + np.percentile(foot_along, 2)) / height


def face_samples(vertices, faces):
    """Every face's corners (M, 3, 3), centroid (M, 3) and area (M,): what the cues below start
    from (the frame computes them once and hands them to each)."""
    tri = vertices[faces]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return tri, tri.mean(axis=1), areas


def face_parts(vertices, faces, low, height, fwd, up, samples=None) -> tuple[float, int]:
    """Where the face's separate parts lie ahead of the head's middle: their area-weighted mean
    offset along ``fwd`` (0 where they lie on both sides), and how many there are.

    A part is a connected piece of surface (vertices at one place joined, as exporters split them
    along UV seams) small against the body, high up and near the middle sideways: eyes, brows, a
    nose.  The head's middle at a part's height is the middle of the body's depth there.
    """
    _, centroids, areas = face_samples(vertices, faces) if samples is None else samples
    key = np.round(vertices / (1e-4 * height)).astype(np.int64)
    merged = welding.unique_rows_inverse(key)[faces]
    # Here, not above: the pipeline imports the frame (and so this) before it has opened the input,
    # and scipy.sparse's import (0.3 CPU s) must not delay the answer to a missing or broken file.
    from scipy import sparse
    from scipy.sparse.csgraph import connected_components

    n = int(merged.max()) + 1
    edges = sparse.coo_matrix((np.ones(3 * len(faces)), (merged.ravel(), np.roll(merged, 1, axis=1).ravel())), shape=(n, n))
    count, label = connected_components(edges, directed=False)
    if count < 2:
        return 0.0, 0
    part = label[merged[:, 0]]
    t = (centroids @ up - low) / height
    side = np.cross(up, fwd)
    lateral = (centroids @ side - np.average(centroids @ side, weights=areas + 1e-30)) / height
    along = centroids @ fwd / height
    order = np.argsort(part, kind="stable")
    bounds = np.flatnonzero(np.diff(np.r_[-1, part[order], count]))
    offsets, weights = [], []
    for a, b in zip(bounds[:-1], bounds[1:]):  # the connected parts, a few dozen at most
        idx = order[a:b]
        extent = np.linalg.norm(centroids[idx].max(axis=0) - centroids[idx].min(axis=0)) / height
        w = areas[idx].sum()
        if extent > _FACE_PART or w <= 0 or t[idx].mean() < _FACE_LOW:
            continue
        if abs(np.average(lateral[idx], weights=areas[idx])) > _FACE_WIDE:
            continue
        band = (np.abs(t - t[idx].mean()) < 0.03) & (np.abs(lateral) < 0.15) & (part != part[idx[0]])
        if band.sum() < 3:
            continue
        middle = 0.5 * (along[band].max() + along[band].min())
        offsets.append(np.average(along[idx], weights=areas[idx]) - middle)
        weights.append(w)
    if not offsets:
        return 0.0, 0
    offsets, weights = np.array(offsets), np.array(weights)
    ahead = weights[offsets > 0].sum() / weights.sum()
    if max(ahead, 1.0 - ahead) < _FACE_ONE_SIDE:
        return 0.0, len(offsets)
    return float(np.average(offsets, weights=weights)), len(offsets)


def throat(vertices, faces, low, height, fwd, up, samples=None) -> float:
    """How much deeper the front of the profile dips in under the head than the back does.

    The profile: per row of height, the front-most and back-most surface (percentiles of samples
    spread over the surface by area, within ``_CORE_WIDE`` of the middle sideways).  The head is
    the deepest row high up, the neck the shallowest row below it, the chest the deepest below
    that; a side's dip is how far its profile at the neck lies behind the lesser of its reach at
    the head (the chin, the back of the skull) and at the chest (the breast, the shoulder blades).
    """
    tri, _, areas = face_samples(vertices, faces) if samples is None else samples
    if areas.sum() <= 0:
        return 0.0
    rng = np.random.default_rng(0)  # the same samples for the same mesh: the rig is repeatable
    pick = rng.choice(len(faces), _SAMPLES, p=areas / areas.sum())
    u, v = rng.random(_SAMPLES), rng.random(_SAMPLES)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t3 = tri[pick]
    points = t3[:, 0] + u[:, None] * (t3[:, 1] - t3[:, 0]) + v[:, None] * (t3[:, 2] - t3[:, 0])
    t = (points @ up - low) / height
    side = np.cross(up, fwd)
    lateral = (points @ side - np.median(points @ side)) / height
    along = points @ fwd / height
    core = np.abs(lateral) < _CORE_WIDE
    rows = np.digitize(t[core], _PROFILE_ROWS) - 1
    n = len(_PROFILE_ROWS) - 1
    keep = (rows >= 0) & (rows < n)
    rows, along = rows[keep], along[core][keep]
    # Per row, the 1st and 99th percentile of the samples (nearest rank): one sort for all rows.
    order = np.lexsort((along, rows))
    rows, along = rows[order], along[order]
    count = np.bincount(rows, minlength=n)
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    filled = count > 5
    front, back = np.full(n, np.nan), np.full(n, np.nan)
    front[filled] = along[first[filled] + np.floor(0.99 * (count[filled] - 1)).astype(int)]
    back[filled] = along[first[filled] + np.ceil(0.01 * (count[filled] - 1)).astype(int)]
    depth = front - back
    mid = 0.5 * (_PROFILE_ROWS[:-1] + _PROFILE_ROWS[1:])
    head_rows = np.flatnonzero((mid > _HEAD_LOW) & np.isfinite(depth))
    if len(head_rows) == 0:
        return 0.0
    head = head_rows[np.argmax(depth[head_rows])]
    neck_rows = np.flatnonzero((mid < mid[head]) & (mid > mid[head] - _NECK_SPAN) & np.isfinite(depth))
    if len(neck_rows) == 0:
        return 0.0
    neck = neck_rows[np.argmin(depth[neck_rows])]
    chest_rows = np.flatnonzero((mid < mid[neck]) & (mid > mid[neck] - _CHEST_SPAN) & np.isfinite(depth))
    if len(chest_rows) == 0:
        return 0.0
    above = slice(neck, n)
    front_dip = min(np.nanmax(front[above]), np.nanmax(front[chest_rows])) - front[neck]
    back_dip = min(np.nanmax(-back[above]), np.nanmax(-back[chest_rows])) + back[neck]
    return float(front_dip - back_dip)


def doubt(source: str) -> str | None:
    """What a supervisor should check about the facing ``frame.Frame.forward_source`` describes, or
    None where it is sure: decided by the feet or the face's parts with no cue against them.

    The throat alone decides only where the feet and the face say nothing, and a pack, hair or a
    hood on the back can move its profile; the file's convention is no evidence at all.
    """
    if source == "given":
        return None
    if source.startswith("file convention") or source.startswith("feet (weak"):
        return f"facing not seen on the body ({source}): check it, or pass --forward"
    if source.startswith("detected from the throat"):
        return "facing read from the throat alone (the feet and the face say nothing): check it, or pass --forward"
    if "disagree" in source:
        return f"facing cues disagree ({source})"
    return None
