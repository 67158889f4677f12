"""A Skeleton already on the input stage (``--skin-only``): a rigger placed the joints, we only weight.

Read through UsdSkel's own queries (UsdSkel.Cache, SkeletonQuery, Topology), never written: the
skeleton is kept exactly, its joints, bind and rest transforms untouched.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from .errors import InputError
from .skeleton import Skeleton


@dataclass(frozen=True)
class GivenSkeleton:
    path: str  # the Skeleton prim
    joints: tuple[str, ...]  # its joint tokens, as authored
    skeleton: Skeleton  # world-space joints at bind (names: the tokens' leaf names)


def find_skeleton(stage: Usd.Stage, root: str | None, where: str, time: float | None = None) -> GivenSkeleton:
    """The one Skeleton under ``root`` (the stage when None), read at bind; refused in one line if
    there is none, several, or UsdSkel cannot read it."""
    top = stage.GetPrimAtPath(root) if root else stage.GetPseudoRoot()
    found = [p for p in Usd.PrimRange(top, Usd.TraverseInstanceProxies()) if p.IsA(UsdSkel.Skeleton)] if top else []
    if not found:
        raise InputError(f"{where}: --skin-only binds to a UsdSkel Skeleton on the stage, and there is none"
                         + (f" under {root}" if root else ""))
    if len(found) > 1:
        listed = ", ".join(str(p.GetPath()) for p in found[:3])
        raise InputError(f"{where}: --skin-only: {len(found)} Skeletons on the stage ({listed}); pick one with --prim")
    prim = found[0]
    skel = UsdSkel.Skeleton(prim)
    query = UsdSkel.Cache().GetSkelQuery(skel)
    joints = tuple(str(j) for j in (skel.GetJointsAttr().Get() or ()))
    if not query or not joints:
        raise InputError(f"{where}: {prim.GetPath()}: UsdSkel cannot read this Skeleton (no joints, or a broken topology)")
    ok, why = query.GetTopology().Validate()
    if not ok:
        raise InputError(f"{where}: {prim.GetPath()}: the Skeleton's joint hierarchy is invalid: {why}")
    parents = tuple(int(p) for p in query.GetTopology().GetParentIndices())
    tc = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    skel_world = np.array(UsdGeom.XformCache(tc).GetLocalToWorldTransform(prim), dtype=np.float64)
    bind = skel.GetBindTransformsAttr().Get()
    if bind is not None and len(bind) == len(joints):
        local = np.array(bind, dtype=np.float64).reshape(-1, 4, 4)
    else:  # no bind pose authored: the rest pose is where the meshes were modelled
        local = np.array(query.ComputeJointSkelTransforms(tc, True), dtype=np.float64).reshape(-1, 4, 4)
    world = local @ skel_world  # Gf row-vector convention: translation in row 3
    if not np.isfinite(world).all():
        raise InputError(f"{where}: {prim.GetPath()}: the Skeleton's bind transforms are not finite")
    axes = world[:, :3, :3] / np.maximum(np.linalg.norm(world[:, :3, :3], axis=2, keepdims=True), 1e-300)
    names = tuple(j.rsplit("/", 1)[-1] for j in joints)
    return GivenSkeleton(str(prim.GetPath()), joints, Skeleton(names, parents, world[:, 3, :3].copy(), axes))
