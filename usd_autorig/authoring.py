"""Authoring the rig itself: the Skeleton's bind and rest pose, each mesh's skin binding, rigid
bindings for curves and points, and the layer metadata OUT must carry."""

from __future__ import annotations

import numpy as np
from pxr import Gf, UsdGeom, UsdSkel, Usd, Vt

from . import naming
from .errors import RigFailure, UsageError
from .read import CharacterMesh
from .skeleton import Skeleton
from .skelroot import matrix

def check_rig_data(character: CharacterMesh, skeleton: Skeleton, weights, where: str):
    names = list(skeleton.names)
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise RigFailure(f"{where}: joint names are not unique ({', '.join(dup)})")
    ok, why = UsdSkel.Topology(Vt.IntArray([int(p) for p in skeleton.parents])).Validate()
    if not ok:
        raise RigFailure(f"{where}: skeleton topology is invalid: {why}")
    try:
        indices = np.asarray(weights.indices)
        values = np.asarray(weights.weights, dtype=np.float64)
    except AttributeError:
        raise RigFailure(f"{where}: weights object has no .indices/.weights arrays") from None
    n = len(character.vertices)
    if indices.ndim != 2 or indices.shape != values.shape or indices.shape[0] != n or indices.shape[1] < 1:
        raise RigFailure(f"{where}: skin weights have shape {indices.shape}/{values.shape}, expected ({n}, K)")
    if not np.issubdtype(indices.dtype, np.integer):
        raise RigFailure(f"{where}: joint indices are not integers")
    if indices.min() < 0 or indices.max() >= len(names):
        raise RigFailure(f"{where}: joint indices out of range 0..{len(names) - 1}")
    if not np.isfinite(values).all() or (values < 0).any():
        raise RigFailure(f"{where}: skin weights hold negative or non-finite values")
    if not (values.sum(axis=1) > 0).all():
        raise RigFailure(f"{where}: {int((values.sum(axis=1) <= 0).sum())} vertices have no weight")
    return indices.astype(np.int32), values.astype(np.float32)


def author_skeleton(work, skel_path, skeleton: Skeleton, skel_world: np.ndarray, profile: naming.Profile,
                    notes) -> None:
    """Bind pose in SkelRoot space, each joint a proper rotation + translation; rest = bind.
    Joints named by ``profile``."""
    bind = skeleton.world_matrices() @ np.linalg.inv(skel_world)
    u, s, vt = np.linalg.svd(bind[:, :3, :3])
    # Polar decomposition: the nearest rotation.  A mirroring SkelRoot would leave a reflection;
    # flipping the least significant singular direction makes it proper (det +1).
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    bind[:, :3, :3] = u @ vt
    t_sv = np.linalg.svd(skel_world[:3, :3], compute_uv=False)
    if np.abs(t_sv - 1).max() > 1e-9:
        notes.append("SkelRoot transform has scale: joint matrices re-orthonormalised")
    if (d < 0).any():
        notes.append("SkelRoot transform mirrors: joint frames made proper rotations")
    rest = bind.copy()
    for j, parent in enumerate(skeleton.parents):
        if parent >= 0:
            rest[j] = bind[j] @ np.linalg.inv(bind[parent])
    skel = UsdSkel.Skeleton.Define(work, skel_path)
    tokens = profile.joint_tokens(skeleton.names)
    skel.CreateJointsAttr(Vt.TokenArray(list(naming.joint_paths(tokens, skeleton.parents))))
    skel.CreateJointNamesAttr(Vt.TokenArray(list(profile.joint_names(skeleton.names))))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(bind)))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(rest)))


def bind_mesh(prim, skel_path, indices, values, geom_bind, joint_count, where) -> None:
    k = indices.shape[1]
    vt_indices = Vt.IntArray.FromNumpy(np.ascontiguousarray(indices, dtype=np.int32).ravel())
    vt_weights = Vt.FloatArray.FromNumpy(np.ascontiguousarray(values, dtype=np.float32).ravel())
    # Vt arrays are edited in place by these.
    if not (UsdSkel.SortInfluences(vt_indices, vt_weights, k) and UsdSkel.NormalizeWeights(vt_weights, k)):
        raise RigFailure(f"{where}: {prim.GetPath()}: UsdSkel could not sort/normalise the influences")
    ok, why = UsdSkel.BindingAPI.ValidateJointIndices(vt_indices, joint_count)
    if not ok:
        raise RigFailure(f"{where}: {prim.GetPath()}: {why}")
    binding = UsdSkel.BindingAPI.Apply(prim)
    binding.CreateSkeletonRel().SetTargets([skel_path])
    binding.CreateJointIndicesPrimvar(False, k).Set(vt_indices)
    binding.CreateJointWeightsPrimvar(False, k).Set(vt_weights)
    binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(geom_bind.tolist()))


def author_metadata(work, in_layer, character, skel_root_path, flatten, notes) -> None:
    # The effective values IN had (authored or fallback), written explicitly.
    UsdGeom.SetStageUpAxis(work, UsdGeom.Tokens.y if character.up_axis == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(work, character.meters_per_unit)
    layer = work.GetRootLayer()
    if not flatten and in_layer.defaultPrim:
        layer.defaultPrim = in_layer.defaultPrim
    if not layer.defaultPrim:
        # Without one OUT cannot be referenced by path alone (and validators refuse it).
        layer.defaultPrim = skel_root_path.GetPrefixes()[0].name
        notes.append(f"IN has no defaultPrim: set {layer.defaultPrim} in OUT")


def bind_rigid_extras(work, skel_root_path, skel_path, bound, skeleton, skel_world, tc, notes, where) -> None:
    """Curves and points under the SkelRoot (hair, fur guides, particles) follow the nearest bone
    rigidly: they inherit the skeleton binding anyway, and left without influences UsdSkel cannot
    skin them (and they would stay behind when the character moves)."""
    xcache = UsdGeom.XformCache(tc)
    starts, ends, owner = _bones(skeleton)
    for prim in Usd.PrimRange(work.GetPrimAtPath(skel_root_path), Usd.TraverseInstanceProxies()):
        if prim.GetPath() in bound or not prim.IsA(UsdGeom.PointBased) or prim.IsA(UsdGeom.Mesh):
            continue
        points = UsdGeom.PointBased(prim).GetPointsAttr().Get(tc)
        if not points:
            continue
        world = matrix(xcache.GetLocalToWorldTransform(prim))
        local = np.asarray(points, dtype=np.float64)
        if not np.isfinite(local).all():
            raise UsageError(f"{where}: {prim.GetPath()}: points are NaN or infinite")
        center = (local @ world[:3, :3] + world[3, :3]).mean(axis=0)
        joint = int(owner[np.argmin(_segment_distance(center, starts, ends))])
        binding = UsdSkel.BindingAPI.Apply(prim)
        binding.CreateSkeletonRel().SetTargets([skel_path])
        binding.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([joint]))
        binding.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
        binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d((world @ np.linalg.inv(skel_world)).tolist()))
        notes.append(f"bound {prim.GetPath()} rigidly to {skeleton.names[joint]}")


def _bones(skeleton: Skeleton):
    """World-space bone segments (joint -> child), each owned by its parent joint."""
    pairs = [(p, j) for j, p in enumerate(skeleton.parents) if p >= 0 and not skeleton.names[j].endswith("_End")]
    owner = np.array([p for p, _ in pairs])
    return skeleton.positions[owner], skeleton.positions[[j for _, j in pairs]], owner


def _segment_distance(point, starts, ends):
    seg = ends - starts
    t = np.clip(((point - starts) * seg).sum(axis=1) / np.maximum((seg * seg).sum(axis=1), 1e-300), 0.0, 1.0)
    return np.linalg.norm(starts + t[:, None] * seg - point, axis=1)


