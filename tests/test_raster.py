"""The numpy rasteriser: coverage, barycentrics and the depth test, against shapes whose pixels are known."""

from __future__ import annotations

import numpy as np

from usd_autorig.raster import rasterise


def test_a_square_covers_its_pixels_and_nothing_else():
    xy = np.array([[2.0, 2.0], [8.0, 2.0], [8.0, 8.0], [2.0, 8.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    r = rasterise(xy, np.zeros(4), faces, 10, 10)
    covered = r.face >= 0
    expected = np.zeros((10, 10), bool)
    expected[2:8, 2:8] = True
    assert (covered == expected).all()
    np.testing.assert_allclose(r.bary[covered].sum(axis=1), 1.0)


def test_barycentrics_interpolate_the_corners():
    xy = np.array([[0.0, 0.0], [20.0, 0.0], [0.0, 20.0]])
    r = rasterise(xy, np.array([0.0, 1.0, 2.0]), np.array([[0, 1, 2]]), 20, 20)
    # Pixel (x=3, y=5) has its centre at (3.5, 5.5): weights 1 - 0.175 - 0.275, 0.175, 0.275.
    np.testing.assert_allclose(r.bary[5, 3], [0.55, 0.175, 0.275])
    np.testing.assert_allclose(r.depth[5, 3], 0.175 + 2 * 0.275)


def test_the_nearer_face_wins_whatever_the_order_and_winding():
    big = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    xy = np.vstack([big, big])
    depth = np.array([5.0] * 4 + [1.0] * 4)
    faces = np.array([[0, 1, 2], [0, 2, 3], [4, 6, 5], [4, 7, 6]])  # the near pair wound the other way
    r = rasterise(xy, depth, faces, 10, 10)
    assert set(np.unique(r.face)) == {2, 3}
    r = rasterise(xy, depth, faces[::-1], 10, 10)
    assert set(np.unique(r.face)) == {0, 1}  # indices into the reversed list: the same near faces


def test_triangles_off_the_canvas_or_degenerate_draw_nothing():
    xy = np.array([[-30.0, -30.0], [-20.0, -30.0], [-20.0, -20.0], [5.0, 5.0], [6.0, 6.0], [7.0, 7.0]])
    r = rasterise(xy, np.zeros(6), np.array([[0, 1, 2], [3, 4, 5]]), 10, 10)
    assert (r.face == -1).all() and np.isinf(r.depth).all()


def test_chunks_give_the_same_image(monkeypatch):
    from usd_autorig import raster

    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 64, (300, 2))
    depth = rng.uniform(0, 1, 300)
    faces = rng.integers(0, 300, (100, 3))
    whole = rasterise(xy, depth, faces, 64, 64)
    monkeypatch.setattr(raster, "_CHUNK", 50)
    chunked = rasterise(xy, depth, faces, 64, 64)
    assert (whole.face == chunked.face).all()
