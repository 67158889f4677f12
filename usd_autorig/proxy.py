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

from dataclasses import dataclass

import numpy as np

# The transfer to every point lives in a room of its own; its names stay reachable here.
from .proxy_transfer import MIN_WEIGHT, _closest_on_triangles, blend, carry, transfer  # noqa: F401

# Above this many triangles the skin weights are solved on a proxy of about this size (the shared
# characters have 0.1k to 7k triangles and are solved as they are).
PROXY_TRIANGLES = 10_000
# Proxy decimation goes through a clustering of about this many triangles first (quadric edge
# collapse costs about 3 us a triangle: run on millions it would cost more than the solve it saves).
PREDECIMATE_TRIANGLES = 40_000
# The Embree scene holds at most about this many triangles (a cell then measures about 0.2 % of the
# height on a human; the silhouette grid and the slices' rays resolve far coarser than that).
SCENE_TRIANGLES = 250_000


@dataclass(frozen=True)
class Reduced:
    points: np.ndarray  # (P, 3) float64
    faces: np.ndarray  # (F, 3) int64 into points
    vertex_map: np.ndarray  # (N,) int64: the reduced point each input point went into
    shell: np.ndarray | None = None  # (N,) each input point's shell (:func:`shells`), where it was computed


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
    return Reduced(points, tri, vertex_map, shell)


def part_orientation(scene, shell: np.ndarray) -> np.ndarray:
    """``inside.face_orientation`` of a scene over the clustered surface's input, its parts the
    shells the clustering found (``Reduced.shell``; points at one place joined at 2^-20 of the extent,
    where face_orientation joins them at 1e-6 of the height) instead of welding and labelling
    millions of triangles again (6 s at 3M): +1 for each triangle whose part encloses a positive
    volume, else -1."""
    v = scene.vertices - scene.vertices.mean(axis=0)
    g = scene.faces
    vol = np.einsum("ij,ij->i", v[g[:, 0]], np.cross(v[g[:, 1]], v[g[:, 2]]))
    part = shell[g[:, 0]]
    per_part = np.bincount(part, weights=vol, minlength=int(shell.max()) + 1)
    return np.where(per_part[part] >= 0, 1.0, -1.0)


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


@dataclass(frozen=True)
class Prepared:
    """What a proxy solve needs that does not depend on the joints: made while the joints are placed."""

    proxy: Reduced
    scene: object | None  # the proxy's RayScene (None: no scene was asked for)
    row: np.ndarray  # (N,) per input point, the row of the blend table it takes (see :func:`carry`)
    bary: np.ndarray  # (N, 3) its weights on that row's three proxy points


def prepare(vertices, faces, shaping=None, with_scene: bool = True, clustered: Reduced | None = None):
    """The joint-independent half of :func:`compute_weights` for a mesh above PROXY_TRIANGLES (None
    below it): the decimated proxy, its ray scene (over the proxy triangles of ``shaping`` faces) and
    where every point lands on it.  Runs in a thread beside the joints' stages (its numpy work lets go
    of the GIL); the result is the same as computed inline."""
    from .raycast import RayScene

    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) <= PROXY_TRIANGLES:
        return None
    proxy = decimate(vertices, faces, PROXY_TRIANGLES, clustered)
    proxy_scene = None
    if with_scene:
        shaping_points = np.zeros(len(proxy.points), dtype=bool)
        shaped = faces if shaping is None else faces[shaping]
        shaping_points[proxy.vertex_map[shaped.ravel()]] = True
        keep = shaping_points[proxy.faces].all(axis=1)
        proxy_scene = RayScene(proxy.points, proxy.faces[keep]) if keep.any() else None
    row, bary = carry(vertices, proxy)
    return Prepared(proxy, proxy_scene, row, bary)


def compute_weights(vertices, faces, positions, parents, names=None, scene=None, shaping=None,
                    max_influences: int = 4, clustered: Reduced | None = None, prepared: Prepared | None = None,
                    **method):
    """``weights.compute_weights`` for any size of mesh: on the mesh itself up to PROXY_TRIANGLES,
    else on a proxy (:func:`decimate`) whose weights every vertex takes by barycentric
    interpolation.  ``scene`` serves the full-mesh solve; a proxy gets a scene of its own over the
    proxy triangles of ``shaping`` faces (bool per face; None: all), so that its points lie on the
    surface their visibility rays start from.  ``clustered``: see :func:`decimate`.  ``prepared``:
    :func:`prepare` of these very arguments, made ahead.  ``method``: the weighting's own options
    (``weights.compute_weights``), the same on the proxy as on the mesh."""
    from . import weights

    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) <= PROXY_TRIANGLES:
        return weights.compute_weights(vertices, faces, positions, parents, names, scene=scene,
                                       max_influences=max_influences, **method)
    if prepared is None:
        prepared = prepare(vertices, faces, shaping, scene is not None, clustered)
    proxy = prepared.proxy
    proxy_scene = None if scene is None else (prepared.scene or scene)
    skin = weights.compute_weights(proxy.points, proxy.faces, positions, parents, names, scene=proxy_scene,
                                   max_influences=max_influences, **method)
    indices, values = blend(prepared.row, prepared.bary, proxy, skin.indices, skin.weights, max_influences)
    return type(skin)(indices, values)
