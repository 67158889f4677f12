"""Joint frames: +Y to the child, proper rotations, left and right mirrored."""

from __future__ import annotations

import numpy as np
import pytest

from usd_autorig import skeleton, template
from usd_autorig.pipeline import RigOptions, rig
from usd_autorig.read import open_stage


@pytest.fixture(scope="module")
def example_skeleton(example_usda):
    return rig(open_stage(str(example_usda)), RigOptions(weights=False)).skeleton


def test_every_joint_points_its_y_axis_at_its_child(example_skeleton):
    skel = example_skeleton
    kids = skeleton.main_children(skel.names, skel.parents)
    for j, child in enumerate(kids):
        if child < 0:
            continue
        bone = skel.positions[child] - skel.positions[j]
        cos = skel.axes[j][1] @ bone / np.linalg.norm(bone)
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))) < 2.0, skel.names[j]


def test_leaves_copy_their_parents_axes(example_skeleton):
    skel = example_skeleton
    kids = skeleton.main_children(skel.names, skel.parents)
    for j, child in enumerate(kids):
        if child < 0:
            np.testing.assert_allclose(skel.axes[j], skel.axes[skel.parents[j]], atol=1e-12)


def test_frames_are_proper_rotations(example_skeleton):
    for axes in example_skeleton.axes:
        np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(axes) == pytest.approx(1.0, abs=1e-9)


def test_left_and_right_chains_mirror(example_skeleton):
    skel = example_skeleton
    mirror = np.diag([-1.0, 1.0, 1.0])  # the example faces +Z, left is +X
    for name in skel.names:
        if not name.startswith("Left"):
            continue
        left, right = skel.axes[skel.index(name)], skel.axes[skel.index("Right" + name[4:])]
        # Y (bone) and Z (roll toward forward) mirror; X = Y x Z flips, the cost of det = +1.
        np.testing.assert_allclose(right[1], mirror @ left[1], atol=0.05)
        np.testing.assert_allclose(right[2], mirror @ left[2], atol=0.05)
        np.testing.assert_allclose(right[0], -(mirror @ left[0]), atol=0.05)


def test_local_matrices_compose_back_to_world(example_skeleton):
    skel = example_skeleton
    world = skel.world_matrices()
    local = skel.local_matrices()
    for j, parent in enumerate(skel.parents):
        expect = local[j] if parent < 0 else local[j] @ world[parent]
        np.testing.assert_allclose(expect, world[j], atol=1e-9)


def test_template_names_unique_and_parents_first():
    assert len(set(template.JOINT_NAMES)) == len(template.JOINT_NAMES)
    for j, parent in enumerate(template.PARENT_INDEX):
        assert parent < j
    assert template.joint_path("LeftHand") == "Hips/Spine/Spine1/Spine2/LeftShoulder/LeftArm/LeftForeArm/LeftHand"
