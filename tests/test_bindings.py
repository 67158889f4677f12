"""``usdautorig IN OUT --skin-only``: the meshes bound to the Skeleton already on IN, the Skeleton kept
exactly (usd_autorig.given reads it, usd_autorig.bindings writes only the bindings)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel

from benchmarks import common
from benchmarks.given_skeleton import write_stage_with_skeleton
from usd_autorig.write import rest_pose_error, validate


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "usd_autorig.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def given(example_usda, example_joints, tmp_path_factory):
    """The example character carrying a rigger's skeleton (the example's joints, identity
    orientations, no weights), bound with --skin-only --max-influences 3."""
    d = tmp_path_factory.mktemp("skin_only")
    src = write_stage_with_skeleton(example_usda, json.loads(example_joints.read_text()), d / "in.usda")
    out = d / "out.usda"
    proc = run_cli(src, out, "--skin-only", "--max-influences", "3")
    return src, out, proc


def skeleton_of(path):
    stage = Usd.Stage.Open(str(path))
    skel = next(UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    return stage, skel


def test_skin_only_keeps_the_skeleton_exactly(given):
    src, out, proc = given
    assert proc.returncode == 0, proc.stderr
    _, before = skeleton_of(src)
    after_stage, after = skeleton_of(out)
    assert after.GetPath() == before.GetPath()
    for attr in ("GetJointsAttr", "GetJointNamesAttr", "GetBindTransformsAttr", "GetRestTransformsAttr"):
        assert list(getattr(after, attr)().Get()) == list(getattr(before, attr)().Get()), attr
    # OUT authors nothing on the Skeleton prim: it is IN's, untouched.
    assert after_stage.GetRootLayer().GetPrimAtPath(after.GetPath()) is None
    assert len([p for p in after_stage.Traverse() if p.IsA(UsdSkel.Skeleton)]) == 1


def test_skin_only_binds_every_mesh_sorted_normalised_and_limited(given):
    _, out, proc = given
    assert proc.returncode == 0, proc.stderr
    assert validate(str(out)) == []
    assert rest_pose_error(str(out)) < 1e-4
    stage, skel = skeleton_of(out)
    joints = len(skel.GetJointsAttr().Get())
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert meshes
    for prim in meshes:
        binding = UsdSkel.BindingAPI(prim)
        assert binding.GetSkeletonRel().GetTargets() == [skel.GetPath()]
        idx, w = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
        assert idx.GetElementSize() == 3 and w.GetElementSize() == 3
        i = np.asarray(idx.Get()).reshape(-1, 3)
        v = np.asarray(w.Get()).reshape(-1, 3)
        assert len(i) == len(UsdGeom.Mesh(prim).GetPointsAttr().Get())
        assert i.min() >= 0 and i.max() < joints
        np.testing.assert_allclose(v.sum(axis=1), 1.0, atol=1e-5)
        assert np.all(np.diff(v, axis=1) <= 1e-7), "influences not sorted"


def test_skin_only_without_a_skeleton_is_refused(example_usda, tmp_path):
    proc = run_cli(example_usda, tmp_path / "out.usda", "--skin-only")
    assert proc.returncode == 3
    assert "Skeleton" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out.usda").exists()


def test_max_influences_must_be_positive(example_usda, tmp_path):
    proc = run_cli(example_usda, tmp_path / "out.usda", "--max-influences", "0")
    assert proc.returncode == 2 and "--max-influences" in proc.stderr


@pytest.mark.shared
def test_skin_only_weights_beat_blender_bone_heat(shared_assets):
    """Issue 12: on a character carrying its artist's skeleton, the coarse agreement is above
    Blender's automatic weights on the same skeletons (83.3 %)."""
    from benchmarks import weights as W

    row = W.evaluate(common.find_asset(shared_assets, "KayKit_Rogue"), "heat-rigger", skin_only=True)
    assert row["status"] == "ok", row.get("error")
    assert row["coarse"] > 0.833 and row["unweighted"] == 0


def test_skin_only_refuses_to_overwrite_a_layer_the_input_uses(example_usda, example_joints, tmp_path):
    """--skin-only writes OUT through the same input guards as a full rig: OUT may not be a layer
    IN is composed of (it would change IN)."""
    import hashlib

    base = write_stage_with_skeleton(example_usda, json.loads(example_joints.read_text()), tmp_path / "base.usda")
    top = Usd.Stage.CreateNew(str(tmp_path / "top.usda"))
    top.GetRootLayer().subLayerPaths.append("./base.usda")
    top.GetRootLayer().Save()
    before = hashlib.sha256(open(base, "rb").read()).hexdigest()
    proc = run_cli(tmp_path / "top.usda", base, "--skin-only", "--flatten")
    assert proc.returncode == 2, proc.stderr
    assert "depends on" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert hashlib.sha256(open(base, "rb").read()).hexdigest() == before
