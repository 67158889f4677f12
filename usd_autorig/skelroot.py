"""The SkelRoot layout: the working stage, which prim becomes the SkelRoot, old rigs under it, and
the transforms between it and the meshes.

Placement is kept identical in UsdSkel and in Blender.  UsdSkel places a skinned mesh by
``geomBindTransform`` relative to the Skeleton; Blender's importer relative to the mesh's parent.
The two agree only if every prim between the SkelRoot and a mesh is an identity, so where one is
not, its transform is baked into the prims below it (world placement unchanged, checked).
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel

from .errors import RigFailure, UsageError

# Matrices equal within this: relative to the translation's size, absolute for the last column.
_EPS = 1e-9
# Root-layer metadata copied from IN: stage metadata is never read from sublayers, and a sublayer
# whose timeCodesPerSecond differs from the root's gets its time samples rescaled.
_COPIED_METADATA = ("timeCodesPerSecond", "framesPerSecond", "startTimeCode", "endTimeCode")
_BAKE_SUFFIX = "autorig"


def working_stage(stage: Usd.Stage, in_layer: Sdf.Layer, flatten: bool):
    """The stage the rig is authored on and its root layer (the layer that becomes OUT)."""
    if flatten:
        root = stage.Flatten()
        # Flatten documents IN's absolute path: machine-specific, so not deterministic across hosts.
        root.documentation = ""
    else:
        root = Sdf.Layer.CreateAnonymous(".usda")
        # Time metadata first, so the sublayer composes with no time rescaling from the start.
        for key in _COPIED_METADATA:
            if in_layer.pseudoRoot.HasInfo(key):
                root.pseudoRoot.SetInfo(key, in_layer.pseudoRoot.GetInfo(key))
        # Composed through IN's identifier; the relative path is written at export.
        root.subLayerPaths.append(in_layer.identifier)
    work = Usd.Stage.Open(root, Usd.Stage.LoadAll)
    work.SetEditTarget(Usd.EditTarget(root))
    return work, root


def make_real(work: Usd.Stage, paths: list[Sdf.Path], notes: list[str]) -> None:
    """Instance proxies cannot be bound: make their instanceable ancestors plain prims in OUT."""
    for path in paths:
        prim = work.GetPrimAtPath(path)
        while prim and prim.IsInstanceProxy():
            # Outermost instance first: the inner ones are proxies until it is made real.
            outer = next((p for p in path.GetPrefixes() if work.GetPrimAtPath(p).IsInstance()), None)
            if outer is None:
                raise RigFailure(f"{path}: instance proxy with no instance above it")
            work.GetPrimAtPath(outer).SetInstanceable(False)
            notes.append(f"made {outer} non-instanceable")
            prim = work.GetPrimAtPath(path)
        if not prim or not prim.IsA(UsdGeom.Mesh):
            raise RigFailure(f"{path}: mesh not found on the stage being written")


def choose_skel_root(work: Usd.Stage, paths: list[Sdf.Path]) -> Sdf.Path:
    common = paths[0]
    for path in paths[1:]:
        common = common.GetCommonPrefix(path)
    # A mesh cannot be the SkelRoot (a single-mesh character, or meshes nested in a mesh).
    while common != Sdf.Path.absoluteRootPath and work.GetPrimAtPath(common).IsA(UsdGeom.Gprim):
        common = common.GetParentPath()
    # An existing SkelRoot around the meshes is reused, not nested.
    for prefix in reversed(common.GetPrefixes()):
        if work.GetPrimAtPath(prefix).IsA(UsdSkel.Root):
            return prefix
    return common


def wrap_at_root(work: Usd.Stage, paths: list[Sdf.Path], notes: list[str]):
    """Flatten mode: move the root prims holding the meshes under a new SkelRoot prim."""
    wrapper = unique_child(work, Sdf.Path.absoluteRootPath, "Character")
    UsdSkel.Root.Define(work, wrapper)
    # In traversal order, so that the meshes keep their order under the wrapper.
    tops = list(dict.fromkeys(p.GetPrefixes()[0] for p in paths))
    layer = work.GetRootLayer()
    default = layer.defaultPrim
    for top in tops:
        # NamespaceEditor (not CopySpec) because it also retargets relationships and connections
        # that point into the moved prims (material bindings, proxyPrim, ...).
        editor = Usd.NamespaceEditor(work)
        if not editor.ReparentPrim(work.GetPrimAtPath(top), work.GetPrimAtPath(wrapper)) or not editor.ApplyEdits():
            raise RigFailure(f"{top}: could not move it under {wrapper}")
    if not default or default in {t.name for t in tops}:
        layer.defaultPrim = wrapper.name
    notes.append(f"wrapped {', '.join(str(t) for t in tops)} in new SkelRoot {wrapper}")
    return wrapper, [p.ReplacePrefix(p.GetPrefixes()[0], wrapper.AppendChild(p.GetPrefixes()[0].name)) for p in paths]


def handle_old_rigs(work, skel_root_path, parts, flatten, replace, where, notes) -> None:
    """An old Skeleton under the SkelRoot is refused, or with ``replace`` deactivated/removed."""
    root_prim = work.GetPrimAtPath(skel_root_path)
    old = [p.GetPath() for p in Usd.PrimRange(root_prim) if p.IsA(UsdSkel.Skeleton)]
    if old and not replace:
        raise UsageError(f"{where}: {old[0]} is already a UsdSkel Skeleton under {skel_root_path}; pass --replace")
    for path in old:
        if flatten:
            work.RemovePrim(path)
            notes.append(f"removed old skeleton {path}")
        else:
            work.GetPrimAtPath(path).SetActive(False)
            notes.append(f"deactivated old skeleton {path}")
    # Old bindings that would survive under the new rig: animation sources (bound to our skeleton
    # by inheritance), per-mesh joint orders (would remap our indices), meshes of the old rig we
    # do not rebind (their indices are into the old skeleton).
    chain = [work.GetPrimAtPath(p) for p in skel_root_path.GetPrefixes()[:-1]]
    for prim in chain + list(Usd.PrimRange(root_prim)):
        binding = UsdSkel.BindingAPI(prim)
        rel = binding.GetAnimationSourceRel()
        if rel and rel.GetTargets():
            rel.SetTargets([])
            notes.append(f"cleared skel:animationSource on {prim.GetPath()}")
        if prim.GetPath() in parts:
            joints = binding.GetJointsAttr()
            if joints and joints.HasAuthoredValue():
                if flatten:
                    prim.RemoveProperty(joints.GetName())
                else:
                    joints.Block()
                notes.append(f"dropped per-mesh skel:joints on {prim.GetPath()}")
        elif old:
            skel_rel = binding.GetSkeletonRel()
            if skel_rel and set(skel_rel.GetTargets()) & set(old):
                skel_rel.SetTargets([])
                notes.append(f"unbound {prim.GetPath()} from the replaced skeleton")


def world_snapshot(work: Usd.Stage, skel_root_path: Sdf.Path, tc) -> dict:
    cache = UsdGeom.XformCache(tc)
    return {p.GetPath(): matrix(cache.GetLocalToWorldTransform(p)) for p in Usd.PrimRange(work.GetPrimAtPath(skel_root_path))}


def type_skel_root(work, path, snapshot, tc, notes) -> None:
    prim = work.GetPrimAtPath(path)
    if prim.IsA(UsdSkel.Root):
        return
    before = prim.GetTypeName() or "typeless"
    prim.SetTypeName("SkelRoot")
    notes.append(f"typed {path} SkelRoot (was {before})")
    # A typeless or Scope prim's xformOps were inert; as a SkelRoot they would apply.
    world = matrix(UsdGeom.XformCache(tc).GetLocalToWorldTransform(prim))
    if not _close(world, snapshot[path]):
        UsdGeom.Xformable(prim).ClearXformOpOrder()
        notes.append(f"cleared the inert xformOps of {path}")


def type_intermediates(work, skel_root_path, paths, notes) -> list[Sdf.Path]:
    """Prims strictly between the SkelRoot and the meshes, typed so that importers see the meshes."""
    between = sorted({a for p in paths for a in p.GetParentPath().GetPrefixes() if a.HasPrefix(skel_root_path) and a != skel_root_path})
    for path in between:
        prim = work.GetPrimAtPath(path)
        if prim.IsA(UsdSkel.Root):
            # A SkelRoot inside ours would own its meshes' bindings.
            prim.SetTypeName("Xform")
            notes.append(f"typed nested SkelRoot {path} Xform")
        elif not prim.IsA(UsdGeom.Imageable):
            has_ops = any(n == "xformOpOrder" or n.startswith("xformOp:") for n in prim.GetPropertyNames())
            new = "Xform" if has_ops else "Scope"
            notes.append(f"typed {path} {new} (was {prim.GetTypeName() or 'typeless'})")
            prim.SetTypeName(new)
    return between


def bake_intermediates(work, skel_root_path, intermediates, parts, snapshot, tc, notes) -> None:
    """Make every prim between SkelRoot and the meshes an identity, keeping world placement."""
    reset = []
    for path in intermediates:
        xf = UsdGeom.Xformable(work.GetPrimAtPath(path))
        if not xf:
            continue
        if xf.TransformMightBeTimeVarying() or xf.GetResetXformStack() or not _close(matrix(xf.GetLocalTransformation(tc)), np.eye(4)):
            reset.append(path)
    time_varying = {p: UsdGeom.Xformable(work.GetPrimAtPath(p)).TransformMightBeTimeVarying() for p in reset}
    for path in reset:
        UsdGeom.Xformable(work.GetPrimAtPath(path)).ClearXformOpOrder()
    intermediate_set = set(intermediates)
    cache = UsdGeom.XformCache(tc)
    baked: list[Sdf.Path] = []

    def below(prim):
        # The first Xformable prim on each branch off the intermediate chain.
        for child in prim.GetChildren():
            if child.GetPath() in intermediate_set:
                continue
            if child.IsA(UsdGeom.Xformable):
                yield child
            else:
                yield from below(child)

    for start in [skel_root_path] + list(intermediates):
        for prim in below(work.GetPrimAtPath(start)):
            path = prim.GetPath()
            xf = UsdGeom.Xformable(prim)
            # A mesh resetting the xform stack would be placed by its local xform in Blender but
            # relative to the SkelRoot by geomBindTransform: bake it too.
            resets_stack = path in parts and xf.GetResetXformStack()
            if _close(matrix(cache.GetLocalToWorldTransform(prim)), snapshot[path]) and not resets_stack:
                continue
            local = snapshot[path] @ np.linalg.inv(matrix(cache.GetParentToWorldTransform(prim)))
            xf.ClearXformOpOrder()
            xf.AddTransformOp(opSuffix=_BAKE_SUFFIX).Set(Gf.Matrix4d(local.tolist()))
            baked.append(path)
            if resets_stack:
                notes.append(f"baked the world transform of {path} (it reset the xform stack)")
    for path in reset:
        count = sum(1 for b in baked if b.HasPrefix(path))
        if count == 0:
            # Its ops never applied (a typeless prim's) or cancelled out: nothing to carry down.
            notes.append(f"cleared the xformOps of {path} (they did not move anything)")
            continue
        varying = " (time-varying: baked at the bind time)" if time_varying[path] else ""
        notes.append(f"baked transform of {path} into {count} prim{'s' if count != 1 else ''}{varying}")


def check_placement(work, paths, character, tc, where) -> None:
    """Every mesh point must stay where IN puts it."""
    cache = UsdGeom.XformCache(tc)
    scale = max(float(np.ptp(character.vertices, axis=0).max()), 1e-12)
    for i, path in enumerate(paths):
        part = character.parts[i]
        prim = work.GetPrimAtPath(path)
        points = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(tc), dtype=np.float64)
        m = matrix(cache.GetLocalToWorldTransform(prim))
        now = points @ m[:3, :3] + m[3, :3]
        if now.shape != part.points_world.shape or np.abs(now - part.points_world).max() > 1e-6 * scale:
            raise RigFailure(f"{where}: {path} would move in OUT (world placement not preserved)")


def unique_child(stage: Usd.Stage, parent: Sdf.Path, base: str) -> Sdf.Path:
    """``parent/base``, or base1, base2, ... if the name is taken (by any prim, even inactive)."""
    name, n = base, 0
    while stage.GetPrimAtPath(parent.AppendChild(name)) or any(
        layer.GetPrimAtPath(parent.AppendChild(name)) for layer in stage.GetLayerStack()
    ):
        n += 1
        name = f"{base}{n}"
    return parent.AppendChild(name)


def matrix(value) -> np.ndarray:
    return np.array(value, dtype=np.float64)


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    scale = max(1.0, float(np.abs(b[3, :3]).max()))
    return bool(np.abs(a[:, :3] - b[:, :3]).max() <= _EPS * scale and np.abs(a[:, 3] - b[:, 3]).max() <= _EPS)


