"""The Embree scene: first hits, every hit along a ray, and the units of the distances."""

from __future__ import annotations

import numpy as np
import trimesh

from usd_autorig.raycast import RayScene


def _scene(*meshes):
    mesh = trimesh.util.concatenate(list(meshes))
    return RayScene(mesh.vertices, mesh.faces)


def _down_rays(xs, ys, z=5.0):
    origins = np.array([[x, y, z] for x in xs for y in ys])
    return origins, np.tile([0.0, 0.0, -1.0], (len(origins), 1))


def test_first_hits_find_the_near_face_at_its_distance_and_misses_are_marked():
    scene = _scene(trimesh.creation.box(extents=(2.0, 2.0, 2.0)))
    origins, directions = _down_rays([-0.5, 0.0, 0.7], [-0.3, 0.4])
    origins = np.vstack([origins, [[3.0, 0.0, 5.0]]])  # beside the box
    directions = np.vstack([directions, [[0.0, 0.0, -1.0]]])
    hits = scene.first_hits(origins, directions)
    assert np.allclose(hits.distance[:-1], 4.0, atol=1e-5)
    assert (hits.triangle[:-1] >= 0).all() and hits.hit[:-1].all()
    # The near face's geometric normal faces the ray's origin.
    assert (hits.normal[:-1] @ np.array([0.0, 0.0, 1.0]) > 0).all()
    assert not hits.hit[-1] and hits.triangle[-1] == -1 and np.isinf(hits.distance[-1])
    assert np.allclose(hits.normal[-1], 0.0)


def test_distances_are_in_the_directions_units_and_max_distance_cuts_rays_short():
    scene = _scene(trimesh.creation.box(extents=(2.0, 2.0, 2.0)))
    origin = np.array([[0.1, 0.2, 5.0]])
    assert np.isclose(scene.first_hits(origin, np.array([[0.0, 0.0, -2.0]])).distance[0], 2.0, atol=1e-5)
    short = scene.first_hits(origin, np.array([[0.0, 0.0, -1.0]]), max_distance=3.0)
    assert not short.hit[0]
    assert scene.first_hits(np.zeros((0, 3)), np.zeros((0, 3))).distance.shape == (0,)


def test_all_hits_lists_every_crossing_per_ray_sorted_by_distance():
    upper = trimesh.creation.box(extents=(2.0, 2.0, 1.0))
    lower = trimesh.creation.box(extents=(2.0, 2.0, 1.0))
    lower.apply_translation([0.0, 0.0, -3.0])
    scene = _scene(upper, lower)
    origins, directions = _down_rays([-0.4, 0.3], [0.0, 0.6])
    origins = np.vstack([origins, [[5.0, 5.0, 5.0]]])
    directions = np.vstack([directions, [[0.0, 0.0, -1.0]]])
    ray, dist, tri = scene.all_hits(origins, directions)
    for r in range(4):
        d = dist[ray == r]
        # Two slabs: in and out of each, at z = 0.5, -0.5, -2.5, -3.5.
        assert np.allclose(d, [4.5, 5.5, 7.5, 8.5], atol=1e-4), d
        assert (np.diff(d) > 0).all()
    assert not (ray == 4).any()  # the ray beside both slabs crosses nothing
    assert (tri >= 0).all()
    assert (np.diff(ray) >= 0).all()  # grouped by ray


def test_all_hits_stops_at_max_hits():
    slabs = []
    for k in range(6):
        slab = trimesh.creation.box(extents=(2.0, 2.0, 0.5))
        slab.apply_translation([0.0, 0.0, -k * 1.0])
        slabs.append(slab)
    scene = _scene(*slabs)
    ray, dist, _ = scene.all_hits(np.array([[0.0, 0.0, 5.0]]), np.array([[0.0, 0.0, -1.0]]), max_hits=5)
    assert len(dist) == 5
    assert np.allclose(dist[:2], [4.75, 5.25], atol=1e-4)
