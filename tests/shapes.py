"""Closed test shapes the tests build characters from."""

from __future__ import annotations

import numpy as np


def box(extents, center):
    """A closed box (trimesh) of these extents centred here."""
    import trimesh

    b = trimesh.creation.box(extents=extents)
    b.apply_translation(center)
    return b


def uv_sphere(n=40):
    """A closed unit UV sphere (poles welded, outward winding) of about 2 n^2 triangles: (points, triangles)."""
    theta = np.linspace(0, np.pi, n + 1)[1:-1]
    phi = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    pts = np.concatenate([[[0, 1, 0]], ring, [[0, -1, 0]]])
    m = 2 * n
    tris = [(0, 1 + (j + 1) % m, 1 + j) for j in range(m)]
    for i in range(n - 2):
        for j in range(m):
            a, b = 1 + i * m + j, 1 + i * m + (j + 1) % m
            tris += [(a, b, b + m), (a, b + m, a + m)]
    last = len(pts) - 1
    tris += [(last, 1 + (n - 2) * m + j, 1 + (n - 2) * m + (j + 1) % m) for j in range(m)]
    return pts, np.array(tris)
