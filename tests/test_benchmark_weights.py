"""benchmarks/weights.py: segment merging, gross-error table, scoring; one small character end to end.

The ``shared`` tests need ``../shared/assets`` (the ``shared_assets`` fixture skips without it).
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import common
from benchmarks import weights as W
from usd_autorig import template


def test_every_template_joint_has_a_role():
    assert {W.our_joint_role(n) for n in template.JOINT_NAMES} <= set(W.ROLES)
    assert W.our_joint_role("mixamorig:LeftHand_End") == "l_wrist"


def test_absent_roles_merge_into_parents_and_an_absent_root_up_the_trunk():
    present = {"spine", "neck", "head", "l_upperarm", "l_elbow", "r_upperarm", "l_hip", "r_hip"}
    m = W.merge_map(present)
    assert m["hips"] == "spine" and m["chest"] == "spine"  # root absent: up the trunk
    assert m["l_shoulder"] == "spine" and m["l_wrist"] == "l_elbow" and m["r_elbow"] == "r_upperarm"
    assert m["l_toe"] == "l_hip"
    assert all(m[r] == r for r in present)


def test_gross_is_another_body_part_and_not_adjacent():
    present = set(W.ROLES) - {"l_shoulder", "r_shoulder"}
    m = W.merge_map(present)
    segs = tuple(r for r in W.ROLES if r in present)
    g, i = W.gross_table(segs, m), {s: k for k, s in enumerate(segs)}
    assert g[i["l_wrist"], i["r_wrist"]] and g[i["l_hip"], i["r_hip"]] and g[i["l_elbow"], i["l_knee"]]
    assert g[i["head"], i["spine"]] and g[i["l_upperarm"], i["hips"]]
    assert not g[i["l_upperarm"], i["chest"]]  # adjacent once l_shoulder is merged into chest
    assert not g[i["l_hip"], i["hips"]] and not g[i["neck"], i["chest"]]
    assert not g[i["l_upperarm"], i["l_wrist"]] and not g[i["hips"], i["chest"]]  # same body part
    assert (g == g.T).all() and not g.diagonal().any()


def test_segment_weights_sum_and_renormalise():
    idx = np.array([[0, 1, 2], [2, 0, 0], [3, 0, 0]])
    w = np.array([[0.5, 0.3, 0.2], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    s = W.segment_weights(idx, w, [0, 0, 1, -1], 2)  # joint 3 has no segment
    np.testing.assert_allclose(s[:2], [[0.8, 0.2], [0.0, 1.0]])
    assert np.isnan(s[2]).all()  # nothing left: unscored, not zero


def test_score_identical_mirrored_and_nan_rows():
    segs = ("hips", "l_hip", "r_hip")
    g = W.gross_table(segs, W.merge_map(segs))
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.6, 0.4, 0.0], [np.nan] * 3])
    same = W.score(a, a, g)
    assert (same["overlap"], same["dominant"], same["gross"], same["scored_vertices"]) == (1.0, 1.0, 0.0, 3)
    mirrored = W.score(a[:, [0, 2, 1]], a, g)
    assert mirrored["gross"] == pytest.approx(2 / 3) and mirrored["overlap"] == pytest.approx(0.6 / 3)


@pytest.mark.shared
@pytest.mark.parametrize("name", ["RiggedFigure", "KayKit_Rogue"])  # one mesh; 7 prims matched by path
def test_one_character_end_to_end(shared_assets, name):
    asset = common.find_asset(shared_assets, name)
    row = W.evaluate(asset)
    assert row["status"] == "ok", row.get("error")
    assert row["scored_vertices"] == row["vertices"] and not row["parts_without_truth"]
    assert not row["truth_prims_not_rigged"]
    assert 0.3 < row["overlap"] <= 1.0 and 0.3 < row["dominant"] <= 1.0 and 0.0 <= row["gross"] < 0.2


# ------------------------------------------------------------------------- issue 12's scorer

from benchmarks import weights_score as S  # noqa: E402


def test_coarse_fallback_goes_up_to_a_segment_both_rigs_have():
    chibi = {"torso", "head", "l_upperarm", "r_upperarm", "l_thigh", "r_thigh"}
    m = S.fallback(set(S.SEGMENTS), chibi)
    assert m["l_hand"] == m["l_forearm"] == "l_upperarm" and m["r_foot"] == "r_thigh"
    assert all(m[s] == s for s in chibi)
    assert S.COARSE["l_shoulder"] == "l_upperarm" and S.COARSE["neck"] == "head" and S.COARSE["l_toe"] == "l_foot"


def _two_bone_rig():
    # Hips at the origin, a left thigh joint below it on +x; y up, z forward.
    names = ("hips", "thigh", "knee")
    return S.RigSide(names, np.array([-1, 0, 1]), np.array([[0, 1, 0], [0.1, 0.9, 0], [0.1, 0.5, 0]], float),
                     ("hips", "l_hip", "l_knee"), {"hips": 0, "l_hip": 1, "l_knee": 2})


def test_coarse_agreement_is_area_weighted_on_the_dominant_bone():
    rig = _two_bone_rig()
    verts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    area = S.vertex_areas(verts, faces)
    np.testing.assert_allclose(area.sum(), 1.0)  # two right triangles of area 1/2
    idx = np.array([[0, 1]] * 4)
    art_w = np.array([[0.6, 0.4]] * 4)
    ours_w = art_w.copy()
    ours_w[1] = [0.3, 0.7]  # vertex 1 (area 1/6) dominated by the thigh instead of the hips
    scored = np.ones(4, bool)
    same = S.coarse_agreement(rig, idx, art_w, rig, idx, art_w, area, scored)["coarse"]
    off = S.coarse_agreement(rig, idx, ours_w, rig, idx, art_w, area, scored)["coarse"]
    assert same == 1.0 and off == pytest.approx(1 - area[1])


def test_identical_rigs_deform_alike_and_a_torn_seam_is_measured():
    hips_thigh = _two_bone_rig()
    rig = S.RigSide(hips_thigh.names, hips_thigh.parents, hips_thigh.positions * [-1, 1, 1],
                    ("hips", "r_hip", "r_knee"), {"hips": 0, "r_hip": 1, "r_knee": 2})
    # Two triangles of two shells meeting along an edge on the right thigh (x = -0.1, y 0.6..0.8).
    verts = np.array([[-0.1, 0.6, 0], [-0.1, 0.8, 0], [-0.15, 0.7, 0.05],
                      [-0.1, 0.6, 0], [-0.1, 0.8, 0], [-0.05, 0.7, 0.05]])
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    touch = S.touching_pairs(verts, faces, np.array([0, 0, 0, 1, 1, 1]), 1.0)
    assert len(touch[0]) >= 4
    idx = np.array([[1, 0]] * 6)
    w = np.array([[1.0, 0.0]] * 6)
    up, fwd, scored = np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), np.ones(6, bool)
    d = S.deformation(verts, faces, 1.0, up, fwd, rig, idx, w, rig, idx, w, scored, touch)
    assert d["poses"] == ["right knee 90", "right hip flexed 45"]  # the others need joints this rig lacks
    assert d["deform_mean"] == pytest.approx(0, abs=1e-12) and d["seam_gap"] == pytest.approx(0, abs=1e-9)
    torn = w.copy()
    torn[3:] = [0.0, 1.0]  # the second shell on the hips: the flexed hip pulls the first off it
    d = S.deformation(verts, faces, 1.0, up, fwd, rig, idx, torn, rig, idx, w, scored, touch)
    assert d["seam_gap"] > 5 and d["artist_seam_gap"] == pytest.approx(0, abs=1e-9)  # % of height
    assert d["kept_seam_gap"] == pytest.approx(d["seam_gap"])  # the artist keeps that seam: it counts
    assert d["deform_mean"] > 1
    # Both rigs tear it (two limbs that touch at rest): the literal gap counts it, the kept one not.
    d = S.deformation(verts, faces, 1.0, up, fwd, rig, idx, torn, rig, idx, torn, scored, touch)
    assert d["seam_gap"] > 5 and d["kept_seam_gap"] == pytest.approx(0, abs=1e-9)


def test_a_foot_hung_from_the_root_moves_with_the_knee_by_body_part():
    """An IK rig hangs the foot from the root: the literal pose leaves it behind, the pose by body
    part turns it with the knee."""
    names = ("root", "thigh", "knee", "foot")
    rig = S.RigSide(names, np.array([-1, 0, 1, 0]), np.array([[0, 1, 0], [0.1, 0.9, 0], [0.1, 0.5, 0], [0.1, 0.1, 0]], float),
                    ("hips", "l_hip", "l_knee", "l_ankle"), {"hips": 0, "l_hip": 1, "l_knee": 2, "l_ankle": 3})
    idx, w = np.array([[3], [2]]), np.array([[1.0], [1.0]])  # a foot vertex, a shin vertex
    np.testing.assert_allclose(S.moved_share(rig, "l_knee", idx, w), [0.0, 1.0])
    np.testing.assert_allclose(S.moved_share_by_role(rig, "l_knee", idx, w), [1.0, 1.0])
    np.testing.assert_allclose(S.moved_share_by_role(rig, "l_hip", idx, w), [1.0, 1.0])
    np.testing.assert_allclose(S.moved_share_by_role(rig, "l_elbow", idx, w), [0.0, 0.0])


def test_deformation_split_tells_the_weights_from_the_joints():
    """The same weights on a knee moved down: the error is the joints' alone; the same knee with the
    shin's weights on the thigh: the weights' alone (benchmarks/weights.deformation_split)."""
    left = _two_bone_rig()  # on the right side: the scorer bends the right knee
    artist = S.RigSide(left.names, left.parents, left.positions * [-1, 1, 1], ("hips", "r_hip", "r_knee"),
                       {"hips": 0, "r_hip": 1, "r_knee": 2})
    low_knee = S.RigSide(artist.names, artist.parents, artist.positions - [[0, 0, 0], [0, 0, 0], [0, 0.1, 0]],
                         artist.joint_role, artist.role_joint)
    verts = np.array([[-0.1, 0.3, 0.0], [-0.1, 0.2, 0.0]])  # two shin points
    idx, w = np.array([[2], [2]]), np.array([[1.0], [1.0]])
    up, fwd, scored = np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), np.ones(2, bool)
    joints = W.deformation_split(verts, 1.0, up, fwd, low_knee, idx, w, artist, idx, w, scored)
    assert joints["deform_joints"] > 1 and joints["deform_weights"] == pytest.approx(0, abs=1e-12)
    thigh = np.array([[1], [1]])
    weights = W.deformation_split(verts, 1.0, up, fwd, artist, thigh, w, artist, idx, w, scored)
    assert weights["deform_weights"] > 1 and weights["deform_joints"] == pytest.approx(0, abs=1e-12)
