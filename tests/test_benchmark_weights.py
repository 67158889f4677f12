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
