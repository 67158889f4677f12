"""The trunk, neck and head band (the paper leaves them open): the depth of the body's centre along a
frontal ray or a horizontal fan, and the neck as the narrowest stretch above the shoulders."""

from __future__ import annotations

import numpy as np

from .bodymap import BodyMap, central_runs
from .errors import NotHumanoidError
from .silhouette import Silhouette
from .slices import cast_slice


def _core_depth(scene, sil, x, y) -> float:
    """Middle of the thickest shell a frontal ray through (x, y) crosses.

    The trunk, the neck and the head are the thickest thing along the ray: a chin in front of
    the neck, a cape or a backpack behind the back are thinner shells and must not hold the
    centre.  Hits pair up as enter/leave in front-to-back order.
    """
    z_front = sil.front[np.isfinite(sil.front)].max() + 1.0
    ray, dist, tri = scene.all_hits(np.array([[x, y, z_front]]), np.array([[0.0, 0.0, -1.0]]))
    if len(dist) < 2:
        # Nothing solid along this ray (a gap, a lone sheet): the body's depth nearby.
        r, c = int(np.clip(sil.row(y), 0, sil.shape[0] - 1)), int(np.clip(sil.col(x), 0, sil.shape[1] - 1))
        mids = sil.shell[max(r - 3, 0) : r + 4, max(c - 3, 0) : c + 4].mean(axis=-1)
        mids = mids[np.isfinite(mids)]
        return float(np.median(mids)) if len(mids) else float(np.nanmedian(sil.front))
    z = z_front - dist
    spans = _solid_spans(scene, z, tri)
    if spans is None:
        # Hits pair up as enter/leave in front-to-back order.
        enter, leave = z[0 : len(z) - 1 : 2], z[1::2]
    else:
        enter, leave = spans
    k = int(np.argmax(enter - leave))
    return float(0.5 * (enter[k] + leave[k]))


def _solid_spans(scene, z, tri):
    """The stretches of a frontal ray (hits at depths ``z``, front to back, on triangles ``tri``)
    inside any shell: entering where a triangle faces the ray, leaving where it faces away, a
    stretch ending where no shell holds the ray any more.  Shells that overlap (a belt worn round
    the waist, a coat over the body) then make one stretch, where pairing the hits in order would
    make the gaps between them solid.  None where the facings do not add up (an inside-out or open
    part): the caller pairs in order."""
    a, b, c = (scene.vertices[scene.faces[tri, i]] for i in range(3))
    facing_z = np.cross(b - a, c - a)[:, 2]  # the ray runs along -z: a front face has normal +z
    step = np.where(facing_z > 0, 1, -1)
    depth = np.cumsum(step)
    if depth[-1] != 0 or (depth < 0).any():
        return None
    starts = np.flatnonzero((step > 0) & (depth == 1))
    ends = np.flatnonzero(depth == 0)
    return z[starts], z[ends]


def _torso_depth(scene, sil, x, y) -> float:
    """Depth of the body's centre at (x, y): the barycenter of a horizontal fan from the middle of
    the body's core, else that middle itself."""
    z0 = _core_depth(scene, sil, x, y)
    sl = cast_slice(scene, np.array([x, y, z0]), np.array([0.0, 1.0, 0.0]), max_distance=0.25)
    if sl.hit_share < 0.85:
        return z0
    return float(sl.barycenter[2])


def _neck_band(sil: Silhouette, bmap: BodyMap):
    runs = central_runs(sil, bmap.center_x)
    widths = runs[:, 1] - runs[:, 0]
    ys = sil.y0 + np.arange(sil.shape[0]) * sil.spacing
    low = max(bmap.armpit["left"][1], bmap.armpit["right"][1]) + 2 * sil.spacing
    high = low + 0.6 * (bmap.top[1] - low)
    band = np.flatnonzero((ys >= low) & (ys <= high) & np.isfinite(widths))
    if len(band) == 0:
        raise NotHumanoidError("no head above the shoulders")
    i_min = band[int(np.argmin(widths[band]))]
    w_min = widths[i_min]
    narrow = widths <= w_min + max(2 * sil.spacing, 0.12 * w_min)
    lo = hi = i_min
    while lo - 1 >= band[0] and narrow[lo - 1]:
        lo -= 1
    while hi + 1 <= band[-1] and narrow[hi + 1]:
        hi += 1
    centers = runs.mean(axis=1)
    return float(ys[lo]), float(ys[hi]), float(centers[lo]), float(centers[hi])
