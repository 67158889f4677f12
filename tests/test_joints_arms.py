"""Arm chains' entry points: an arm hidden inside or behind the torso's front shell."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from usd_autorig.joints_arms import _hidden_entry
from usd_autorig.raycast import RayScene


def _scene(*boxes):
    meshes = [trimesh.creation.box(bounds=np.array(b, float)) for b in boxes]
    mesh = trimesh.util.concatenate(meshes)
    return RayScene(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64))


TORSO = [[-0.15, 0.30, -0.10], [0.15, 0.60, 0.10]]


@pytest.mark.parametrize("arm_z", [(-0.03, 0.03), (-0.165, -0.105)], ids=["sunk into the torso", "behind it"])
def test_the_entry_of_a_hidden_arm_is_inside_the_arm_not_the_torso(arm_z):
    arm = [[0.08, 0.20, arm_z[0]], [0.14, 0.58, arm_z[1]]]
    scene = _scene(TORSO, arm)
    # The tries carry the torso's front shell's middle, as the silhouette gives it.
    tries = np.array([[0.11, 0.40, 0.05], [0.11, 0.35, 0.05]])
    entry = _hidden_entry(scene, tries, np.array([0.0, -1.0, 0.0]))
    assert entry is not None
    assert entry[:2] == pytest.approx([0.11, 0.40])
    assert arm_z[0] < entry[2] < arm_z[1]


def test_a_hidden_entry_outside_every_part_is_none():
    scene = _scene(TORSO)
    assert _hidden_entry(scene, np.array([[0.5, 0.4, 0.0]]), np.array([0.0, -1.0, 0.0])) is None
