"""Validation of a written file: pxr.UsdValidation's validators, the UsdSkel topology, and the rest
pose as UsdSkel skins it against the static meshes."""

from __future__ import annotations

import os

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, UsdSkel, UsdValidation, Vt

from .errors import UsageError
from .outfile import first_line

# Rest pose skinned by UsdSkel must land on the static mesh within this fraction of the height.
REST_POSE_TOLERANCE = 1e-4


def validate(path: str) -> list[str]:
    """Every Error from pxr.UsdValidation's validators and from the UsdSkel checks; [] if clean."""
    stage, problem = _open_fresh(path)
    if stage is None:
        return [problem]
    errors = []
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    for error in UsdValidation.ValidationContext(validators).Validate(stage):
        if error.GetType() != UsdValidation.ValidationErrorType.Error:
            continue
        name = error.GetValidator().GetMetadata().name if error.GetValidator() else error.GetName()
        sites = [str(s.GetPrim().GetPath()) for s in error.GetSites() if s.IsPrim()]
        errors.append(first_line(f"{name}: {error.GetMessage()}" + (f" ({', '.join(sites)})" if sites else "")))
    for prim in stage.Traverse():
        if prim.IsA(UsdSkel.Skeleton):
            joints = UsdSkel.Skeleton(prim).GetJointsAttr().Get() or []
            ok, why = UsdSkel.Topology(joints).Validate()
            if not ok:
                errors.append(f"usdSkel: {prim.GetPath()}: {why}")
    up = UsdGeom.GetStageUpAxis(stage)
    error, problems = rest_pose_check(stage, Usd.TimeCode.Default(), None, up)
    errors.extend(f"usdSkel: {p}" for p in problems)
    if error > REST_POSE_TOLERANCE:
        errors.append(f"usdSkel: rest pose skinned by UsdSkel is off the mesh by {error:.2e} of the height")
    return sorted(errors)


def rest_pose_error(path: str) -> float:
    """Max distance between UsdSkel's skinned rest pose and the static meshes, over the height."""
    stage, problem = _open_fresh(path)
    if stage is None:
        raise UsageError(problem)
    error, _ = rest_pose_check(stage, Usd.TimeCode.Default(), None, UsdGeom.GetStageUpAxis(stage))
    return error


def rest_pose_check(stage, tc, height: float | None, up_axis: str | None = None):
    """(max skinned-vs-static distance / height, problems) over every skinned prim of ``stage``."""
    problems: list[str] = []
    worst = 0.0
    rest_points = []
    reached: set[Sdf.Path] = set()
    cache = UsdSkel.Cache()
    xcache = UsdGeom.XformCache(tc)
    predicate = Usd.TraverseInstanceProxies()
    for prim in stage.Traverse(predicate):
        if not prim.IsA(UsdSkel.Root):
            continue
        root = UsdSkel.Root(prim)
        cache.Populate(root, predicate)
        for binding in cache.ComputeSkelBindings(root, predicate):
            skel = binding.GetSkeleton()
            query = cache.GetSkelQuery(skel)
            if not query:
                problems.append(f"{skel.GetPath()}: invalid skeleton query")
                continue
            xforms = query.ComputeSkinningTransforms(tc)
            skel_world = _np(xcache.GetLocalToWorldTransform(skel.GetPrim()))
            for target in binding.GetSkinningTargets():
                mesh = target.GetPrim()
                reached.add(mesh.GetPath())
                if not target.HasJointInfluences():
                    continue  # inherits the skeleton but holds no weights: UsdSkel leaves it be
                points = UsdGeom.PointBased(mesh).GetPointsAttr().Get(tc)
                if not points:
                    continue
                local = np.asarray(points, dtype=np.float64)
                m = _np(xcache.GetLocalToWorldTransform(mesh))
                static = local @ m[:3, :3] + m[3, :3]
                if target.IsRigidlyDeformed():
                    rigid = _np(target.ComputeSkinnedTransform(xforms, tc))
                    skinned = local @ rigid[:3, :3] + rigid[3, :3]
                else:
                    work = Vt.Vec3fArray(points)
                    if not target.ComputeSkinnedPoints(xforms, work, tc):
                        problems.append(f"{mesh.GetPath()}: UsdSkel could not skin the mesh")
                        continue
                    skinned = np.asarray(work, dtype=np.float64)
                # Skinned points are in skeleton space.
                skinned = skinned @ skel_world[:3, :3] + skel_world[3, :3]
                worst = max(worst, float(np.linalg.norm(skinned - static, axis=1).max()))
                rest_points.append(static)
    for prim in stage.Traverse(predicate):
        if prim.HasAPI(UsdSkel.BindingAPI) and UsdSkel.IsSkinnablePrim(prim):
            indices = UsdSkel.BindingAPI(prim).GetJointIndicesAttr()
            if indices and indices.HasAuthoredValue() and prim.GetPath() not in reached:
                problems.append(f"{prim.GetPath()}: bound but not reached by UsdSkel (no SkelRoot or skeleton)")
    if height is None:
        height = character_height(np.concatenate(rest_points), up_axis or "Y") if rest_points else 1.0
    return worst / height, problems


def _open_fresh(path: str):
    if not os.path.isfile(path):
        return None, f"{path}: no such file"
    # A layer left open in this process would be served stale after OUT was replaced.
    layer = Sdf.Layer.Find(path)
    if layer is not None:
        layer.Reload(True)
    try:
        stage = Usd.Stage.Open(path, Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        return None, f"{path}: cannot open: {first_line(exc)}"
    if stage is None:
        return None, f"{path}: cannot open"
    return stage, ""


def character_height(points: np.ndarray, up_axis: str) -> float:
    axis = 2 if str(up_axis).upper() == "Z" else 1
    span = float(np.ptp(points[:, axis])) if len(points) else 0.0
    return span if span > 0 else max(float(np.ptp(points, axis=0).max()) if len(points) else 0.0, 1e-12)


def _np(matrix) -> np.ndarray:
    return np.array(matrix, dtype=np.float64)
