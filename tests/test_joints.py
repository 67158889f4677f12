"""Joint placement rules on real characters (the shared ones; skipped where ../shared is absent)."""

from __future__ import annotations

import numpy as np
import pytest

from usd_autorig.pipeline import RigOptions, rig
from usd_autorig.read import open_stage


def _heights(shared_assets, name):
    result = rig(open_stage(str(shared_assets / f"{name}.usda")), RigOptions(weights=False))
    local = result.frame.to_local(result.skeleton.positions)
    skel = result.skeleton
    y = {joint: float(local[skel.index(joint)][1]) for joint in ("Hips", "LeftUpLeg", "RightUpLeg", "LeftLeg")}
    return y, result.diagnostics["crotch_height"]


@pytest.mark.parametrize("name", ["KayKit_Rogue", "RobotExpressive"])
def test_a_root_over_legs_that_go_on_inside_the_trunk_hangs_below_the_hip_joints(shared_assets, name):
    """The legs go on up inside a coat or a robot's hip plates (a hidden crotch, 0.05-0.06 above the
    silhouette's): the root carries the pelvis between, half way down the hidden stretch (its
    artist's is 4-5 % of height below the hip joints; between them it was 4.1-5.0 % off)."""
    y, crotch = _heights(shared_assets, name)
    hip = 0.5 * (y["LeftUpLeg"] + y["RightUpLeg"])
    assert hip - crotch >= 0.04, (hip, crotch)
    assert y["Hips"] == pytest.approx(hip - 0.5 * (hip - crotch), abs=0.005)


@pytest.mark.parametrize("name", ["CryptovoxelsAvatar", "Quaternius_Male_Casual"])
def test_realistic_legs_turn_at_the_femoral_head_under_a_pelvis_root(shared_assets, name):
    y, crotch = _heights(shared_assets, name)
    # Legs near half the height: the femoral head about 5 % of height above the crotch, the root
    # at the pelvis centre 4-5 % above the femoral heads (Mixamo, VRM, UE5, Unity Humanoid).
    for side in ("LeftUpLeg", "RightUpLeg"):
        assert 0.04 <= y[side] - crotch <= 0.07, (side, y[side], crotch)
    assert 0.035 <= y["Hips"] - 0.5 * (y["LeftUpLeg"] + y["RightUpLeg"]) <= 0.06
    assert y["LeftLeg"] < crotch - 0.15


@pytest.mark.parametrize("name", ["KenneyMini_male-a", "Quaternius_Goblin"])
def test_stylised_legs_turn_where_they_meet_the_torso(shared_assets, name):
    y, crotch = _heights(shared_assets, name)
    for joint in ("LeftUpLeg", "RightUpLeg", "Hips"):
        assert abs(y[joint] - crotch) <= 0.01, (joint, y[joint], crotch)
