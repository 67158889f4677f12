"""The surface the heat solve works on: welding split vertices back into one, dropping degenerate
triangles, connected components, and outward normals (per face, per vertex, and of a ray scene's
triangles) oriented per component so that an inside-out part still faces out."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .raycast import RayScene

# Points closer than this are one vertex for the solve (UV and normal seams split vertices; the heat
# must still flow across them).
WELD_DISTANCE = 1e-7
# Triangles with less area than this (after welding) are degenerate and left out of the Laplacian.
MIN_TRIANGLE_AREA = 1e-14


def _weld(vertices):
    """(map original -> welded index, welded positions): points within WELD_DISTANCE are one."""
    n = len(vertices)
    pairs = cKDTree(vertices).query_pairs(WELD_DISTANCE, output_type="ndarray")
    if len(pairs) == 0:
        return np.arange(n), vertices
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    _, first, weld = np.unique(label, return_index=True, return_inverse=True)
    return weld.ravel(), vertices[first]


def _non_degenerate(points, tri):
    distinct = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    return distinct & (area >= MIN_TRIANGLE_AREA)


def _components(n, tri):
    """Connected component of each point over the triangles (an unreferenced point is its own)."""
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]]])
    graph = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def _outward_face_normals(points, tri, label):
    """Unit face normals, flipped per connected component whose signed volume is negative (an
    inside-out part).  The volume is taken about the component's centroid, so an open part still gets
    the sign its closed surroundings suggest."""
    if len(tri) == 0:
        return np.zeros((0, 3))
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    cross = np.cross(b - a, c - a)
    comp = label[tri[:, 0]]
    ncomp = label.max() + 1
    count = np.bincount(label, minlength=ncomp)
    centroid = np.stack([np.bincount(label, weights=points[:, i], minlength=ncomp) for i in range(3)], 1)
    centroid /= np.maximum(count, 1)[:, None]
    volume = np.bincount(comp, weights=np.einsum("mk,mk->m", a - centroid[comp], cross), minlength=ncomp)
    sign = np.where(volume < 0, -1.0, 1.0)[comp]
    length = np.linalg.norm(cross, axis=1)
    return cross * (sign / np.where(length > 0, length, 1.0))[:, None]


def _vertex_normals(points, tri, label):
    """Area-weighted outward normals of the points (zero for a point in no triangle)."""
    face = _outward_face_normals(points, tri, label)
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    weighted = np.tile(face * np.linalg.norm(np.cross(b - a, c - a), axis=1)[:, None], (3, 1))
    corners = tri.T.ravel()  # the three corners of every face, matching the tiled rows
    out = np.stack([np.bincount(corners, weights=weighted[:, i], minlength=len(points)) for i in range(3)], 1)
    length = np.linalg.norm(out, axis=1)
    return out / np.where(length > 0, length, 1.0)[:, None]


def _scene_normals(scene: RayScene):
    """Outward unit normals of the scene's triangles (components found on its welded vertices, so that
    UV seams do not cut a part into pieces with unreliable volume signs)."""
    weld, points = _weld(scene.vertices)
    tri = weld[scene.faces]
    return _outward_face_normals(points, tri, _components(len(points), tri))
