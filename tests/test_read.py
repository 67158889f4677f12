"""Reading the stage: composition, transforms, triangulation, refusals that name the prim."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom

from usd_autorig import read
from usd_autorig.errors import InputError, UsageError


def _quad_stage(path, points=None, counts=(4,), indices=(0, 1, 2, 3)):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.Xform.Define(stage, "/Root")
    xf = UsdGeom.Xform.Define(stage, "/Root/Moved")
    xf.AddTranslateOp().Set(Gf.Vec3d(10, 0, 0))
    mesh = UsdGeom.Mesh.Define(stage, "/Root/Moved/Quad")
    mesh.CreatePointsAttr(points if points is not None else [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)] * 3)
    mesh.CreateFaceVertexCountsAttr(list(counts))
    mesh.CreateFaceVertexIndicesAttr(list(indices))
    stage.GetRootLayer().Save()
    return stage


def test_triangulate_fans_ngons():
    tris = read.triangulate(np.array([3, 5]), np.array([0, 1, 2, 3, 4, 5, 6, 7]))
    np.testing.assert_array_equal(tris, [[0, 1, 2], [3, 4, 5], [3, 5, 6], [3, 6, 7]])


def test_world_points_follow_nested_transforms(tmp_path):
    stage = _quad_stage(tmp_path / "q.usda")
    mesh = read.read_character(stage)
    assert mesh.parts[0].path == "/Root/Moved/Quad"
    assert mesh.vertices[:, 0].min() == pytest.approx(10.0)
    assert len(mesh.faces) == 2


def test_reference_and_instances_are_read(tmp_path):
    _quad_stage(tmp_path / "part.usda")
    stage = Usd.Stage.CreateNew(str(tmp_path / "top.usda"))
    for name in ("A", "B"):
        prim = stage.DefinePrim(f"/{name}")
        prim.GetReferences().AddReference("./part.usda", "/Root")
        prim.SetInstanceable(True)
    mesh = read.read_character(stage)
    assert sorted(p.path for p in mesh.parts) == ["/A/Moved/Quad", "/B/Moved/Quad"]
    assert all(p.instance_proxy for p in mesh.parts)


@pytest.mark.parametrize(
    "points,counts,indices,needle",
    [
        ([(0, 0, 0), (1, 0, 0), (float("nan"), 1, 0), (0, 1, 0)], (4,), (0, 1, 2, 3), "NaN"),
        ([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], (4,), (0, 1, 2, 9), "out of range"),
        ([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], (4, 3), (0, 1, 2, 3), "add up"),
        ([(0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0)], (4,), (0, 1, 2, 3), "degenerate"),
    ],
)
def test_broken_meshes_are_refused_naming_the_prim(tmp_path, points, counts, indices, needle):
    stage = _quad_stage(tmp_path / "bad.usda", points, counts, indices)
    with pytest.raises(InputError) as err:
        read.read_character(stage)
    assert "/Root/Moved/Quad" in str(err.value) and needle in str(err.value)


def test_invisible_and_guide_meshes_do_not_shape_but_are_read(tmp_path):
    stage = _quad_stage(tmp_path / "q.usda")
    UsdGeom.Imageable(stage.GetPrimAtPath("/Root/Moved/Quad")).MakeInvisible()
    with pytest.raises(InputError, match="invisible or guide"):
        read.read_character(stage)


def test_open_stage_refusals(tmp_path):
    with pytest.raises(UsageError):
        read.open_stage(str(tmp_path / "missing.usda"))
    with pytest.raises(UsageError):
        read.open_stage(str(tmp_path))
    empty = tmp_path / "empty.usda"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match="empty"):
        read.open_stage(str(empty))
    junk = tmp_path / "junk.usda"
    junk.write_text("this is not usd\n")
    with pytest.raises(InputError, match="junk.usda"):
        read.open_stage(str(junk))


def test_projective_transform_is_refused_naming_the_prim(tmp_path):
    stage = _quad_stage(tmp_path / "q.usda")
    m = Gf.Matrix4d(1.0)
    m.SetColumn(3, Gf.Vec4d(0.1, 0, 0, 1))  # a perspective term
    UsdGeom.Xformable(stage.GetPrimAtPath("/Root/Moved/Quad")).AddTransformOp().Set(m)
    with pytest.raises(InputError, match="/Root/Moved/Quad.*projective"):
        read.read_character(stage)


def test_mesh_nested_under_a_mesh_is_refused(tmp_path):
    stage = _quad_stage(tmp_path / "q.usda")
    inner = UsdGeom.Mesh.Define(stage, "/Root/Moved/Quad/Inner")
    inner.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)])
    inner.CreateFaceVertexCountsAttr([4])
    inner.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    with pytest.raises(InputError, match="/Root/Moved/Quad/Inner.*nested under the gprim /Root/Moved/Quad"):
        read.read_character(stage)
