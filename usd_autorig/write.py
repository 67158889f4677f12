"""Skeleton + skin weights -> UsdSkel: a SkelRoot, a Skeleton and a SkelBindingAPI on every mesh.

By default OUT is a new layer that sublayers IN by a relative path and holds only the rig (overs and
new prims); IN is never opened for writing.  ``flatten=True`` writes one self-contained stage
instead (the only way to .usdz, and the only way to rig meshes that sit at the root).

This is the entry room; the work is done in ``outfile`` (output paths, atomic files, export),
``skelroot`` (which prim becomes the SkelRoot and the transforms baked between it and the meshes),
``authoring`` (the Skeleton and the bindings) and ``validation`` (validators and the rest pose check).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pxr import Sdf, Tf, Usd, UsdSkel

from . import __version__, autorigapi, naming
from .authoring import author_metadata, author_skeleton, bind_mesh, bind_rigid_extras, check_rig_data
from .errors import RigFailure, UsageError
from .autorigapi import RigRecord, file_sha256
from .outfile import EXTENSIONS, atomic_output, check_input_layer, check_output_path, export, first_line, input_reference
from .read import CharacterMesh
from .skeleton import Skeleton
from .skelroot import (bake_intermediates, check_placement, choose_skel_root, handle_old_rigs, make_real,
                       type_intermediates, type_skel_root, unique_child, working_stage, world_snapshot,
                       wrap_at_root)
from .validation import REST_POSE_TOLERANCE, character_height, rest_pose_check, rest_pose_error, validate

__all__ = ["EXTENSIONS", "REST_POSE_TOLERANCE", "RigRecord", "WriteReport", "atomic_output", "check_output_path",
           "rest_pose_error", "validate", "write_rig", "write_rigs"]


@dataclass
class WriteReport:
    output_path: str
    skel_root: str
    skeleton: str
    bound_meshes: list[str]
    notes: list[str] = field(default_factory=list)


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
    record: RigRecord | None = None,
    profile: str | naming.Profile = naming.DEFAULT,
) -> WriteReport:
    """Author the rig for ``character`` (read from ``stage``, opened on ``input_path``) into OUT.

    ``weights`` is any object with ``.indices`` (N, K) int and ``.weights`` (N, K) float arrays,
    N = len(character.vertices), rows into ``skeleton.names``.  ``record`` is what the SkelRoot's
    AutoRigAPI says about the rig beyond the tool, the profile and the input (None: only those);
    ``profile`` names the joints (``naming.load``).
    """
    return write_rigs(stage, input_path, output_path, [(character, skeleton, weights, record)],
                      flatten=flatten, replace=replace, time=time, profile=profile)[0]


def write_rigs(
    stage: Usd.Stage,
    input_path: str,
    output_path: str,
    rigs,
    *,
    flatten: bool = False,
    replace: bool = False,
    time: float | None = None,
    profile: str | naming.Profile = naming.DEFAULT,
) -> list[WriteReport]:
    """Author several characters' rigs, each under its own SkelRoot, into one OUT.

    ``rigs`` is a sequence of ``(character, skeleton, weights, record)`` (see :func:`write_rig`);
    the characters' meshes must not share a SkelRoot (their common ancestors must differ).
    """
    out = check_output_path(input_path, output_path, flatten)
    profile = naming.load(profile)
    if not rigs:
        raise RigFailure(f"{output_path}: nothing to write")
    if time is None:
        time = rigs[0][0].time
    tc = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    in_layer = check_input_layer(stage, input_path, output_path, out)
    checked = [check_rig_data(c, s, w, output_path) for c, s, w, _ in rigs]
    input_sha256 = file_sha256(input_path)

    reports = []
    try:
        work, root = working_stage(stage, in_layer, flatten)
        for (character, skeleton, _, record), (indices, values) in zip(rigs, checked):
            skel_root_path, skel_path, paths, notes = _author_rig(
                work, character, skeleton, indices, values, flatten, replace, tc, output_path, profile
            )
            if any(r.skel_root == str(skel_root_path) for r in reports):
                raise RigFailure(f"{output_path}: two characters would share the SkelRoot {skel_root_path}")
            autorigapi.author(work.GetPrimAtPath(skel_root_path), version=__version__, profile=profile.label,
                              input_layer=input_reference(input_path, out), input_sha256=input_sha256,
                              record=record, joint_count=len(skeleton.names), where=output_path)
            reports.append(WriteReport(output_path=out, skel_root=str(skel_root_path), skeleton=str(skel_path),
                                       bound_meshes=[str(p) for p in paths], notes=notes))
        author_metadata(work, in_layer, rigs[0][0], Sdf.Path(reports[0].skel_root), flatten, reports[0].notes)
        height = max(character_height(c.vertices, c.up_axis) for c, _, _, _ in rigs)
        error, problems = rest_pose_check(work, tc, height)
        if problems:
            raise RigFailure(f"{output_path}: UsdSkel does not accept the rig: {problems[0]}")
        if error > REST_POSE_TOLERANCE:
            raise RigFailure(f"{output_path}: UsdSkel rest pose is off the mesh by {error:.2e} of the height")
    except Tf.ErrorException as exc:
        raise RigFailure(f"{output_path}: USD refused an edit: {first_line(exc)}") from None
    export(root, out, in_layer, input_path, flatten, output_path)
    return reports


def _author_rig(work, character, skeleton, indices, values, flatten, replace, tc, output_path, profile):
    """Author one character's rig on the working stage; return what was made."""
    notes: list[str] = []
    paths = [Sdf.Path(p.path) for p in character.parts]
    make_real(work, paths, notes)

    skel_root_path = choose_skel_root(work, paths)
    if skel_root_path == Sdf.Path.absoluteRootPath:
        if not flatten:
            raise UsageError(
                f"{output_path}: the meshes have no common parent prim to become the SkelRoot "
                f"(they sit at the stage root); use --flatten to wrap them in one"
            )
        skel_root_path, paths = wrap_at_root(work, paths, notes)

    handle_old_rigs(work, skel_root_path, set(paths), flatten, replace, output_path, notes)

    # World transforms before anything that could move a prim; every edit below must keep them.
    snapshot = world_snapshot(work, skel_root_path, tc)
    type_skel_root(work, skel_root_path, snapshot, tc, notes)
    intermediates = type_intermediates(work, skel_root_path, paths, notes)
    bake_intermediates(work, skel_root_path, intermediates, set(paths), snapshot, tc, notes)
    check_placement(work, paths, character, tc, output_path)

    skel_world = snapshot[skel_root_path]
    skel_path = unique_child(work, skel_root_path, "Skeleton")
    author_skeleton(work, skel_path, skeleton, skel_world, profile, notes)
    UsdSkel.BindingAPI.Apply(work.GetPrimAtPath(skel_root_path)).CreateSkeletonRel().SetTargets([skel_path])
    for i, path in enumerate(paths):
        sl = character.part_slice(i)
        bind = snapshot[path] @ np.linalg.inv(skel_world)
        bind_mesh(work.GetPrimAtPath(path), skel_path, indices[sl], values[sl], bind, len(skeleton.names), output_path)
    bind_rigid_extras(work, skel_root_path, skel_path, set(paths), skeleton, skel_world, tc, notes, output_path)
    return skel_root_path, skel_path, paths, notes


