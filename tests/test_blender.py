"""OUT in Blender: its own USD importer must see one armature with every joint as a bone, every mesh
skinned to it, the bones pointing down their chains, and the same deformation as UsdSkel.  Then the
rig must survive Blender's glTF and FBX round trips (export, re-import): the same bones with the
same parents at the same places, the same vertex groups, and the same deformation of a posed elbow.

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
from scipy.spatial import cKDTree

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
ROUNDTRIP_DEGREES = 90.0
# Shared characters the round trip runs on in CI: a glTF-born man, a chibi in armour with a cape,
# a realistic woman in a T-pose.
ROUNDTRIP_SHARED = ("CesiumMan", "KayKit_Knight", "Quaternius_Female_Casual")
# Positions survive both formats within this fraction of the height (float32 in both files).
ROUNDTRIP_TOLERANCE = 1e-4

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


ROUNDTRIP_SCRIPT = '''
"""Import USD; export glTF and FBX; re-import each; pose the left elbow alike in all; dump JSON."""
import json
import math
import os
import sys

import bpy
import mathutils

usd_path, json_path, work_dir, bend_bone, degrees = sys.argv[-5:]
degrees = float(degrees)


def only_armature():
    arms = [ob for ob in bpy.data.objects if ob.type == "ARMATURE"]
    return arms[0] if len(arms) == 1 else None


def meshes(arm):
    depsgraph = bpy.context.evaluated_depsgraph_get()
    out = {}
    for ob in bpy.data.objects:
        if ob.type != "MESH":
            continue
        ev = ob.evaluated_get(depsgraph)
        m = ev.matrix_world
        out[ob.name] = [list(m @ v.co) for v in ev.data.vertices]
    return out


def dump(arm, pivot, axis):
    bones = {b.name: {"head": list(arm.matrix_world @ b.head_local), "parent": b.parent.name if b.parent else None}
             for b in arm.data.bones}
    # The groups that weigh something: a glTF skin lists every joint, weighted here or not.
    groups = {ob.name: sorted({ob.vertex_groups[g.group].name for v in ob.data.vertices for g in v.groups
                               if g.weight > 0})
              for ob in bpy.data.objects if ob.type == "MESH" and ob.vertex_groups}
    rest = meshes(arm)
    pb = arm.pose.bones[bend_bone]
    # The same rotation in the world about the same pivot in every client: a re-import may roll
    # the bone differently (glTF's bone heuristics), which must not change the test.
    turn = (mathutils.Matrix.Translation(pivot) @ mathutils.Matrix.Rotation(math.radians(degrees), 4, axis)
            @ mathutils.Matrix.Translation(-pivot))
    pb.matrix = arm.matrix_world.inverted() @ turn @ arm.matrix_world @ pb.bone.matrix_local
    bpy.context.view_layer.update()
    posed = meshes(arm)
    return {"bones": bones, "vertex_groups": groups, "rest": rest, "posed": posed}


bpy.ops.wm.read_factory_settings(use_empty=True)
result = {"usd_import": sorted(bpy.ops.wm.usd_import(filepath=usd_path))}
arm = only_armature()
bone = arm.data.bones[bend_bone]
world = arm.matrix_world
pivot = world @ bone.head_local
axis = (world.to_3x3() @ bone.matrix_local.to_3x3().col[0]).normalized()
glb = os.path.join(work_dir, "roundtrip.glb")
fbx = os.path.join(work_dir, "roundtrip.fbx")
result["gltf_export"] = sorted(bpy.ops.export_scene.gltf(filepath=glb, export_format="GLB", export_skins=True,
                                                          export_animations=False))
result["fbx_export"] = sorted(bpy.ops.export_scene.fbx(filepath=fbx, add_leaf_bones=False, bake_anim=False))
result["usd"] = dump(arm, pivot, axis)
for key, path, importer in (("gltf", glb, lambda p: bpy.ops.import_scene.gltf(filepath=p)),
                            ("fbx", fbx, lambda p: bpy.ops.import_scene.fbx(filepath=p))):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result[f"{key}_import"] = sorted(importer(path))
    arm = only_armature()
    result[key] = dump(arm, pivot, axis) if arm is not None else None
with open(json_path, "w") as f:
    json.dump(result, f)
'''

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


# ----------------------------------------------------------------------------------------------
# glTF and FBX round trips through Blender


@pytest.fixture(scope="module", params=["example", *ROUNDTRIP_SHARED])
def roundtrip(request, example_usda, tmp_path_factory):
    """Blender's dump of the USD import and of the glTF and FBX re-imports, each posed alike."""
    name = request.param
    if name == "example":
        source = example_usda
    else:
        source = request.getfixturevalue("shared_assets") / f"{name}.usda"
    directory = tmp_path_factory.mktemp(f"roundtrip_{name}")
    src = directory / source.name
    shutil.copyfile(source, src)
    out = directory / "rigged.usda"
    proc = run_cli(src, out)
    assert proc.returncode == 0, proc.stderr
    script = directory / "roundtrip.py"
    script.write_text(ROUNDTRIP_SCRIPT)
    dump = directory / "roundtrip.json"
    proc = subprocess.run([sys.executable, str(script), str(out), str(dump), str(directory), "LeftForeArm",
                           str(ROUNDTRIP_DEGREES)], capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, f"Blender round trip failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    return name, json.loads(dump.read_text())


def _height(client: dict) -> float:
    z = np.concatenate([np.asarray(points)[:, 2] for points in client["rest"].values()])
    return float(z.max() - z.min())


def test_roundtrip_exports_and_imports_finish(roundtrip):
    _, dump = roundtrip
    for step in ("usd_import", "gltf_export", "fbx_export", "gltf_import", "fbx_import"):
        assert dump[step] == ["FINISHED"], step
    assert dump["gltf"] is not None and dump["fbx"] is not None, "a re-import made no single armature"


@pytest.mark.parametrize("client", ["gltf", "fbx"])
def test_roundtrip_keeps_the_bones(roundtrip, client):
    name, dump = roundtrip
    usd, other = dump["usd"]["bones"], dump[client]["bones"]
    assert set(other) == set(usd), f"{name} via {client}: bones {sorted(set(other) ^ set(usd))} differ"
    height = _height(dump["usd"])
    for bone, data in usd.items():
        assert other[bone]["parent"] == data["parent"], f"{name} via {client}: {bone}'s parent"
        gap = np.linalg.norm(np.subtract(other[bone]["head"], data["head"]))
        assert gap < ROUNDTRIP_TOLERANCE * height, f"{name} via {client}: {bone} moved {gap / height:.1e} of the height"


@pytest.mark.parametrize("client", ["gltf", "fbx"])
def test_roundtrip_keeps_the_meshes_and_their_weighted_groups(roundtrip, client):
    name, dump = roundtrip
    usd, other = dump["usd"], dump[client]
    for mesh, groups in usd["vertex_groups"].items():
        assert mesh in other["vertex_groups"], f"{name} via {client}: mesh {mesh} lost"
        assert set(other["vertex_groups"][mesh]) == set(groups), f"{name} via {client}: {mesh}'s vertex groups"


@pytest.mark.parametrize("client", ["gltf", "fbx"])
def test_roundtrip_bends_the_elbow_alike(roundtrip, client):
    """Each re-imported vertex is matched to the USD import's vertex at its rest place (glTF splits
    vertices along UV and normal seams), then the posed places must agree."""
    name, dump = roundtrip
    usd, other = dump["usd"], dump[client]
    height = _height(usd)
    moved = 0.0
    for mesh in usd["rest"]:
        rest = np.asarray(usd["rest"][mesh])
        posed = np.asarray(usd["posed"][mesh])
        distance, match = cKDTree(rest).query(np.asarray(other["rest"][mesh]))
        assert distance.max() < ROUNDTRIP_TOLERANCE * height, f"{name} via {client}: {mesh} rests elsewhere"
        assert len(np.unique(match)) == len(rest), f"{name} via {client}: {mesh} lost vertices"
        gap = np.linalg.norm(np.asarray(other["posed"][mesh]) - posed[match], axis=1).max()
        assert gap < ROUNDTRIP_TOLERANCE * height, \
            f"{name} via {client}: {mesh} bends {gap / height:.1e} of the height away from the USD import"
        moved = max(moved, np.linalg.norm(posed - rest, axis=1).max())
    assert moved > 0.05 * height, f"{name}: the elbow bend moved nothing"
