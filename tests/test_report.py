"""``--report FILE.json``: what a run did, as a batch reads it -- also for a refused input."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from usd_autorig import report

TIMEOUT = 300
STAGES = ("read", "frame", "ray scene", "silhouette and body map", "slices and joints", "weights", "write")


def run_cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usd_autorig.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=TIMEOUT)


@pytest.fixture(scope="module")
def rigged(tmp_path_factory, example_usda):
    directory = tmp_path_factory.mktemp("report")
    src = directory / example_usda.name
    shutil.copyfile(example_usda, src)
    out, rep, png = directory / "rig.usda", directory / "rig.json", directory / "rig.png"
    proc = run_cli(src, out, "--report", rep, "--preview", png)
    assert proc.returncode == 0, proc.stderr
    return src, out, json.loads(rep.read_text()), png


def test_report_says_what_was_rigged_from_what(rigged):
    src, out, data, png = rigged
    assert data["result"] == "rigged" and data["exit_code"] == 0 and data["reason"] is None
    assert data["input"] == str(src.resolve()) and data["output"] == str(out.resolve())
    assert data["input_sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
    assert data["preview"] == str(png.resolve())
    assert data["versions"]["pxr"] == ".".join(map(str, Usd.GetVersion()))
    assert data["versions"]["usd_autorig"] and data["versions"]["numpy"] == np.__version__
    assert len(data["characters"]) == 1


def test_report_has_every_stage_timing(rigged):
    _, _, data, _ = rigged
    timings = data["characters"][0]["timings"]
    assert set(STAGES) <= set(timings)
    assert all(t >= 0 for t in timings.values())
    assert sum(timings.values()) <= data["seconds"]


def test_report_joints_are_the_written_skeleton(rigged):
    _, out, data, _ = rigged
    character = data["characters"][0]
    layer = Sdf.Layer.Find(str(out))
    if layer is not None:
        layer.Reload(True)
    stage = Usd.Stage.Open(str(out))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(character["skeleton"]))
    names = list(skel.GetJointNamesAttr().Get())
    assert [j["name"] for j in character["joints"]] == names
    world = np.array(UsdGeom.XformCache().GetLocalToWorldTransform(skel.GetPrim()))
    for joint, bind in zip(character["joints"], skel.GetBindTransformsAttr().Get()):
        expected = (np.array(bind) @ world)[3, :3]
        np.testing.assert_allclose(joint["position"], expected, atol=1e-6, err_msg=joint["name"])


def test_report_frame_says_how_it_was_decided(rigged):
    _, _, data, _ = rigged
    frame = data["characters"][0]["frame"]
    assert frame["up_source"].startswith("stage upAxis")
    assert frame["forward_source"]
    np.testing.assert_allclose(np.linalg.norm(frame["up"]), 1.0, atol=1e-9)
    assert frame["height"] > 0


def test_report_weights_summary_matches_the_written_weights(rigged):
    _, out, data, _ = rigged
    summary = data["characters"][0]["weights"]
    stage = Usd.Stage.Open(str(out))
    total, unweighted, used = 0, 0, set()
    names = None
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            binding = UsdSkel.BindingAPI(prim)
            w = np.asarray(binding.GetJointWeightsAttr().Get()).reshape(-1, 4)
            idx = np.asarray(binding.GetJointIndicesAttr().Get()).reshape(-1, 4)
            total += len(w)
            unweighted += int((w.sum(axis=1) <= 0).sum())
            used |= set(idx[w > 0].tolist())
        if prim.IsA(UsdSkel.Skeleton):
            names = list(UsdSkel.Skeleton(prim).GetJointNamesAttr().Get())
    assert summary["vertices"] == total
    assert sum(summary["influences_per_vertex"].values()) == total
    assert summary["unweighted_vertices"] == unweighted
    assert set(summary["joints_with_weight"]) == {names[j] for j in used}
    assert set(summary["joints_with_weight"]) | set(summary["joints_without_weight"]) == set(names)


def test_a_refused_input_gets_a_report_with_its_reason(tmp_path):
    bad = tmp_path / "broken.usda"
    bad.write_text("#usda 1.0\ndef Mesh \"M\" {\n  point3f[] points = [(0,0\n")
    rep = tmp_path / "broken.json"
    proc = run_cli(bad, tmp_path / "out.usda", "--report", rep)
    assert proc.returncode == 3
    data = json.loads(rep.read_text())
    assert data["result"] == "rejected" and data["exit_code"] == 3
    assert data["reason"] in proc.stderr and "broken.usda" in data["reason"]
    assert data["characters"] == [] and data["confidence"] is None
    assert data["input_sha256"] == hashlib.sha256(bad.read_bytes()).hexdigest()
    assert not (tmp_path / "out.usda").exists()


def test_an_unwritable_report_path_is_refused_before_any_work(tmp_path, example_usda):
    proc = run_cli(example_usda, tmp_path / "out.usda", "--report", tmp_path / "nowhere" / "r.json")
    assert proc.returncode == 2 and "--report" in proc.stderr
    assert not (tmp_path / "out.usda").exists()
    proc = run_cli(example_usda, tmp_path / "out.usda", "--report", tmp_path / "r.txt")
    assert proc.returncode == 2 and ".json" in proc.stderr


def test_report_json_has_no_nan_and_round_trips():
    # A measure that came out NaN is written as null: strict JSON readers refuse NaN.
    assert report._jsonable({"a": float("nan"), "b": np.float32(1.5), "c": (np.int64(2), None)}) == \
        {"a": None, "b": 1.5, "c": [2, None]}
