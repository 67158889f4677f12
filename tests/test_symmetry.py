"""The left-right axis where the spread does not tell it: the plane the surface mirrors onto itself."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from shapes import box
from usd_autorig import frame, symmetry

UP = np.array([0.0, 1.0, 0.0])



def _figure_arms_down(backpack=True):
    """A blocky figure facing +z, arms hanging, feet ahead, a big pack on its back: as deep as it is wide."""
    parts = [box((0.34, 0.35, 0.2), (0.0, 0.6, 0.0)), box((0.2, 0.2, 0.2), (0.0, 0.9, 0.04))]
    parts += [box((0.1, 0.43, 0.12), (x, 0.215, 0.0)) for x in (-0.09, 0.09)]
    parts += [box((0.1, 0.05, 0.2), (x, 0.025, 0.06)) for x in (-0.09, 0.09)]  # feet, toes forward
    parts += [box((0.07, 0.4, 0.08), (x, 0.55, 0.0)) for x in (-0.21, 0.21)]  # arms down
    if backpack:
        parts.append(box((0.3, 0.4, 0.3), (0.0, 0.6, -0.27)))
    m = trimesh.util.concatenate(parts)
    # Dense as a character's surface is: the cues and the mirror read triangle centroids.
    vertices, faces = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=0.02)
    return vertices, faces


def test_a_pack_as_deep_as_the_body_is_wide_does_not_turn_the_frame():
    vertices, faces = _figure_arms_down()
    fr = frame.detect_frame(vertices, faces, "Y")
    assert abs(fr.left @ np.array([1.0, 0.0, 0.0])) > 0.99, fr.describe()
    assert fr.forward @ np.array([0.0, 0.0, 1.0]) > 0.99, fr.describe()


def test_the_mirror_plane_of_the_figure_is_its_sagittal_plane():
    vertices, faces = _figure_arms_down()
    cen, areas, _ = frame._surface_samples(vertices, faces)
    e1, e2 = frame._plane_basis(UP)
    # Handed the depth as the spread's axis, with a spread that does not tell: the mirror decides.
    axis, how = symmetry.left_right_axis(cen, areas, e1, e2, np.array([0.0, 0.0, 1.0]), 1.05)
    assert how == "mirror symmetry" and abs(axis @ np.array([1.0, 0.0, 0.0])) > 0.995
    # A clear spread is the span, whatever the mirror says.
    axis, how = symmetry.left_right_axis(cen, areas, e1, e2, np.array([0.0, 0.0, 1.0]), 3.0)
    assert how == "span" and np.allclose(axis, [0.0, 0.0, 1.0])


def test_mirror_distance_is_small_only_across_a_plane_of_symmetry():
    from scipy.spatial import cKDTree

    vertices, faces = _figure_arms_down(backpack=False)
    pts, _, _ = frame._surface_samples(vertices, faces)  # the triangles' centroids
    tree = cKDTree(pts)
    sagittal = symmetry.mirror_distance(pts, tree, np.array([1.0, 0.0, 0.0]))
    coronal = symmetry.mirror_distance(pts, tree, np.array([0.0, 0.0, 1.0]))
    # The figure's triangles mirror onto each other across its sagittal plane; the toes and the
    # face have no mirror image across the coronal plane.
    assert sagittal < 0.2 * coronal, (sagittal, coronal)
