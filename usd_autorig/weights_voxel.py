"""Geodesic voxel binding: Dionne & de Lasa (2013), "Geodesic Voxel Binding for Production Character
Meshes", SCA (Maya's default bind).

The character is voxelised solid (its surface voxels, and the voxels they enclose: loose, open and
interpenetrating parts all join the one solid they make together), each bone's voxels are marked,
and the distance from every voxel to every bone is measured *through the solid* (Dijkstra over the
26-neighbour voxel graph), so a thigh is far from the other thigh however close they stand.  A
vertex's weights fall off with its geodesic distance to each bone, w_j ~ d_j^-FALLOFF (the paper's
falloff family), and are then smoothed on the surface with one implicit diffusion step.  Because the
weights are a function of position in the solid, two shells that touch get the same weights where
they touch.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy import ndimage
from scipy.sparse.csgraph import dijkstra
from scipy.sparse.linalg import splu

# Voxels along the character's height (the frame is normalised to height 1).
VOXELS_PER_HEIGHT = 96
# A bone's geodesic reach (fraction of height): farther voxels get none of its weight.
REACH = 0.35
# w_j ~ d_j^-FALLOFF; only bones within NEAR_FACTOR of the nearest bone's distance share a vertex.
FALLOFF = 4.0
NEAR_FACTOR = 2.0
# Surface smoothing: (M + SMOOTH K) W = M W0, SMOOTH in height^2.
SMOOTH = 2e-4


def compute_voxel_weights(vertices, faces, positions, parents, names=None, scene=None, max_influences=4,
                          resolution: int = VOXELS_PER_HEIGHT):
    from .weights import SkinWeights, _cotan_laplacian, _top_influences, _weld, bone_segments

    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    starts, ends, owner = bone_segments(positions, parents, names)
    owners, owner_col = np.unique(owner, return_inverse=True)
    n = len(vertices)
    if n == 0:
        return SkinWeights(np.zeros((0, max_influences), np.int32), np.zeros((0, max_influences), np.float32))
    h = 1.0 / resolution
    lo = np.minimum(vertices.min(axis=0), np.minimum(starts.min(axis=0), ends.min(axis=0))) - 2 * h
    hi = np.maximum(vertices.max(axis=0), np.maximum(starts.max(axis=0), ends.max(axis=0))) + 2 * h
    dims = np.ceil((hi - lo) / h).astype(int) + 1

    def cell(p):
        return np.clip(np.floor((p - lo) / h).astype(np.int64), 0, dims - 1)

    surface = np.zeros(dims, dtype=bool)
    samples = np.vstack([vertices, _triangle_samples(vertices, faces, 0.5 * h)])
    surface[tuple(cell(samples).T)] = True
    solid = ndimage.binary_fill_holes(surface)
    bone_points, bone_of = _segment_samples(starts, ends, 0.5 * h)
    bone_cells = cell(bone_points)
    solid[tuple(bone_cells.T)] = True

    index = np.full(dims, -1, dtype=np.int64)
    where = np.argwhere(solid)
    index[tuple(where.T)] = np.arange(len(where))
    graph = _voxel_graph(index, where, h)
    dist = np.full((len(where), len(owners)), np.inf)
    for col in range(len(owners)):
        src = np.unique(index[tuple(bone_cells[owner_col[bone_of] == col].T)])
        dist[:, col] = dijkstra(graph, indices=src, min_only=True, limit=REACH)

    vcell = cell(vertices)
    vi = index[tuple(vcell.T)]
    centre = lo + (vcell + 0.5) * h
    d = dist[np.maximum(vi, 0)] + np.linalg.norm(vertices - centre, axis=1)[:, None] + 0.5 * h
    d[vi < 0] = np.inf
    # A vertex outside every bone's reach (a far prop): its nearest bone in a straight line.
    lost = ~np.isfinite(d).any(axis=1)
    if lost.any():
        from .weights import _nearest_bones

        seg, seg_d, _ = _nearest_bones(vertices[lost], None, starts, ends, None, None)
        d[lost] = np.inf
        d[np.flatnonzero(lost), owner_col[seg[:, 0]]] = seg_d[:, 0] + h
    near = d <= NEAR_FACTOR * d.min(axis=1, keepdims=True)
    w = np.where(near, np.maximum(d, 0.25 * h) ** -FALLOFF, 0.0)
    w /= w.sum(axis=1, keepdims=True)

    weld, points = _weld(vertices)
    tri = weld[faces]
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    wp = np.zeros((len(points), w.shape[1]))
    np.add.at(wp, weld, w)
    wp /= np.maximum(np.bincount(weld, minlength=len(points)), 1)[:, None]
    if len(tri) and SMOOTH > 0:
        stiffness, mass = _cotan_laplacian(points, tri)
        mass = np.maximum(mass, 1e-16)
        lu = splu((sp.diags(mass) + SMOOTH * stiffness).tocsc(), permc_spec="COLAMD", diag_pivot_thresh=0.0,
                  options={"SymmetricMode": True})
        wp = np.clip(lu.solve(wp * mass[:, None]), 0.0, None)
    fallback = sp.csr_matrix(np.eye(w.shape[1])[np.argmax(wp, axis=1)])
    cols, weights = _top_influences(wp, fallback, max_influences)
    indices = np.where(weights > 0, owners[cols], 0).astype(np.int32)
    return SkinWeights(indices[weld], weights[weld])


def _triangle_samples(vertices, faces, spacing):
    """Points on every triangle no farther apart than ``spacing`` (a barycentric lattice per triangle,
    triangles grouped by lattice size)."""
    if len(faces) == 0:
        return np.zeros((0, 3))
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    longest = np.max([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1), np.linalg.norm(a - c, axis=1)], axis=0)
    steps = np.clip(np.ceil(longest / spacing).astype(int), 1, 64)
    out = []
    for s in np.unique(steps):
        sel = steps == s
        i, j = np.meshgrid(np.arange(s + 1), np.arange(s + 1), indexing="ij")
        keep = (i + j) <= s
        u, v = i[keep] / s, j[keep] / s
        out.append((a[sel][:, None] + u[None, :, None] * (b[sel] - a[sel])[:, None]
                    + v[None, :, None] * (c[sel] - a[sel])[:, None]).reshape(-1, 3))
    return np.vstack(out)


def _segment_samples(starts, ends, spacing):
    """Points along every bone, no farther apart than ``spacing``; returns (points, bone index)."""
    length = np.linalg.norm(ends - starts, axis=1)
    count = np.maximum(np.ceil(length / spacing).astype(int), 1) + 1
    bone = np.repeat(np.arange(len(starts)), count)
    t = np.concatenate([np.linspace(0, 1, k) for k in count])
    return starts[bone] + t[:, None] * (ends - starts)[bone], bone


def _voxel_graph(index, where, h):
    """The 26-neighbour graph of the solid voxels, edges weighted by the distance between centres."""
    rows, cols, vals = [], [], []
    dims = np.array(index.shape)
    for off in np.argwhere(np.ones((3, 3, 3), bool)) - 1:
        if tuple(off) <= (0, 0, 0):  # each pair once (the 13 "positive" offsets)
            continue
        nb = where + off
        ok = np.all((nb >= 0) & (nb < dims), axis=1)
        j = np.full(len(where), -1)
        j[ok] = index[tuple(nb[ok].T)]
        ok = j >= 0
        rows.append(np.flatnonzero(ok))
        cols.append(j[ok])
        vals.append(np.full(ok.sum(), h * np.linalg.norm(off)))
    r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    n = len(where)
    return sp.csr_matrix((np.r_[v, v], (np.r_[r, c], np.r_[c, r])), shape=(n, n))
