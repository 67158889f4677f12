"""OUT in Blender: its own USD importer must see one armature with every joint as a bone, every mesh
skinned to it, the bones pointing down their chains, and the same deformation as UsdSkel.

bpy and pxr (usd-core) each bring their own USD libraries and may clash in one process, so Blender
runs in a subprocess (a small script written to tmp_path) and reports JSON; pxr stays here.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

pytestmark = [
    pytest.mark.dcc,
    pytest.mark.skipif(
        importlib.util.find_spec("bpy") is None,
        reason="Blender's bpy module is not installed (pip install 'usd-autorig[dcc]', i.e. bpy==5.0.1 on Python 3.11)",
    ),
]

HEIGHT = 1.75
ELBOW_DEGREES = 75.0
TIMEOUT = 300

BLENDER_SCRIPT = textwrap.dedent(
    '''
    """Import a USD file into an empty Blender scene; dump what the importer made as JSON."""
    import json
    import math
    import sys

    import bpy
    import mathutils

    usd_path, json_path, bend_bone, degrees = sys.argv[-4], sys.argv[-3], sys.argv[-2], float(sys.argv[-1])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.wm.usd_import(filepath=usd_path)


    def mesh_points(arm):
        """Every mesh's evaluated (deformed) vertices, in the armature's space."""
        depsgraph = bpy.context.evaluated_depsgraph_get()
        out = {}
        to_arm = arm.matrix_world.inverted() if arm else mathutils.Matrix.Identity(4)
        for ob in bpy.data.objects:
            if ob.type != "MESH":
                continue
            ev = ob.evaluated_get(depsgraph)
            m = to_arm @ ev.matrix_world
            out[ob.name] = [list(m @ v.co) for v in ev.data.vertices]
        return out


    armatures = [ob for ob in bpy.data.objects if ob.type == "ARMATURE"]
    arm = armatures[0] if len(armatures) == 1 else None
    report = {
        "result": sorted(result),
        "armatures": [
            {
                "name": ob.name,
                "bones": {
                    b.name: {
                        "head": list(b.head_local),
                        "tail": list(b.tail_local),
                        "parent": b.parent.name if b.parent else None,
                        "matrix_local": [list(row) for row in b.matrix_local],
                    }
                    for b in ob.data.bones
                },
            }
            for ob in armatures
        ],
        "meshes": {
            ob.name: {
                "vertex_groups": [g.name for g in ob.vertex_groups],
                "armature_modifiers": [m.object.name if m.object else None for m in ob.modifiers if m.type == "ARMATURE"],
                "vertex_count": len(ob.data.vertices),
            }
            for ob in bpy.data.objects
            if ob.type == "MESH"
        },
    }
    if arm is not None:
        report["rest"] = mesh_points(arm)
        pose_bone = arm.pose.bones.get(bend_bone)
        if pose_bone is not None:
            pose_bone.rotation_mode = "QUATERNION"
            # About the bone's own X axis: Blender's bone frame is the joint frame (Y along the bone).
            pose_bone.rotation_quaternion = mathutils.Quaternion((1.0, 0.0, 0.0), math.radians(degrees))
            bpy.context.view_layer.update()
            report["posed"] = mesh_points(arm)
    with open(json_path, "w") as f:
        json.dump(report, f)
    '''
)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "usd_autorig.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=TIMEOUT)


def run_blender(tmp_path: Path, usd: Path, bend_bone="LeftForeArm", degrees=ELBOW_DEGREES) -> dict:
    script = tmp_path / "blender_dump.py"
    script.write_text(BLENDER_SCRIPT)
    out = tmp_path / f"{usd.stem}.blender.json"
    proc = subprocess.run([sys.executable, str(script), str(usd), str(out), bend_bone, str(degrees)],
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, f"Blender script failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    return json.loads(out.read_text())


@pytest.fixture(scope="module", params=["layer", "flatten"])
def rigged(request, example_usda, tmp_path_factory):
    """(OUT, Blender's report) for OUT as a layer over IN (.usda) and flattened (.usdc)."""
    directory = tmp_path_factory.mktemp(f"blender_{request.param}")
    src = directory / example_usda.name
    shutil.copyfile(example_usda, src)
    if request.param == "layer":
        out = directory / "rigged.usda"
        proc = run_cli(src, out)
    else:
        out = directory / "rigged_flat.usdc"
        proc = run_cli(src, out, "--flatten")
    assert proc.returncode == 0, proc.stderr
    return out, run_blender(directory, out)


def _open(path: Path) -> Usd.Stage:
    layer = Sdf.Layer.Find(str(path))
    if layer is not None:
        layer.Reload(True)
    return Usd.Stage.Open(str(path))


def _skeleton(stage) -> UsdSkel.Skeleton:
    prims = [p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    assert len(prims) == 1
    return UsdSkel.Skeleton(prims[0])


def _joint_positions(skel: UsdSkel.Skeleton) -> dict[str, np.ndarray]:
    names = list(skel.GetJointNamesAttr().Get())
    return {n: np.array(m)[3, :3] for n, m in zip(names, skel.GetBindTransformsAttr().Get())}


def _usd_meshes(stage) -> dict[str, Usd.Prim]:
    return {p.GetName(): p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)}


def test_import_finished_with_one_armature(rigged):
    _, report = rigged
    assert report["result"] == ["FINISHED"]
    assert len(report["armatures"]) == 1, [a["name"] for a in report["armatures"]]


def test_every_joint_is_a_bone_with_its_parent(rigged):
    out, report = rigged
    stage = _open(out)  # kept alive: a prim of a collected stage is invalid
    skel = _skeleton(stage)
    names = list(skel.GetJointNamesAttr().Get())
    paths = list(skel.GetJointsAttr().Get())
    bones = report["armatures"][0]["bones"]
    assert set(names) <= set(bones), f"joints missing as bones: {sorted(set(names) - set(bones))}"
    for name, path in zip(names, paths):
        parent = Sdf.Path(path).GetParentPath()
        expected = None if parent.isEmpty or str(parent) == "." else parent.name
        assert bones[name]["parent"] == expected, name


def test_every_mesh_is_skinned_to_the_armature(rigged):
    out, report = rigged
    arm = report["armatures"][0]
    stage = _open(out)
    usd_meshes = _usd_meshes(stage)
    assert set(usd_meshes) <= set(report["meshes"]), f"meshes not imported: {sorted(set(usd_meshes) - set(report['meshes']))}"
    for name, mesh in report["meshes"].items():
        assert mesh["vertex_groups"], f"{name} has no vertex groups"
        assert set(mesh["vertex_groups"]) <= set(arm["bones"]), f"{name}: groups that are no bone"
        assert mesh["armature_modifiers"] == [arm["name"]], f"{name}: armature modifiers {mesh['armature_modifiers']}"
        prim = usd_meshes[name]
        assert mesh["vertex_count"] == len(UsdGeom.Mesh(prim).GetPointsAttr().Get())


def test_bones_sit_on_the_joints_and_point_down_the_chain(rigged):
    out, report = rigged
    stage = _open(out)
    joints = _joint_positions(_skeleton(stage))
    bones = report["armatures"][0]["bones"]
    for name, position in joints.items():
        np.testing.assert_allclose(bones[name]["head"], position, atol=1e-5 * HEIGHT, err_msg=name)
    for bone, child in (("LeftForeArm", "LeftHand"), ("RightForeArm", "RightHand"), ("LeftLeg", "LeftFoot"),
                        ("RightLeg", "RightFoot"), ("Spine", "Spine1"), ("Neck", "Head")):
        direction = np.subtract(bones[bone]["tail"], bones[bone]["head"])
        expected = joints[child] - joints[bone]
        cos = direction @ expected / (np.linalg.norm(direction) * np.linalg.norm(expected))
        assert cos > 0.9, f"{bone} points {cos:.3f} (cosine) away from {child}"


def test_bone_frames_are_the_joint_frames(rigged):
    # Blender's bone matrix (column vectors) is the transpose of the UsdSkel joint matrix (row vectors).
    out, report = rigged
    stage = _open(out)
    skel = _skeleton(stage)
    bones = report["armatures"][0]["bones"]
    for name, matrix in zip(skel.GetJointNamesAttr().Get(), skel.GetBindTransformsAttr().Get()):
        np.testing.assert_allclose(np.array(bones[name]["matrix_local"]), np.array(matrix).T, atol=1e-4, err_msg=name)


def test_rest_pose_in_blender_is_the_mesh(rigged):
    out, report = rigged
    stage = _open(out)
    cache = UsdGeom.XformCache()
    skel_world = np.array(cache.GetLocalToWorldTransform(_skeleton(stage).GetPrim()))
    to_skel = np.linalg.inv(skel_world)
    for name, prim in _usd_meshes(stage).items():
        points = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(), dtype=np.float64)
        m = np.array(cache.GetLocalToWorldTransform(prim)) @ to_skel
        expected = points @ m[:3, :3] + m[3, :3]
        got = np.asarray(report["rest"][name])
        assert np.abs(got - expected).max() < 1e-4 * HEIGHT, f"{name} sits elsewhere in Blender"


def test_bent_elbow_deforms_alike_in_blender_and_usdskel(rigged):
    out, report = rigged
    stage = _open(out)
    skel = _skeleton(stage)
    names = list(skel.GetJointNamesAttr().Get())
    j = names.index("LeftForeArm")
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        rest = [Gf.Matrix4d(m) for m in skel.GetRestTransformsAttr().Get()]
        rest[j] = Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(1, 0, 0), ELBOW_DEGREES)) * rest[j]
        skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray(rest))
    tc = Usd.TimeCode.Default()
    cache = UsdSkel.Cache()
    root = UsdSkel.Root.Find(skel.GetPrim())
    cache.Populate(root, Usd.TraverseInstanceProxies())
    xforms = cache.GetSkelQuery(skel).ComputeSkinningTransforms(tc)
    moved_somewhere = False
    for name, prim in _usd_meshes(stage).items():
        points = UsdGeom.Mesh(prim).GetPointsAttr().Get()
        work = Vt.Vec3fArray(points)
        assert cache.GetSkinningQuery(prim).ComputeSkinnedPoints(xforms, work, tc)
        usdskel = np.asarray(work, dtype=np.float64)  # skeleton space = Blender's armature space
        blender = np.asarray(report["posed"][name])
        gap = np.linalg.norm(blender - usdskel, axis=1).max()
        assert gap < 1e-4 * HEIGHT, f"{name}: Blender and UsdSkel disagree by {gap / HEIGHT:.2e} of the height"
        moved_somewhere |= np.linalg.norm(usdskel - np.asarray(points, dtype=np.float64), axis=1).max() > 0.05 * HEIGHT
    assert moved_somewhere, "the elbow bend moved nothing"
