"""The joint between two rigid parts of a limb (``joints_march.articulation``): the end caps one ray
along the limb's axis meets, nearest where the template's ratio puts the joint."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from usd_autorig.joints_legs import _knee_between_parts
from usd_autorig.joints_march import articulation
from usd_autorig.raycast import RayScene
from usd_autorig.slices import Chain, cast_slice


def _scene(*boxes):
    meshes = [trimesh.creation.box(bounds=np.array(b, float)) for b in boxes]
    mesh = trimesh.util.concatenate(meshes)
    return RayScene(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64))


def _straight_arm(scene, x0=0.15, x1=0.75):
    """A chain along +x at y 0.6 with its slices cast (as the march leaves them)."""
    points = np.column_stack([np.linspace(x0, x1, 31), np.full(31, 0.6), np.zeros(31)])
    slices = tuple(cast_slice(scene, p, np.array([1.0, 0.0, 0.0])) for p in points)
    return Chain(points=points, slices=slices)


@pytest.mark.parametrize("boundary", [0.36, 0.42, 0.50])
def test_an_arm_of_rigid_parts_bends_between_them(boundary):
    """An upper-arm part and a forearm part meeting at x = boundary: the elbow goes to their joint,
    anywhere within the window around the ratio's (0.56 of shoulder to wrist, here x 0.45)."""
    scene = _scene([[0.15, 0.56, -0.04], [boundary, 0.64, 0.04]], [[boundary + 0.01, 0.55, -0.05], [0.75, 0.65, 0.05]])
    arm = _straight_arm(scene)
    s = articulation(scene, arm, 0.30, 0.54)  # the ratio's elbow at x 0.45, the wrist at 0.69
    assert arm.at_length(s)[0] == pytest.approx(boundary, abs=0.011)


def test_an_arm_of_one_skin_keeps_the_ratios_elbow():
    scene = _scene([[0.15, 0.56, -0.04], [0.75, 0.64, 0.04]])
    assert articulation(scene, _straight_arm(scene), 0.30, 0.54) == 0.30
    # A joint between parts beyond the window (a glove's cuff near the wrist) is not the elbow.
    scene = _scene([[0.15, 0.56, -0.04], [0.64, 0.64, 0.04]], [[0.65, 0.55, -0.05], [0.75, 0.65, 0.05]])
    assert articulation(scene, _straight_arm(scene), 0.30, 0.54) == 0.30


def test_a_leg_of_rigid_parts_bends_at_the_knee_between_them():
    """A thigh piece over a shin piece meeting at y 0.27 (the table's knee, half way from the hip at
    0.5 to the ankle at 0.04, is at 0.27 + 0.0): moved there; one skin keeps the table's knee."""
    def leg(scene):
        points = np.column_stack([np.full(46, 0.1), np.linspace(0.5, 0.05, 46), np.zeros(46)])
        slices = tuple(cast_slice(scene, p, np.array([0.0, -1.0, 0.0])) for p in points)
        return Chain(points=points, slices=slices)

    hip, knee, ankle = np.array([0.1, 0.5, 0.0]), np.array([0.1, 0.30, 0.0]), np.array([0.1, 0.04, 0.0])
    parts = _scene([[0.06, 0.25, -0.04], [0.14, 0.55, 0.04]], [[0.055, 0.0, -0.045], [0.145, 0.245, 0.045]])
    assert _knee_between_parts(parts, leg(parts), hip, knee, ankle)[1] == pytest.approx(0.245, abs=0.011)
    skin = _scene([[0.06, 0.0, -0.04], [0.14, 0.55, 0.04]])
    assert np.array_equal(_knee_between_parts(skin, leg(skin), hip, knee, ankle), knee)
