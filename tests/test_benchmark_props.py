"""benchmarks/props.py: the shared characters with props added, each rigged right or refused."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import common, props


@pytest.mark.shared
def test_a_prop_is_added_where_it_is_placed_and_the_original_is_untouched(shared_assets, tmp_path):
    from pxr import Usd, UsdGeom

    asset = common.find_asset(shared_assets, "CesiumMan")
    before = asset.usda.read_bytes()
    copy = props.make_copy(asset, "shield", tmp_path)
    assert asset.usda.read_bytes() == before
    stage = Usd.Stage.Open(str(copy.usda))
    shield = stage.GetDefaultPrim().GetChild("Prop_shield0")
    points = np.array(UsdGeom.Mesh(shield).GetPointsAttr().Get())
    world = np.c_[points, np.ones(len(points))] @ np.array(UsdGeom.XformCache().GetLocalToWorldTransform(shield))
    joints = asset.joints()
    forearm = 0.5 * (common.role_position(joints, "l_elbow") + common.role_position(joints, "l_wrist"))
    # In front of the left forearm, strapped to it.
    offset = (world[:, :3].mean(axis=0) - forearm) / joints["height"]
    assert np.linalg.norm(offset) < 0.1
    assert offset @ common.forward_vector(joints) > 0.05
    # A prop placed by joints a character lacks is skipped.
    assert props.make_copy(common.find_asset(shared_assets, "KenneyMini_male-a"), "sword", tmp_path) is None


def test_verdicts():
    assert props.verdict({"status": "ok", "mean": 3.0}) == "right"
    assert props.verdict({"status": "ok", "mean": 12.0}) == "WRONG"
    assert props.verdict({"status": "failed", "mean": float("nan")}) == "refused"


@pytest.mark.shared
def test_a_base_and_a_halo_leave_the_rig_as_it_was(shared_assets, capsys):
    assert props.main(["CesiumMan", "RobotExpressive", "--props", "plinth", "halo"]) == 0
    out = capsys.readouterr().out
    assert "all: 4 right, 0 refused, 0 wrong with exit 0 (of 4)" in out
