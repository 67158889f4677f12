"""``usdautorig IN OUT`` end to end, as a user runs it: a subprocess on a copy of the example.

What a rig must give: exit 0, an OUT that UsdSkel and the validators accept, whose rest pose is the
static mesh, IN untouched, OUT a thin relative layer over IN (or one self-contained stage with
--flatten, the only way to .usdz), the same bytes on every run, and a skeleton that actually deforms
the right part of the body when a joint turns.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from usd_autorig.write import rest_pose_error, validate

HEIGHT = 1.75  # the example's stature, metres (examples/capsule_hero.joints.json)
SKEL_ROOT = "/CapsuleHero/Geo"
MESHES = ("/CapsuleHero/Geo/Body", "/CapsuleHero/Geo/Head")
TIMEOUT = 300


def run_cli(*args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usd_autorig.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=TIMEOUT)


def sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def fresh_layer(path) -> Sdf.Layer:
    """The layer as it is on disk now (a layer left open in this process would be stale)."""
    layer = Sdf.Layer.Find(str(path))
    if layer is not None:
        layer.Reload(True)
        return layer
    return Sdf.Layer.FindOrOpen(str(path))


def fresh_stage(path) -> Usd.Stage:
    fresh_layer(path)
    return Usd.Stage.Open(str(path), Usd.Stage.LoadAll)


def assert_rigged(proc: subprocess.CompletedProcess, out: Path):
    assert proc.returncode == 0, f"exit {proc.returncode}: {proc.stderr.strip()}"
    assert proc.stderr.strip() == "", f"a clean run printed on stderr: {proc.stderr!r}"
    assert out.is_file()
    assert validate(str(out)) == []
    assert rest_pose_error(str(out)) < 1e-4


@dataclass
class Rigged:
    directory: Path
    input: Path
    input_sha: str
    output: Path
    proc: subprocess.CompletedProcess
    listing_before: list[str]


@pytest.fixture(scope="module")
def rigged(example_usda, tmp_path_factory) -> Rigged:
    directory = tmp_path_factory.mktemp("cli")
    src = directory / example_usda.name
    shutil.copyfile(example_usda, src)
    before = sorted(os.listdir(directory))
    sha = sha256(src)
    out = directory / "rigged.usda"
    proc = run_cli(src, out)
    return Rigged(directory, src, sha, out, proc, before)


# ----------------------------------------------------------------------------------------------
# The plain run


def test_python_m_cli_rigs_the_example(rigged):
    assert_rigged(rigged.proc, rigged.output)
    assert "rigged" in rigged.proc.stdout and SKEL_ROOT in rigged.proc.stdout


def test_input_is_byte_identical_after(rigged):
    assert sha256(rigged.input) == rigged.input_sha


def test_only_out_appears_beside_the_input(rigged):
    # No temp file, no scratch folder, no other layer: exactly OUT is new.
    after = sorted(os.listdir(rigged.directory))
    assert sorted(set(after) - set(rigged.listing_before)) == [rigged.output.name]


def test_out_is_a_relative_layer_over_in_with_the_stage_metadata(rigged):
    layer = fresh_layer(rigged.output)
    assert list(layer.subLayerPaths) == [f"./{rigged.input.name}"]
    info = layer.pseudoRoot
    assert info.HasInfo("upAxis") and info.GetInfo("upAxis") == "Y"
    assert info.HasInfo("metersPerUnit") and info.GetInfo("metersPerUnit") == 1.0
    assert layer.defaultPrim == "CapsuleHero"
    # OUT holds the rig only: IN's geometry is not copied into it.
    for mesh in MESHES:
        assert layer.GetAttributeAtPath(f"{mesh}.points") is None
        assert layer.GetAttributeAtPath(f"{mesh}.faceVertexIndices") is None


def test_out_composes_a_skeleton_binding_every_mesh(rigged):
    stage = fresh_stage(rigged.output)
    assert stage.GetPrimAtPath(SKEL_ROOT).IsA(UsdSkel.Root)
    skeletons = [p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    assert len(skeletons) == 1
    names = list(UsdSkel.Skeleton(skeletons[0]).GetJointNamesAttr().Get())
    assert {"Hips", "Head", "LeftForeArm", "RightForeArm", "LeftFoot", "RightFoot"} <= set(names)
    for mesh in MESHES:
        binding = UsdSkel.BindingAPI(stage.GetPrimAtPath(mesh))
        assert binding.GetSkeletonRel().GetTargets() or UsdSkel.BindingAPI(stage.GetPrimAtPath(SKEL_ROOT)).GetSkeletonRel().GetTargets()
        assert binding.GetJointIndicesAttr().HasAuthoredValue()
        assert binding.GetJointWeightsAttr().HasAuthoredValue()


def test_out_in_another_directory_sublayers_in_relatively(rigged, tmp_path):
    # Both files moved together keep working: the path is relative, not absolute.
    (tmp_path / "assets").mkdir()
    (tmp_path / "rigs").mkdir()
    src = tmp_path / "assets" / "hero.usda"
    shutil.copyfile(rigged.input, src)
    out = tmp_path / "rigs" / "hero_rig.usda"
    assert_rigged(run_cli(src, out), out)
    assert list(fresh_layer(out).subLayerPaths) == ["../assets/hero.usda"]
    moved = tmp_path / "moved"
    shutil.copytree(tmp_path / "assets", moved / "assets")
    shutil.copytree(tmp_path / "rigs", moved / "rigs")
    assert validate(str(moved / "rigs" / "hero_rig.usda")) == []


# ----------------------------------------------------------------------------------------------
# Determinism


def test_rerun_gives_byte_identical_usda(rigged):
    first = rigged.output.read_bytes()
    proc = run_cli(rigged.input, rigged.output)  # over the existing OUT
    assert proc.returncode == 0, proc.stderr
    assert rigged.output.read_bytes() == first


def test_rerun_gives_byte_identical_usdc(rigged, tmp_path):
    src = tmp_path / rigged.input.name
    shutil.copyfile(rigged.input, src)
    out = tmp_path / "rigged.usdc"
    assert_rigged(run_cli(src, out), out)
    first = out.read_bytes()
    assert first[:8] == b"PXR-USDC"
    out.unlink()
    assert run_cli(src, out).returncode == 0
    assert out.read_bytes() == first


# ----------------------------------------------------------------------------------------------
# --flatten and .usdz


def test_flatten_writes_one_self_contained_stage(rigged, tmp_path):
    src = tmp_path / rigged.input.name
    shutil.copyfile(rigged.input, src)
    out = tmp_path / "flat.usda"
    assert_rigged(run_cli(src, out, "--flatten"), out)
    layer = fresh_layer(out)
    assert list(layer.subLayerPaths) == []
    assert layer.GetAttributeAtPath("/CapsuleHero/Geo/Body.points") is not None
    assert layer.defaultPrim == "CapsuleHero"
    assert str(tmp_path) not in out.read_text()  # nothing machine-specific
    # Self-contained: it still validates with IN gone.
    src.unlink()
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copyfile(out, alone / "flat.usda")
    assert validate(str(alone / "flat.usda")) == []


def test_usdz_with_flatten(rigged, tmp_path):
    src = tmp_path / rigged.input.name
    shutil.copyfile(rigged.input, src)
    out = tmp_path / "hero.usdz"
    assert_rigged(run_cli(src, out, "--flatten"), out)
    stage = fresh_stage(out)
    assert any(p.IsA(UsdSkel.Skeleton) for p in stage.Traverse())
    assert list(stage.GetRootLayer().subLayerPaths) == []
    first = out.read_bytes()
    assert run_cli(src, out, "--flatten").returncode == 0
    assert out.read_bytes() == first, "two packagings of the same rig differ"
    assert sorted(os.listdir(tmp_path)) == sorted([src.name, out.name])


# ----------------------------------------------------------------------------------------------
# Options


def test_help_lists_every_option_and_the_exit_codes():
    proc = run_cli("--help")
    assert proc.returncode == 0
    text = proc.stdout
    for option in ("--flatten", "--time", "--up", "--forward", "--prim", "--replace", "--debug", "--verbose"):
        assert option in text, option
    assert "exit codes" in text
    for code in ("0", "2", "3", "4"):
        assert any(line.strip().startswith(code + " ") for line in text.splitlines()), f"exit code {code} not listed"


def test_console_script_is_installed():
    script = Path(sys.executable).with_name("usdautorig")
    assert script.is_file(), "the usdautorig entry point is not installed in the venv"
    proc = subprocess.run([str(script), "--version"], capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0 and proc.stdout.startswith("usdautorig ")


def test_debug_writes_the_pictures(rigged, tmp_path):
    src = tmp_path / rigged.input.name
    shutil.copyfile(rigged.input, src)
    out = tmp_path / "rigged.usda"
    debug = tmp_path / "debug"
    proc = run_cli(src, out, "--debug", debug, "--verbose")
    assert_rigged(proc, out)
    names = sorted(p.name for p in debug.iterdir())
    assert names == ["1_silhouette.png", "2_bodymap.png", "3_slices.png", "4_joints.png"]
    for name in names:
        assert (debug / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "height" in proc.stdout  # --verbose diagnostics


def test_explicit_frame_prim_and_time_options(rigged, tmp_path):
    src = tmp_path / rigged.input.name
    shutil.copyfile(rigged.input, src)
    out = tmp_path / "rigged.usda"
    proc = run_cli(src, out, "--up", "Y", "--forward", "+Z", "--prim", "/CapsuleHero", "--time", "0")
    assert_rigged(proc, out)


# ----------------------------------------------------------------------------------------------
# The rig deforms what it should


def _rotation_about_local_x(degrees: float) -> Gf.Matrix4d:
    return Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(1, 0, 0), degrees))


def _skeleton(stage) -> UsdSkel.Skeleton:
    prims = [p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    assert len(prims) == 1
    return UsdSkel.Skeleton(prims[0])


def _skinned(stage, skel_root: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{mesh: (static world points, skinned world points)} at the default time."""
    tc = Usd.TimeCode.Default()
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath(skel_root))
    assert cache.Populate(root, Usd.TraverseInstanceProxies())
    skel = _skeleton(stage)
    query = cache.GetSkelQuery(skel)
    xforms = query.ComputeSkinningTransforms(tc)
    xcache = UsdGeom.XformCache(tc)
    skel_world = np.array(xcache.GetLocalToWorldTransform(skel.GetPrim()))
    out = {}
    for path in MESHES:
        prim = stage.GetPrimAtPath(path)
        skinning = cache.GetSkinningQuery(prim)
        assert skinning, f"{path} is not skinned"
        points = UsdGeom.Mesh(prim).GetPointsAttr().Get(tc)
        work = Vt.Vec3fArray(points)
        assert skinning.ComputeSkinnedPoints(xforms, work, tc)
        m = np.array(xcache.GetLocalToWorldTransform(prim))
        static = np.asarray(points, dtype=np.float64) @ m[:3, :3] + m[3, :3]
        skinned = np.asarray(work, dtype=np.float64) @ skel_world[:3, :3] + skel_world[3, :3]
        out[path] = (static, skinned)
    return out


def _joint_position(skel: UsdSkel.Skeleton, name: str) -> np.ndarray:
    names = list(skel.GetJointNamesAttr().Get())
    return np.array(skel.GetBindTransformsAttr().Get()[names.index(name)])[3, :3]


def _assert_only_the_left_forearm_moved(rest_and_posed: dict, elbow: np.ndarray):
    static = np.concatenate([v[0] for v in rest_and_posed.values()])
    moved = np.concatenate([np.linalg.norm(v[1] - v[0], axis=1) for v in rest_and_posed.values()]) / HEIGHT
    x, y = static[:, 0], static[:, 1]
    # Far left-out vertices beyond the elbow: the forearm and the hand (the example is in A-pose,
    # the arm going out along +X and down).
    forearm = x > elbow[0] + 0.06
    right_arm = x < -0.25
    legs = y < 0.8
    head = (y > 1.5) & (np.abs(x) < 0.15)
    for name, mask in (("forearm", forearm), ("right arm", right_arm), ("legs", legs), ("head", head)):
        assert mask.sum() > 50, f"too few {name} vertices picked ({mask.sum()})"
    assert moved[forearm].min() > 0.01, f"a left forearm vertex moved only {moved[forearm].min():.2e} of the height"
    assert np.median(moved[forearm]) > 0.05
    for name, mask in (("right arm", right_arm), ("legs", legs), ("head", head)):
        assert moved[mask].max() < 1e-5, f"the {name} moved by {moved[mask].max():.2e} of the height"


def test_bending_the_left_elbow_by_rest_transforms(rigged):
    stage = fresh_stage(rigged.output)
    skel = _skeleton(stage)
    rest_before = _skinned(stage, SKEL_ROOT)
    for static, skinned in rest_before.values():
        assert np.abs(skinned - static).max() < 1e-4 * HEIGHT
    names = list(skel.GetJointNamesAttr().Get())
    j = names.index("LeftForeArm")
    # A session-layer edit: OUT on disk is not touched.
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        rest = [Gf.Matrix4d(m) for m in skel.GetRestTransformsAttr().Get()]
        rest[j] = _rotation_about_local_x(75) * rest[j]  # about the joint's own X axis
        skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray(rest))
    _assert_only_the_left_forearm_moved(_skinned(stage, SKEL_ROOT), _joint_position(skel, "LeftForeArm"))


def _author_elbow_animation(stage, skel: UsdSkel.Skeleton, degrees: float) -> None:
    """A UsdSkel.Animation for LeftForeArm only, bound to the Skeleton by skel:animationSource."""
    joints = list(skel.GetJointsAttr().Get())
    names = list(skel.GetJointNamesAttr().Get())
    j = names.index("LeftForeArm")
    local = _rotation_about_local_x(degrees) * Gf.Matrix4d(skel.GetRestTransformsAttr().Get()[j])
    anim = UsdSkel.Animation.Define(stage, skel.GetPath().GetParentPath().AppendChild("ElbowBend"))
    anim.CreateJointsAttr(Vt.TokenArray([joints[j]]))
    anim.CreateTranslationsAttr(Vt.Vec3fArray([Gf.Vec3f(local.ExtractTranslation())]))
    anim.CreateRotationsAttr(Vt.QuatfArray([Gf.Quatf(local.ExtractRotationQuat())]))
    anim.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)]))
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])


def test_bending_the_left_elbow_by_an_animation(rigged):
    stage = fresh_stage(rigged.output)
    skel = _skeleton(stage)
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        _author_elbow_animation(stage, skel, 60)
    _assert_only_the_left_forearm_moved(_skinned(stage, SKEL_ROOT), _joint_position(skel, "LeftForeArm"))
    assert sha256(rigged.input) == rigged.input_sha


def test_bending_the_left_elbow_with_bake_skinning(rigged, tmp_path):
    src = tmp_path / rigged.input.name
    shutil.copyfile(rigged.input, src)
    out = tmp_path / "flat.usda"
    assert run_cli(src, out, "--flatten").returncode == 0
    stage = fresh_stage(out)
    skel = _skeleton(stage)
    elbow = _joint_position(skel, "LeftForeArm")
    static = {p: np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath(p)).GetPointsAttr().Get(), dtype=np.float64) for p in MESHES}
    _author_elbow_animation(stage, skel, 90)
    assert UsdSkel.BakeSkinning(stage.Traverse())
    baked = {p: (static[p], np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath(p)).GetPointsAttr().Get(), dtype=np.float64))
             for p in MESHES}
    # No prim between the SkelRoot and the meshes moves anything: local points are world points.
    _assert_only_the_left_forearm_moved(baked, elbow)


def test_console_script_leaves_with_its_output_and_exit_code(example_usda, tmp_path):
    """`usdautorig` leaves the process without tearing the interpreter down (cli.entry): the line it
    printed must still reach a pipe, the rig be whole on disk, and a refusal keep its exit code."""
    script = Path(sys.executable).with_name("usdautorig")
    out = tmp_path / "rigged.usda"
    proc = subprocess.run([str(script), str(example_usda), str(out)], capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usdautorig: rigged ")
    assert Usd.Stage.Open(str(out)).GetPrimAtPath("/") and out.read_text().rstrip().endswith("}")
    missing = subprocess.run([str(script), str(tmp_path / "missing.usda"), str(tmp_path / "o.usda")],
                             capture_output=True, text=True, timeout=TIMEOUT)
    assert missing.returncode == 2 and "no such file" in missing.stderr
