"""Seams closed by a contact band: where a separate shell lies on another (a head on a neck, clothes
over skin, a robot's forearm piece on its upper arm), the follower's points that touch take the
weights of the leader's surface under them, and the change fades out smoothly into the follower's
own solve further away.  Both sides of a seam then carry the same weights, so it stays closed in a
pose, while the rest of each shell keeps the weights its own solve gave it (forcing the whole shell,
as a stiff coupling in the solve does, drags a collar's weights down the jacket).

Who follows whom: a rigid part leads (it must move with its bone alone), then the larger shell (the
body leads its clothes, a head its hair).  A chain (a button on a shirt on the skin) settles in a few
passes, each leader's band taken from the weights its own band already has.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .weights_contact import TOUCH_DISTANCE, contact_pairs

# The change fades to nothing this far (fraction of height) from the band along the follower.
BAND_FADE = 0.01
# Band points whose change is blended (Shepard's inverse-distance weighting) at a point nearby.
BAND_NEIGHBOURS = 8
# Passes over the contacts (a chain of shells leading one another settles in as many).
BAND_PASSES = 3
# A follower's face corner that a leader's point touches is in the band too, however far the corner
# lies from the leader (a low-poly brim's big triangle resting on the head), up to this distance.
CORNER_REACH = 0.02
# Rank a rigid shell gains over any other (shell_rank).
RIGID_LEAD = 0.0
# Parent links between a band point's bone and its leader's for the band to join them (related_owners).
BAND_HOPS = -1  # -1: every contact (1 measured: coarse 89.2 %, but the widest seams, limbs that touch, stay open)


def shell_rank(points, tri, label, fixed):
    """(label count,) rank of every shell: rigid shells above the others, then by area."""
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    area = np.bincount(label[tri[:, 0]], weights=np.linalg.norm(np.cross(b - a, c - a), axis=1),
                       minlength=label.max() + 1)
    rigid = np.bincount(label, weights=fixed, minlength=label.max() + 1) > 0
    return area / max(area.max(), 1e-300) + RIGID_LEAD * rigid


def band_pairs(points, tri, label, rank, tol=TOUCH_DISTANCE):
    """(point (P,), corners (P, 3), barycentric (P, 3)): every follower point of the band and the point
    under it on the higher-ranked shell it follows."""
    import igl

    point, corners, bary = contact_pairs(points, tri, label, tol)
    if len(point) == 0:
        return point, corners, bary
    follows = rank[label[point]] < rank[label[corners[:, 0]]]
    # The other way round: a leader's point touching a follower's face puts that face's corners in the
    # band, each taking the leader's weights at its own closest point on the leader.
    lead = ~follows
    extra_p, extra_c, extra_b = [], [], []
    if lead.any():
        corner_pts = np.unique(np.c_[corners[lead].ravel(), np.repeat(label[point[lead]], 3)], axis=0)
        corner_pts = corner_pts[rank[label[corner_pts[:, 0]]] < rank[corner_pts[:, 1]]]
        corner_pts = corner_pts[~np.isin(corner_pts[:, 0], point[follows])]
        face_shell = label[tri[:, 0]]
        for s in np.unique(corner_pts[:, 1]):
            q = corner_pts[corner_pts[:, 1] == s, 0]
            fs = tri[face_shell == s]
            d2, fi, closest = igl.point_mesh_squared_distance(points[q], points, fs)
            near = np.asarray(d2) <= CORNER_REACH ** 2
            if not near.any():
                continue
            f = fs[np.asarray(fi)[near]]
            a, b, c = (np.ascontiguousarray(points[f[:, i]]) for i in range(3))
            bc = np.asarray(igl.barycentric_coordinates(np.ascontiguousarray(np.asarray(closest)[near]), a, b, c))
            bc = np.clip(np.nan_to_num(bc, nan=1.0 / 3), 0.0, 1.0)
            extra_p.append(q[near])
            extra_c.append(f)
            extra_b.append(bc / np.maximum(bc.sum(axis=1, keepdims=True), 1e-12))
    point = np.concatenate([point[follows]] + extra_p)
    corners = np.concatenate([corners[follows]] + extra_c)
    bary = np.concatenate([bary[follows]] + extra_b)
    # One leader per band point: the first found (a point touching two shells keeps one).
    point, first = np.unique(point, return_index=True)
    return point, corners[first], bary[first]


def apply_band(points, label, w, point, corners, bary, fade=None, related=None):
    """Band points take their leader's weights; the change fades out over ``fade`` along each follower
    shell (in place on ``w``, (n, owners)).  ``related`` (owners, owners) bool: a band point follows
    only where its own dominant bone and the leader's there are one bone or parent and child (a
    sleeve on its arm, a head on its neck), not where two limbs merely touch (a chibi's legs side by
    side, an arm against a big head): those part in a pose as the limbs do."""
    if related is not None and len(point):
        under = np.einsum("pk,pkj->pj", bary, w[corners]).argmax(axis=1)
        keep = related[w[point].argmax(axis=1), under]
        point, corners, bary = point[keep], corners[keep], bary[keep]
    if len(point) == 0:
        return w
    fade = BAND_FADE if fade is None else fade
    own = w.copy()
    # Follower shells only: a point's nearest band points must be of its own shell (the shell's label,
    # far apart on a fourth axis, keeps shells out of each other's neighbourhoods).
    follower = np.zeros(label.max() + 1, dtype=bool)
    follower[label[point]] = True
    rows = np.flatnonzero(follower[label])
    lift = 10.0 * (1.0 + np.abs(points).max())
    tree = cKDTree(np.c_[points[point], label[point] * lift])
    k = min(BAND_NEIGHBOURS, len(point))
    dist, near = tree.query(np.c_[points[rows], label[rows] * lift], k=k, distance_upper_bound=fade)
    dist, near = dist.reshape(len(rows), k), near.reshape(len(rows), k)
    reached = np.isfinite(dist[:, 0])
    rows, dist, near = rows[reached], dist[reached], near[reached]
    valid = np.isfinite(dist)
    near = np.where(valid, near, 0)
    exact = dist[:, 0] <= 1e-12
    idw = np.where(valid, 1.0 / np.maximum(dist, 1e-12) ** 2, 0.0)
    idw[exact] = 0.0
    idw[exact, 0] = 1.0
    idw /= idw.sum(axis=1, keepdims=True)
    s = np.clip(dist[:, 0] / fade, 0.0, 1.0)
    alpha = 1.0 - s * s * (3.0 - 2.0 * s)
    for _ in range(BAND_PASSES):
        target = np.einsum("pk,pkj->pj", bary, w[corners])
        delta = target - own[point]
        change = np.einsum("rk,rkj->rj", idw, delta[near]) * alpha[:, None]
        w[rows] = np.clip(own[rows] + change, 0.0, None)
        w[rows] /= np.maximum(w[rows].sum(axis=1, keepdims=True), 1e-300)
    return w


def related_owners(owners, parents, hops=1):
    """(O, O) bool: owners within ``hops`` parent links of each other (itself included)."""
    parents = np.asarray(parents)
    col = {int(j): c for c, j in enumerate(owners)}
    near = np.eye(len(owners), dtype=bool)
    for c, j in enumerate(owners):
        k = int(j)
        for _ in range(hops):
            k = int(parents[k])
            if k < 0:
                break
            if k in col:
                near[c, col[k]] = near[col[k], c] = True
    return near


def close_by_band(points, tri, label, w, fixed, related=None):
    """The contact band over a solved shell set: (the band's point count) after changing ``w`` in place."""
    if len(tri) == 0:
        return 0
    rank = shell_rank(points, tri, label, fixed)
    point, corners, bary = band_pairs(points, tri, label, rank)
    apply_band(points, label, w, point, corners, bary, related=related)
    return len(point)
