"""Builders of bad inputs for the CLI tests: each writes one file (plus what it needs) into a folder.

Every builder is ``builder(directory: Path) -> Path`` and returns the input file to pass as IN.
Shapes are built in metres, Y up, in human sizes (so that only the defect under test can refuse
them), under one root Xform that is the defaultPrim.  The example character's variants copy
``examples/capsule_hero.usda`` and damage exactly one thing.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import numpy as np
import trimesh
import trimesh.creation
import trimesh.geometry
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "capsule_hero.usda"
EXAMPLE_ROOT = "/CapsuleHero"
EXAMPLE_GEO = "/CapsuleHero/Geo"
EXAMPLE_BODY = "/CapsuleHero/Geo/Body"
EXAMPLE_HEAD = "/CapsuleHero/Geo/Head"


def sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def listing(directory) -> list[str]:
    """Every entry of ``directory``, hidden ones included (temp files are hidden)."""
    return sorted(os.listdir(directory))


# ----------------------------------------------------------------------------------------------
# Stage helpers


def new_stage(path: Path, up: str = "Y", meters_per_unit: float = 1.0, root: str = "/Root") -> Usd.Stage:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    prim = UsdGeom.Xform.Define(stage, root).GetPrim()
    stage.SetDefaultPrim(prim)
    return stage


def add_mesh(stage: Usd.Stage, path: str, vertices, faces=None, *, counts=None, indices=None) -> UsdGeom.Mesh:
    """A Mesh prim from (n, 3) vertices and (m, k) faces, or from raw counts/indices."""
    mesh = UsdGeom.Mesh.Define(stage, path)
    vertices = np.asarray(vertices, dtype=np.float64)
    if faces is not None:
        faces = np.asarray(faces, dtype=np.int64)
        counts = np.full(len(faces), faces.shape[1])
        indices = faces.ravel()
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(vertices, dtype=np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([int(c) for c in counts]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([int(i) for i in indices]))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    finite = vertices[np.isfinite(vertices).all(axis=1)]
    if len(finite):
        mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*finite.min(axis=0)), Gf.Vec3f(*finite.max(axis=0))]))
    return mesh


def add_trimesh(stage: Usd.Stage, path: str, mesh: trimesh.Trimesh) -> UsdGeom.Mesh:
    return add_mesh(stage, path, mesh.vertices, mesh.faces)


def shape_stage(path: Path, parts: dict[str, trimesh.Trimesh]) -> Path:
    """A Y-up stage in metres with one mesh prim per part under /Root."""
    stage = new_stage(path)
    for name, mesh in parts.items():
        add_trimesh(stage, f"/Root/{name}", mesh)
    stage.GetRootLayer().Save()
    return path


def copy_example(directory: Path, name: str = "capsule_hero.usda") -> Path:
    target = Path(directory) / name
    shutil.copyfile(EXAMPLE, target)
    return target


def edit_example(directory: Path, name: str, edit) -> Path:
    """A copy of the example with ``edit(stage)`` applied and saved (as .usda or .usdc by name)."""
    directory = Path(directory)
    src = copy_example(directory, ".src-" + Path(name).stem + ".usda")
    layer = Sdf.Layer.FindOrOpen(str(src))
    stage = Usd.Stage.Open(layer)
    edit(stage)
    target = directory / name
    layer.Export(str(target))
    os.unlink(src)
    return target


def _set_points(stage, path, fn):
    attr = UsdGeom.Mesh(stage.GetPrimAtPath(path)).GetPointsAttr()
    pts = np.asarray(attr.Get(), dtype=np.float64)
    attr.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(fn(pts), dtype=np.float32)))


# ----------------------------------------------------------------------------------------------
# Shapes (trimesh builds Z-up; these helpers take Y-up points)


def _to_y_up(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Rotate a Z-up trimesh so that its +Z becomes +Y."""
    mesh = mesh.copy()
    mesh.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    return mesh


def box(lo, hi) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi - lo)
    m.apply_translation((lo + hi) / 2)
    return m


def capsule(a, b, radius, count=(16, 16)) -> trimesh.Trimesh:
    """A capsule whose axis runs from ``a`` to ``b`` (sphere centres)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = b - a
    m = trimesh.creation.capsule(height=float(np.linalg.norm(axis)), radius=radius, count=list(count))
    m.apply_transform(trimesh.geometry.align_vectors([0, 0, 1], axis / np.linalg.norm(axis)))
    m.apply_translation((a + b) / 2)
    return m


def cube(directory: Path) -> Path:
    return shape_stage(Path(directory) / "cube.usda", {"Cube": box((-0.5, 0, -0.5), (0.5, 1.0, 0.5))})


def uv_sphere(directory: Path) -> Path:
    m = trimesh.creation.uv_sphere(radius=0.85, count=[32, 32])
    m.apply_translation((0, 0.85, 0))
    return shape_stage(Path(directory) / "sphere.usda", {"Sphere": m})


def plane(directory: Path) -> Path:
    """A standing sheet 1 m wide and 1.8 m tall facing +Z (a billboard), subdivided into a grid."""
    nx, ny = 10, 18
    xs, ys = np.meshgrid(np.linspace(-0.5, 0.5, nx + 1), np.linspace(0, 1.8, ny + 1))
    verts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    quads = []
    for j in range(ny):
        for i in range(nx):
            a = j * (nx + 1) + i
            quads.append([a, a + 1, a + nx + 2, a + nx + 1])
    stage = new_stage(Path(directory) / "plane.usda")
    add_mesh(stage, "/Root/Plane", verts, quads)
    stage.GetRootLayer().Save()
    return Path(directory) / "plane.usda"


def ground_plane(directory: Path) -> Path:
    """A flat 2 m x 2 m ground plane: no extent along up at all."""
    nx = 8
    xs, zs = np.meshgrid(np.linspace(-1, 1, nx + 1), np.linspace(-1, 1, nx + 1))
    verts = np.stack([xs.ravel(), np.zeros(xs.size), zs.ravel()], axis=1)
    quads = [[j * (nx + 1) + i, j * (nx + 1) + i + nx + 1, j * (nx + 1) + i + nx + 2, j * (nx + 1) + i + 1]
             for j in range(nx) for i in range(nx)]
    stage = new_stage(Path(directory) / "ground_plane.usda")
    add_mesh(stage, "/Root/Ground", verts, quads)
    stage.GetRootLayer().Save()
    return Path(directory) / "ground_plane.usda"


def chair(directory: Path) -> Path:
    """Four legs, a seat and a back: seen from the front, two 'legs' and a body but no arms or head."""
    parts = {}
    for i, (x, z) in enumerate([(-0.22, -0.22), (0.22, -0.22), (-0.22, 0.22), (0.22, 0.22)]):
        parts[f"Leg{i}"] = box((x - 0.025, 0, z - 0.025), (x + 0.025, 0.45, z + 0.025))
    parts["Seat"] = box((-0.25, 0.45, -0.25), (0.25, 0.5, 0.25))
    parts["Back"] = box((-0.25, 0.5, -0.25), (0.25, 1.0, -0.2))
    return shape_stage(Path(directory) / "chair.usda", parts)


def quadruped(directory: Path) -> Path:
    """A dog-like animal of capsules: body along +Z, four legs, neck and head forward."""
    parts = {
        "Body": capsule((0, 0.75, -0.45), (0, 0.75, 0.45), 0.22),
        "Neck": capsule((0, 0.85, 0.5), (0, 1.15, 0.7), 0.09),
        "HeadGeo": capsule((0, 1.2, 0.72), (0, 1.15, 0.95), 0.1),
        "Tail": capsule((0, 0.85, -0.65), (0, 1.0, -0.95), 0.04),
    }
    for name, x, z in [("FrontLeft", 0.14, 0.38), ("FrontRight", -0.14, 0.38),
                       ("BackLeft", 0.14, -0.38), ("BackRight", -0.14, -0.38)]:
        parts[name] = capsule((x, 0.06, z), (x, 0.7, z), 0.06)
    return shape_stage(Path(directory) / "quadruped.usda", parts)


def tree(directory: Path) -> Path:
    trunk = _to_y_up(trimesh.creation.cylinder(radius=0.15, segment=[[0, 0, 0], [0, 0, 2.2]], sections=24))
    crown = trimesh.creation.uv_sphere(radius=1.0, count=[32, 32])
    crown.apply_translation((0, 2.8, 0))
    return shape_stage(Path(directory) / "tree.usda", {"Trunk": trunk, "Crown": crown})


NON_HUMANOIDS = {
    "cube": cube,
    "uv_sphere": uv_sphere,
    "plane": plane,
    "chair": chair,
    "quadruped": quadruped,
    "tree": tree,
}


# ----------------------------------------------------------------------------------------------
# Broken files


def empty_file(directory: Path) -> Path:
    path = Path(directory) / "empty.usda"
    path.write_bytes(b"")
    return path


def not_usd_text(directory: Path) -> Path:
    path = Path(directory) / "notes.usda"
    path.write_text("This is a shopping list, not a USD file.\nmilk\neggs\n")
    return path


def not_usd_binary(directory: Path) -> Path:
    path = Path(directory) / "random.usdc"
    path.write_bytes(np.random.default_rng(7).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    return path


def png_named_usd(directory: Path) -> Path:
    path = Path(directory) / "picture.usd"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(200))
    return path


def truncated_usdc(directory: Path) -> Path:
    full = Path(directory) / ".full.usdc"
    Sdf.Layer.FindOrOpen(str(EXAMPLE)).Export(str(full))
    data = full.read_bytes()
    full.unlink()
    path = Path(directory) / "truncated.usdc"
    path.write_bytes(data[: len(data) // 2])
    return path


def usda_syntax_error(directory: Path) -> Path:
    text = EXAMPLE.read_text()
    marker = 'def Mesh "Body"'
    assert marker in text
    path = Path(directory) / "syntax_error.usda"
    path.write_text(text.replace(marker, 'def Mesh "Body" ((( = ', 1))
    return path


def missing_sublayer(directory: Path) -> Path:
    copy_example(directory, "hero.usda")
    path = Path(directory) / "missing_sublayer.usda"
    layer = Sdf.Layer.CreateNew(str(path))
    layer.subLayerPaths.append("./hero.usda")
    layer.subLayerPaths.append("./no_such_layer.usda")
    layer.defaultPrim = "CapsuleHero"
    layer.Save()
    return path


def missing_reference(directory: Path) -> Path:
    copy_example(directory, "hero.usda")
    path = Path(directory) / "missing_reference.usda"
    stage = new_stage(path, root="/World")
    hero = stage.DefinePrim("/World/Hero", "Xform")
    hero.GetReferences().AddReference("./hero.usda")
    prop = stage.DefinePrim("/World/Prop", "Xform")
    prop.GetReferences().AddReference("./no_such_asset.usda")
    stage.GetRootLayer().Save()
    return path


def cyclic_sublayer(directory: Path) -> Path:
    """The example with itself among its own sublayers."""
    path = copy_example(directory, "cyclic.usda")
    layer = Sdf.Layer.FindOrOpen(str(path))
    layer.subLayerPaths.append("./cyclic.usda")
    layer.Save()
    return path


def reference_cycle(directory: Path) -> Path:
    """a.usda references b.usda, which references a.usda."""
    a, b = Path(directory) / "cycle_a.usda", Path(directory) / "cycle_b.usda"
    for this, other, name in ((a, b, "A"), (b, a, "B")):
        layer = Sdf.Layer.CreateNew(str(this))
        prim = Sdf.CreatePrimInLayer(layer, f"/{name}")
        prim.specifier = Sdf.SpecifierDef
        prim.referenceList.Prepend(Sdf.Reference(f"./{other.name}"))
        layer.defaultPrim = name
        layer.Save()
    return a


def named_pipe(directory: Path) -> Path:
    """A FIFO named like a USD file: opening it would block the batch forever."""
    path = Path(directory) / "pipe.usda"
    os.mkfifo(path)
    return path


def no_extension(directory: Path) -> Path:
    """A good .usda whose name has no extension: USD cannot tell its format."""
    return copy_example(directory, "character")


def foreign_extension(directory: Path) -> Path:
    """A good .usda named .fbx: no USD file format plugin reads that extension."""
    return copy_example(directory, "character.fbx")


# ----------------------------------------------------------------------------------------------
# Nothing to rig


def points_only(directory: Path) -> Path:
    path = Path(directory) / "points_only.usda"
    stage = new_stage(path)
    pts = UsdGeom.Points.Define(stage, "/Root/Cloud")
    rng = np.random.default_rng(1)
    xyz = rng.uniform((-0.3, 0, -0.2), (0.3, 1.8, 0.2), (500, 3))
    pts.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(xyz.astype(np.float32)))
    pts.CreateWidthsAttr(Vt.FloatArray([0.01] * len(xyz)))
    stage.GetRootLayer().Save()
    return path


def curves_only(directory: Path) -> Path:
    path = Path(directory) / "curves_only.usda"
    stage = new_stage(path)
    curves = UsdGeom.BasisCurves.Define(stage, "/Root/Hair")
    n, k = 20, 6
    xyz = [(0.01 * i, 1.6 + 0.03 * j, 0.0) for i in range(n) for j in range(k)]
    curves.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*p) for p in xyz]))
    curves.CreateCurveVertexCountsAttr(Vt.IntArray([k] * n))
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateWidthsAttr(Vt.FloatArray([0.002] * len(xyz)))
    stage.GetRootLayer().Save()
    return path


def only_invisible(directory: Path) -> Path:
    def edit(stage):
        UsdGeom.Imageable(stage.GetPrimAtPath(EXAMPLE_ROOT)).MakeInvisible()

    return edit_example(directory, "invisible.usda", edit)


def only_guide(directory: Path) -> Path:
    def edit(stage):
        for path in (EXAMPLE_BODY, EXAMPLE_HEAD):
            UsdGeom.Imageable(stage.GetPrimAtPath(path)).CreatePurposeAttr(UsdGeom.Tokens.guide)

    return edit_example(directory, "guide.usda", edit)


def no_meshes(directory: Path) -> Path:
    path = Path(directory) / "no_meshes.usda"
    stage = new_stage(path)
    UsdGeom.Xform.Define(stage, "/Root/Empty")
    UsdGeom.Cube.Define(stage, "/Root/Empty/ImplicitCube")  # a gprim, but not a mesh
    stage.GetRootLayer().Save()
    return path


def handful_of_points(directory: Path) -> Path:
    path = Path(directory) / "four_points.usda"
    stage = new_stage(path)
    verts = [(0, 0, 0), (0.5, 0, 0), (0, 1.7, 0), (0, 0, 0.3)]
    add_mesh(stage, "/Root/Tetra", verts, [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)])
    stage.GetRootLayer().Save()
    return path


# ----------------------------------------------------------------------------------------------
# Broken geometry (the example with one defect)


def nan_point(directory: Path) -> Path:
    def edit(stage):
        def fn(p):
            p[123] = (np.nan, 0, 0)
            return p

        _set_points(stage, EXAMPLE_BODY, fn)

    return edit_example(directory, "nan_point.usda", edit)


def deep_nan_point(directory: Path) -> Path:
    """The NaN point of ``nan_point`` in a body 200 Xforms deep: the prim path alone is longer
    than a log line, and the line must still end with what is wrong."""
    def edit(stage):
        path = EXAMPLE_ROOT
        for level in range(200):
            path += f"/Level{level}"
            UsdGeom.Xform.Define(stage, path)
        layer = stage.GetRootLayer()
        Sdf.CopySpec(layer, EXAMPLE_GEO, layer, path + "/Geo")
        stage.RemovePrim(EXAMPLE_GEO)

        def fn(p):
            p[123] = (np.nan, 0, 0)
            return p

        _set_points(stage, path + "/Geo/Body", fn)

    return edit_example(directory, "deep_nan_point.usda", edit)


def all_faces_holes(directory: Path) -> Path:
    """Every face of both meshes listed in holeIndices: nothing is left to render."""
    def edit(stage):
        for path in (EXAMPLE_BODY, EXAMPLE_HEAD):
            mesh = UsdGeom.Mesh(stage.GetPrimAtPath(path))
            mesh.CreateHoleIndicesAttr(list(range(len(mesh.GetFaceVertexCountsAttr().Get()))))

    return edit_example(directory, "all_faces_holes.usda", edit)


def hole_index_out_of_range(directory: Path) -> Path:
    def edit(stage):
        UsdGeom.Mesh(stage.GetPrimAtPath(EXAMPLE_HEAD)).CreateHoleIndicesAttr([0, 10**6])

    return edit_example(directory, "hole_index_out_of_range.usda", edit)


def point_instancer_only(directory: Path) -> Path:
    """A crowd: the character only as a PointInstancer's prototype, scattered twice."""
    def edit(stage):
        instancer = UsdGeom.PointInstancer.Define(stage, "/Crowd")
        UsdGeom.Scope.Define(stage, "/Crowd/Prototypes")
        layer = stage.GetRootLayer()
        Sdf.CopySpec(layer, EXAMPLE_GEO, layer, "/Crowd/Prototypes/Hero")
        stage.RemovePrim(EXAMPLE_ROOT)
        instancer.CreatePrototypesRel().SetTargets(["/Crowd/Prototypes/Hero"])
        instancer.CreateProtoIndicesAttr([0, 0])
        instancer.CreatePositionsAttr([(-2.0, 0.0, 0.0), (2.0, 0.0, 0.0)])
        layer.defaultPrim = "Crowd"

    return edit_example(directory, "point_instancer_only.usda", edit)


def up_axis_x(directory: Path) -> Path:
    """upAxis "X": USD allows only Y or Z."""
    return edit_example(directory, "up_axis_x.usda", lambda stage: stage.SetMetadata("upAxis", "X"))


def meters_per_unit_zero(directory: Path) -> Path:
    return edit_example(directory, "meters_per_unit_zero.usda", lambda stage: stage.SetMetadata("metersPerUnit", 0.0))


def meters_per_unit_negative(directory: Path) -> Path:
    return edit_example(directory, "meters_per_unit_negative.usda", lambda stage: stage.SetMetadata("metersPerUnit", -0.01))


def inf_point(directory: Path) -> Path:
    def edit(stage):
        def fn(p):
            p[77] = (0, np.inf, 0)
            return p

        _set_points(stage, EXAMPLE_HEAD, fn)

    return edit_example(directory, "inf_point.usdc", edit)


def index_out_of_range(directory: Path) -> Path:
    def edit(stage):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(EXAMPLE_BODY))
        n = len(mesh.GetPointsAttr().Get())
        idx = list(mesh.GetFaceVertexIndicesAttr().Get())
        idx[10] = n + 5
        mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray(idx))

    return edit_example(directory, "index_out_of_range.usda", edit)


def negative_index(directory: Path) -> Path:
    def edit(stage):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(EXAMPLE_HEAD))
        idx = list(mesh.GetFaceVertexIndicesAttr().Get())
        idx[4] = -1
        mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray(idx))

    return edit_example(directory, "negative_index.usda", edit)


def counts_not_adding_up(directory: Path) -> Path:
    def edit(stage):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(EXAMPLE_BODY))
        counts = list(mesh.GetFaceVertexCountsAttr().Get())
        counts[-1] += 1
        mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray(counts))

    return edit_example(directory, "bad_counts.usda", edit)


def count_below_three(directory: Path) -> Path:
    def edit(stage):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(EXAMPLE_BODY))
        counts = list(mesh.GetFaceVertexCountsAttr().Get())
        counts[0], counts[1] = 2, 4  # still adds up
        mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray(counts))

    return edit_example(directory, "count_two.usda", edit)


def degenerate_faces(directory: Path) -> Path:
    """Twenty points on one line, every triangle of them zero-area."""
    path = Path(directory) / "degenerate.usda"
    stage = new_stage(path)
    verts = [(0, 0.09 * i, 0) for i in range(20)]
    add_mesh(stage, "/Root/Sliver", verts, [(i, i + 1, i + 2) for i in range(18)])
    stage.GetRootLayer().Save()
    return path


def huge_point(directory: Path) -> Path:
    """One finite but absurd point (1e30 m) in the head: the character's extent is astronomical."""

    def edit(stage):
        def fn(p):
            p[227, 2] = 1e30  # along forward only
            return p

        _set_points(stage, EXAMPLE_HEAD, fn)

    return edit_example(directory, "huge_point.usda", edit)


def float32_limit_point(directory: Path) -> Path:
    """A 3e38 point (finite, near the float32 limit) in the body, made a proxy: only the head shapes."""

    def edit(stage):
        def fn(p):
            p[413, 2] = 3e38
            return p

        _set_points(stage, EXAMPLE_BODY, fn)
        UsdGeom.Imageable(stage.GetPrimAtPath(EXAMPLE_BODY)).CreatePurposeAttr(UsdGeom.Tokens.proxy)

    return edit_example(directory, "float32_limit.usda", edit)


def _scaled_example(directory: Path, name: str, factor: float) -> Path:
    def edit(stage):
        for path in (EXAMPLE_BODY, EXAMPLE_HEAD):
            _set_points(stage, path, lambda p: p * factor)
            UsdGeom.Mesh(stage.GetPrimAtPath(path)).GetExtentAttr().Clear()

    return edit_example(directory, name, edit)


def too_small(directory: Path) -> Path:
    """The example scaled to 0.175 mm tall (metersPerUnit stays 1)."""
    return _scaled_example(directory, "tiny.usda", 1e-4)


def too_large(directory: Path) -> Path:
    """The example scaled to 17.5 km tall (metersPerUnit stays 1)."""
    return _scaled_example(directory, "giant.usda", 1e4)


def too_small_by_units(directory: Path) -> Path:
    """The example in its own numbers but metersPerUnit 1e-6: 1.75 micrometres tall."""
    return edit_example(directory, "micro_units.usda", lambda s: UsdGeom.SetStageMetersPerUnit(s, 1e-6))


# ----------------------------------------------------------------------------------------------
# Already rigged


def already_rigged(directory: Path) -> Path:
    """The example with an old rig: /CapsuleHero a SkelRoot, a 3-joint Skeleton, Body bound to it."""

    def edit(stage):
        root = stage.GetPrimAtPath(EXAMPLE_ROOT)
        root.SetTypeName("SkelRoot")
        skel = UsdSkel.Skeleton.Define(stage, "/CapsuleHero/OldSkeleton")
        skel.CreateJointsAttr(Vt.TokenArray(["Root", "Root/Spine", "Root/Spine/Head"]))
        mats = [Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, y, 0)) for y in (0.9, 1.2, 1.5)]
        local = [mats[0], Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 0.3, 0)), Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 0.3, 0))]
        skel.CreateBindTransformsAttr(Vt.Matrix4dArray(mats))
        skel.CreateRestTransformsAttr(Vt.Matrix4dArray(local))
        body = stage.GetPrimAtPath(EXAMPLE_BODY)
        binding = UsdSkel.BindingAPI.Apply(body)
        binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
        n = len(UsdGeom.Mesh(body).GetPointsAttr().Get())
        binding.CreateJointIndicesPrimvar(False, 1).Set(Vt.IntArray([0] * n))
        binding.CreateJointWeightsPrimvar(False, 1).Set(Vt.FloatArray([1.0] * n))
        binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(1))

    return edit_example(directory, "already_rigged.usda", edit)


def with_hidden_proxy_box(directory: Path) -> Path:
    """The example plus an invisible small box under /CapsuleHero/Geo (must still be bound)."""

    def edit(stage):
        m = box((0.05, 1.0, 0.05), (0.12, 1.07, 0.12))
        mesh = add_trimesh(stage, f"{EXAMPLE_GEO}/HiddenBox", m)
        mesh.MakeInvisible()
        proxy = box((-0.12, 1.0, 0.05), (-0.05, 1.07, 0.12))
        add_trimesh(stage, f"{EXAMPLE_GEO}/ProxyBox", proxy).CreatePurposeAttr(UsdGeom.Tokens.proxy)

    return edit_example(directory, "hidden_box.usda", edit)


def with_curves_and_points(directory: Path, what: str) -> Path:
    """The example plus hair (BasisCurves) or a Points prim under /CapsuleHero/Geo, beside the meshes."""

    def edit(stage):
        if what == "hair_curves":
            curves = UsdGeom.BasisCurves.Define(stage, f"{EXAMPLE_GEO}/Hair")
            tips = [(x * 0.01, 1.70 + 0.002 * i, 0.0) for i, x in enumerate(range(-5, 5))]
            pts = [p for x, y, z in tips for p in ((x, y, z), (x, y + 0.05, z - 0.02))]
            curves.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*p) for p in pts]))
            curves.CreateCurveVertexCountsAttr(Vt.IntArray([2] * len(tips)))
            curves.CreateTypeAttr(UsdGeom.Tokens.linear)
            curves.CreateWidthsAttr(Vt.FloatArray([0.002] * len(pts)))
        else:
            points = UsdGeom.Points.Define(stage, f"{EXAMPLE_GEO}/Sparkles")
            points.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(0, 1.0, 0.2), Gf.Vec3f(0.1, 1.1, 0.2)]))
            points.CreateWidthsAttr(Vt.FloatArray([0.01, 0.01]))

    return edit_example(directory, f"with_{what}.usda", edit)


# Every one exits 3.
BAD_INPUTS = {
    "empty_file": empty_file,
    "not_usd_text": not_usd_text,
    "not_usd_binary": not_usd_binary,
    "png_named_usd": png_named_usd,
    "truncated_usdc": truncated_usdc,
    "usda_syntax_error": usda_syntax_error,
    "missing_sublayer": missing_sublayer,
    "missing_reference": missing_reference,
    "cyclic_sublayer": cyclic_sublayer,
    "reference_cycle": reference_cycle,
    "named_pipe": named_pipe,
    "no_extension": no_extension,
    "foreign_extension": foreign_extension,
    "no_meshes": no_meshes,
    "points_only": points_only,
    "curves_only": curves_only,
    "only_invisible": only_invisible,
    "only_guide": only_guide,
    "nan_point": nan_point,
    "inf_point": inf_point,
    "deep_nan_point": deep_nan_point,
    "all_faces_holes": all_faces_holes,
    "hole_index_out_of_range": hole_index_out_of_range,
    "up_axis_x": up_axis_x,
    "point_instancer_only": point_instancer_only,
    "meters_per_unit_zero": meters_per_unit_zero,
    "meters_per_unit_negative": meters_per_unit_negative,
    "index_out_of_range": index_out_of_range,
    "negative_index": negative_index,
    "counts_not_adding_up": counts_not_adding_up,
    "count_below_three": count_below_three,
    "degenerate_faces": degenerate_faces,
    "handful_of_points": handful_of_points,
    "ground_plane": ground_plane,
    "too_small": too_small,
    "too_large": too_large,
    "too_small_by_units": too_small_by_units,
    "huge_point": huge_point,
    "float32_limit_point": float32_limit_point,
    "already_rigged": already_rigged,
    **NON_HUMANOIDS,
}


# ----------------------------------------------------------------------------------------------
# Random damage (the fuzz test draws these ops; each is a plain tuple so that hypothesis can
# shrink and print it)

DAMAGE_PRIMS = (EXAMPLE_ROOT, EXAMPLE_GEO, EXAMPLE_BODY, EXAMPLE_HEAD)
DAMAGE_MESHES = (EXAMPLE_BODY, EXAMPLE_HEAD)
SPECIAL_FLOATS = (0.0, -1.0, 1e-12, 1e12, 1e30, -1e-3, 2.0, 0.5, float("nan"), float("inf"))
RETYPES = {
    "float[]": (Sdf.ValueTypeNames.FloatArray, Vt.FloatArray([1.0, 2.0, 3.0])),
    "string": (Sdf.ValueTypeNames.String, "broken"),
    "int": (Sdf.ValueTypeNames.Int, 7),
    "token": (Sdf.ValueTypeNames.Token, "invisible"),
    "double3[]": (Sdf.ValueTypeNames.Double3Array, Vt.Vec3dArray([Gf.Vec3d(0, 0, 0), Gf.Vec3d(0, 1, 0)])),
    "matrix4d": (Sdf.ValueTypeNames.Matrix4d, Gf.Matrix4d(1)),
    "int[]": (Sdf.ValueTypeNames.IntArray, Vt.IntArray([3, 3, 3])),
}
DAMAGEABLE_ATTRS = ("points", "faceVertexCounts", "faceVertexIndices", "normals", "extent", "visibility",
                    "purpose", "orientation", "xformOpOrder", "primvars:displayColor")


def apply_damage(stage: Usd.Stage, op: tuple) -> None:
    """Apply one damage op to a stage opened on a copy of the example (edits its root layer)."""
    kind = op[0]
    layer = stage.GetRootLayer()
    target = op[1] if len(op) > 1 and isinstance(op[1], str) and op[1].startswith("/") else None
    if target is not None and kind not in ("retype", "delete"):
        prim = stage.GetPrimAtPath(target)
        if not prim or not prim.IsActive():
            return  # an earlier op deactivated or hid it: nothing left to damage
        if kind in ("bad_points", "remove_faces", "shuffle_counts", "orientation", "empty_points") and not (
            prim.IsA(UsdGeom.Mesh) and UsdGeom.Mesh(prim).GetPointsAttr().Get() is not None
            and UsdGeom.Mesh(prim).GetFaceVertexCountsAttr().Get() is not None
            and len(UsdGeom.Mesh(prim).GetPointsAttr().Get()) > 0
            and len(UsdGeom.Mesh(prim).GetFaceVertexCountsAttr().Get()) > 0
        ):
            return  # an earlier op already broke the mesh this op edits
        if kind == "xform" and not prim.IsA(UsdGeom.Xformable):
            return
    if kind == "xform":
        _, prim_path, what, values, n = op
        xf = UsdGeom.Xformable(stage.GetPrimAtPath(prim_path))
        suffix = f"fuzz{n}"
        if what == "translate":
            xf.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble, suffix).Set(Gf.Vec3d(*values))
        elif what == "scale":
            xf.AddScaleOp(UsdGeom.XformOp.PrecisionDouble, suffix).Set(Gf.Vec3d(*values))
        elif what == "rotateXYZ":
            xf.AddRotateXYZOp(UsdGeom.XformOp.PrecisionDouble, suffix).Set(Gf.Vec3d(*values))
        else:  # a whole matrix, possibly singular or non-affine
            m = Gf.Matrix4d(1)
            for i, v in enumerate(values):
                m[i % 4, (i * 3) % 4] = v
            xf.AddTransformOp(UsdGeom.XformOp.PrecisionDouble, suffix).Set(m)
    elif kind == "bad_points":
        _, mesh_path, where, value = op
        attr = UsdGeom.Mesh(stage.GetPrimAtPath(mesh_path)).GetPointsAttr()
        pts = np.asarray(attr.Get(), dtype=np.float64)
        for i in where:
            pts[i % len(pts), i % 3] = value
        attr.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(pts, dtype=np.float32)))
    elif kind == "remove_faces":
        _, mesh_path, start, count, consistent = op
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(mesh_path))
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
        indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
        start = start % len(counts)
        stop = min(len(counts), start + count)
        offsets = np.concatenate([[0], np.cumsum(counts)])
        new_counts = np.concatenate([counts[:start], counts[stop:]])
        if consistent:
            indices = np.concatenate([indices[: offsets[start]], indices[offsets[stop]:]])
        mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray([int(c) for c in new_counts]))
        mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray([int(i) for i in indices]))
    elif kind == "shuffle_counts":
        _, mesh_path, seed, how = op
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(mesh_path))
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
        rng = np.random.default_rng(seed)
        if how == "merge":  # pairs of triangles into hexagons: adds up, topology changes
            k = min(len(counts) // 2, 50)
            counts = np.concatenate([np.full(k, 6), counts[2 * k:]])
        elif how == "random":  # a few counts changed at random: usually does not add up
            idx = rng.integers(0, len(counts), 5)
            counts[idx] = rng.integers(0, 7, 5)
        else:  # permutation of a heterogeneous list that still adds up
            counts = np.concatenate([[4, 2], counts[2:]])
            counts = rng.permutation(counts)
        mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray([int(c) for c in counts]))
    elif kind == "retype":
        _, prim_path, attr_name, type_key = op
        spec = layer.GetPrimAtPath(prim_path)
        if spec is None:
            spec = Sdf.CreatePrimInLayer(layer, prim_path)
        if attr_name in spec.properties:
            spec.RemoveProperty(spec.properties[attr_name])
        type_name, value = RETYPES[type_key]
        new = Sdf.AttributeSpec(spec, attr_name, type_name)
        new.default = value
    elif kind == "delete":
        _, prim_path, attr_name = op
        spec = layer.GetPrimAtPath(prim_path)
        if spec is not None and attr_name in spec.properties:
            spec.RemoveProperty(spec.properties[attr_name])
    elif kind == "visibility":
        _, prim_path, invisible = op
        img = UsdGeom.Imageable(stage.GetPrimAtPath(prim_path))
        img.MakeInvisible() if invisible else img.MakeVisible()
    elif kind == "purpose":
        _, prim_path, purpose = op
        UsdGeom.Imageable(stage.GetPrimAtPath(prim_path)).CreatePurposeAttr(purpose)
    elif kind == "stage_meta":
        _, key, value = op
        layer.pseudoRoot.SetInfo(key, value)
    elif kind == "orientation":
        _, mesh_path = op
        UsdGeom.Mesh(stage.GetPrimAtPath(mesh_path)).GetOrientationAttr().Set(UsdGeom.Tokens.leftHanded)
    elif kind == "empty_points":
        _, mesh_path = op
        UsdGeom.Mesh(stage.GetPrimAtPath(mesh_path)).GetPointsAttr().Set(Vt.Vec3fArray())
    elif kind == "deactivate":
        _, prim_path = op
        stage.GetPrimAtPath(prim_path).SetActive(False)
    elif kind == "retype_prim":
        _, prim_path, type_name = op
        stage.GetPrimAtPath(prim_path).SetTypeName(type_name)
    else:
        raise ValueError(f"unknown damage {op!r}")


def damaged_example(directory: Path, name: str, ops) -> Path:
    def edit(stage):
        for op in ops:
            apply_damage(stage, op)

    return edit_example(directory, name, edit)
