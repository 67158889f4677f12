"""benchmarks/speed.py: the subdivision keeps the shape and the surface closed; the growth exponent."""

from __future__ import annotations

import numpy as np

from benchmarks import speed


def _tetrahedron():
    points = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return points, faces


def _areas(points, faces):
    a, b, c = (points[faces[:, i]] for i in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def test_subdivision_keeps_shape_and_closes():
    points, faces = _tetrahedron()
    for n in (2, 3, 5):
        sub_points, sub_faces = speed.subdivide(points, faces, n)
        assert len(sub_faces) == len(faces) * n * n
        # Closed: every edge is shared by exactly two triangles (points on shared edges are shared).
        edges = np.sort(np.concatenate([sub_faces[:, [0, 1]], sub_faces[:, [1, 2]], sub_faces[:, [2, 0]]]), axis=1)
        _, count = np.unique(edges, axis=0, return_counts=True)
        assert (count == 2).all()
        assert np.isclose(_areas(sub_points, sub_faces).sum(), _areas(points, faces).sum())
        # Euler characteristic of a sphere, and each small triangle keeps its face's orientation.
        assert len(sub_points) - len(count) + len(sub_faces) == 2
        normal = np.cross(sub_points[sub_faces[:, 1]] - sub_points[sub_faces[:, 0]],
                          sub_points[sub_faces[:, 2]] - sub_points[sub_faces[:, 0]])
        centroid = sub_points[sub_faces].mean(axis=1) - points.mean(axis=0)
        assert (np.einsum("ij,ij->i", normal, centroid) > 0).all()  # all outward


def test_growth_exponent():
    sizes = [300_000, 1_000_000, 3_000_000]
    fit, ends = speed.growth_exponent([(n, 2e-6 * n ** 0.9) for n in [100_000] + sizes])
    assert np.isclose(fit, 0.9) and np.isclose(ends, 0.9)
    assert speed.growth_exponent([(100_000, 1.0), (300_000, 2.0)]) == (None, None)


def test_the_child_times_this_checkout_whatever_the_working_folder(tmp_path, monkeypatch):
    """A checkout of usd_autorig in the working folder must not be timed in this one's place."""
    import subprocess
    import sys

    from benchmarks import speed

    decoy = tmp_path / "usd_autorig"
    decoy.mkdir()
    (decoy / "__init__.py").write_text("raise SystemExit('the decoy was imported')\n")
    child = speed._CHILD.replace("from usd_autorig.cli import entry\nentry()",
                                 "print(pipeline.__file__)")
    assert child != speed._CHILD
    env = dict(__import__("os").environ, USD_AUTORIG_SPEED_REPO=str(speed.REPO))
    out = subprocess.run([sys.executable, "-c", child], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().startswith(str(speed.REPO))
