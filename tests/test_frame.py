"""frame.detect_frame on a clustered surface: measured on the surface itself (``surface``)."""

from __future__ import annotations

import numpy as np

from usd_autorig import frame, proxy


def _body(n=120):
    """A closed ellipsoid, wider sideways (x) than deep (z), standing on y = 0: about 2 n^2 triangles."""
    theta = np.linspace(0, np.pi, n + 1)[1:-1]
    phi = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    pts = np.concatenate([[[0, 1, 0]], ring, [[0, -1, 0]]]) * [0.4, 1.0, 0.15] + [0.3, 1.0, -0.2]
    m = 2 * n
    tris = [(0, 1 + (j + 1) % m, 1 + j) for j in range(m)]
    for i in range(n - 2):
        for j in range(m):
            a, b = 1 + i * m + j, 1 + i * m + (j + 1) % m
            tris += [(a, b, b + m), (a, b + m, a + m)]
    last = 1 + (n - 2) * m
    tris += [(last + j, last + (j + 1) % m, last + m) for j in range(m)]
    return pts, np.array(tris)


def test_a_clustered_surface_measured_on_the_surface_itself_gives_its_frame():
    pts, tri = _body()
    full = frame.detect_frame(pts, tri, "Y", forward=np.array([0.0, 0.0, 1.0]))
    coarse = proxy.cluster(pts, tri, len(tri) // 6)
    assert len(coarse.faces) < len(tri) // 3
    plain = frame.detect_frame(coarse.points, coarse.faces, "Y", forward=np.array([0.0, 0.0, 1.0]))
    measured = frame.detect_frame(coarse.points, coarse.faces, "Y", forward=np.array([0.0, 0.0, 1.0]),
                                  surface=(pts, tri))
    # The clustering's points fall short of the extremes; measured on the surface, they do not.
    assert plain.height < full.height
    assert measured.height == full.height
    assert np.allclose(measured.origin, full.origin, rtol=0, atol=1e-12)


def test_the_chunked_moments_match_the_centre_and_spread_of_a_small_surface():
    pts, tri = _body(40)
    up = np.array([0.0, 1.0, 0.0])
    e1, e2 = frame._plane_basis(up)
    tri_pts = pts[tri]
    areas = 0.5 * np.linalg.norm(np.cross(tri_pts[:, 1] - tri_pts[:, 0], tri_pts[:, 2] - tri_pts[:, 0]), axis=1)
    horizontal = tri_pts.mean(axis=1) * [1.0, 0.0, 1.0]
    center = np.average(horizontal, axis=0, weights=areas)
    flat = np.stack([(horizontal - center) @ e1, (horizontal - center) @ e2], axis=1)
    cov = np.cov(flat.T, aweights=areas, bias=True)
    heights, got_center, got_cov = frame._moments(pts, tri, up, e1, e2, chunk=1000)  # several chunks
    assert np.allclose(got_center, center, atol=1e-12)
    assert np.allclose(got_cov, cov, atol=1e-12)
    assert np.isclose(heights.min(), 0.0) and np.isclose(heights.max(), 2.0)


def test_the_side_axis_is_read_on_the_surface():
    pts, tri = _body()
    coarse = proxy.cluster(pts, tri, len(tri) // 6)
    measured = frame.detect_frame(coarse.points, coarse.faces, "Y", surface=(pts, tri))
    full = frame.detect_frame(pts, tri, "Y")
    assert abs(abs(measured.left @ full.left) - 1.0) < 1e-9  # the wide axis, whichever way it faces
    assert abs(measured.left[0]) > 0.999
