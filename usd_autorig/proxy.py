"""Bounded-size stand-ins for a dense mesh (a scan, a subdivided character), so that the stages whose
cost grows with the triangle count -- the Embree scene, the skin-weight solve -- do not.

- :func:`cluster` merges the points falling in one cell of a uniform grid (vertex clustering,
  Rossignac & Borrel 1993): one vectorised pass, linear in the size of the input, used to bring the
  ray scene of millions of triangles down to a few hundred thousand (a cell is a small fraction of a
  percent of the height: the silhouette and the slices cannot tell).
- :func:`compute_weights` solves the skin weights on a decimated proxy (clustering, then quadric
  edge collapses with ``fast-simplification``, which never merges surfaces that do not share an
  edge) and carries them back to every vertex by barycentric interpolation on the nearest proxy
  triangle among those around the proxy vertex it collapsed into, so a vertex always takes its
  weights from its own shell.  Below :data:`PROXY_TRIANGLES` the full mesh is solved as it is.

Everything here is deterministic (no random sampling; threads only split rows that do not interact):
the same input gives the same bytes on any number of threads.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

# Above this many triangles the skin weights are solved on a proxy of about this size (the shared
# characters have 0.1k to 7k triangles and are solved as they are).
PROXY_TRIANGLES = 10_000
# Proxy decimation goes through a clustering of about this many triangles first (quadric edge
# collapse costs about 3 us a triangle: run on millions it would cost more than the solve it saves).
PREDECIMATE_TRIANGLES = 40_000
# The Embree scene holds at most about this many triangles (a cell then measures about 0.2 % of the
# height on a human; the silhouette grid and the slices' rays resolve far coarser than that).
SCENE_TRIANGLES = 250_000
# A transferred weight below this is dropped before renormalising (as the solve itself does).
MIN_WEIGHT = 1e-3
# Threads for the transfer to every vertex (the machine this must be fast on has two cores).
THREADS = min(2, os.cpu_count() or 1)
# Rows of the transfer handled at once (bounds the temporaries at a few tens of MB).
_CHUNK = 1 << 16


@dataclass(frozen=True)
class Reduced:
    points: np.ndarray  # (P, 3) float64
    faces: np.ndarray  # (F, 3) int64 into points
    vertex_map: np.ndarray  # (N,) int64: the reduced point each input point went into


def cluster(vertices: np.ndarray, faces: np.ndarray, max_triangles: int) -> Reduced:
    """Vertex clustering to about ``max_triangles`` triangles (or fewer); the input as it is when it
    is already small enough.  A cluster's point is the member nearest the members' mean; triangles whose corners
    fall into fewer than three clusters go, and of triangles over the same three clusters one stays.
    Points in no triangle are clusters of their own kind (mapped, never dropped)."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) <= max_triangles:
        return Reduced(vertices, faces, np.arange(len(vertices)))
    # The area from every 8th face is a close enough estimate, at an eighth of the cost.
    sample = faces[::8]
    a, b, c = (vertices[sample[:, i]] for i in range(3))
    area = 0.5 * float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()) * len(faces) / len(sample)
    del a, b, c
    # A surface cut by cubes of side h meets about 1.5 area / h^2 of them (the mean cross-section of a
    # cube across a random plane is 1.5 h^2), and the clustered mesh has twice as many triangles.
    cell = np.sqrt(3.0 * area / max_triangles) if area > 0 else 1.0
    lo = vertices.min(axis=0)
    grid = np.floor((vertices - lo) / cell).astype(np.int64)
    span = grid.max(axis=0) + 1
    if float(np.prod(span.astype(np.float64))) < 2.0**62:
        key = (grid[:, 0] * span[1] + grid[:, 1]) * span[2] + grid[:, 2]
        cells, vertex_map = np.unique(key, return_inverse=True)
    else:  # points strewn far apart (a part lying far away): rows compared whole, slower
        cells, vertex_map = np.unique(grid, axis=0, return_inverse=True)
    vertex_map = vertex_map.ravel()
    # A cell never joins two shells (a sleeve over an arm, a part of a character made of pieces):
    # the weights of separate shells are solved apart, and a proxy must keep them so.
    shell = shells(vertices, faces)
    if shell.max() > 0:
        cells, vertex_map = np.unique(vertex_map * (int(shell.max()) + 1) + shell, return_inverse=True)
        vertex_map = vertex_map.ravel()
    # Each cluster is represented by its member nearest the members' mean (the first such), a point
    # of the surface: the mean itself cuts corners and closes thin gaps, and moved a subdivided
    # CesiumMan's hand by 0.65 % of its height (0.40 % with this member; 0.64 % with the first).
    count = np.bincount(vertex_map, minlength=len(cells)).astype(np.float64)
    mean = np.stack([np.bincount(vertex_map, weights=vertices[:, i], minlength=len(cells)) for i in range(3)], 1)
    mean /= count[:, None]
    gap = vertices - mean[vertex_map]
    gap = np.einsum("ij,ij->i", gap, gap)
    least = np.full(len(cells), np.inf)
    np.minimum.at(least, vertex_map, gap)
    nearest = np.flatnonzero(gap <= least[vertex_map])
    first = np.full(len(cells), len(vertices), dtype=np.int64)
    np.minimum.at(first, vertex_map[nearest], nearest)
    points = vertices[first]
    tri = vertex_map[faces]
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    # One triangle per set of three clusters (the first met, with its orientation).
    corners = np.sort(tri, axis=1)
    n = len(cells)
    tri_key = (corners[:, 0] * n + corners[:, 1]) * n + corners[:, 2] if n < 2_000_000 else None
    if tri_key is not None:
        _, first = np.unique(tri_key, return_index=True)
    else:  # n^3 would overflow int64
        _, first = np.unique(corners, axis=0, return_index=True)
    tri = tri[np.sort(first)]
    return Reduced(points, tri, vertex_map)


def shells(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The connected piece of surface each point belongs to (points at the same place are one, as
    the weights' own weld makes them: a UV seam does not cut a shell); a point in no face is a shell
    of its own."""
    lo = vertices.min(axis=0)
    extent = float(np.ptp(vertices, axis=0).max()) or 1.0
    # 2^20 steps of the extent on each axis (about 1e-6: the weights weld at 1e-7 of the height)
    q = np.minimum(np.floor((vertices - lo) * ((1 << 20) / extent)), (1 << 20) - 1).astype(np.int64)
    _, weld = np.unique((q[:, 0] << 42) | (q[:, 1] << 21) | q[:, 2], return_inverse=True)
    weld = weld.ravel()
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = int(weld.max()) + 1
    tri = weld[faces]
    edges = np.concatenate([tri[:, :2], tri[:, 1:]])
    edges = edges.astype(np.int32) if n < 2**31 else edges  # a third faster to build and to walk
    graph = coo_matrix((np.ones(len(edges), dtype=np.int8), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1][weld].astype(np.int64)


def decimate(vertices: np.ndarray, faces: np.ndarray, target: int, clustered: Reduced | None = None) -> Reduced:
    """A proxy of about ``target`` triangles: clustering down to PREDECIMATE_TRIANGLES, then quadric
    edge collapses (``fast-simplification``).  Every input point is mapped to a proxy point of its
    own shell.  ``clustered``: a clustering of this very mesh already made (the ray scene's), to
    start from."""
    import fast_simplification

    if clustered is None:
        coarse = cluster(vertices, faces, PREDECIMATE_TRIANGLES)
    else:
        coarse = cluster(clustered.points, clustered.faces, PREDECIMATE_TRIANGLES)
        coarse = Reduced(coarse.points, coarse.faces, coarse.vertex_map[clustered.vertex_map])
    if len(coarse.faces) <= target:
        return coarse
    points, _, collapses = fast_simplification.simplify(
        coarse.points, coarse.faces.astype(np.int32), target_count=target, return_collapses=True)
    # Where each coarse point went: collapses[i] = (kept, removed), chained; followed by pointer
    # jumping (replay_simplification recomputes the positions in float32 and was seen to return
    # garbage for some).  The library keeps, in index order, the points still in a triangle.
    root = np.arange(len(coarse.points))
    root[collapses[:, 1]] = collapses[:, 0]
    while True:
        deeper = root[root]
        if np.array_equal(deeper, root):
            break
        root = deeper
    tri = root[coarse.faces]
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    kept = np.unique(tri)
    if len(kept) != len(points):
        raise RuntimeError(f"fast-simplification kept {len(points)} points, the collapses {len(kept)}")
    rank = np.full(len(coarse.points), -1, dtype=np.int64)
    rank[kept] = np.arange(len(kept))
    tri = rank[tri]
    points = np.asarray(points, dtype=np.float64)
    # A point whose every triangle collapsed away (a shell smaller than the proxy's resolution)
    # stays as a point of its own: it still needs weights of its own.
    lost = np.unique(root[rank[root] < 0])
    rank[lost] = len(points) + np.arange(len(lost))
    points = np.concatenate([points, coarse.points[lost]])
    mapping = rank[root]
    return Reduced(points, tri, mapping[coarse.vertex_map])


def compute_weights(vertices, faces, positions, parents, names=None, scene=None, shaping=None,
                    max_influences: int = 4, clustered: Reduced | None = None, **method):
    """``weights.compute_weights`` for any size of mesh: on the mesh itself up to PROXY_TRIANGLES,
    else on a proxy (:func:`decimate`) whose weights every vertex takes by barycentric
    interpolation.  ``scene`` serves the full-mesh solve; a proxy gets a scene of its own over the
    proxy triangles of ``shaping`` faces (bool per face; None: all), so that its points lie on the
    surface their visibility rays start from.  ``clustered``: see :func:`decimate`.  ``method``: the
    weighting's own options (``weights.compute_weights``), the same on the proxy as on the mesh."""
    from . import weights
    from .raycast import RayScene

    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) <= PROXY_TRIANGLES:
        return weights.compute_weights(vertices, faces, positions, parents, names, scene=scene,
                                       max_influences=max_influences, **method)
    proxy = decimate(vertices, faces, PROXY_TRIANGLES, clustered)
    proxy_scene = None
    if scene is not None:
        shaping_points = np.zeros(len(proxy.points), dtype=bool)
        shaped = faces if shaping is None else faces[shaping]
        shaping_points[proxy.vertex_map[shaped.ravel()]] = True
        keep = shaping_points[proxy.faces].all(axis=1)
        proxy_scene = RayScene(proxy.points, proxy.faces[keep]) if keep.any() else scene
    skin = weights.compute_weights(proxy.points, proxy.faces, positions, parents, names, scene=proxy_scene,
                                   max_influences=max_influences, **method)
    indices, values = transfer(vertices, proxy, skin.indices, skin.weights, max_influences)
    return type(skin)(indices, values)


def transfer(vertices, proxy: Reduced, indices, values, k: int):
    """Per-point weights from a proxy's: each point is projected on the proxy triangles around the
    proxy point it went into, the barycentric coordinates of the projection blend the three
    corners' rows, and the k largest joints are kept, renormalised, sorted descending (rows of
    (N, k) int32 joint indices and float32 weights, padded with joint 0 at weight 0)."""
    points_n = len(proxy.points)
    # The table of what can be blended: every proxy triangle, then every proxy point alone (for
    # the points whose proxy point lies in no triangle).
    table = np.concatenate([proxy.faces, np.repeat(np.arange(points_n)[:, None], 3, axis=1)])
    joints, blend = _triangle_joints(table, indices, values)
    fan_tri, fan_centroid = _fans(proxy.points, proxy.faces)
    n = len(vertices)
    out_idx = np.zeros((n, k), dtype=np.int32)
    out_val = np.zeros((n, k), dtype=np.float32)

    def chunk(lo):
        rows = slice(lo, min(n, lo + _CHUNK))
        owner = proxy.vertex_map[rows]
        tri, bary = _nearest_fan_triangle(vertices[rows], proxy.points, proxy.faces, fan_tri, fan_centroid, owner)
        row = np.where(tri >= 0, tri, len(proxy.faces) + owner)
        bary = np.where(tri[:, None] >= 0, bary, np.array([1.0, 0.0, 0.0]))
        weight = np.einsum("mc,mcs->ms", bary, blend[row])
        out_idx[rows], out_val[rows] = _top(joints[row], weight, k)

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
    return out_idx, out_val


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
