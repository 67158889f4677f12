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


def _example_copy(tmp_path, edit):
    from pathlib import Path

    example = Path(__file__).resolve().parent.parent / "examples" / "capsule_hero.usda"
    path = tmp_path / "hero.usda"
    source = Usd.Stage.Open(str(example))  # held: its layer must outlive the transfer
    stage = Usd.Stage.CreateNew(str(path))
    stage.GetRootLayer().TransferContent(source.GetRootLayer())
    edit(stage)
    stage.GetRootLayer().Save()
    return example, path


@pytest.mark.parametrize("start", [None, 5.0])
def test_meshes_with_only_time_samples_are_read_at_their_first_time(tmp_path, start):
    """A cache exported from an animation package has no default values: read at the default time
    it has no points at all.  It is read at the stage's start time, else its earliest sample."""
    body = "/CapsuleHero/Geo/Body"

    def to_samples(stage):
        points = UsdGeom.Mesh(stage.GetPrimAtPath(body)).GetPointsAttr()
        rest = points.Get()
        points.Clear()
        points.Set(rest, 5.0)
        points.Set([p * 2 for p in rest], 10.0)  # an animation after the rest frame
        if start is not None:
            stage.SetStartTimeCode(start)
            stage.SetEndTimeCode(10.0)

    example, path = _example_copy(tmp_path, to_samples)
    want = read.read_character(Usd.Stage.Open(str(example)))
    got = read.read_character(Usd.Stage.Open(str(path)))
    assert got.time == 5.0 and any("time 5" in note for note in got.notes)
    np.testing.assert_allclose(got.vertices, want.vertices, atol=1e-6)
    # Asked for, a time is kept; the default time still reads a stage with default values.
    assert read.read_character(Usd.Stage.Open(str(path)), time=10.0).time == 10.0
    assert want.time is None and want.notes == ()


def test_hole_faces_shape_nothing_and_all_holes_is_refused(tmp_path):
    head = "/CapsuleHero/Geo/Head"

    def half_holes(stage):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(head))
        mesh.CreateHoleIndicesAttr(list(range(0, len(mesh.GetFaceVertexCountsAttr().Get()), 2)))

    example, path = _example_copy(tmp_path, half_holes)
    whole = read.read_character(Usd.Stage.Open(str(example)))
    holed = read.read_character(Usd.Stage.Open(str(path)))
    head_tris = lambda ch: len(ch.parts[[p.path for p in ch.parts].index(head)].triangles)  # noqa: E731
    assert head_tris(holed) == head_tris(whole) // 2
    assert len(holed.vertices) == len(whole.vertices)  # the points are still bound

    def all_holes(stage):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(head))
        mesh.CreateHoleIndicesAttr(list(range(len(mesh.GetFaceVertexCountsAttr().Get()))))

    _, path = _example_copy(tmp_path, all_holes)
    with pytest.raises(InputError, match=f"{head}: every face is a hole"):
        read.read_character(Usd.Stage.Open(str(path)))


def test_point_instancer_prototypes_are_no_part_of_the_character(tmp_path):
    """Prototypes beneath a PointInstancer are drawn only where it copies them: a prop scattered
    beside the character (here, copies of its own head) neither shapes nor joins it."""
    from pxr import Sdf

    def scatter_heads(stage):
        instancer = UsdGeom.PointInstancer.Define(stage, "/CapsuleHero/Scatter")
        UsdGeom.Scope.Define(stage, "/CapsuleHero/Scatter/Prototypes")
        Sdf.CopySpec(stage.GetRootLayer(), "/CapsuleHero/Geo/Head", stage.GetRootLayer(), "/CapsuleHero/Scatter/Prototypes/Head")
        instancer.CreatePrototypesRel().SetTargets(["/CapsuleHero/Scatter/Prototypes/Head"])
        instancer.CreateProtoIndicesAttr([0, 0])
        instancer.CreatePositionsAttr([(3.0, 0.0, 0.0), (-3.0, 0.0, 0.0)])

    example, path = _example_copy(tmp_path, scatter_heads)
    got = read.read_character(Usd.Stage.Open(str(path)))
    assert [p.path for p in got.parts] == [p.path for p in read.read_character(Usd.Stage.Open(str(example))).parts]
