"""The method end to end on real characters: joints against the artists' within the issue's figures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from usd_autorig import template
from usd_autorig.errors import NotHumanoidError
from usd_autorig.pipeline import RigOptions, rig
from usd_autorig.read import open_stage


def core_errors(result, joints_json: dict) -> dict:
    errors = {}
    for role in template.CORE_ROLES:
        if role not in joints_json["semantic"] or role in joints_json.get("exclude", {}):
            continue
        ours = result.skeleton.positions[result.skeleton.index(template.ROLE_TO_JOINT[role])]
        theirs = np.asarray(joints_json["joints"][joints_json["semantic"][role]])
        errors[role] = float(np.linalg.norm(ours - theirs) / joints_json["height"] * 100)
    return errors


@pytest.fixture(scope="module")
def shared_scores(shared_assets):
    scores = {}
    for joints_path in sorted(shared_assets.glob("*.joints.json")):
        name = joints_path.name[: -len(".joints.json")]
        gt = json.loads(joints_path.read_text())
        result = rig(open_stage(str(shared_assets / f"{name}.usda")), RigOptions(weights=False))
        scores[name] = core_errors(result, gt)
    return scores


def test_every_shared_character_rigs(shared_scores, shared_assets):
    assert len(shared_scores) == len(list(shared_assets.glob("*.joints.json"))) == 20


def test_shared_mean_core_error_within_5_percent(shared_scores):
    means = {name: np.mean(list(e.values())) for name, e in shared_scores.items()}
    overall = float(np.mean(list(means.values())))
    assert overall <= 5.0, f"overall mean {overall:.2f}% of height; per character {means}"


def test_no_shared_character_above_15_percent(shared_scores):
    means = {name: float(np.mean(list(e.values()))) for name, e in shared_scores.items()}
    worst = max(means, key=means.get)
    assert means[worst] <= 15.0, f"{worst}: mean {means[worst]:.2f}% of height"


def test_example_joints_match_construction(example_usda, example_joints):
    gt = json.loads(example_joints.read_text())
    result = rig(open_stage(str(example_usda)), RigOptions(weights=False))
    errors = core_errors(result, gt)
    assert len(errors) == len(template.CORE_ROLES)
    assert np.mean(list(errors.values())) < 5.0, errors
    assert max(errors.values()) < 10.0, errors


def test_left_is_the_characters_own_left(example_usda):
    result = rig(open_stage(str(example_usda)), RigOptions(weights=False))
    skel = result.skeleton
    # The example faces +Z with Y up, so its own left is +X.
    for name in ("Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot"):
        assert skel.positions[skel.index("Left" + name)][0] > 0 > skel.positions[skel.index("Right" + name)][0]


def test_a_box_is_not_a_humanoid(tmp_path):
    from pxr import Usd, UsdGeom

    path = tmp_path / "cube.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.Xform.Define(stage, "/Root")
    cube = UsdGeom.Mesh.Define(stage, "/Root/Cube")
    pts = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    cube.CreatePointsAttr(pts)
    cube.CreateFaceVertexCountsAttr([4] * 6)
    cube.CreateFaceVertexIndicesAttr([0, 1, 3, 2, 4, 6, 7, 5, 0, 4, 5, 1, 2, 3, 7, 6, 0, 2, 6, 4, 1, 5, 7, 3])
    stage.GetRootLayer().Save()
    with pytest.raises(NotHumanoidError):
        rig(open_stage(str(path)), RigOptions(weights=False))


def test_every_shared_character_writes_a_valid_rig(shared_assets, tmp_path):
    """The whole step on real characters: validators clean, UsdSkel's rest pose on the mesh."""
    import hashlib

    from pxr import Usd

    from usd_autorig.pipeline import rig_file
    from usd_autorig.write import rest_pose_error, validate

    problems = {}
    for joints_path in sorted(shared_assets.glob("*.joints.json")):
        name = joints_path.name[: -len(".joints.json")]
        out = tmp_path / f"{name}_rig.usdc"
        source = shared_assets / f"{name}.usda"
        (result,), (report,) = rig_file(str(source), str(out))
        errors = validate(str(out))
        error = rest_pose_error(str(out))
        if errors or error > 1e-4:
            problems[name] = (errors[:3], error)
        # Every rig says what made it, from what, and how sure it is (AutoRigAPI).
        stage = Usd.Stage.Open(str(out))
        root = stage.GetPrimAtPath(report.skel_root)
        values = {a.GetName(): a.Get() for a in root.GetAttributes() if a.GetName().startswith("autorig:")}
        expected = {"autorig:inputSha256": hashlib.sha256(source.read_bytes()).hexdigest(),
                    "autorig:upSource": result.frame.up_source, "autorig:forwardSource": result.frame.forward_source,
                    "autorig:namingProfile": "mixamo"}
        wrong = [k for k, v in expected.items() if values.get(k) != v]
        if result.confidence is not None and len(values.get("autorig:jointConfidence") or []) != len(result.skeleton.names):
            wrong.append("autorig:jointConfidence")
        if not root.HasAPI("AutoRigAPI") or wrong:
            problems[name] = f"AutoRigAPI {'wrong: ' + ', '.join(wrong) if wrong else 'not applied'}"
    assert not problems, problems


def test_hips_lie_in_the_middle_of_the_pelvis(shared_assets):
    """Front to back, the Hips joint sits in the middle third of the body at its height, wherever
    the body there is a pelvis and not a lone spine (a skeleton's): a belt worn as a ring round
    the waist once put it in the belt behind the back (Kenney's minis)."""
    from usd_autorig.raycast import RayScene

    placed = {}
    for usda in sorted(shared_assets.glob("*.usda")):
        result = rig(open_stage(str(usda)), RigOptions(weights=False))
        local = result.frame.to_local(result.character.vertices)
        scene = RayScene(local, result.character.faces[result.character.shaping_faces])
        hips = result.frame.to_local(result.skeleton.positions[result.skeleton.index("Hips")][None])[0]
        z_front = local[:, 2].max() + 1.0
        # A little above the joint: at the crotch's own height the ray may pass between the legs.
        _, distance, _ = scene.all_hits(np.array([[hips[0], hips[1] + 0.03, z_front]]), np.array([[0.0, 0.0, -1.0]]))
        front, back = z_front - distance.min(), z_front - distance.max()
        if front - back > 0.05:
            placed[usda.stem] = float((front - hips[2]) / (front - back))
    assert len(placed) >= 19
    outside = {name: round(at, 2) for name, at in placed.items() if not 1 / 3 <= at <= 2 / 3}
    assert not outside, outside
