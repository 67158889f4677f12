"""A z-buffered triangle rasteriser in numpy: per pixel, the nearest face and its barycentrics.

Every triangle's bounding box is expanded into candidate pixels with ``np.repeat`` (in chunks, so
memory stays bounded), the edge functions test them all at once, and the nearest candidate per
pixel wins by one sort: no Python loop over triangles or pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Candidate pixels tested at once: bounds the memory of a chunk to some 100 MB.
_CHUNK = 2_000_000


@dataclass(frozen=True)
class Raster:
    face: np.ndarray  # (H, W) int64 face index, -1 where no face covers the pixel centre
    bary: np.ndarray  # (H, W, 3) barycentric weights of the face's corners (0 where empty)
    depth: np.ndarray  # (H, W) interpolated depth, +inf where empty


def rasterise(xy: np.ndarray, depth: np.ndarray, faces: np.ndarray, width: int, height: int) -> Raster:
    """``xy`` (N, 2) pixel coordinates (x right, y down), ``depth`` (N,) smaller = nearer."""
    xy = np.asarray(xy, dtype=np.float64)
    depth = np.asarray(depth, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    n_pix = width * height
    best_depth = np.full(n_pix, np.inf)
    best_face = np.full(n_pix, -1, dtype=np.int64)
    best_bary = np.zeros((n_pix, 3))

    tri = xy[faces]  # (F, 3, 2)
    # Pixel centres at integer + 0.5: the covered centres lie in [ceil(min - 0.5), floor(max - 0.5)].
    x0 = np.clip(np.ceil(tri[:, :, 0].min(axis=1) - 0.5), 0, width).astype(np.int64)
    x1 = np.clip(np.floor(tri[:, :, 0].max(axis=1) - 0.5), -1, width - 1).astype(np.int64)
    y0 = np.clip(np.ceil(tri[:, :, 1].min(axis=1) - 0.5), 0, height).astype(np.int64)
    y1 = np.clip(np.floor(tri[:, :, 1].max(axis=1) - 0.5), -1, height - 1).astype(np.int64)
    w = np.maximum(x1 - x0 + 1, 0)
    h = np.maximum(y1 - y0 + 1, 0)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    keep = np.flatnonzero((w * h > 0) & (np.abs(area) > 1e-12))
    counts = (w * h)[keep]
    # Chunks of whole triangles whose candidate counts add up to about _CHUNK.
    group = (np.cumsum(counts) - counts) // _CHUNK
    stops = np.append(np.flatnonzero(np.diff(group)) + 1, len(keep))
    start = 0
    for stop in stops:
        ids, n = keep[start:stop], counts[start:stop]
        start = stop
        if len(ids) == 0:
            continue
        t = np.repeat(ids, n)
        offset = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        px = x0[t] + offset % w[t]
        py = y0[t] + offset // w[t]
        cx, cy = px + 0.5, py + 0.5
        # Barycentrics from the signed sub-areas; either winding is accepted.
        l0 = ((b[t, 0] - cx) * (c[t, 1] - cy) - (b[t, 1] - cy) * (c[t, 0] - cx)) / area[t]
        l1 = ((c[t, 0] - cx) * (a[t, 1] - cy) - (c[t, 1] - cy) * (a[t, 0] - cx)) / area[t]
        l2 = 1.0 - l0 - l1
        inside = (l0 >= -1e-9) & (l1 >= -1e-9) & (l2 >= -1e-9)
        t, px, py = t[inside], px[inside], py[inside]
        lam = np.stack([l0[inside], l1[inside], l2[inside]], axis=1)
        z = (depth[faces[t]] * lam).sum(axis=1)
        pix = py * width + px
        order = np.lexsort((z, pix))
        first = order[np.r_[True, pix[order][1:] != pix[order][:-1]]]
        pix, z = pix[first], z[first]
        nearer = z < best_depth[pix]
        pix = pix[nearer]
        best_depth[pix] = z[nearer]
        best_face[pix] = t[first][nearer]
        best_bary[pix] = lam[first][nearer]
    return Raster(face=best_face.reshape(height, width), bary=best_bary.reshape(height, width, 3),
                  depth=best_depth.reshape(height, width))
