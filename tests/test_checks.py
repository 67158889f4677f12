"""The skeleton checks: each corruption of a placed skeleton caught by name, the pipeline trying
the next reading and refusing (exit 3, nothing written) when none passes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from usd_autorig import bodymap, checks, cli, frame, joints, pipeline, read, silhouette, template
from usd_autorig.errors import NotHumanoidError
from usd_autorig.raycast import RayScene

I = template.INDEX


def placed(usda):
    """The example's stages up to the placed joints, as the pipeline makes them."""
    mesh = read.read_character(read.open_stage(str(usda)))
    shaping = mesh.faces[mesh.shaping_faces]
    fr = frame.detect_frame(mesh.vertices, shaping, mesh.up_axis, where=str(usda))
    local = fr.to_local(mesh.vertices)
    used = np.unique(shaping)
    remap = np.full(len(local), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    scene = RayScene(local[used], remap[shaping])
    sil = silhouette.frontal_silhouette(scene, local[used].min(axis=0), local[used].max(axis=0))
    cut, bmap = next(bodymap.readings(sil))
    return joints.place_joints(scene, cut, bmap), scene, cut, bmap


@pytest.fixture(scope="module")
def example(example_usda):
    return placed(example_usda)


def verdict(positions, example):
    _, scene, cut, bmap = example
    return checks.check_skeleton(positions, scene, cut, bmap, joints.arm_region)


def test_the_placed_example_passes_every_check(example):
    result = verdict(example[0].positions, example)
    assert [c.name for c in checks.failed(result)] == []
    assert len({c.name for c in result}) == len(result) == 10
    assert all(np.isfinite(c.measure) and c.margin >= 0 for c in result)


def _push_elbow_out(p):
    p[I["LeftForeArm"], 2] += 0.3  # a third of the height in front of the arm


def _fold_the_arm(p):
    # The elbow beyond the hand's tip, the wrist between them (issue 9's cuffed chibis).
    p[I["LeftForeArm"]] = p[I["LeftArm"]] + 1.3 * (p[I["LeftHand_End"]] - p[I["LeftArm"]])


def _stretch_one_arm(p):
    root = p[I["LeftArm"]].copy()
    for n in ("LeftForeArm", "LeftHand", "LeftHand_End"):
        p[I[n]] = root + 2.2 * (p[I[n]] - root)


def _absurd_upper_arm(p):
    p[I["LeftForeArm"]] = p[I["LeftArm"]] + 0.01 * (p[I["LeftForeArm"]] - p[I["LeftArm"]])


def _hand_in_the_chest(p):
    p[I["LeftHand"]] = p[I["Spine1"]]


def _feet_off_the_floor(p):
    for n in ("Foot", "ToeBase", "Toe_End"):
        for side in ("Left", "Right"):
            p[I[side + n], 1] += 0.15


def _hips_at_the_shoulders(p):
    lift = 0.5 * (p[I["LeftArm"], 1] + p[I["RightArm"], 1]) - p[I["LeftUpLeg"], 1]
    for n in ("Hips", "LeftUpLeg", "RightUpLeg"):
        p[I[n], 1] += lift - 0.01


CORRUPTIONS = {
    "legs, trunk and head in proportion": _hips_at_the_shoulders,
    "bones inside the surface": _push_elbow_out,
    "limb chains advance": _fold_the_arm,
    "left and right limbs alike in length": _stretch_one_arm,
    "segments not too short": _absurd_upper_arm,
    "hands at the ends of the arms": _hand_in_the_chest,
    "feet on the floor": _feet_off_the_floor,
}


@pytest.mark.parametrize("check", sorted(CORRUPTIONS))
def test_each_corruption_is_caught_by_name(example, check):
    p = example[0].positions.copy()
    CORRUPTIONS[check](p)
    failed = {c.name: c for c in checks.failed(verdict(p, example))}
    assert check in failed, [c.describe() for c in verdict(p, example)]
    assert failed[check].margin < 0


def test_shoulders_at_different_heights_are_caught(example):
    p = example[0].positions.copy()
    for n in ("LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftHand_End"):
        p[I[n], 1] -= 0.2
    assert "left and right limbs at one height" in {c.name for c in checks.failed(verdict(p, example))}


def test_an_absurdly_long_segment_is_caught(example):
    p = example[0].positions.copy()
    p[I["LeftToeBase"]] = p[I["LeftFoot"]]  # harmless to the leg's segments
    knee, ankle = p[I["LeftLeg"]], p[I["LeftFoot"]]
    p[I["LeftLeg"]] = ankle + 0.05 * (knee - ankle)  # the thigh takes the shank's length too
    p[I["RightLeg"]] = p[I["RightFoot"]] + 0.05 * (p[I["RightLeg"]] - p[I["RightFoot"]])
    names = {c.name for c in checks.failed(verdict(p, example))}
    assert "segments not too short" in names  # the shank


def test_inside_share_sees_inside_and_outside_of_a_box_with_either_winding():
    import trimesh

    box = trimesh.creation.box((0.3, 0.3, 0.3))  # a limb's size: the scene's height is 1
    for faces in (box.faces, box.faces[:, ::-1]):  # a part modelled inside out is read the same
        scene = RayScene(box.vertices, faces)
        share = checks.inside_share(scene, np.array([[0.0, 0.0, 0.0], [0.05, 0.1, -0.03], [0.3, 0.0, 0.0], [0.0, 0.2, 0.0]]))
        assert share[0] == share[1] == 1.0
        assert share[2] <= 0.5 and share[3] <= 0.6


def _corrupt_first(monkeypatch, corrupt, readings=2):
    """place_joints corrupting the first reading's skeleton; bodymap.readings yielding ``readings``."""
    real_place, real_readings = joints.place_joints, bodymap.readings
    calls = []

    def place(scene, sil, bmap):
        placement = real_place(scene, sil, bmap)
        calls.append(1)
        if len(calls) == 1 or corrupt == "always":
            p = placement.positions.copy()
            _fold_the_arm(p)
            placement = dataclasses.replace(placement, positions=p)
        return placement

    def several(sil, where=""):
        for _ in range(readings):
            yield from real_readings(sil, where)

    monkeypatch.setattr(joints, "place_joints", place)
    monkeypatch.setattr(bodymap, "readings", several)
    return calls


def test_a_failed_check_gives_way_to_the_next_reading(example_usda, monkeypatch):
    calls = _corrupt_first(monkeypatch, "first")
    rig = pipeline.rig(read.open_stage(str(example_usda)), pipeline.RigOptions(weights=False))
    assert len(calls) == 2 and rig.diagnostics["readings tried"] == 2
    assert rig.checks and all(c.passed for c in rig.checks)
    assert any("limb chains advance passed" in line for line in rig.diagnostics["checks"])


def test_when_no_reading_passes_the_character_is_refused_naming_the_check(example_usda, monkeypatch, tmp_path, capsys):
    _corrupt_first(monkeypatch, "always", readings=3)
    with pytest.raises(NotHumanoidError, match="limb chains advance") as exc:
        pipeline.rig(read.open_stage(str(example_usda)), pipeline.RigOptions(weights=False))
    assert "3 readings of the body tried" in str(exc.value) and "\n" not in str(exc.value)
    out = tmp_path / "out.usda"
    assert cli.main([str(example_usda), str(out)]) == 3
    assert not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "limb chains advance" in err[0], err


def test_an_arm_region_as_thin_as_a_sheet_is_caught(example):
    _, _, cut, bmap = example
    assert checks.arms_wide_enough(cut, bmap, joints.arm_region).passed

    def strip(sil, bmap, side):  # a brim's edge: two pixels tall from the armpit to the tip
        region = np.zeros(sil.shape, bool)
        r = int(sil.row(bmap.armpit[side][1]))
        c0, c1 = sorted(int(sil.col(x)) for x in (bmap.armpit[side][0], bmap.hand[side][0]))
        region[r : r + 2, c0 : c1 + 1] = True
        return region

    check = checks.arms_wide_enough(cut, bmap, strip)
    assert not check.passed and check.name == "arms as wide as arms"


def add_hat_brim(src, dst, height, radius, thickness=0.012):
    """``src`` with a flat disc (a hat brim) round the character at ``height``, in heights."""
    import trimesh
    from pxr import Sdf, Usd, UsdGeom, Vt

    source = read.open_stage(str(src))
    mesh = read.read_character(source)
    fr = frame.detect_frame(mesh.vertices, mesh.faces[mesh.shaping_faces], mesh.up_axis)
    local = fr.to_local(mesh.vertices)
    disc = trimesh.creation.cylinder(radius=radius, height=thickness, sections=48)
    centre = np.array([np.median(local[:, 0]), height, np.median(local[:, 2])])
    world = fr.to_world(disc.vertices[:, [0, 2, 1]] + centre)
    stage = Usd.Stage.CreateNew(str(dst))
    stage.GetRootLayer().subLayerPaths.append(str(src))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.GetStageUpAxis(source))
    UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.GetStageMetersPerUnit(source))
    root = source.GetDefaultPrim().GetPath()
    stage.SetDefaultPrim(stage.GetPrimAtPath(root))
    to_root = np.array(UsdGeom.XformCache().GetLocalToWorldTransform(stage.GetPrimAtPath(root)).GetInverse())
    brim = UsdGeom.Mesh.Define(stage, root.AppendChild("HatBrim"))
    brim.CreatePointsAttr(Vt.Vec3fArray.FromNumpy((np.c_[world, np.ones(len(world))] @ to_root)[:, :3].astype(np.float32)))
    brim.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(disc.faces)))
    brim.CreateFaceVertexIndicesAttr(Vt.IntArray(disc.faces.ravel().tolist()))
    stage.GetRootLayer().Save()


@pytest.mark.shared
@pytest.mark.parametrize("thickness", [0.012, 0.03])
def test_arms_looked_for_in_a_hat_brim_are_refused_not_rigged(shared_assets, tmp_path, capsys, thickness):
    """Issue 9's mage: a brim wider than the shoulders, the arms lowered 70 degrees.  Without these
    checks both rigged with exit 0, the wrists 54 % of height from the artist's: a thin brim's
    "arm" is a strip, a thicker one puts the "shoulders" far too high above the legs.  Which check
    the refusal names is the first reading's (the body map's readings decide which that is)."""
    from benchmarks import common, variants

    asset = variants.cached_variant(common.find_asset(shared_assets, "KayKit_Knight"), 70)
    hat = tmp_path / "KayKit_Knight_arms70_brim.usda"
    add_hat_brim(asset.usda, hat, height=0.75, radius=0.4, thickness=thickness)
    out = tmp_path / "out.usda"
    assert cli.main([str(hat), str(out)]) == 3
    assert not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "its skeleton fails the check" in err[0], err
