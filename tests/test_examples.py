"""The example character in examples/: reproducible, well-formed, and its ground truth is sound."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom  # noqa: E402

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
SCRIPT = EXAMPLES / "make_example.py"
USDA = EXAMPLES / "capsule_hero.usda"
JOINTS = EXAMPLES / "capsule_hero.joints.json"
FILES = (USDA.name, JOINTS.name)
MESHES = ("/CapsuleHero/Geo/Body", "/CapsuleHero/Geo/Head")
ROLES = (
    "hips spine chest neck head l_shoulder r_shoulder l_upperarm r_upperarm l_elbow r_elbow "
    "l_wrist r_wrist l_hip r_hip l_knee r_knee l_ankle r_ankle l_toe r_toe"
).split()


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def stage():
    return Usd.Stage.Open(str(USDA))


@pytest.fixture(scope="module")
def gt():
    return json.loads(JOINTS.read_text())


@pytest.fixture(scope="module")
def meshes(stage):
    """{prim path: (points float64 (n, 3), triangles int64 (m, 3))}"""
    out = {}
    for path in MESHES:
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(path))
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get())
        assert (counts == 3).all(), f"{path}: not all triangles"
        tris = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
        out[path] = (np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64), tris)
    return out


def _winding_number(points, tris, q):
    """Generalised winding number of the closed triangle mesh around q (1 inside, 0 outside)."""
    a, b, c = (points[tris[:, i]] - q for i in range(3))
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la
           + np.einsum("ij,ij->i", c, a) * lb)
    return float(np.arctan2(num, den).sum() / (2.0 * math.pi))


# (a) reproducible -----------------------------------------------------------------------------

def test_regenerating_gives_identical_bytes(tmp_path):
    result = _run("--out", tmp_path)
    assert result.returncode == 0, result.stderr
    for name in FILES:
        assert (tmp_path / name).read_bytes() == (EXAMPLES / name).read_bytes(), (
            f"examples/{name} is not what make_example.py makes: regenerate it"
        )


def test_check_flag(tmp_path):
    for name in FILES:
        shutil.copy(EXAMPLES / name, tmp_path / name)
    ok = _run("--check", "--out", tmp_path)
    assert ok.returncode == 0, ok.stderr
    stale = tmp_path / JOINTS.name
    stale.write_text(stale.read_text().replace('"pose": "A"', '"pose": "T"'))
    bad = _run("--check", "--out", tmp_path)
    assert bad.returncode == 1
    assert JOINTS.name in bad.stderr and USDA.name not in bad.stderr


# (b) the stage --------------------------------------------------------------------------------

def test_stage_metadata_and_prims(stage):
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == "/CapsuleHero"
    assert stage.GetRootLayer().documentation
    mesh_paths = [str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert mesh_paths == list(MESHES)
    for prim in stage.Traverse():
        assert not prim.GetTypeName().startswith("Skel"), prim.GetPath()
        assert not any("Skel" in s for s in prim.GetAppliedSchemas()), prim.GetPath()
        assert not any(a.GetName().startswith("skel:") for a in prim.GetAttributes()), prim.GetPath()
    for path in MESHES:
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(path))
        assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
        assert mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.rightHanded
        assert mesh.GetDoubleSidedAttr().Get() is False


def test_size_and_extents(meshes, stage, gt):
    triangles = sum(len(t) for _, t in meshes.values())
    assert 8_000 <= triangles <= 20_000
    assert USDA.stat().st_size < 3_000_000
    for path, (points, _) in meshes.items():
        extent = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath(path)).GetExtentAttr().Get())
        np.testing.assert_allclose(extent, [points.min(axis=0), points.max(axis=0)], atol=1e-6)
    ys = np.concatenate([p[:, 1] for p, _ in meshes.values()])
    assert abs(ys.min()) < 1e-6, "stands on y = 0"
    assert abs((ys.max() - ys.min()) - gt["height"]) < 1e-4
    assert abs(gt["height"] - 1.75) < 0.01


def test_meshes_closed_and_outward(meshes, stage):
    trimesh = pytest.importorskip("trimesh")
    for path, (points, tris) in meshes.items():
        tm = trimesh.Trimesh(points, tris, process=False)
        assert tm.is_watertight and tm.is_winding_consistent, path
        assert tm.volume > 0, f"{path}: faces wound inward"
        assert tm.body_count == 1, path
        normals = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath(path)).GetNormalsAttr().Get())
        assert (np.einsum("ij,ij->i", normals, tm.vertex_normals) > 0.5).mean() > 0.99, path
    # the head is a separate mesh that overlaps the top of the neck
    body, head = (meshes[p][0] for p in MESHES)
    assert head[:, 1].min() < body[:, 1].max()
    assert np.ptp(head[:, 0]) > 1.2 * np.ptp(body[body[:, 1] > head[:, 1].min(), 0]), "neck narrower than head"


# (c) the ground truth -------------------------------------------------------------------------

def test_every_joint_inside_the_surface(meshes, gt):
    outside = []
    for name, pos in gt["joints"].items():
        q = np.asarray(pos, dtype=np.float64)
        windings = [_winding_number(p, t, q) for p, t in meshes.values()]
        if max(windings) < 0.5:
            outside.append(f"{name} {pos} (winding {[round(w, 3) for w in windings]})")
    assert not outside, "joints outside the surface: " + "; ".join(outside)


def test_ground_truth_format(gt):
    assert gt["source"] == {
        "repo": "usd-autorig", "commit": None, "path": "examples/make_example.py",
        "licence": "Apache-2.0", "author": "usd-autorig",
    }
    assert gt["up_axis"] == "Y" and gt["meters_per_unit"] == 1.0 and gt["forward"] == [0.0, 0.0, 1.0]
    assert gt["pose"] == "A" and gt["exclude"] == {}
    joints, parents = gt["joints"], gt["parents"]
    assert set(parents) == set(joints)
    assert [j for j, p in parents.items() if p is None] == ["Hips"]
    for joint in joints:  # every chain reaches the root
        seen = set()
        while joint is not None:
            assert joint not in seen
            seen.add(joint)
            joint = parents[joint]
    assert sorted(gt["semantic"]) == sorted(ROLES)
    assert set(gt["semantic"].values()) <= set(joints)
    assert set(gt["segment_of"]) <= set(joints) and set(gt["segment_of"].values()) <= set(ROLES)


def test_ground_truth_geometry(gt):
    j = {role: np.asarray(gt["joints"][name]) for role, name in gt["semantic"].items()}
    height = gt["height"]
    for side, sign in (("l", 1.0), ("r", -1.0)):
        for part in ("shoulder", "upperarm", "elbow", "wrist", "hip", "knee", "ankle", "toe"):
            assert sign * j[f"{side}_{part}"][0] > 0, f"{side}_{part} on the wrong side (left = +X)"
        arm = j[f"{side}_wrist"] - j[f"{side}_upperarm"]
        drop = math.degrees(math.atan2(-arm[1], abs(arm[0])))
        assert 30 <= drop <= 40, f"{side} arm {drop:.1f} degrees below horizontal"
        assert j[f"{side}_toe"][2] - j[f"{side}_ankle"][2] > 0.05 * height, "feet point forward (+Z)"
        for upper, lower, ratio in (("upperarm", "elbow", 0.186), ("elbow", "wrist", 0.146),
                                    ("hip", "knee", 0.245), ("knee", "ankle", 0.246)):
            length = np.linalg.norm(j[f"{side}_{upper}"] - j[f"{side}_{lower}"]) / height
            assert abs(length - ratio) < 0.01, (side, upper, lower, length)
    chain = ("hips", "spine", "chest", "neck", "head")
    assert all(j[a][1] < j[b][1] for a, b in zip(chain, chain[1:]))


def test_the_tool_reads_the_frame():
    """The README's first command rigs this file: its reader must find up, forward and left."""
    from usd_autorig.frame import detect_frame
    from usd_autorig.read import open_stage, read_character

    character = read_character(open_stage(str(USDA)))
    frame = detect_frame(character.vertices, character.faces, character.up_axis)
    assert frame.forward @ np.array([0.0, 0.0, 1.0]) > 0.99, frame.describe()
    assert frame.left @ np.array([1.0, 0.0, 0.0]) > 0.99, frame.describe()
    assert "feet" in frame.forward_source and "weak" not in frame.forward_source, frame.describe()
