"""Ray fans and the barycenter march on shapes whose centre is known."""

from __future__ import annotations

import numpy as np
import trimesh

from usd_autorig import slices
from usd_autorig.raycast import RayScene


def test_barycenter_ignores_uneven_sampling():
    theta = np.concatenate([np.linspace(0, 0.5, 40, endpoint=False), np.linspace(0.5, 2 * np.pi, 12, endpoint=False)])
    circle = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=1) + [3.0, -2.0, 0.0]
    naive = circle.mean(axis=0)
    weighted = slices.weighted_barycenter(circle)
    assert np.linalg.norm(weighted[:2] - [3.0, -2.0]) < 0.1 < np.linalg.norm(naive[:2] - [3.0, -2.0])


def test_fan_directions_are_unit_and_across_the_axis():
    axis = np.array([1.0, 2.0, -0.5])
    dirs = slices.fan_directions(axis, 36)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
    np.testing.assert_allclose(dirs @ (axis / np.linalg.norm(axis)), 0.0, atol=1e-12)


def test_march_follows_a_bent_tube_to_its_end():
    a = trimesh.creation.cylinder(radius=0.05, segment=[[0, 0, 0], [0.5, 0, 0]], sections=24)
    # A 20 degree bend, as an elbow in a T or A pose.
    tip = np.array([0.5 + 0.4 * np.cos(np.radians(20)), -0.4 * np.sin(np.radians(20)), 0.0])
    b = trimesh.creation.cylinder(radius=0.05, segment=[[0.5, 0, 0], tip], sections=24)
    mesh = trimesh.util.concatenate([a, b, trimesh.creation.icosphere(radius=0.05).apply_translation([0.5, 0, 0])])
    scene = RayScene(mesh.vertices, mesh.faces)
    chain = slices.march(scene, np.array([0.1, 0.01, 0.0]), np.array([1.0, 0.0, 0.0]), step=0.01)
    assert chain.stop_reason.startswith("left the mesh")
    end = chain.points[-1]
    assert np.linalg.norm(end - tip) < 0.03  # it turned the corner and reached the tip
    # Every barycenter sits on the tube's axis.
    on_first = chain.points[chain.points[:, 0] < 0.4]
    assert np.abs(on_first[:, 1:]).max() < 0.01


def test_march_bridges_a_gap_between_parts_only_inside_the_silhouette():
    a = trimesh.creation.cylinder(radius=0.05, segment=[[0, 0, 0], [0.3, 0, 0]], sections=24)
    b = trimesh.creation.cylinder(radius=0.05, segment=[[0.33, 0, 0], [0.6, 0, 0]], sections=24)
    scene = RayScene(*(lambda m: (m.vertices, m.faces))(trimesh.util.concatenate([a, b])))
    start, d = np.array([0.05, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    stopped = slices.march(scene, start, d, step=0.01)
    assert stopped.points[-1][0] < 0.31
    bridged = slices.march(scene, start, d, step=0.01, within=lambda p: p[0] < 0.6, bridge=0.06)
    assert bridged.points[-1][0] > 0.55


def test_march_goes_on_past_a_hole_in_the_surface_but_not_past_the_end():
    # A tube 1.0 long whose surface misses a window a third of the way round over 0.1 of its
    # length (an open scan): fans there lose a third of their rays, more than a gap between parts
    # allows, but the limb goes on.
    tube = trimesh.creation.cylinder(radius=0.05, segment=[[0, 0, 0], [1.0, 0, 0]], sections=24)
    tube = tube.subdivide_to_size(0.02)
    centroids = tube.triangles_center
    window = (centroids[:, 0] > 0.4) & (centroids[:, 0] < 0.5) & (centroids[:, 1] > 0.02)
    assert window.sum() > 50
    tube.update_faces(~window)
    scene = RayScene(tube.vertices, tube.faces)

    def inside(point):  # the silhouette: the tube's own extent
        return -0.01 <= point[0] <= 1.01

    chain = slices.march(scene, np.array([0.1, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), step=0.01,
                         within=inside, bridge=0.03)
    assert 0.95 < chain.points[:, 0].max() <= 1.0 + 1e-9  # past the hole, to the end and no further
    assert np.abs(chain.points[chain.points[:, 0] > 0.55, 1:]).max() < 0.01
