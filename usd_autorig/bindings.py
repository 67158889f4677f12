"""--skin-only output: the skin bindings of every mesh to a Skeleton already on the stage, nothing else.

The Skeleton is not touched (joints, bind and rest transforms stay as the rigger authored them); OUT
holds each mesh's SkelBindingAPI (skel:skeleton, jointIndices, jointWeights, geomBindTransform) and,
if no SkelRoot holds both the meshes and the Skeleton yet, their common parent typed SkelRoot.  The
same output rules as the full rig (write.py): a layer over IN or a flattened stage, written atomically.
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Tf, Usd, UsdSkel

from .authoring import author_metadata, bind_mesh
from .errors import InputError, RigFailure, UsageError
from .outfile import check_input_layer, check_output_path, export, first_line
from .read import CharacterMesh
from .skelroot import choose_skel_root, make_real, type_skel_root, working_stage, world_snapshot
from .validation import REST_POSE_TOLERANCE, character_height, rest_pose_check


def write_bindings(stage: Usd.Stage, input_path: str, output_path: str, character: CharacterMesh, skel_path: str,
                   weights, *, flatten: bool = False, time: float | None = None):
    """Bind ``character``'s meshes to the Skeleton at ``skel_path`` with ``weights`` (rows into its
    joints, in its order) and write OUT.  Returns a write.WriteReport."""
    from .write import WriteReport

    out = check_output_path(input_path, output_path, flatten)
    time = character.time if time is None else time
    tc = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    in_layer = check_input_layer(stage, input_path, output_path, out)
    joints = UsdSkel.Skeleton(stage.GetPrimAtPath(skel_path)).GetJointsAttr().Get() or []
    indices = np.asarray(weights.indices, dtype=np.int32)
    values = np.asarray(weights.weights, dtype=np.float32)
    if indices.shape != values.shape or len(indices) != len(character.vertices):
        raise RigFailure(f"{output_path}: skin weights have shape {indices.shape}, expected ({len(character.vertices)}, K)")
    if len(indices) and (indices.min() < 0 or indices.max() >= len(joints)):
        raise RigFailure(f"{output_path}: joint indices out of range 0..{len(joints) - 1}")
    notes: list[str] = []
    try:
        work, root = working_stage(stage, in_layer, flatten)
        paths = [Sdf.Path(p.path) for p in character.parts]
        make_real(work, paths, notes)
        skel = Sdf.Path(skel_path)
        skel_root_path = choose_skel_root(work, paths + [skel])
        if skel_root_path == Sdf.Path.absoluteRootPath:
            raise UsageError(f"{output_path}: the meshes and {skel_path} have no common parent prim to become the SkelRoot")
        if skel_root_path.HasPrefix(skel) or any(skel_root_path.HasPrefix(p) for p in paths):
            raise InputError(f"{input_path}: the meshes and {skel_path} are nested in one another; UsdSkel cannot bind them")
        snapshot = world_snapshot(work, skel_root_path, tc)
        type_skel_root(work, skel_root_path, snapshot, tc, notes)
        skel_world = snapshot[skel]
        for i, path in enumerate(paths):
            prim = work.GetPrimAtPath(path)
            mapping = UsdSkel.BindingAPI(prim).GetJointsAttr()
            if mapping and mapping.HasAuthoredValue():  # a per-mesh joint order would remap our indices
                if flatten:
                    prim.RemoveProperty(mapping.GetName())
                else:
                    mapping.Block()
                notes.append(f"dropped per-mesh skel:joints on {path}")
            sl = character.part_slice(i)
            bind_mesh(prim, skel, indices[sl], values[sl], snapshot[path] @ np.linalg.inv(skel_world), len(joints),
                      output_path)
        author_metadata(work, in_layer, character, skel_root_path, flatten, notes)
        error, problems = rest_pose_check(work, tc, character_height(character.vertices, character.up_axis))
        if problems:
            raise RigFailure(f"{output_path}: UsdSkel does not accept the bindings: {problems[0]}")
        if error > REST_POSE_TOLERANCE:  # the rigger's rest pose is not the bind pose: kept as given
            notes.append(f"the Skeleton's rest pose moves the meshes by {error:.2e} of the height (kept as given)")
    except Tf.ErrorException as exc:
        raise RigFailure(f"{output_path}: USD refused an edit: {first_line(exc)}") from None
    export(root, out, in_layer, input_path, flatten, output_path)
    return WriteReport(output_path=out, skel_root=str(skel_root_path), skeleton=skel_path,
                       bound_meshes=[str(p) for p in paths], notes=notes)
