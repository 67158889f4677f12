"""The template skeleton: its hierarchy, the anthropometric ratios and the realism of a body."""

from __future__ import annotations

import numpy as np
import pytest

from usd_autorig import template


def test_hierarchy_is_parents_first_with_one_root_and_unique_names():
    parents = template.PARENT_INDEX
    assert len(set(template.JOINT_NAMES)) == len(template.JOINT_NAMES)
    assert [i for i, p in enumerate(parents) if p < 0] == [0]
    assert all(p < i for i, p in enumerate(parents) if p >= 0)
    assert template.JOINT_NAMES[0] == "Hips"


def test_every_role_and_main_child_names_a_template_joint():
    assert set(template.ROLE_TO_JOINT.values()) <= set(template.JOINT_NAMES)
    for joint, child in template.MAIN_CHILD.items():
        assert template.PARENT[child] == joint


def test_joint_paths_are_parents_first_tokens():
    assert template.joint_path("Hips") == "Hips"
    assert template.joint_path("Spine1") == "Hips/Spine/Spine1"
    assert template.joint_path("LeftHand").endswith("Spine2/LeftShoulder/LeftArm/LeftForeArm/LeftHand")
    paths = template.joint_paths()
    assert len(paths) == len(template.JOINT_NAMES)
    # A parent's path is a prefix of each child's: the order USD's UsdSkel.Topology needs.
    for (name, parent), path in zip(template.JOINTS, paths):
        if parent is not None:
            assert path.startswith(paths[template.INDEX[parent]] + "/")


def test_ratios_are_drillis_and_contini():
    arm = template.ArmRatios()
    assert 0 < arm.elbow < arm.wrist < 1
    assert arm.elbow_of_wrist == pytest.approx(arm.elbow / arm.wrist)
    assert template.ARM == pytest.approx(0.186 + 0.146 + 0.108)
    assert template.LegRatios().knee == pytest.approx(0.245 / (0.245 + 0.246))
    # The femoral head above the crotch, the pelvis centre above both.
    assert template.HIP_JOINT == pytest.approx(0.530)
    assert template.CROTCH < template.HIP_JOINT < template.PELVIS_CENTRE


def test_realism_goes_from_stylised_to_realistic_with_the_crotch_height():
    assert template.realism(0.15) == 0.0
    assert template.realism(template.STYLISED_CROTCH) == 0.0
    assert template.realism(template.REALISTIC_CROTCH) == 1.0
    assert template.realism(0.49) == 1.0
    between = [template.realism(c) for c in np.linspace(template.STYLISED_CROTCH, template.REALISTIC_CROTCH, 7)]
    assert (np.diff(between) > 0).all()
