"""Carrying a proxy's skin weights back to every point of the dense mesh (proxy.py makes the proxy):
each point is projected on the nearest proxy triangle of the fan around the proxy point it went
into, and its weights blended from that triangle's corners by barycentric interpolation.

Deterministic: threads only split rows that do not interact, so the bytes do not depend on them.
"""

from __future__ import annotations

import os

import numpy as np

# A transferred weight below this is dropped before renormalising (as the solve itself does).
MIN_WEIGHT = 1e-3
# Threads for the transfer to every vertex (the machine this must be fast on has two cores).
THREADS = min(2, os.cpu_count() or 1)
# Rows of the transfer handled at once (bounds the temporaries at a few tens of MB).
_CHUNK = 1 << 16


def transfer(vertices, proxy, indices, values, k: int):
    """Per-point weights from a proxy's: each point is projected on the proxy triangles around the
    proxy point it went into, the barycentric coordinates of the projection blend the three
    corners' rows, and the k largest joints are kept, renormalised, sorted descending (rows of
    (N, k) int32 joint indices and float32 weights, padded with joint 0 at weight 0)."""
    row, bary = carry(vertices, proxy)
    return blend(row, bary, proxy, indices, values, k)


def carry(vertices, proxy):
    """Where each point lands on the proxy: (row, bary), the row of the blend table -- every proxy
    triangle, then every proxy point alone (for the points whose proxy point lies in no triangle) --
    and the point's barycentric weights on its three points (its projection on the nearest triangle
    of the fan around the proxy point it went into)."""
    fan_tri, fan_centroid = _fans(proxy.points, proxy.faces)
    n = len(vertices)
    row = np.zeros(n, dtype=np.int64)
    bary = np.zeros((n, 3))

    def chunk(lo):
        rows = slice(lo, min(n, lo + _CHUNK))
        owner = proxy.vertex_map[rows]
        tri, b = _nearest_fan_triangle(vertices[rows], proxy.points, proxy.faces, fan_tri, fan_centroid, owner)
        row[rows] = np.where(tri >= 0, tri, len(proxy.faces) + owner)
        bary[rows] = np.where(tri[:, None] >= 0, b, np.array([1.0, 0.0, 0.0]))

    _each_chunk(chunk, n)
    return row, bary


def blend(row, bary, proxy, indices, values, k: int):
    """The proxy's weight rows (indices, values) carried to the points (:func:`carry`), top k."""
    points_n = len(proxy.points)
    table = np.concatenate([proxy.faces, np.repeat(np.arange(points_n)[:, None], 3, axis=1)])
    joints, blend_rows = _triangle_joints(table, indices, values)
    n = len(row)
    out_idx = np.zeros((n, k), dtype=np.int32)
    out_val = np.zeros((n, k), dtype=np.float32)

    def chunk(lo):
        rows = slice(lo, min(n, lo + _CHUNK))
        r = row[rows]
        weight = np.einsum("mc,mcs->ms", bary[rows], blend_rows[r])
        out_idx[rows], out_val[rows] = _top(joints[r], weight, k)

    _each_chunk(chunk, n)
    return out_idx, out_val


def _each_chunk(chunk, n):
    starts = range(0, n, _CHUNK)
    if len(starts) > 1 and THREADS > 1:
        # Chunks are independent and each writes its own rows: the result is the same on any number
        # of threads, and numpy lets go of the GIL inside its loops.
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=THREADS) as pool:
            list(pool.map(chunk, starts))
    else:
        for lo in starts:
            chunk(lo)


def _triangle_joints(table, indices, values):
    """For each row of three proxy points: the distinct joints of their weight rows (T, S; -1 where
    none) and each corner's weight on each of them (T, 3, S), S the most any row has."""
    corner_joint = indices[table].reshape(len(table), -1)  # (T, 3K)
    corner_weight = values[table]  # (T, 3, K)
    live = corner_weight.reshape(len(table), -1) > 0
    joint = np.where(live, corner_joint, np.iinfo(np.int32).max).astype(np.int64)
    joint.sort(axis=1)
    repeat = np.zeros(joint.shape, dtype=bool)
    repeat[:, 1:] = joint[:, 1:] == joint[:, :-1]
    joint[repeat | (joint == np.iinfo(np.int32).max)] = -1
    # Distinct joints to the front (stable: ascending), as few slots as the fullest row needs.
    order = np.argsort(joint < 0, axis=1, kind="stable")
    joint = np.take_along_axis(joint, order, 1)
    width = max(1, int((joint >= 0).sum(axis=1).max()))
    joint = joint[:, :width]
    same = corner_joint.reshape(len(table), 3, -1)[:, :, :, None] == joint[:, None, None, :]  # (T, 3, K, S)
    blend = np.einsum("tck,tcks->tcs", corner_weight.astype(np.float64), same & (joint >= 0)[:, None, None, :])
    return joint, blend


def _top(joint, weight, k):
    """The k heaviest joints of each row, renormalised (weights under MIN_WEIGHT dropped first),
    sorted by weight descending then joint ascending; padding: joint 0 at weight 0."""
    weight = np.where(joint >= 0, weight, 0.0)
    if weight.shape[1] > k:
        keep = np.argpartition(-weight, k - 1, axis=1)[:, :k]
        weight = np.take_along_axis(weight, keep, 1)
        joint = np.take_along_axis(joint, keep, 1)
    for _ in range(2):  # renormalise, drop what is under MIN_WEIGHT, renormalise again
        total = weight.sum(axis=1, keepdims=True)
        weight = np.where(total > 0, weight / np.where(total > 0, total, 1.0), 0.0)
        weight[weight < MIN_WEIGHT] = 0.0
    total = weight.sum(axis=1, keepdims=True)
    weight = np.where(total > 0, weight / np.where(total > 0, total, 1.0), 0.0)
    joint = np.where(weight > 0, joint, 0)
    order = _row_sort(weight, joint)
    joint = np.take_along_axis(joint, order, 1)
    weight = np.take_along_axis(weight, order, 1)
    if joint.shape[1] < k:
        pad = ((0, 0), (0, k - joint.shape[1]))
        joint, weight = np.pad(joint, pad), np.pad(weight, pad)
    return joint.astype(np.int32), weight.astype(np.float32)


def _fans(points, faces):
    """The triangles around each proxy point, padded to the widest fan: (P, W) triangle indices (-1
    for padding) and their centroids (P, W, 3) float32 (padding far away, never nearest)."""
    corner_point = faces.ravel()
    order = np.argsort(corner_point, kind="stable")
    size = np.bincount(corner_point, minlength=len(points))
    width = max(1, int(size.max()) if len(size) else 1)
    slot = np.arange(len(order)) - np.repeat(np.cumsum(size) - size, size)
    fan_tri = np.full((len(points), width), -1, dtype=np.int64)
    fan_tri[corner_point[order], slot] = order // 3
    centroid = points[faces].mean(axis=1).astype(np.float32)
    fan_centroid = np.where((fan_tri >= 0)[..., None], centroid[np.maximum(fan_tri, 0)], np.float32(1e30))
    return fan_tri, fan_centroid.astype(np.float32)


def _nearest_fan_triangle(points, proxy_points, faces, fan_tri, fan_centroid, owner):
    """For each point, the triangle of its owner's fan whose centroid is nearest to it (the fan is
    a handful of triangles about as large as their distance to the point: the centroid picks the
    one the point lies over; ties: the first in the fan), and the barycentric coordinates of the
    point of that triangle nearest to it; -1 where the owner is in no triangle."""
    gap = fan_centroid[owner] - points.astype(np.float32)[:, None, :]  # (m, W, 3); padding at +inf
    slot = np.argmin(np.einsum("mwc,mwc->mw", gap, gap), axis=1)
    best_tri = fan_tri[owner, slot]
    bary = np.zeros((len(points), 3))
    found = best_tri >= 0
    bary[found] = _closest_on_triangles(points[found], proxy_points[faces[best_tri[found]]])[0]
    return best_tri, bary


def _closest_on_triangles(p, tri):
    """Barycentric coordinates of the point of each triangle nearest to p, and the squared distance
    (Ericson, Real-Time Collision Detection, 5.1.5, vectorised over the regions)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v_in, w_in = vb / denom, vc / denom
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        bary = np.stack([1 - v_in - w_in, v_in, w_in], axis=1)
    # Outer regions, most specific last so they win: edges, then vertices.
    edge_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    edge_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    edge_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    bary[edge_bc] = np.stack([np.zeros(edge_bc.sum()), 1 - t_bc[edge_bc], t_bc[edge_bc]], 1)
    bary[edge_ac] = np.stack([1 - t_ac[edge_ac], np.zeros(edge_ac.sum()), t_ac[edge_ac]], 1)
    bary[edge_ab] = np.stack([1 - t_ab[edge_ab], t_ab[edge_ab], np.zeros(edge_ab.sum())], 1)
    bary[(d6 >= 0) & (d5 <= d6)] = (0.0, 0.0, 1.0)
    bary[(d3 >= 0) & (d4 <= d3)] = (0.0, 1.0, 0.0)
    bary[(d1 <= 0) & (d2 <= 0)] = (1.0, 0.0, 0.0)
    bad = ~np.isfinite(bary).all(axis=1)  # a degenerate triangle: its first corner
    bary[bad] = (1.0, 0.0, 0.0)
    bary = np.clip(bary, 0.0, 1.0)
    bary /= bary.sum(axis=1, keepdims=True)
    q = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    return bary, _dot(q - p, q - p)


def _dot(u, v):
    return np.einsum("ij,ij->i", u, v)


def _row_sort(total, joint):
    """Per row, the slot order by weight descending, joint ascending."""
    joints = int(joint.max()) + 1 if joint.size else 1
    # The weights are in [0, 1]: quantised to 2^-40 they order as floats do, and the joint breaks ties.
    q = np.round(total * (1 << 40)).astype(np.int64)
    key = -q * joints + joint
    return np.argsort(key, axis=1, kind="stable")
