"""Stage -> one world-space triangle mesh, with the map back to every mesh prim's own points.

Every UsdGeom.Mesh under the chosen root is read (instance proxies included), at one time code.
Visible meshes of purpose default or render *shape* the skeleton; all meshes are *bound*, so that
hidden and proxy meshes follow the rig too.  Broken geometry is refused, naming the prim and what is
wrong, never silently repaired: a rig built on repaired geometry would not match the file.

Opening the file (and refusing a broken one) is :mod:`stagefile`'s, telling the characters on one
stage apart :mod:`characters`'; both are offered here under their old names.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from .characters import split_characters, subset  # noqa: F401  (offered here: the reader's public names)
from .errors import InputError, UsageError
from .stagefile import open_stage  # noqa: F401

# Below this many points a prim cannot be a character part worth binding on its own; a whole stage
# below it is refused (issue: "a handful of points").
MIN_CHARACTER_POINTS = 8
# Coordinates past this are garbage (a light year in millimetres is 1e19): refused, not raycast.
MAX_COORDINATE = 1e20


@dataclass(frozen=True)
class MeshPart:
    """One UsdGeom.Mesh prim as read: its own points in world space and its triangles."""

    path: str
    points_world: np.ndarray  # (n, 3) float64, the prim's points in the stage's world space
    triangles: np.ndarray  # (m, 3) int64, indices into points_world
    local_to_world: np.ndarray  # (4, 4) float64, row-vector convention as Gf.Matrix4d
    shapes_skeleton: bool  # visible, purpose default/render
    instance_proxy: bool

    @property
    def point_count(self) -> int:
        return len(self.points_world)


@dataclass(frozen=True)
class CharacterMesh:
    """All mesh parts of a character concatenated; ``vertex_offsets[i]`` starts part i."""

    parts: tuple[MeshPart, ...]
    vertices: np.ndarray  # (N, 3) float64 world
    faces: np.ndarray  # (M, 3) int64 into vertices
    shaping_faces: np.ndarray  # (M,) bool: the face belongs to a part that shapes the skeleton
    vertex_offsets: np.ndarray  # (P + 1,)
    up_axis: str
    meters_per_unit: float
    root_path: str
    source: str = ""
    time: float | None = None
    notes: tuple[str, ...] = field(default=())

    def part_slice(self, index: int) -> slice:
        return slice(int(self.vertex_offsets[index]), int(self.vertex_offsets[index + 1]))


def read_character(
    stage: Usd.Stage,
    root: str | None = None,
    time: float | None = None,
) -> CharacterMesh:
    """Read every mesh under ``root`` (default: the whole stage) into one world-space mesh."""
    source = stage.GetRootLayer().identifier
    if root is None:
        root_prim = stage.GetPseudoRoot()
    else:
        if not Sdf.Path.IsValidPathString(root):
            raise UsageError(f"{source}: --prim {root!r} is not a valid prim path")
        root_prim = stage.GetPrimAtPath(root)
        if not root_prim or not root_prim.IsValid():
            raise UsageError(f"{source}: no prim at {root}")
    notes = []
    if time is None:
        time = rest_time(stage, root_prim)
        if time is not None:
            notes.append(f"the meshes have only time samples: read at time {time:g}")
    timecode = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)

    xform_cache = UsdGeom.XformCache(timecode)
    parts: list[MeshPart] = []
    prototypes = 0
    for prim in _scene_prims(root_prim):
        if prim.IsA(UsdGeom.PointInstancer):
            prototypes += sum(1 for p in Usd.PrimRange(prim) if p.IsA(UsdGeom.Mesh))
            continue
        if not prim.IsA(UsdGeom.Mesh):
            continue
        part = _read_mesh(prim, timecode, xform_cache, source)
        if part is not None:
            parts.append(part)

    if not parts and prototypes:
        raise InputError(f"{source}: nothing to rig: the only meshes under {root_prim.GetPath()} are a "
                         "PointInstancer's prototypes (drawn only where it copies them)")
    if not parts:
        raise InputError(f"{source}: nothing to rig: no UsdGeom.Mesh with faces under {root_prim.GetPath()}")
    if not any(p.shapes_skeleton for p in parts):
        raise InputError(
            f"{source}: nothing to rig: every mesh under {root_prim.GetPath()} is invisible or guide purpose"
        )
    offsets = np.cumsum([0] + [p.point_count for p in parts])
    vertices = np.concatenate([p.points_world for p in parts])
    faces = np.concatenate([p.triangles + offsets[i] for i, p in enumerate(parts)])
    shaping = np.concatenate([np.full(len(p.triangles), p.shapes_skeleton) for p in parts])
    if int(sum(p.point_count for p in parts if p.shapes_skeleton)) < MIN_CHARACTER_POINTS:
        raise InputError(f"{source}: nothing to rig: only a handful of points")
    return CharacterMesh(
        parts=tuple(parts),
        vertices=vertices,
        faces=faces,
        shaping_faces=shaping,
        vertex_offsets=offsets,
        up_axis=str(UsdGeom.GetStageUpAxis(stage)),
        meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(stage)),
        root_path=str(root_prim.GetPath()),
        source=source,
        time=time,
        notes=tuple(notes),
    )


def _scene_prims(root_prim: Usd.Prim):
    """Every prim under ``root_prim`` (instance proxies included) but what lies below a
    PointInstancer: its prototypes are drawn only where it scatters them, never where they stand,
    so they are no part of a character (and UsdSkel cannot bind what an instancer copies).  The
    PointInstancer itself is yielded."""
    prims = iter(Usd.PrimRange(root_prim, Usd.TraverseInstanceProxies()))
    for prim in prims:
        yield prim
        if prim.IsA(UsdGeom.PointInstancer):
            prims.PruneChildren()


def rest_time(stage: Usd.Stage, root_prim: Usd.Prim) -> float | None:
    """The time to read a character at when none is asked for: None (the default time) unless some
    mesh's points, faces or transform have time samples but no default value -- a cache exported
    from an animation package -- and then the stage's start time, else the earliest sample.

    Read at the default time, such a mesh has no points at all.
    """
    earliest = []
    prims = list(_scene_prims(root_prim))
    ancestor = root_prim.GetParent()
    while ancestor and not ancestor.IsPseudoRoot():
        prims.append(ancestor)
        ancestor = ancestor.GetParent()
    for prim in prims:  # the character's prims, a handful to a few thousand
        attrs = []
        if prim.IsA(UsdGeom.Mesh):
            mesh = UsdGeom.Mesh(prim)
            attrs += [mesh.GetPointsAttr(), mesh.GetFaceVertexCountsAttr(), mesh.GetFaceVertexIndicesAttr()]
        if prim.IsA(UsdGeom.Xformable):
            attrs += [op.GetAttr() for op in UsdGeom.Xformable(prim).GetOrderedXformOps()]
        for attr in attrs:  # a few per prim
            if attr and attr.GetNumTimeSamples() and attr.Get(Usd.TimeCode.Default()) is None:
                earliest.append(attr.GetTimeSamples()[0])
    if not earliest:
        return None
    return float(stage.GetStartTimeCode()) if stage.HasAuthoredTimeCodeRange() else float(min(earliest))


def _read_mesh(prim: Usd.Prim, timecode, xform_cache, source: str) -> MeshPart | None:
    mesh = UsdGeom.Mesh(prim)
    where = f"{source}: {prim.GetPath()}"
    points = mesh.GetPointsAttr().Get(timecode)
    counts = mesh.GetFaceVertexCountsAttr().Get(timecode)
    indices = mesh.GetFaceVertexIndicesAttr().Get(timecode)
    if points is None or len(points) == 0:
        if counts:
            raise InputError(f"{where}: mesh has faces but no points")
        return None  # an empty mesh prim is a placeholder, not a broken one
    points = np.asarray(points, dtype=np.float64)
    counts = np.asarray(counts if counts is not None else [], dtype=np.int64)
    indices = np.asarray(indices if indices is not None else [], dtype=np.int64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"{where}: points are not 3-vectors")
    if not np.isfinite(points).all():
        bad = int((~np.isfinite(points).all(axis=1)).sum())
        raise InputError(f"{where}: {bad} point(s) are NaN or infinite")
    if np.abs(points).max() > MAX_COORDINATE:
        raise InputError(f"{where}: points reach {np.abs(points).max():.3g}, beyond any real geometry ({MAX_COORDINATE:g})")
    if len(counts) == 0:
        raise InputError(f"{where}: mesh has points but no faces")
    if (counts < 3).any():
        raise InputError(f"{where}: faceVertexCounts holds a face of fewer than 3 vertices")
    if int(counts.sum()) != len(indices):
        raise InputError(
            f"{where}: faceVertexCounts add up to {int(counts.sum())} but faceVertexIndices has {len(indices)}"
        )
    if len(indices) and (indices.min() < 0 or indices.max() >= len(points)):
        raise InputError(
            f"{where}: faceVertexIndices out of range (points: {len(points)}, max index {int(indices.max())})"
        )
    triangles = triangulate(counts, indices)
    holes = mesh.GetHoleIndicesAttr().Get(timecode)
    if holes is not None and len(holes):
        # Faces a renderer leaves out shape nothing; their points are still bound.
        holes = np.asarray(holes, dtype=np.int64)
        if holes.min() < 0 or holes.max() >= len(counts):
            raise InputError(f"{where}: holeIndices out of range (faces: {len(counts)}, max index {int(holes.max())})")
        kept = ~np.isin(np.repeat(np.arange(len(counts)), counts - 2), holes)
        if not kept.any():
            raise InputError(f"{where}: every face is a hole (holeIndices)")
        triangles = triangles[kept]
    if mesh.GetOrientationAttr().Get(timecode) == UsdGeom.Tokens.leftHanded:
        triangles = triangles[:, ::-1]
    matrix = np.asarray(xform_cache.GetLocalToWorldTransform(prim), dtype=np.float64)
    if not np.isfinite(matrix).all() or abs(np.linalg.det(matrix[:3, :3])) < 1e-300:
        raise InputError(f"{where}: its world transform is singular or not finite")
    if np.abs(matrix[:3, 3]).max() > 1e-9 * max(1.0, np.abs(matrix).max()) or abs(matrix[3, 3] - 1.0) > 1e-9:
        raise InputError(f"{where}: its world transform is projective, not affine: no skeleton can follow it")
    parent = prim.GetParent()
    while parent and not parent.IsPseudoRoot():
        if parent.IsA(UsdGeom.Gprim):
            raise InputError(f"{where}: is nested under the gprim {parent.GetPath()}: UsdSkel does not bind "
                             "geometry below another gprim")
        parent = parent.GetParent()
    world = points @ matrix[:3, :3] + matrix[3, :3]
    if not np.isfinite(world).all() or np.abs(world).max() > MAX_COORDINATE:
        raise InputError(f"{where}: points overflow once transformed to world space")
    area = triangle_areas(world, triangles)
    if not (area > 0).any():
        raise InputError(f"{where}: every face is degenerate (zero area)")
    imageable = UsdGeom.Imageable(prim)
    visible = imageable.ComputeVisibility(timecode) != UsdGeom.Tokens.invisible
    purpose = imageable.ComputePurpose()
    shapes = visible and purpose in (UsdGeom.Tokens.default_, UsdGeom.Tokens.render)
    return MeshPart(
        path=str(prim.GetPath()),
        points_world=world,
        triangles=triangles[area > 0],
        local_to_world=matrix,
        shapes_skeleton=bool(shapes),
        instance_proxy=prim.IsInstanceProxy(),
    )


def triangulate(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Fan-triangulate polygons given USD's faceVertexCounts / faceVertexIndices (vectorised)."""
    counts = np.asarray(counts, dtype=np.int64)
    if len(counts) and len(indices) == 3 * len(counts) and (counts == 3).all():
        return np.asarray(indices, dtype=np.int64).reshape(-1, 3)  # already triangles (a scan)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    per_face = counts - 2
    face_of_tri = np.repeat(np.arange(len(counts)), per_face)
    # k-th triangle of its face: (v0, v_{k+1}, v_{k+2})
    k = np.arange(int(per_face.sum())) - np.repeat(np.cumsum(per_face) - per_face, per_face)
    base = starts[face_of_tri]
    return np.stack([indices[base], indices[base + k + 1], indices[base + k + 2]], axis=1)


def triangle_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    a = vertices[triangles[:, 0]]
    ab = vertices[triangles[:, 1]] - a
    ac = vertices[triangles[:, 2]] - a
    del a
    # The cross product spelled out: np.cross allocates several temporaries of millions of rows.
    cross = np.empty_like(ab)
    cross[:, 0] = ab[:, 1] * ac[:, 2] - ab[:, 2] * ac[:, 1]
    cross[:, 1] = ab[:, 2] * ac[:, 0] - ab[:, 0] * ac[:, 2]
    cross[:, 2] = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
    return 0.5 * np.linalg.norm(cross, axis=1)
