"""Naming profiles: the joints of a rig written with --profile vrm / ue5 are found by those
conventions' own bone tables, a studio's JSON mapping round-trips, and a bad mapping is refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdSkel

from usd_autorig import cli, template
from usd_autorig.naming import path_tokens
from usd_autorig.pipeline import RigOptions, rig_file
from usd_autorig.write import rest_pose_error, validate

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "capsule_hero.usda"

# VRM 1.0 humanoid (VRMC_vrm-1.0 specification, humanoid.md: humanBones and their parents),
# the bones of the body; the optional finger and eye bones are left out.  "left" is the
# character's own left.
VRM_PARENT = {
    "hips": None, "spine": "hips", "chest": "spine", "upperChest": "chest", "neck": "upperChest",
    "head": "neck", "jaw": "head", "leftEye": "head", "rightEye": "head",
    "leftShoulder": "upperChest", "leftUpperArm": "leftShoulder", "leftLowerArm": "leftUpperArm",
    "leftHand": "leftLowerArm", "rightShoulder": "upperChest", "rightUpperArm": "rightShoulder",
    "rightLowerArm": "rightUpperArm", "rightHand": "rightLowerArm",
    "leftUpperLeg": "hips", "leftLowerLeg": "leftUpperLeg", "leftFoot": "leftLowerLeg", "leftToes": "leftFoot",
    "rightUpperLeg": "hips", "rightLowerLeg": "rightUpperLeg", "rightFoot": "rightLowerLeg",
    "rightToes": "rightFoot",
}
# Unreal Engine's mannequin: UE4's skeleton (spine_01..03, neck_01), a subset of UE5 Manny's
# (spine_01..05, neck_01..02), without the fingers, twist, IK and root bones.
UE_PARENT = {
    "pelvis": None, "spine_01": "pelvis", "spine_02": "spine_01", "spine_03": "spine_02",
    "neck_01": "spine_03", "head": "neck_01",
    "clavicle_l": "spine_03", "upperarm_l": "clavicle_l", "lowerarm_l": "upperarm_l", "hand_l": "lowerarm_l",
    "clavicle_r": "spine_03", "upperarm_r": "clavicle_r", "lowerarm_r": "upperarm_r", "hand_r": "lowerarm_r",
    "thigh_l": "pelvis", "calf_l": "thigh_l", "foot_l": "calf_l", "ball_l": "foot_l",
    "thigh_r": "pelvis", "calf_r": "thigh_r", "foot_r": "calf_r", "ball_r": "foot_r",
}
# The assets' joint roles (template.CORE_ROLES and the rest) as each convention names them.
ROLE = {
    "hips": ("hips", "pelvis"), "spine": ("spine", "spine_01"), "chest": ("chest", "spine_02"),
    "neck": ("neck", "neck_01"), "head": ("head", "head"),
    "l_shoulder": ("leftShoulder", "clavicle_l"), "r_shoulder": ("rightShoulder", "clavicle_r"),
    "l_upperarm": ("leftUpperArm", "upperarm_l"), "r_upperarm": ("rightUpperArm", "upperarm_r"),
    "l_elbow": ("leftLowerArm", "lowerarm_l"), "r_elbow": ("rightLowerArm", "lowerarm_r"),
    "l_wrist": ("leftHand", "hand_l"), "r_wrist": ("rightHand", "hand_r"),
    "l_hip": ("leftUpperLeg", "thigh_l"), "r_hip": ("rightUpperLeg", "thigh_r"),
    "l_knee": ("leftLowerLeg", "calf_l"), "r_knee": ("rightLowerLeg", "calf_r"),
    "l_ankle": ("leftFoot", "foot_l"), "r_ankle": ("rightFoot", "foot_r"),
    "l_toe": ("leftToes", "ball_l"), "r_toe": ("rightToes", "ball_r"),
}


def _skeleton(path: Path):
    """(jointNames, joint paths, bind positions) of the one Skeleton in ``path``."""
    layer = Sdf.Layer.Find(str(path))
    if layer is not None:
        layer.Reload(True)
    stage = Usd.Stage.Open(str(path))
    (prim,) = [p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    skel = UsdSkel.Skeleton(prim)
    # Bind transforms are in the Skeleton's space, the same SkelRoot for every profile.
    where = np.array(skel.GetBindTransformsAttr().Get())[:, 3, :3]
    return list(skel.GetJointNamesAttr().Get()), [str(j) for j in skel.GetJointsAttr().Get()], where


@pytest.fixture(scope="module")
def rigs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("profiles")
    out = {}
    for profile in ("mixamo", "vrm", "ue5"):
        path = folder / f"hero_{profile}.usda"
        rig_file(str(EXAMPLE), str(path), RigOptions(profile=profile))
        out[profile] = (path, *_skeleton(path))
    return out


@pytest.mark.parametrize("profile, column, parents", [("vrm", 0, VRM_PARENT), ("ue5", 1, UE_PARENT)])
def test_every_core_joint_found_by_the_conventions_table(rigs, profile, column, parents):
    _, mixamo_names, _, mixamo_world = rigs["mixamo"]
    path, names, joints, world = rigs[profile]
    assert validate(str(path)) == [] and rest_pose_error(str(path)) < 1e-4
    by_name = {n: i for i, n in enumerate(names)}
    for role, standard in ROLE.items():
        name = standard[column]
        assert name in by_name, f"{profile}: no {name} ({role})"
        # The same joint as the default profile's, at the same place.
        ours = mixamo_names.index(template.ROLE_TO_JOINT[role])
        assert np.allclose(world[by_name[name]], mixamo_world[ours], atol=1e-6), f"{profile}: {name} misplaced"
    for role in template.CORE_ROLES:
        assert ROLE[role][column] in parents
    # Each standard bone hangs from the bone the convention says (where that one is in the rig).
    leaf_to_name = dict(zip((j.rsplit("/", 1)[-1] for j in joints), names))
    for i, name in enumerate(names):
        if name not in parents:
            # Only our end leaves lie outside the table, and say so in their names.
            assert "end" in name.lower() and not any(j.startswith(joints[i] + "/") for j in joints), \
                f"{profile}: {name} is not in the convention's table"
            continue
        parent = leaf_to_name[joints[i].rsplit("/", 2)[-2]] if "/" in joints[i] else None
        expected = parents[name]
        while expected is not None and expected not in by_name:  # an optional bone the rig lacks
            expected = parents[expected]
        assert parent == expected, f"{profile}: {name}'s parent is {parent}, the convention says {expected}"


def test_json_mapping_with_invalid_tokens_round_trips(rigs, tmp_path):
    mapping = {name: f"mixamorig:{name}" for name in template.JOINT_NAMES}
    profile = tmp_path / "studio.json"
    profile.write_text(json.dumps(mapping))
    out = tmp_path / "hero_studio.usda"
    rig_file(str(EXAMPLE), str(out), RigOptions(profile=str(profile)))
    names, joints, world = _skeleton(out)
    assert names == [mapping[n] for n in template.JOINT_NAMES]
    inverse = {v: k for k, v in mapping.items()}
    assert [inverse[n] for n in names] == list(template.JOINT_NAMES)
    # Paths stay valid prim paths; names keep the colon.
    assert all(Sdf.Path.IsValidPathString(j) and ":" not in j for j in joints)
    assert joints[0] == "mixamorig_Hips" and joints[1] == "mixamorig_Hips/mixamorig_Spine"
    assert validate(str(out)) == [] and rest_pose_error(str(out)) < 1e-4
    _, _, _, mixamo_world = rigs["mixamo"]
    assert np.allclose(world, mixamo_world, atol=1e-6)
    # A partial mapping renames only the joints it names.
    profile.write_text(json.dumps({"Hips": "root_pelvis"}))
    rig_file(str(EXAMPLE), str(out), RigOptions(profile=str(profile)))
    names, _, _ = _skeleton(out)
    assert names == ["root_pelvis"] + list(template.JOINT_NAMES[1:])


@pytest.mark.parametrize("content, says", [
    ({"Hipz": "pelvis"}, "joints the template does not have: 'Hipz'"),
    ({"Hips": "pelvis", "Spine": "pelvis"}, "two joints the same name: pelvis"),
    ({"Spine": "Hips"}, "two joints the same name: Hips"),
    ({"Hips": ""}, "gives 'Hips' no usable name"),
    ({"Hips": 3}, "gives 'Hips' no usable name"),
    (["Hips"], "must be a JSON object"),
    ("{not json", "is not JSON"),
])
def test_bad_mapping_refused_in_one_line(tmp_path, capsys, content, says):
    profile = tmp_path / "studio.json"
    profile.write_text(content if isinstance(content, str) else json.dumps(content))
    out = tmp_path / "out.usda"
    assert cli.main([str(EXAMPLE), str(out), "--profile", str(profile)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(profile) in err and says in err
    assert not out.exists()


def test_unknown_profile_refused(tmp_path, capsys):
    assert cli.main([str(EXAMPLE), str(tmp_path / "out.usda"), "--profile", "maya"]) == 2
    assert "neither a built-in profile (mixamo, vrm, ue5) nor a JSON file" in capsys.readouterr().err


def test_tokens_made_valid_and_unique():
    assert path_tokens(["a:b", "a_b", "a b", "Hips", "1st", "腕"]) == ("a_b", "a_b_1", "a_b_2", "Hips", "_st", "腕")
