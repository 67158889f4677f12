"""The same character moved, turned about up, scaled or re-expressed gives the same joints."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pxr import Gf, Usd, UsdGeom

from usd_autorig.pipeline import RigOptions, rig
from usd_autorig.read import open_stage

CHARACTERS = ("Quaternius_Female_Casual", "CesiumMan", "KayKit_Knight")


def _joints(stage):
    result = rig(stage, RigOptions(weights=False))
    return result.skeleton.positions, result.frame.height


def _transformed(path: str, matrix: Gf.Matrix4d, up_axis=None, meters_per_unit=None) -> Usd.Stage:
    """IN referenced under a new root prim carrying ``matrix``, in memory."""
    stage = Usd.Stage.CreateInMemory()
    src = Usd.Stage.Open(path)
    UsdGeom.SetStageUpAxis(stage, up_axis or UsdGeom.GetStageUpAxis(src))
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit or UsdGeom.GetStageMetersPerUnit(src))
    root = UsdGeom.Xform.Define(stage, "/Moved")
    root.AddTransformOp().Set(matrix)
    child = stage.DefinePrim("/Moved/Character")
    child.GetReferences().AddReference(path)
    return stage


def _up(path):
    return Gf.Vec3d(0, 1, 0) if UsdGeom.GetStageUpAxis(Usd.Stage.Open(path)) == "Y" else Gf.Vec3d(0, 0, 1)


@pytest.mark.parametrize("name", CHARACTERS)
@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    angle=st.sampled_from([30.0, 90.0, 180.0]) | st.floats(0.0, 360.0),
    scale=st.sampled_from([0.01, 100.0]) | st.floats(0.01, 100.0),
    shift=st.tuples(*[st.floats(-50, 50)] * 3),
)
def test_turned_scaled_moved_gives_the_same_joints(shared_assets, name, angle, scale, shift):
    path = str(shared_assets / f"{name}.usda")
    base, height = _joints(open_stage(path))
    rot = Gf.Matrix4d().SetRotate(Gf.Rotation(_up(path), angle))
    matrix = Gf.Matrix4d().SetScale(scale) * rot * Gf.Matrix4d().SetTranslate(Gf.Vec3d(*shift) * height)
    moved, _ = _joints(_transformed(path, matrix))
    back = np.array([Gf.Vec3d(*p) for p in moved])
    inverse = np.array(matrix.GetInverse())
    mapped = back @ inverse[:3, :3] + inverse[3, :3]
    err = np.linalg.norm(mapped - base, axis=1).max() / height * 100
    assert err <= 0.5, f"{name}: turned {angle:.1f} deg, scaled {scale:.3g}: joints moved {err:.2f}% of height"


@pytest.mark.parametrize("name", CHARACTERS)
def test_centimetres_and_z_up_give_the_same_joints(shared_assets, name):
    path = str(shared_assets / f"{name}.usda")
    base, height = _joints(open_stage(path))
    src_up = UsdGeom.GetStageUpAxis(Usd.Stage.Open(path))
    # Re-express: Y-up -> Z-up is a +90 degree turn about X (and back for a Z-up source).
    to_other = Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(1, 0, 0), 90.0 if src_up == "Y" else -90.0))
    other = "Z" if src_up == "Y" else "Y"
    cm = Gf.Matrix4d().SetScale(100.0) * to_other
    moved, _ = _joints(_transformed(path, cm, up_axis=other, meters_per_unit=0.01))
    inverse = np.array(cm.GetInverse())
    mapped = moved @ inverse[:3, :3] + inverse[3, :3]
    err = np.linalg.norm(mapped - base, axis=1).max() / height * 100
    assert err <= 0.5, f"{name}: as {other}-up centimetres, joints moved {err:.2f}% of height"


def test_a_lowered_arm_variant_moved_and_scaled_gives_the_same_joints(shared_assets):
    """Moved by a few heights and scaled, the floating-point sums come out a hair different: a
    joint read where a slice first crosses a threshold (the ankle, the hidden crotch) must not jump
    a whole march step for it (KayKit_Knight with its arms at 70 degrees: the ankle moved 0.8 %)."""
    from benchmarks import common, variants

    asset = next(a for a in common.find_assets(shared_assets) if a.name == "KayKit_Knight")
    path = str(variants.cached_variant(asset, 70.0).usda)
    base, height = _joints(open_stage(path))
    matrix = Gf.Matrix4d().SetScale(3.0) * Gf.Matrix4d().SetTranslate(Gf.Vec3d(1, 2, 3) * height)
    moved, _ = _joints(_transformed(path, matrix))
    inverse = np.array(matrix.GetInverse())
    mapped = moved @ inverse[:3, :3] + inverse[3, :3]
    err = np.linalg.norm(mapped - base, axis=1).max() / height * 100
    assert err <= 0.5, f"joints moved {err:.2f}% of height"
