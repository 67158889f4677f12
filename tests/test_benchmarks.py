"""The benchmarks' own tests: the scoring function and the lowered-arm variant generator.

Tests marked ``shared`` need the ground-truth folder ``../shared/assets`` beside the repo: they skip
where it is absent, and fail instead when the environment variable CI is set.  The full rig over
every character is not run here (the accuracy tests do that).
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # `benchmarks` is not an installed package
    sys.path.insert(0, str(REPO))

from benchmarks import accuracy, common, variants  # noqa: E402
from usd_autorig import template  # noqa: E402
from usd_autorig.errors import NotHumanoidError  # noqa: E402

# Two T-pose characters unlike each other: Y-up facing -Z, one smoothly skinned mesh with weights
# spread over shoulders and chest (VRoid); Z-up facing -Y (Blender), arms measured to the palm.
VARIANT_CHARACTERS = ("CryptovoxelsAvatar", "Quaternius_Knight")


@pytest.fixture(scope="module")
def shared_dir() -> Path:
    if not common.has_shared_assets():
        if os.environ.get("CI"):
            pytest.fail(f"{common.SHARED_MISSING} (CI is set: failing instead of skipping)")
        pytest.skip(common.SHARED_MISSING)
    return common.SHARED_ASSETS


def synthetic_joints() -> dict:
    """A tiny ground truth: height 2, one excluded role, roles outside CORE_ROLES."""
    names = {role: f"J_{role}" for role in template.CORE_ROLES + ("spine", "chest")}
    rng = np.random.default_rng(0)
    return {
        "name": "Synthetic",
        "up_axis": "Y",
        "forward": [0.0, 0.0, 1.0],
        "height": 2.0,
        "joints": {j: list(rng.uniform(-1, 1, 3)) for j in names.values()},
        "parents": {j: None for j in names.values()},
        "semantic": {role: j for role, j in names.items() if role != "r_ankle"},  # r_ankle absent
        "exclude": {"l_ankle": "at the sole"},
        "pose": "T",
    }


# ------------------------------------------------------------------------------------------ scoring


def test_shared_dir_is_beside_the_repo():
    assert common.SHARED_ASSETS == REPO.parent / "shared" / "assets"


def test_score_is_zero_for_the_ground_truth():
    gt = synthetic_joints()
    score = accuracy.score_character(gt, common.artist_roles(gt))
    expected_roles = [r for r in template.CORE_ROLES if r not in ("l_ankle", "r_ankle")]
    assert score["roles"] == expected_roles
    assert set(score["errors"]) == set(expected_roles)
    assert all(e == 0.0 for e in score["errors"].values())
    assert score["mean"] == 0.0 and score["missing"] == []


def test_score_of_a_known_offset():
    gt = synthetic_joints()
    truth = common.artist_roles(gt)
    shift = np.array([0.06, 0.0, 0.08])  # |shift| = 0.1 = 5% of height 2
    score = accuracy.score_character(gt, {r: p + shift for r, p in truth.items()})
    assert all(math.isclose(e, 5.0) for e in score["errors"].values())
    assert math.isclose(score["mean"], 5.0)

    # One joint off by 0.3 (15%), the rest exact: mean = 15 / 13, worst = that joint.
    pred = dict(truth)
    pred["l_wrist"] = truth["l_wrist"] + np.array([0.0, -0.3, 0.0])
    pred["l_ankle"] = truth["l_ankle"] + 100.0  # excluded: must not count
    score = accuracy.score_character(gt, pred)
    assert len(score["roles"]) == 13
    assert math.isclose(score["errors"]["l_wrist"], 15.0)
    assert math.isclose(score["mean"], 15.0 / 13)
    assert score["worst_role"] == "l_wrist" and math.isclose(score["worst_error"], 15.0)


def test_score_reports_missing_roles():
    gt = synthetic_joints()
    pred = {r: p for r, p in common.artist_roles(gt).items() if r != "head"}
    pred["neck"] = (float("nan"), 0.0, 0.0)
    score = accuracy.score_character(gt, pred)
    assert score["missing"] == ["neck", "head"]
    assert "head" not in score["errors"] and score["mean"] == 0.0


def test_role_breakdown_shares_sum_to_the_overall_mean(capsys):
    # Two rigs: one scoring two roles, one scoring one; the overall mean is the mean of their means.
    rows = [{"name": "A", "status": "ok", "errors": {"head": 2.0, "l_hip": 6.0}, "mean": 4.0},
            {"name": "B", "status": "ok", "errors": {"head": 1.0}, "mean": 1.0},
            {"name": "Refused", "status": "failed"}]
    by_role = accuracy.role_breakdown(rows)
    assert by_role["head"] == {"mean": 1.5, "rigs": 2, "share": pytest.approx((2.0 / 2 + 1.0) / 2)}
    assert by_role["l_hip"]["share"] == pytest.approx(6.0 / 2 / 2) and by_role["l_hip"]["rigs"] == 1
    assert sum(v["share"] for v in by_role.values()) == pytest.approx((4.0 + 1.0) / 2)
    accuracy.print_breakdown(by_role)
    assert capsys.readouterr().out.startswith("by role, share of the overall mean (mean error over the rigs scoring it): lHip 1.50 (6.0%)")


def test_confidence_report_measures_how_low_confidence_predicts_error():
    from usd_autorig import confidence

    rows = []
    for k in range(6):  # the less sure a rig, the larger every one of its errors
        conf = {"head": 0.9 - 0.15 * k, "neck": 0.05 if k == 5 else 0.8 - 0.1 * k}
        rows.append({"name": f"C{k}", "status": "ok", "confidence": conf,
                     "errors": {"head": 1.0 + k, "neck": 2.0 + k}, "mean": 1.5 + k,
                     "overall_confidence": 0.95 - 0.1 * k, "min_confidence": min(conf.values())})
    rows.append({"name": "Refused", "status": "failed"})
    report = accuracy.confidence_report(rows)
    assert report["joints"] == 12 and report["characters"] == 6
    assert report["character_spearman_overall"] == pytest.approx(-1.0)
    assert report["joint_spearman"] < -0.8
    assert report["joints_below"] == 1 and report["error_below"] == 7.0
    assert report["flagged"] == [r["name"] for r in rows[:6] if r["overall_confidence"] < confidence.REVIEW_BELOW]


def test_predicted_roles_maps_template_joints_to_roles():
    names = template.JOINT_NAMES
    positions = np.arange(len(names) * 3, dtype=float).reshape(-1, 3)
    result = SimpleNamespace(skeleton=SimpleNamespace(names=names, positions=positions, index=names.index))
    roles = accuracy.predicted_roles(result)
    assert set(roles) == set(template.ROLE_TO_JOINT)
    for role, joint in template.ROLE_TO_JOINT.items():
        assert roles[role] == tuple(positions[names.index(joint)])


@pytest.mark.shared
def test_ground_truth_predictor_scores_zero_on_every_character(shared_dir, tmp_path):
    out = tmp_path / "gt.json"
    assert accuracy.main(["--predictor", "gt", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    names = [r["name"] for r in data["characters"]]
    assert names == sorted(names) and len(names) == len(common.find_assets(shared_dir))
    assert data["summary"]["characters"]["mean"] == 0.0
    assert data["summary"]["characters"]["failed"] == 0
    for row in data["characters"]:
        assert row["forward_ok"] is True
        assert row["roles"] == list(common.scored_roles(common.load_joints(shared_dir / f"{row['name']}.joints.json")))


@pytest.mark.shared
def test_known_offset_on_a_real_character(shared_dir):
    gt = common.load_joints(shared_dir / "KayKit_Knight.joints.json")
    shift = common.up_vector(gt) * 0.02 * gt["height"]  # 2% of height
    score = accuracy.score_character(gt, {r: p + shift for r, p in common.artist_roles(gt).items()})
    assert math.isclose(score["mean"], 2.0) and not score["missing"]


@pytest.mark.shared
def test_failures_are_counted_and_reported(shared_dir, monkeypatch, capsys):
    def failing(asset, joints):
        if asset.name == "CesiumMan":
            raise NotHumanoidError(f"{asset.usda}: not a humanoid: test")
        return accuracy.predict_gt(asset, joints)

    monkeypatch.setitem(accuracy.PREDICTORS, "rig", failing)
    assets = common.find_assets(shared_dir)[:3]
    rows, summaries = accuracy.run(assets, "rig")
    assert [r["status"] for r in rows] == ["failed", "ok", "ok"]
    assert rows[0]["error"].startswith("NotHumanoidError: ") and "\n" not in rows[0]["error"]
    assert summaries["characters"]["failed"] == 1 and summaries["characters"]["mean"] == 0.0
    accuracy.print_table(rows, summaries)
    printed = capsys.readouterr().out
    assert "FAILED CesiumMan: NotHumanoidError" in printed and "failed 1/3" in printed


# ------------------------------------------------------------------------------------------ variants


def world_points(usda: Path) -> dict[str, np.ndarray]:
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(usda))
    cache = UsdGeom.XformCache()
    out = {}
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            p = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(), dtype=np.float64)
            m = np.asarray(cache.GetLocalToWorldTransform(prim))
            out[str(prim.GetPath())] = p @ m[:3, :3] + m[3, :3]
    return out


@pytest.mark.shared
@pytest.mark.parametrize("name", VARIANT_CHARACTERS)
@pytest.mark.parametrize("degrees", variants.VARIANT_DEGREES)
def test_variant_lowers_the_arms(shared_dir, tmp_path, name, degrees):
    from pxr import Usd, UsdGeom

    gt = common.load_joints(shared_dir / f"{name}.joints.json")
    assert gt["pose"] == "T"
    usda, jpath = variants.make_variant(shared_dir, name, degrees, tmp_path)
    assert usda.name == f"{name}_arms{degrees:g}.usda" and jpath.name == f"{name}_arms{degrees:g}.joints.json"
    new = common.load_joints(jpath)
    assert new["name"] == f"{name}_arms{degrees:g}" and new["pose"] == f"A{degrees:g}"

    # The stage: the same prims and metadata, flattened, with new points.
    src_stage, dst_stage = Usd.Stage.Open(str(shared_dir / f"{name}.usda")), Usd.Stage.Open(str(usda))
    assert UsdGeom.GetStageUpAxis(dst_stage) == UsdGeom.GetStageUpAxis(src_stage)
    assert UsdGeom.GetStageMetersPerUnit(dst_stage) == UsdGeom.GetStageMetersPerUnit(src_stage)
    assert dst_stage.GetDefaultPrim().GetPath() == src_stage.GetDefaultPrim().GetPath()

    up, left, height = common.up_vector(gt), common.left_vector(gt), gt["height"]
    before, after = world_points(shared_dir / f"{name}.usda"), world_points(usda)
    assert before.keys() == after.keys()
    npz = np.load(shared_dir / f"{name}.weights.npz")
    joint_names = [str(j) for j in npz["joint_names"]]
    body_joints = {j for j, role in gt["segment_of"].items() if role in variants.BODY_ROLES}

    for side, sign in (("l", 1.0), ("r", -1.0)):
        upper = gt["semantic"][f"{side}_upperarm"]
        end = gt["semantic"].get(f"{side}_wrist") or gt["semantic"][f"{side}_elbow"]
        arm = common.descendants(gt, upper)
        shoulder = np.asarray(gt["joints"][upper])
        assert np.allclose(new["joints"][upper], shoulder)  # the pivot stays
        d = np.asarray(new["joints"][end]) - shoulder
        # The wrist is below the shoulder by the target angle, still on its own side.
        elevation = math.degrees(math.asin(-(d @ up) / np.linalg.norm(d)))
        assert elevation == pytest.approx(degrees, abs=1e-6)
        assert d @ left * sign > 0
        d0 = np.asarray(gt["joints"][end]) - shoulder
        assert np.linalg.norm(d) == pytest.approx(np.linalg.norm(d0))  # a rotation: the bone keeps its length
        for j in arm:  # every arm joint moved (but the pivot), none outside the arm
            if np.linalg.norm(np.asarray(gt["joints"][j]) - shoulder) > 1e-6 * height:
                assert not np.allclose(new["joints"][j], gt["joints"][j]), j

        moved_far = []
        for path, p0 in before.items():
            idx, w = npz[f"{path}.indices"], npz[f"{path}.weights"]
            on_arm = (w * np.isin(np.asarray(joint_names)[idx], list(arm))).sum(axis=1)
            sel = (on_arm > 1 - 1e-6) & (np.linalg.norm(p0 - shoulder, axis=1) > 0.1 * height)
            moved_far.append(np.linalg.norm(after[path][sel] - p0[sel], axis=1))
            # Arm vertices went down (toward -up) relative to where they were.
            if sel.any():
                assert ((after[path][sel] - p0[sel]) @ up).max() < 0
        moved_far = np.concatenate(moved_far)
        assert len(moved_far) > 0 and moved_far.min() > 0.02 * height

    for j, p in gt["joints"].items():  # joints outside both arms did not move
        if not any(j in common.descendants(gt, gt["semantic"][f"{s}_upperarm"]) for s in "lr"):
            assert new["joints"][j] == p, j

    for path, p0 in before.items():  # vertices weighted only to spine/legs did not move
        idx, w = npz[f"{path}.indices"], npz[f"{path}.weights"]
        on_body = (w * np.isin(np.asarray(joint_names)[idx], list(body_joints))).sum(axis=1)
        body = on_body > 1 - 1e-6
        assert np.abs(after[path][body] - p0[body]).max(initial=0.0) < 1e-6 * height

    check = variants.check_variant(shared_dir, name, degrees, usda, jpath)
    assert check["problems"] == [], check["problems"]
    assert check["body_vertices"] > 0


@pytest.mark.shared
def test_variant_cache_reuses_by_content(shared_dir, tmp_path):
    asset = common.find_asset(shared_dir, "KayKit_Knight")
    first = variants.cached_variant(asset, 45, tmp_path)
    stamp = first.usda.stat().st_mtime_ns
    second = variants.cached_variant(asset, 45, tmp_path)
    assert second.usda == first.usda and second.usda.stat().st_mtime_ns == stamp
    assert second.variant_of == "KayKit_Knight" and second.name == "KayKit_Knight_arms45"
    assert variants.cached_variant(asset, 70, tmp_path).usda != first.usda
    eligible = [a.name for a in common.find_assets(shared_dir) if variants.eligible(a.joints())]
    assert "KayKit_Knight" in eligible and "CesiumMan" not in eligible  # A-pose: no variant


def test_issue_3_figures_on_the_characters_and_their_lowered_arm_variants(shared_dir, tmp_path):
    """The acceptance of issue 3, as the benchmark measures it: every shared character and every
    lowered-arm variant rigged, facing the right way, the mean of their mean core-joint errors at
    most 4 % of height and none above 10 % -- but for the rigs the skeleton checks refuse (issue 9:
    never a wrong rig with exit 0), each of which must have been a wrong rig (a joint 10 % of height
    or more from the artist's): no false alarm."""
    out = tmp_path / "acc.json"
    accuracy.main(["--variants", "--json", str(out)])
    data = json.loads(out.read_text())
    summary = data["summary"]["all"]
    assert summary["characters"] == 52
    refused = summary["refused_by_checks"]
    assert summary["false_alarms"] == [], {n: refused[n] for n in summary["false_alarms"]}
    assert set(summary["failed_names"]) == set(refused), "only the skeleton checks may refuse one"
    # None: the checks refusing everything would pass the line above (measured: 0 of 52 refused,
    # mean 3.41 %, the largest character mean 8.75 %).
    assert len(refused) == 0, refused
    assert summary["forward_agreed"] == summary["forward_checked"] == 52 - len(refused)
    assert summary["mean"] <= 3.6
    assert summary["max_mean"] <= 9.5, summary["max_mean_name"]


@pytest.mark.shared
def test_the_skeleton_checks_raise_no_false_alarm_on_arms_lowered_80_degrees(shared_dir):
    """The 80-degree copies (hands at the hips, issue 9): every one the checks refuse was a wrong
    rig.  (The 45 and 70-degree copies are covered by the issue-3 test's rigs above.)"""
    assets = variants.variant_assets(common.find_assets(shared_dir), (80,))
    rows, summaries = accuracy.run(assets, "rig")
    summary = summaries["characters"] if "characters" in summaries else next(iter(summaries.values()))
    assert summary["false_alarms"] == [], summary["refused_by_checks"]
    for row in rows:
        if row["status"] != "ok":
            assert "refused_worst_error" in row or "no armpit" in row["error"], row["error"]


def test_degrees_needs_variants():
    with pytest.raises(SystemExit) as exc:
        accuracy.main(["--degrees", "60"])
    assert exc.value.code == 2


def test_holes_benchmark_punches_what_it_says(example_usda):
    from pxr import UsdGeom

    from benchmarks import holes

    def stage_and_faces():
        stage = holes.in_memory_copy(example_usda)
        return stage, sum(len(m.GetFaceVertexCountsAttr().Get()) for m in holes._meshes(stage))

    stage, before = stage_and_faces()
    holes.punch_scattered(stage, np.random.default_rng(0), 0.1, 1.75)
    after = sum(len(m.GetFaceVertexCountsAttr().Get()) for m in holes._meshes(stage))
    assert 0.85 * before < after < 0.95 * before
    stage, before = stage_and_faces()
    cache = UsdGeom.XformCache()
    whole = {tuple(np.round(c, 6)) for m in holes._meshes(stage) for c in holes._face_centroids(m, cache)}
    holes.punch_round(stage, np.random.default_rng(0), 1, 0.05, 1.75)
    left = {tuple(np.round(c, 6)) for m in holes._meshes(stage) for c in holes._face_centroids(m, cache)}
    gone = np.array(sorted(whole - left))
    assert len(gone) > 10 and left < whole
    # One hole: every removed face within a ball of radius 0.05 x 1.75.
    spread = np.linalg.norm(gone[:, None] - gone[None], axis=2).max()
    assert spread <= 2 * 0.05 * 1.75


@pytest.mark.shared
def test_holes_benchmark_runs_and_reports(shared_dir, tmp_path, capsys):
    from benchmarks import holes

    out = tmp_path / "holes.json"
    assert holes.main(["--seeds", "0", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data) == {"scattered 0.005, seed 0", "round 5 x 0.03, seed 0"}
    assert all(len(rows) == 20 for rows in data.values())
    assert "rigged 20/20" in capsys.readouterr().out  # the scattered pinholes rig every character


@pytest.mark.parametrize("turn", [90, 180])
def test_issue_9_shared_characters_turned_about_up_face_the_right_way(shared_dir, tmp_path, turn):
    """Turned away from their file's convention (no --forward), every shared character is rigged
    facing the right way, and its joints (turned back) are where they were."""
    out = tmp_path / "turned.json"
    assert accuracy.main(["--turn", str(turn), "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    summary = data["summary"]["characters"]
    assert data["turn_deg"] == turn
    assert summary["failed"] == 0, summary["failed_names"]
    assert summary["forward_agreed"] == summary["forward_checked"] == 20
    assert summary["mean"] <= 4.0
