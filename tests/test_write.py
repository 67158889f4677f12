"""UsdSkel authoring: OUT layers and flattened stages, placement, refusals, atomicity, determinism."""

from __future__ import annotations

import hashlib
import os
import signal
from dataclasses import dataclass

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from usd_autorig import template
from usd_autorig.errors import RigFailure, UsageError
from usd_autorig.read import open_stage, read_character
from usd_autorig.skeleton import build
from usd_autorig.write import atomic_output, rest_pose_error, validate, write_rig


@dataclass(frozen=True)
class Weights:
    """Stands in for weights.SkinWeights (same two fields)."""

    indices: np.ndarray
    weights: np.ndarray


# A blocky humanoid designed Y-up in metres, facing +Z, its left on +X.
JOINTS_Y = {
    "Hips": (0, 0.95, 0), "Spine": (0, 1.05, 0), "Spine1": (0, 1.15, 0), "Spine2": (0, 1.28, 0),
    "Neck": (0, 1.5, 0), "Head": (0, 1.6, 0), "HeadTop_End": (0, 1.8, 0),
    "LeftShoulder": (0.05, 1.45, 0), "LeftArm": (0.18, 1.45, 0), "LeftForeArm": (0.46, 1.45, 0),
    "LeftHand": (0.72, 1.45, 0), "LeftHand_End": (0.9, 1.45, 0),
    "LeftUpLeg": (0.1, 0.92, 0), "LeftLeg": (0.1, 0.5, 0), "LeftFoot": (0.1, 0.08, 0),
    "LeftToeBase": (0.1, 0.02, 0.12), "LeftToe_End": (0.1, 0.02, 0.2),
}
for _name, _pos in list(JOINTS_Y.items()):
    if _name.startswith("Left"):
        JOINTS_Y["Right" + _name[4:]] = (-_pos[0], _pos[1], _pos[2])

# (name, start, end, radius, segments) in the Y-up design.
LIMBS = (
    ("Torso", (0, 0.9, 0), (0, 1.5, 0), 0.15, 6),
    ("Head", (0, 1.5, 0), (0, 1.8, 0), 0.1, 3),
    ("LeftArmGeo", (0.12, 1.45, 0), (0.72, 1.45, 0), 0.05, 12),
    ("RightArmGeo", (-0.12, 1.45, 0), (-0.72, 1.45, 0), 0.05, 12),
)
LEGS = (
    ("LeftLegGeo", (0.1, 0.92, 0), (0.1, 0.05, 0), 0.07, 10),
    ("RightLegGeo", (-0.1, 0.92, 0), (-0.1, 0.05, 0), 0.07, 10),
)


def to_frame(points, up: str, scale: float) -> np.ndarray:
    """Y-up design -> the stage's frame: Z-up turns +90 degrees about X (forward becomes -Y)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if up == "Z":
        p = np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)
    return p * scale


def bar(a, b, radius: float, segments: int):
    """A closed square tube from a to b: points, faceVertexCounts, faceVertexIndices."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = (b - a) / np.linalg.norm(b - a)
    helper = np.array([0, 0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0, 0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    t = np.linspace(0, 1, segments + 1)
    corners = np.array([u + v, -u + v, -u - v, u - v]) * radius
    points = (a + t[:, None, None] * (b - a) + corners[None]).reshape(-1, 3)
    ring = np.arange(segments)[:, None] * 4
    quads = []
    for c in range(4):
        quads.append(np.stack([ring + c, ring + (c + 1) % 4, ring + 4 + (c + 1) % 4, ring + 4 + c], axis=-1))
    quads = np.concatenate(quads, axis=1).reshape(-1, 4)
    caps = np.array([[3, 2, 1, 0], [segments * 4 + 0, segments * 4 + 1, segments * 4 + 2, segments * 4 + 3]])
    faces = np.concatenate([quads, caps])
    return points, np.full(len(faces), 4), faces.ravel()


def define_mesh(stage, path, world_points, counts, indices):
    mesh = UsdGeom.Mesh.Define(stage, path)
    parent = UsdGeom.XformCache().GetParentToWorldTransform(mesh.GetPrim())
    inv = np.linalg.inv(np.array(parent))
    local = world_points @ inv[:3, :3] + inv[3, :3]
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(local.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts.astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(indices.astype(np.int32)))
    return mesh


def make_input(tmp_path, name="in.usda", *, up="Y", scale=1.0, mpu=1.0, root_scale=None,
               instanced=False, at_root=False, single=False) -> str:
    """A character file: /Char (transformed) / Geo (rotated+scaled Xform) / limbs, /Char/Legs
    typeless, /Char/Extras typeless with inert xformOps; or variants."""
    path = str(tmp_path / name)
    stage = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up == "Z" else UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    stage.GetRootLayer().timeCodesPerSecond = 30
    limbs = LIMBS + LEGS
    if at_root:
        for limb, a, b, r, n in limbs:
            define_mesh(stage, f"/{limb}", *_bar(a, b, r, n, up, scale))
        stage.GetRootLayer().Save()
        return path
    char = UsdGeom.Xform.Define(stage, "/Char")
    stage.SetDefaultPrim(char.GetPrim())
    char.AddTranslateOp().Set(Gf.Vec3d(*(to_frame([0.5, 0, -0.3], up, scale)[0])))
    char.AddRotateZOp().Set(15.0)
    if root_scale is not None:
        char.AddScaleOp().Set(Gf.Vec3f(*root_scale))
    if single:
        points, counts, indices = _bar((0, 0.05, 0), (0, 1.8, 0), 0.2, 30, up, scale)
        define_mesh(stage, "/Char/Body", points, counts, indices)
        stage.GetRootLayer().Save()
        return path
    geo = UsdGeom.Xform.Define(stage, "/Char/Geo")
    geo.AddTranslateOp().Set(Gf.Vec3d(*(to_frame([0.1, 0.2, 0], up, scale)[0])))
    geo.AddRotateXYZOp().Set(Gf.Vec3f(0, 35, 10))
    geo.AddScaleOp().Set(Gf.Vec3f(1.3, 1.3, 1.3))
    for limb, a, b, r, n in LIMBS:
        define_mesh(stage, f"/Char/Geo/{limb}", *_bar(a, b, r, n, up, scale))
    stage.DefinePrim("/Char/Legs")  # typeless: must become a Scope
    for limb, a, b, r, n in LEGS:
        define_mesh(stage, f"/Char/Legs/{limb}", *_bar(a, b, r, n, up, scale))
    extras = stage.DefinePrim("/Char/Extras")  # typeless with xformOps USD ignores
    extras.CreateAttribute("xformOp:translate", Sdf.ValueTypeNames.Double3).Set(Gf.Vec3d(5, 5, 5))
    extras.CreateAttribute("xformOpOrder", Sdf.ValueTypeNames.TokenArray, variability=Sdf.VariabilityUniform).Set(
        Vt.TokenArray(["xformOp:translate"])
    )
    define_mesh(stage, "/Char/Extras/Hat", *_bar((0, 1.8, 0), (0, 1.9, 0), 0.12, 1, up, scale))
    if instanced:
        proto = stage.CreateClassPrim("/_HandProto")
        stage.DefinePrim("/_HandProto/Box", "Mesh")
        points, counts, indices = bar((-0.09, 0, 0), (0.09, 0, 0), 0.04, 3)
        box = UsdGeom.Mesh(stage.GetPrimAtPath("/_HandProto/Box"))
        box.CreatePointsAttr(Vt.Vec3fArray.FromNumpy((points * scale).astype(np.float32)))
        box.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts.astype(np.int32)))
        box.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(indices.astype(np.int32)))
        UsdGeom.Xform.Define(stage, "/Char/Geo/Hands")
        cache = UsdGeom.XformCache()
        for side, x in (("LeftHand", 0.81), ("RightHand", -0.81)):
            inst = UsdGeom.Xform.Define(stage, f"/Char/Geo/Hands/{side}")
            inst.GetPrim().GetReferences().AddInternalReference(proto.GetPath())
            inst.GetPrim().SetInstanceable(True)
            parent = np.array(cache.GetParentToWorldTransform(inst.GetPrim()))
            world = np.eye(4)
            world[3, :3] = to_frame([x, 1.45, 0], up, scale)[0]
            if up == "Z":
                world[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
            inst.AddTransformOp().Set(Gf.Matrix4d((world @ np.linalg.inv(parent)).tolist()))
    stage.GetRootLayer().Save()
    return path


def _bar(a, b, r, n, up, scale):
    points, counts, indices = bar(a, b, r, n)
    return to_frame(points, up, scale), counts, indices


def rig_inputs(path: str, time=None):
    stage = open_stage(path)
    character = read_character(stage, time=time)
    up = character.up_axis
    scale = 100.0 if character.meters_per_unit == 0.01 else 1.0
    positions = to_frame([JOINTS_Y[n] for n in template.JOINT_NAMES], up, scale)
    forward = to_frame([0, 0, 1], up, 1)[0]
    upv = to_frame([0, 1, 0], up, 1)[0]
    skeleton = build(positions, forward, upv)
    d = np.linalg.norm(character.vertices[:, None, :] - positions[None], axis=2)
    nearest = d.argmin(axis=1)
    indices = np.zeros((len(nearest), 4), np.int32)
    weights = np.zeros((len(nearest), 4), np.float32)
    indices[:, 0] = nearest
    weights[:, 0] = 1
    return stage, character, skeleton, Weights(indices, weights)


def rig(tmp_path, in_path, out_name="out.usda", **kwargs):
    stage, character, skeleton, weights = rig_inputs(in_path)
    out = str(tmp_path / out_name)
    report = write_rig(stage, in_path, out, character, skeleton, weights, **kwargs)
    return out, report, character, skeleton, weights


def sha(path) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def stray_temps(directory) -> list[str]:
    return [n for n in os.listdir(directory) if ".tmp-" in n or n.startswith(".autorig-")]


def world_vertices(path) -> np.ndarray:
    return read_character(Usd.Stage.Open(path)).vertices


# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("up,scale,mpu", [("Y", 1.0, 1.0), ("Z", 100.0, 0.01)])
def test_layer_mode_rig_is_valid_and_sublayers_input(tmp_path, up, scale, mpu):
    src = make_input(tmp_path, up=up, scale=scale, mpu=mpu)
    before = sha(src)
    stage, character, skeleton, weights = rig_inputs(src)
    out = str(tmp_path / "out.usda")
    report = write_rig(stage, src, out, character, skeleton, weights)
    assert not stage.GetRootLayer().dirty  # IN's layer is shared with the working stage
    assert validate(out) == []
    assert rest_pose_error(out) < 1e-5
    assert sha(src) == before
    layer = Sdf.Layer.OpenAsAnonymous(out)
    assert list(layer.subLayerPaths) == ["./in.usda"]
    assert layer.pseudoRoot.GetInfo("upAxis") == up and layer.pseudoRoot.GetInfo("metersPerUnit") == mpu
    assert layer.defaultPrim == "Char"
    assert layer.timeCodesPerSecond == 30  # else IN's samples would be rescaled
    # Only overs, except the new Skeleton.
    defs = []
    layer.Traverse("/", lambda p: defs.append(str(p)) if p.IsPrimPath() and layer.GetPrimAtPath(p).specifier == Sdf.SpecifierDef else None)
    assert defs == [report.skeleton] == ["/Char/Skeleton"]
    assert report.skel_root == "/Char"
    assert sorted(report.bound_meshes) == sorted(p.path for p in character.parts)
    assert any("baked transform of /Char/Geo" in n for n in report.notes)
    np.testing.assert_allclose(world_vertices(out), character.vertices, atol=1e-5 * scale)


def test_skel_root_and_intermediate_types(tmp_path):
    out, report, _, _, _ = rig(tmp_path, make_input(tmp_path))
    stage = Usd.Stage.Open(out)
    root = stage.GetPrimAtPath("/Char")
    assert root.GetTypeName() == "SkelRoot"
    assert UsdSkel.BindingAPI(root).GetSkeletonRel().GetTargets() == [Sdf.Path("/Char/Skeleton")]
    assert stage.GetPrimAtPath("/Char/Legs").GetTypeName() == "Scope"
    assert stage.GetPrimAtPath("/Char/Extras").GetTypeName() == "Xform"
    for path in ("/Char/Geo", "/Char/Extras"):
        assert np.allclose(UsdGeom.Xformable(stage.GetPrimAtPath(path)).GetLocalTransformation(), np.eye(4))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Char/Skeleton"))
    assert list(skel.GetJointsAttr().Get()) == list(template.joint_paths())
    assert list(skel.GetJointNamesAttr().Get()) == list(template.JOINT_NAMES)
    assert not UsdGeom.Xformable(skel).GetOrderedXformOps()
    for path in report.bound_meshes:
        prim = stage.GetPrimAtPath(path)
        binding = UsdSkel.BindingAPI(prim)
        assert prim.HasAPI(UsdSkel.BindingAPI)
        assert binding.GetSkeletonRel().GetTargets() == [Sdf.Path("/Char/Skeleton")]
        assert not binding.GetJointsAttr().HasAuthoredValue()
        idx, wts = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
        assert idx.GetInterpolation() == "vertex" and idx.GetElementSize() == 4 and wts.GetElementSize() == 4
        w = np.asarray(wts.Get()).reshape(-1, 4)
        np.testing.assert_allclose(w.sum(axis=1), 1, atol=1e-6)
        # Blender's placement (geomBindTransform relative to the parent) == UsdSkel's (to the SkelRoot).
        cache = UsdGeom.XformCache()
        to_root = cache.ComputeRelativeTransform(prim, root)[0]
        local = UsdGeom.Xformable(prim).GetLocalTransformation()
        assert np.allclose(binding.GetGeomBindTransformAttr().Get(), to_root)
        assert np.allclose(local, to_root)


def test_joint_matrices_are_rigid_under_a_scaled_skel_root(tmp_path):
    out, report, character, skeleton, _ = rig(tmp_path, make_input(tmp_path, root_scale=(1.0, 2.0, 0.5)))
    assert validate(out) == []
    assert rest_pose_error(out) < 1e-5
    assert any("re-orthonormalised" in n for n in report.notes)
    stage = Usd.Stage.Open(out)
    bind = np.array(UsdSkel.Skeleton(stage.GetPrimAtPath("/Char/Skeleton")).GetBindTransformsAttr().Get())
    rot = bind[:, :3, :3]
    np.testing.assert_allclose(rot @ rot.transpose(0, 2, 1), np.broadcast_to(np.eye(3), rot.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(rot), 1, atol=1e-9)
    # Joint positions still land on the skeleton's world positions.
    root_world = np.array(UsdGeom.XformCache().GetLocalToWorldTransform(stage.GetPrimAtPath("/Char")))
    world = bind[:, 3, :] @ root_world
    np.testing.assert_allclose(world[:, :3], skeleton.positions, atol=1e-9)
    np.testing.assert_allclose(world_vertices(out), character.vertices, atol=1e-5)


def test_single_mesh_uses_its_parent(tmp_path):
    out, report, _, _, _ = rig(tmp_path, make_input(tmp_path, single=True))
    assert report.skel_root == "/Char"
    assert report.bound_meshes == ["/Char/Body"]
    assert validate(out) == []


def test_instanced_meshes_are_made_real_and_bound(tmp_path):
    src = make_input(tmp_path, instanced=True)
    out, report, character, _, _ = rig(tmp_path, src)
    assert {"/Char/Geo/Hands/LeftHand/Box", "/Char/Geo/Hands/RightHand/Box"} <= set(report.bound_meshes)
    assert "made /Char/Geo/Hands/LeftHand non-instanceable" in report.notes
    stage = Usd.Stage.Open(out)
    for side in ("LeftHand", "RightHand"):
        assert not stage.GetPrimAtPath(f"/Char/Geo/Hands/{side}").IsInstance()
        assert stage.GetPrimAtPath(f"/Char/Geo/Hands/{side}/Box").HasAPI(UsdSkel.BindingAPI)
    assert validate(out) == []
    assert rest_pose_error(out) < 1e-5
    np.testing.assert_allclose(world_vertices(out), character.vertices, atol=1e-5)


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usd"])
def test_flatten_is_self_contained(tmp_path, ext):
    src = make_input(tmp_path, instanced=True)
    out, report, character, _, _ = rig(tmp_path, src, "flat" + ext, flatten=True)
    layer = Sdf.Layer.OpenAsAnonymous(out)
    assert list(layer.subLayerPaths) == []
    stage = Usd.Stage.Open(out)
    assert [lay.realPath for lay in stage.GetUsedLayers() if lay.realPath] == [os.path.realpath(out)]
    assert layer.pseudoRoot.GetInfo("upAxis") == "Y" and layer.defaultPrim == "Char"
    assert validate(out) == []
    assert rest_pose_error(out) < 1e-5
    np.testing.assert_allclose(world_vertices(out), character.vertices, atol=1e-5)


def test_usdz_with_flatten(tmp_path):
    src = make_input(tmp_path, up="Z", scale=100, mpu=0.01)
    out, _, character, _, _ = rig(tmp_path, src, "char.usdz", flatten=True)
    assert validate(out) == []
    assert rest_pose_error(out) < 1e-5
    np.testing.assert_allclose(world_vertices(out), character.vertices, atol=1e-3)
    assert stray_temps(tmp_path) == []


def test_meshes_at_root_need_flatten_then_get_wrapped(tmp_path):
    src = make_input(tmp_path, at_root=True)
    with pytest.raises(UsageError, match="--flatten"):
        rig(tmp_path, src)
    assert not os.path.exists(tmp_path / "out.usda") and stray_temps(tmp_path) == []
    out, report, character, _, _ = rig(tmp_path, src, "flat.usda", flatten=True)
    assert report.skel_root == "/Character"
    assert all(p.startswith("/Character/") for p in report.bound_meshes)
    stage = Usd.Stage.Open(out)
    assert stage.GetPrimAtPath("/Character").GetTypeName() == "SkelRoot"
    assert Sdf.Layer.OpenAsAnonymous(out).defaultPrim == "Character"
    assert validate(out) == []
    assert rest_pose_error(out) < 1e-5
    np.testing.assert_allclose(world_vertices(out), character.vertices, atol=1e-5)


@pytest.mark.parametrize(
    "case", ["same", "missing_dir", "parent_is_file", "bad_ext", "no_ext", "usdz_layer", "root_meshes"]
)
def test_refusals_leave_out_untouched(tmp_path, case):
    src = make_input(tmp_path, at_root=(case == "root_meshes"))
    stage, character, skeleton, weights = rig_inputs(src)
    existing = tmp_path / "existing.usda"
    existing.write_text("#usda 1.0\n")
    out = {
        "same": src,
        "missing_dir": str(tmp_path / "nope" / "out.usda"),
        "parent_is_file": str(existing / "out.usda"),
        "bad_ext": str(tmp_path / "out.abc"),
        "no_ext": str(tmp_path / "out"),
        "usdz_layer": str(tmp_path / "out.usdz"),
        "root_meshes": str(existing),
    }[case]
    for name in ("out.abc", "out", "out.usdz"):
        (tmp_path / name).write_bytes(b"previous")
    before = {n: sha(tmp_path / n) for n in os.listdir(tmp_path) if os.path.isfile(tmp_path / n)}
    with pytest.raises(UsageError) as info:
        write_rig(stage, src, out, character, skeleton, weights)
    assert "\n" not in str(info.value)
    assert os.path.basename(out) in str(info.value) or case == "same"
    after = {n: sha(tmp_path / n) for n in os.listdir(tmp_path) if os.path.isfile(tmp_path / n)}
    assert after == before
    assert stray_temps(tmp_path) == []
    assert not os.path.exists(tmp_path / "nope")


def test_failure_during_export_leaves_out_untouched(tmp_path, monkeypatch):
    src = make_input(tmp_path)
    stage, character, skeleton, weights = rig_inputs(src)
    out = tmp_path / "out.usda"
    out.write_bytes(b"previous")

    def broken_export(self, path, *args, **kwargs):
        with open(path, "w") as f:
            f.write("half a file")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Sdf.Layer, "Export", broken_export)
    with pytest.raises(UsageError, match="out.usda"):
        write_rig(stage, src, str(out), character, skeleton, weights)
    assert out.read_bytes() == b"previous"
    assert stray_temps(tmp_path) == []


def test_sigterm_during_export_leaves_out_untouched(tmp_path, monkeypatch):
    src = make_input(tmp_path)
    stage, character, skeleton, weights = rig_inputs(src)
    out = tmp_path / "out.usdc"
    out.write_bytes(b"previous")

    def killed_export(self, path, *args, **kwargs):
        with open(path, "w") as f:
            f.write("half a file")
        os.kill(os.getpid(), signal.SIGTERM)
        return True

    monkeypatch.setattr(Sdf.Layer, "Export", killed_export)
    with pytest.raises(SystemExit) as info:
        write_rig(stage, src, str(out), character, skeleton, weights)
    assert info.value.code == 143
    assert out.read_bytes() == b"previous"
    assert stray_temps(tmp_path) == []


def test_bad_weights_are_a_rig_failure(tmp_path):
    src = make_input(tmp_path)
    stage, character, skeleton, weights = rig_inputs(src)
    bad = Weights(weights.indices[:-1], weights.weights[:-1])
    with pytest.raises(RigFailure, match="out.usda"):
        write_rig(stage, src, str(tmp_path / "out.usda"), character, skeleton, bad)
    out_of_range = Weights(weights.indices + 40, weights.weights)
    with pytest.raises(RigFailure):
        write_rig(stage, src, str(tmp_path / "out.usda"), character, skeleton, out_of_range)
    assert not os.path.exists(tmp_path / "out.usda")


@pytest.mark.parametrize("name,flatten", [("a.usda", False), ("a.usdc", False), ("a.usdc", True), ("a.usdz", True)])
def test_deterministic(tmp_path, name, flatten):
    src = make_input(tmp_path, instanced=True)
    out, _, _, _, _ = rig(tmp_path, src, name, flatten=flatten)
    first = sha(out)
    os.utime(src)  # a later mtime must not matter either
    rig(tmp_path, src, name, flatten=flatten)
    assert sha(out) == first


def test_posing_the_elbow_moves_only_its_vertices(tmp_path):
    out, report, character, skeleton, weights = rig(tmp_path, make_input(tmp_path))
    stage = Usd.Stage.Open(out)
    stage.SetEditTarget(stage.GetSessionLayer())
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(report.skeleton))
    rest = np.array(skel.GetRestTransformsAttr().Get())
    elbow = skeleton.index("LeftForeArm")
    bend = np.eye(4)
    bend[:3, :3] = np.array(Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(1, 0, 0), 60)))[:3, :3]
    rest[elbow] = bend @ rest[elbow]
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(rest))

    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath(report.skel_root))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    query = cache.GetSkelQuery(skel)
    xforms = query.ComputeSkinningTransforms(Usd.TimeCode.Default())
    skel_world = np.array(UsdGeom.XformCache().GetLocalToWorldTransform(skel.GetPrim()))
    moved = []
    for i, path in enumerate(report.bound_meshes):
        prim = stage.GetPrimAtPath(path)
        points = UsdGeom.Mesh(prim).GetPointsAttr().Get()
        skinning = cache.GetSkinningQuery(prim)
        posed = Vt.Vec3fArray(points)
        assert skinning.ComputeSkinnedPoints(xforms, posed, Usd.TimeCode.Default())
        posed = np.asarray(posed, float) @ skel_world[:3, :3] + skel_world[3, :3]
        sl = character.part_slice(character.parts.index(next(p for p in character.parts if p.path == path)))
        moved.append(np.linalg.norm(posed - character.vertices[sl], axis=1))
    moved = np.concatenate(moved)
    # Order of parts in the report is the character's order.
    assert report.bound_meshes == [p.path for p in character.parts]
    forearm = {skeleton.index(n) for n in ("LeftForeArm", "LeftHand", "LeftHand_End")}
    driven = np.isin(weights.indices[:, 0], list(forearm))
    assert driven.sum() > 10
    assert moved[~driven].max() < 1e-5
    assert np.median(moved[driven]) > 0.01


def test_replace_an_existing_rig(tmp_path):
    first, _, _, _, _ = rig(tmp_path, make_input(tmp_path), "rigged.usda", flatten=True)
    # Leftovers of an old rig that would corrupt the new one: a per-mesh joint order and an
    # animation source the new skeleton would inherit.
    old = Usd.Stage.Open(first)
    torso = UsdSkel.BindingAPI(old.GetPrimAtPath("/Char/Geo/Torso"))
    torso.CreateJointsAttr(Vt.TokenArray(list(reversed(template.joint_paths()))))
    UsdSkel.Animation.Define(old, "/Char/Anim")
    UsdSkel.BindingAPI(old.GetPrimAtPath("/Char")).CreateAnimationSourceRel().SetTargets(["/Char/Anim"])
    old.GetRootLayer().Save()
    del old, torso
    stage, character, skeleton, weights = rig_inputs(first)
    with pytest.raises(UsageError, match="--replace"):
        write_rig(stage, first, str(tmp_path / "again.usda"), character, skeleton, weights)
    report = write_rig(stage, first, str(tmp_path / "again.usda"), character, skeleton, weights, replace=True)
    assert report.skeleton == "/Char/Skeleton1"
    assert "deactivated old skeleton /Char/Skeleton" in report.notes
    assert "dropped per-mesh skel:joints on /Char/Geo/Torso" in report.notes
    assert "cleared skel:animationSource on /Char" in report.notes
    assert validate(str(tmp_path / "again.usda")) == []
    assert rest_pose_error(str(tmp_path / "again.usda")) < 1e-5
    report = write_rig(stage, first, str(tmp_path / "flat.usda"), character, skeleton, weights, replace=True, flatten=True)
    assert report.skeleton == "/Char/Skeleton"
    assert "removed old skeleton /Char/Skeleton" in report.notes
    assert validate(str(tmp_path / "flat.usda")) == []


def test_validate_reports_a_broken_rig(tmp_path):
    out, report, _, _, _ = rig(tmp_path, make_input(tmp_path), flatten=True)
    stage = Usd.Stage.Open(out)
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(report.skeleton))
    bind = np.array(skel.GetBindTransformsAttr().Get())
    bind[:, 3, :3] += 0.1  # joints moved off the bind pose: the rest pose no longer matches
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(bind))
    stage.GetRootLayer().Save()
    assert rest_pose_error(out) > 1e-3
    assert any("rest pose" in e for e in validate(out))


def test_atomic_output_cleans_up_on_error_and_signals(tmp_path):
    target = tmp_path / "x.usda"
    target.write_bytes(b"previous")
    old = signal.getsignal(signal.SIGTERM)
    with pytest.raises(RuntimeError):
        with atomic_output(str(target)) as tmp:
            assert os.path.dirname(tmp) == str(tmp_path) and os.path.basename(tmp).startswith(".x.usda.tmp-")
            assert tmp.endswith(".usda")
            open(tmp, "w").write("partial")
            raise RuntimeError("boom")
    with pytest.raises(SystemExit) as info:
        with atomic_output(str(target)) as tmp:
            open(tmp, "w").write("partial")
            os.kill(os.getpid(), signal.SIGTERM)
    assert info.value.code == 143
    with pytest.raises(KeyboardInterrupt):
        with atomic_output(str(target)) as tmp:
            open(tmp, "w").write("partial")
            os.kill(os.getpid(), signal.SIGINT)
    assert target.read_bytes() == b"previous"
    assert stray_temps(tmp_path) == []
    assert signal.getsignal(signal.SIGTERM) is old
    with atomic_output(str(target)) as tmp:
        open(tmp, "w").write("new")
    assert target.read_text() == "new"


def test_out_in_another_directory_sublayers_relatively(tmp_path):
    (tmp_path / "src").mkdir()
    (tmp_path / "out").mkdir()
    src = make_input(tmp_path / "src")
    out, _, character, _, _ = rig(tmp_path / "out", src, "char.usdc")
    assert list(Sdf.Layer.OpenAsAnonymous(out).subLayerPaths) == ["../src/in.usda"]
    assert validate(out) == []
    np.testing.assert_allclose(world_vertices(out), character.vertices, atol=1e-5)


def test_missing_default_prim_is_set(tmp_path):
    src = make_input(tmp_path)
    layer = Sdf.Layer.FindOrOpen(src)
    layer.ClearDefaultPrim()
    layer.Save()
    out, report, _, _, _ = rig(tmp_path, src)
    assert Sdf.Layer.OpenAsAnonymous(out).defaultPrim == "Char"
    assert "IN has no defaultPrim: set Char in OUT" in report.notes
    assert validate(out) == []


def test_refuses_to_overwrite_a_layer_the_input_uses(tmp_path):
    src = make_input(tmp_path, "base.usda")
    top = Usd.Stage.CreateNew(str(tmp_path / "top.usda"))
    top.GetRootLayer().subLayerPaths.append("./base.usda")
    top.GetRootLayer().Save()
    before = sha(src)
    stage, character, skeleton, weights = rig_inputs(str(tmp_path / "top.usda"))
    with pytest.raises(UsageError, match="depends on"):
        write_rig(stage, str(tmp_path / "top.usda"), src, character, skeleton, weights, flatten=True)
    assert sha(src) == before


def test_time_sampled_intermediate_is_baked_at_the_bind_time(tmp_path):
    src = make_input(tmp_path)
    stage = Usd.Stage.Open(src)
    op = UsdGeom.Xformable(stage.GetPrimAtPath("/Char/Geo")).GetOrderedXformOps()[0]
    op.Set(Gf.Vec3d(0.1, 0.2, 0), 1)
    op.Set(Gf.Vec3d(0.4, 0.2, 0), 2)
    stage.GetRootLayer().Save()
    stage, character, skeleton, weights = rig_inputs(src, time=2)
    out = str(tmp_path / "out.usda")
    report = write_rig(stage, src, out, character, skeleton, weights, time=2)
    assert any("/Char/Geo" in n and "time-varying" in n for n in report.notes)
    assert validate(out) == []
    np.testing.assert_allclose(read_character(Usd.Stage.Open(out), time=2).vertices, character.vertices, atol=1e-5)
