"""Arm chains' entry points: an arm hidden inside or behind the torso's front shell."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from usd_autorig.joints_arms import _block_middle, _hidden_entry, _shoulder_depth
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


# An arm along +x at shoulder height, its underside at 0.55 (radius 0.05), the armpit's cross-section at
# x = 0.15 (the torso's side).
ARM_RADIUS = 0.05
ANCHOR = np.array([0.15, 0.55, 0.0])
ENTRY = np.array([0.40, 0.60, 0.0])


@pytest.mark.parametrize("lowered", [0.0, 30.0, 45.0, 70.0])
def test_an_arm_of_one_skin_with_the_torso_turns_at_the_torsos_side(lowered):
    """No wall across the arm's root (its inside opens into the torso's): the joint lies r tan(a) in
    from the armpit's cross-section, the fold of an arm lowered by a (at most a radius)."""
    scene = _scene([[-0.30, 0.55, -0.05], [0.60, 0.65, 0.05]])  # the arm's inside runs on past the root
    a = np.radians(lowered)
    out_dir = np.array([np.cos(a), -np.sin(a), 0.0])
    depth, walled = _shoulder_depth(scene, ENTRY, ENTRY - 0.25 * out_dir, out_dir, ARM_RADIUS)
    assert depth == pytest.approx(ARM_RADIUS * min(np.tan(a), 1.0), abs=1e-9) and not walled


def test_an_arm_pushed_into_a_torso_block_turns_a_radius_inside_it():
    """The torso's wall runs across the arm's root (a tube pushed into a block): the joint is a radius
    inside, in a T as lowered."""
    scene = _scene([[-0.15, 0.30, -0.10], [0.15, 0.90, 0.10]], [[0.05, 0.55, -0.05], [0.60, 0.65, 0.05]])
    assert _shoulder_depth(scene, ENTRY, ANCHOR, np.array([1.0, 0.0, 0.0]), ARM_RADIUS) == (ARM_RADIUS, True)


@pytest.mark.parametrize("name, before", [("Quaternius_Alien", 6.3), ("Quaternius_Female_Casual", 5.5),
                                          ("KayKit_Knight", 0.9), ("KenneyMini_male-a", 7.2)])
def test_t_pose_shoulders_turn_where_the_body_says(shared_assets, name, before):
    """In a T, one skin: the shoulder at the torso's side (Quaternius_Alien's and _Female_Casual's upper
    arms were a radius inside it, 6.3 and 5.5 % of height off); a blocky torso the arms are pushed
    into: a radius inside (KayKit's artist too), at the block's middle depth (KenneyMini_male-a's
    arm tubes sit in its front half: 7.2 % off at the tube's depth)."""
    from benchmarks import accuracy, common
    from usd_autorig import pipeline
    from usd_autorig.read import open_stage

    asset = next(a for a in common.find_assets(shared_assets) if a.name == name)
    result = pipeline.rig(open_stage(str(asset.usda)), pipeline.RigOptions(weights=False))
    score = accuracy.score_character(asset.joints(), accuracy.predicted_roles(result))
    for role in ("l_upperarm", "r_upperarm"):
        assert score["errors"][role] <= max(2.5, 0.5 * before), score["errors"]


@pytest.mark.parametrize("name", ["Quaternius_Robot", "RobotExpressive"])
def test_robot_elbows_at_the_joint_between_their_arm_parts(shared_assets, name):
    """Their thin upper arms end in a ball the big forearm turns on (7-10 % of height off by the ratio)."""
    from benchmarks import accuracy, common
    from usd_autorig import pipeline
    from usd_autorig.read import open_stage

    asset = next(a for a in common.find_assets(shared_assets) if a.name == name)
    result = pipeline.rig(open_stage(str(asset.usda)), pipeline.RigOptions(weights=False))
    score = accuracy.score_character(asset.joints(), accuracy.predicted_roles(result))
    assert score["errors"]["l_elbow"] <= 3.5 and score["errors"]["r_elbow"] <= 3.5, score["errors"]


def test_an_arm_pushed_into_the_front_of_a_block_turns_at_the_blocks_middle_depth():
    from types import SimpleNamespace

    scene = _scene([[-0.15, 0.30, -0.10], [0.15, 0.90, 0.10]], [[0.05, 0.55, 0.02], [0.60, 0.65, 0.10]])
    sil = SimpleNamespace(front=np.array([[0.10, np.nan]]))
    assert _block_middle(scene, sil, np.array([0.10, 0.60, 0.06])) == pytest.approx(0.0, abs=1e-6)
    # Nothing along the ray (a joint off the body): its own depth.
    assert _block_middle(scene, sil, np.array([0.90, 0.60, 0.06])) == 0.06


def _rig_variant(shared_assets, name, degrees):
    from benchmarks import accuracy, common, variants
    from usd_autorig import pipeline
    from usd_autorig.read import open_stage

    asset = next(a for a in common.find_assets(shared_assets) if a.name == name)
    variant = variants.cached_variant(asset, degrees)
    result = pipeline.rig(open_stage(str(variant.usda)), pipeline.RigOptions(weights=False))
    return result, accuracy.score_character(variant.joints(), accuracy.predicted_roles(result))


@pytest.mark.parametrize("name", ["KayKit_Barbarian", "KayKit_Rogue"])
def test_arms_lowered_behind_the_torsos_front_are_rigged_inside_the_arms(shared_assets, name):
    """Lowered 80 degrees, these chibis' arms sink into the torso's shell (only the hands show below
    it): no seam in front parts them; the far face's seams do, and the chains are followed inside
    the arms, not in the torso's front (8-10 % of height off in depth there)."""
    result, score = _rig_variant(shared_assets, name, 80.0)
    assert any("behind the torso's front" in note for note in result.diagnostics["body_map"])
    assert score["mean"] <= 4.0, score["errors"]
    for role in ("l_upperarm", "r_upperarm", "l_elbow", "l_wrist"):
        assert score["errors"][role] <= 7.5, score["errors"]


def test_a_cut_free_arm_the_march_left_at_its_cuff_ends_in_its_own_region(shared_assets):
    """KenneyMini_male-a lowered 70 degrees: the inward march stops at the cuff over the slab hand;
    the shoulder is the middle of the arm's region at the seam's top, at the depth of the arm
    there, not the chain prolonged along the hand's line and depth (9 and 16 % of height off)."""
    _, score = _rig_variant(shared_assets, "KenneyMini_male-a", 70.0)
    assert score["errors"]["l_upperarm"] <= 7.5 and score["errors"]["r_upperarm"] <= 7.5, score["errors"]


def test_a_cut_free_arm_pushed_into_a_torso_block_turns_inside_it(shared_assets):
    """KenneyMini_male-a lowered 70 degrees: its arms cut free along seams are tubes pushed into the
    torso block; the joint a radius inside the block from the seam's top (5.5-5.8 % of height off
    at the seam's top itself)."""
    _, score = _rig_variant(shared_assets, "KenneyMini_male-a", 70.0)
    assert score["errors"]["l_upperarm"] <= 3.5 and score["errors"]["r_upperarm"] <= 3.5, score["errors"]
