"""Skeleton + skin weights -> UsdSkel: a SkelRoot, a Skeleton and a SkelBindingAPI on every mesh.

By default OUT is a new layer that sublayers IN by a relative path and holds only the rig (overs and
new prims); IN is never opened for writing.  ``flatten=True`` writes one self-contained stage
instead (the only way to .usdz, and the only way to rig meshes that sit at the root).

Placement is kept identical in UsdSkel and in Blender.  UsdSkel places a skinned mesh by
``geomBindTransform`` relative to the Skeleton; Blender's importer relative to the mesh's parent.
The two agree only if every prim between the SkelRoot and a mesh is an identity, so where one is
not, its transform is baked into the prims below it (world placement unchanged, checked).

The file appears atomically (temp file in OUT's directory, then ``os.replace``): a failure or a
SIGINT/SIGTERM leaves an existing OUT byte-identical and no temp file behind.
"""

from __future__ import annotations

import os
import signal
import tempfile
import threading
import time as time_module
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, UsdUtils, UsdValidation, Vt

from .errors import RigFailure, UsageError
from .read import CharacterMesh
from .skeleton import Skeleton

EXTENSIONS = (".usda", ".usdc", ".usd", ".usdz")
# Rest pose skinned by UsdSkel must land on the static mesh within this fraction of the height.
REST_POSE_TOLERANCE = 1e-4
# Matrices equal within this: relative to the translation's size, absolute for the last column.
_EPS = 1e-9
# usdz entries carry the file's mtime as a local-time DOS date: a fixed local date keeps two
# packagings byte-identical, in any time zone.
_USDZ_DATE = (2000, 1, 1, 0, 0, 0, 0, 0, -1)
# Root-layer metadata copied from IN: stage metadata is never read from sublayers, and a sublayer
# whose timeCodesPerSecond differs from the root's gets its time samples rescaled.
_COPIED_METADATA = ("timeCodesPerSecond", "framesPerSecond", "startTimeCode", "endTimeCode")
_BAKE_SUFFIX = "autorig"


@dataclass
class WriteReport:
    output_path: str
    skel_root: str
    skeleton: str
    bound_meshes: list[str]
    notes: list[str] = field(default_factory=list)


# ----------------------------------------------------------------------------------------------
# Output path and atomic writing


def check_output_path(input_path: str, output_path: str, flatten: bool) -> str:
    """Refuse an OUT that cannot be written as asked; return its absolute path."""
    out = os.path.abspath(output_path)
    ext = _extension(out)
    if ext not in EXTENSIONS:
        raise UsageError(f"{output_path}: unknown output extension {ext or '(none)'!r}; use one of {', '.join(EXTENSIONS)}")
    if ext == ".usdz" and not flatten:
        raise UsageError(f"{output_path}: .usdz output needs --flatten (a package cannot sublayer its input)")
    parent = os.path.dirname(out)
    if not os.path.exists(parent):
        raise UsageError(f"{output_path}: output directory {parent} does not exist")
    if not os.path.isdir(parent):
        raise UsageError(f"{output_path}: {parent} is not a directory")
    if os.path.isdir(out):
        raise UsageError(f"{output_path}: is a directory")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{output_path}: output directory {parent} is not writable")
    if _same_file(input_path, out):
        raise UsageError(f"{output_path}: output is the input file; IN is never overwritten")
    return out


@contextmanager
def atomic_output(path: str):
    """Yield a hidden temp path next to ``path``; on success it replaces ``path`` atomically.

    On any exception, and on SIGINT/SIGTERM (handlers installed for the duration, old ones
    restored), the temp file is removed and an existing ``path`` is left untouched.  SIGINT then
    raises KeyboardInterrupt, SIGTERM SystemExit(143).
    """
    path = os.path.abspath(path)
    directory, name = os.path.split(path)
    tmp = os.path.join(directory, f".{name}.tmp-{os.getpid()}{_extension(name)}")

    def remove_tmp():
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass

    def on_signal(signum, _frame):
        remove_tmp()
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)

    previous = {}
    # signal.signal only works in the main thread; elsewhere the exception path still cleans up.
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        remove_tmp()
        raise
    finally:
        for sig, handler in previous.items():
            # None: a handler installed outside Python; the default is the nearest we can restore.
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)


# ----------------------------------------------------------------------------------------------
# Writing


def write_rig(
    stage: Usd.Stage,
    input_path: str,
    output_path: str,
    character: CharacterMesh,
    skeleton: Skeleton,
    weights,
    *,
    flatten: bool = False,
    replace: bool = False,
    time: float | None = None,
) -> WriteReport:
    """Author the rig for ``character`` (read from ``stage``, opened on ``input_path``) into OUT.

    ``weights`` is any object with ``.indices`` (N, K) int and ``.weights`` (N, K) float arrays,
    N = len(character.vertices), rows into ``skeleton.names``.
    """
    return write_rigs(stage, input_path, output_path, [(character, skeleton, weights)],
                      flatten=flatten, replace=replace, time=time)[0]


def write_rigs(
    stage: Usd.Stage,
    input_path: str,
    output_path: str,
    rigs,
    *,
    flatten: bool = False,
    replace: bool = False,
    time: float | None = None,
) -> list[WriteReport]:
    """Author several characters' rigs, each under its own SkelRoot, into one OUT.

    ``rigs`` is a sequence of ``(character, skeleton, weights)``; the characters' meshes must not
    share a SkelRoot (their common ancestors must differ).
    """
    out = check_output_path(input_path, output_path, flatten)
    if not rigs:
        raise RigFailure(f"{output_path}: nothing to write")
    if time is None:
        time = rigs[0][0].time
    tc = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    in_layer = stage.GetRootLayer()
    if not _same_file(in_layer.realPath or in_layer.identifier, input_path):
        raise RigFailure(f"{output_path}: the stage given is not opened on {input_path}")
    if in_layer.dirty:
        raise RigFailure(f"{input_path}: the input layer has unsaved edits in memory; OUT would not match IN")
    if any(_same_file(layer.realPath, out) for layer in stage.GetUsedLayers() if layer.realPath):
        raise UsageError(f"{output_path}: is a layer the input depends on; writing it would change IN")
    checked = [_check_rig_data(c, s, w, output_path) for c, s, w in rigs]

    reports = []
    try:
        work, root = _working_stage(stage, in_layer, flatten)
        for (character, skeleton, _), (indices, values) in zip(rigs, checked):
            skel_root_path, skel_path, paths, notes = _author_rig(
                work, character, skeleton, indices, values, flatten, replace, tc, output_path
            )
            if any(r.skel_root == str(skel_root_path) for r in reports):
                raise RigFailure(f"{output_path}: two characters would share the SkelRoot {skel_root_path}")
            reports.append(WriteReport(output_path=out, skel_root=str(skel_root_path), skeleton=str(skel_path),
                                       bound_meshes=[str(p) for p in paths], notes=notes))
        _author_metadata(work, in_layer, rigs[0][0], Sdf.Path(reports[0].skel_root), flatten, reports[0].notes)
        height = max(_height(c.vertices, c.up_axis) for c, _, _ in rigs)
        error, problems = _rest_pose_check(work, tc, height)
        if problems:
            raise RigFailure(f"{output_path}: UsdSkel does not accept the rig: {problems[0]}")
        if error > REST_POSE_TOLERANCE:
            raise RigFailure(f"{output_path}: UsdSkel rest pose is off the mesh by {error:.2e} of the height")
    except Tf.ErrorException as exc:
        raise RigFailure(f"{output_path}: USD refused an edit: {_first_line(exc)}") from None
    _export(root, out, in_layer, input_path, flatten, output_path)
    return reports


def _author_rig(work, character, skeleton, indices, values, flatten, replace, tc, output_path):
    """Author one character's rig on the working stage; return what was made."""
    notes: list[str] = []
    paths = [Sdf.Path(p.path) for p in character.parts]
    _make_real(work, paths, notes)

    skel_root_path = _choose_skel_root(work, paths)
    if skel_root_path == Sdf.Path.absoluteRootPath:
        if not flatten:
            raise UsageError(
                f"{output_path}: the meshes have no common parent prim to become the SkelRoot "
                f"(they sit at the stage root); use --flatten to wrap them in one"
            )
        skel_root_path, paths = _wrap_at_root(work, paths, notes)

    _handle_old_rigs(work, skel_root_path, set(paths), flatten, replace, output_path, notes)

    # World transforms before anything that could move a prim; every edit below must keep them.
    snapshot = _world_snapshot(work, skel_root_path, tc)
    _type_skel_root(work, skel_root_path, snapshot, tc, notes)
    intermediates = _type_intermediates(work, skel_root_path, paths, notes)
    _bake_intermediates(work, skel_root_path, intermediates, set(paths), snapshot, tc, notes)
    _check_placement(work, paths, character, tc, output_path)

    skel_world = snapshot[skel_root_path]
    skel_path = _unique_child(work, skel_root_path, "Skeleton")
    _author_skeleton(work, skel_path, skeleton, skel_world, notes)
    UsdSkel.BindingAPI.Apply(work.GetPrimAtPath(skel_root_path)).CreateSkeletonRel().SetTargets([skel_path])
    for i, path in enumerate(paths):
        sl = character.part_slice(i)
        bind = snapshot[path] @ np.linalg.inv(skel_world)
        _bind_mesh(work.GetPrimAtPath(path), skel_path, indices[sl], values[sl], bind, len(skeleton.names), output_path)
    _bind_rigid_extras(work, skel_root_path, skel_path, set(paths), skeleton, skel_world, tc, notes, output_path)
    return skel_root_path, skel_path, paths, notes


def _bind_rigid_extras(work, skel_root_path, skel_path, bound, skeleton, skel_world, tc, notes, where) -> None:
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
        world = _np(xcache.GetLocalToWorldTransform(prim))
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


def _check_rig_data(character: CharacterMesh, skeleton: Skeleton, weights, where: str):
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


def _working_stage(stage: Usd.Stage, in_layer: Sdf.Layer, flatten: bool):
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


def _make_real(work: Usd.Stage, paths: list[Sdf.Path], notes: list[str]) -> None:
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


def _choose_skel_root(work: Usd.Stage, paths: list[Sdf.Path]) -> Sdf.Path:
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


def _wrap_at_root(work: Usd.Stage, paths: list[Sdf.Path], notes: list[str]):
    """Flatten mode: move the root prims holding the meshes under a new SkelRoot prim."""
    wrapper = _unique_child(work, Sdf.Path.absoluteRootPath, "Character")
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


def _handle_old_rigs(work, skel_root_path, parts, flatten, replace, where, notes) -> None:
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


def _world_snapshot(work: Usd.Stage, skel_root_path: Sdf.Path, tc) -> dict:
    cache = UsdGeom.XformCache(tc)
    return {p.GetPath(): _np(cache.GetLocalToWorldTransform(p)) for p in Usd.PrimRange(work.GetPrimAtPath(skel_root_path))}


def _type_skel_root(work, path, snapshot, tc, notes) -> None:
    prim = work.GetPrimAtPath(path)
    if prim.IsA(UsdSkel.Root):
        return
    before = prim.GetTypeName() or "typeless"
    prim.SetTypeName("SkelRoot")
    notes.append(f"typed {path} SkelRoot (was {before})")
    # A typeless or Scope prim's xformOps were inert; as a SkelRoot they would apply.
    world = _np(UsdGeom.XformCache(tc).GetLocalToWorldTransform(prim))
    if not _close(world, snapshot[path]):
        UsdGeom.Xformable(prim).ClearXformOpOrder()
        notes.append(f"cleared the inert xformOps of {path}")


def _type_intermediates(work, skel_root_path, paths, notes) -> list[Sdf.Path]:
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


def _bake_intermediates(work, skel_root_path, intermediates, parts, snapshot, tc, notes) -> None:
    """Make every prim between SkelRoot and the meshes an identity, keeping world placement."""
    reset = []
    for path in intermediates:
        xf = UsdGeom.Xformable(work.GetPrimAtPath(path))
        if not xf:
            continue
        if xf.TransformMightBeTimeVarying() or xf.GetResetXformStack() or not _close(_np(xf.GetLocalTransformation(tc)), np.eye(4)):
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
            if _close(_np(cache.GetLocalToWorldTransform(prim)), snapshot[path]) and not resets_stack:
                continue
            local = snapshot[path] @ np.linalg.inv(_np(cache.GetParentToWorldTransform(prim)))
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


def _check_placement(work, paths, character, tc, where) -> None:
    """Every mesh point must stay where IN puts it."""
    cache = UsdGeom.XformCache(tc)
    scale = max(float(np.ptp(character.vertices, axis=0).max()), 1e-12)
    for i, path in enumerate(paths):
        part = character.parts[i]
        prim = work.GetPrimAtPath(path)
        points = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(tc), dtype=np.float64)
        m = _np(cache.GetLocalToWorldTransform(prim))
        now = points @ m[:3, :3] + m[3, :3]
        if now.shape != part.points_world.shape or np.abs(now - part.points_world).max() > 1e-6 * scale:
            raise RigFailure(f"{where}: {path} would move in OUT (world placement not preserved)")


def _author_skeleton(work, skel_path, skeleton: Skeleton, skel_world: np.ndarray, notes) -> None:
    """Bind pose in SkelRoot space, each joint a proper rotation + translation; rest = bind."""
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
    skel.CreateJointsAttr(Vt.TokenArray(list(skeleton.paths)))
    skel.CreateJointNamesAttr(Vt.TokenArray(list(skeleton.names)))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(bind)))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(rest)))


def _bind_mesh(prim, skel_path, indices, values, geom_bind, joint_count, where) -> None:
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


def _author_metadata(work, in_layer, character, skel_root_path, flatten, notes) -> None:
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


def _export(root: Sdf.Layer, out: str, in_layer, input_path: str, flatten: bool, where: str) -> None:
    ext = _extension(out)
    if not flatten:
        rel = os.path.relpath(os.path.abspath(input_path), os.path.dirname(out)).replace(os.sep, "/")
        # A copy, so that the working stage does not recompose against an unresolvable path.
        final = Sdf.Layer.CreateAnonymous(ext)
        final.TransferContent(root)
        final.subLayerPaths.clear()
        final.subLayerPaths.append(rel if rel.startswith("../") else f"./{rel}")
    else:
        final = root
    try:
        with atomic_output(out) as tmp:
            if ext == ".usdz":
                with tempfile.TemporaryDirectory(dir=os.path.dirname(out), prefix=".autorig-") as scratch:
                    # Named after OUT: the name is the package's root layer entry.
                    inner = os.path.join(scratch, os.path.splitext(os.path.basename(out))[0] + ".usdc")
                    if not final.Export(inner):
                        raise RigFailure(f"{where}: could not write the layer to package")
                    stamp = time_module.mktime(_USDZ_DATE)
                    os.utime(inner, (stamp, stamp))
                    if not UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(inner), tmp):
                        raise RigFailure(f"{where}: could not create the usdz package")
            elif not final.Export(tmp):
                raise RigFailure(f"{where}: could not write the layer")
    except Tf.ErrorException as exc:
        raise UsageError(f"{where}: cannot write: {_first_line(exc)}") from None
    except OSError as exc:
        raise UsageError(f"{where}: cannot write: {exc.strerror or exc}") from None


# ----------------------------------------------------------------------------------------------
# Validation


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
        errors.append(_first_line(f"{name}: {error.GetMessage()}" + (f" ({', '.join(sites)})" if sites else "")))
    for prim in stage.Traverse():
        if prim.IsA(UsdSkel.Skeleton):
            joints = UsdSkel.Skeleton(prim).GetJointsAttr().Get() or []
            ok, why = UsdSkel.Topology(joints).Validate()
            if not ok:
                errors.append(f"usdSkel: {prim.GetPath()}: {why}")
    up = UsdGeom.GetStageUpAxis(stage)
    error, problems = _rest_pose_check(stage, Usd.TimeCode.Default(), None, up)
    errors.extend(f"usdSkel: {p}" for p in problems)
    if error > REST_POSE_TOLERANCE:
        errors.append(f"usdSkel: rest pose skinned by UsdSkel is off the mesh by {error:.2e} of the height")
    return sorted(errors)


def rest_pose_error(path: str) -> float:
    """Max distance between UsdSkel's skinned rest pose and the static meshes, over the height."""
    stage, problem = _open_fresh(path)
    if stage is None:
        raise UsageError(problem)
    error, _ = _rest_pose_check(stage, Usd.TimeCode.Default(), None, UsdGeom.GetStageUpAxis(stage))
    return error


def _rest_pose_check(stage, tc, height: float | None, up_axis: str | None = None):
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
        height = _height(np.concatenate(rest_points), up_axis or "Y") if rest_points else 1.0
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
        return None, f"{path}: cannot open: {_first_line(exc)}"
    if stage is None:
        return None, f"{path}: cannot open"
    return stage, ""


# ----------------------------------------------------------------------------------------------
# Helpers


def _unique_child(stage: Usd.Stage, parent: Sdf.Path, base: str) -> Sdf.Path:
    """``parent/base``, or base1, base2, ... if the name is taken (by any prim, even inactive)."""
    name, n = base, 0
    while stage.GetPrimAtPath(parent.AppendChild(name)) or any(
        layer.GetPrimAtPath(parent.AppendChild(name)) for layer in stage.GetLayerStack()
    ):
        n += 1
        name = f"{base}{n}"
    return parent.AppendChild(name)


def _height(points: np.ndarray, up_axis: str) -> float:
    axis = 2 if str(up_axis).upper() == "Z" else 1
    height = float(np.ptp(points[:, axis])) if len(points) else 0.0
    return height if height > 0 else max(float(np.ptp(points, axis=0).max()) if len(points) else 0.0, 1e-12)


def _np(matrix) -> np.ndarray:
    return np.array(matrix, dtype=np.float64)


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    scale = max(1.0, float(np.abs(b[3, :3]).max()))
    return bool(np.abs(a[:, :3] - b[:, :3]).max() <= _EPS * scale and np.abs(a[:, 3] - b[:, 3]).max() <= _EPS)


def _extension(path: str) -> str:
    return os.path.splitext(path)[1].lower()


def _same_file(a: str, b: str) -> bool:
    if not a or not b:
        return False
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _first_line(value) -> str:
    return " ".join(str(value).split())[:300]
