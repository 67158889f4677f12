"""The bones of a skeleton a rigger made (``--skin-only``): any names, any hierarchy, any joints.

Our own template's bones are simple (weights.bone_segments: each joint owns the segments to its
children, the ``*_End`` leaves own none).  A rigger's skeleton also holds joints that deform nothing
and joints that deform alone:

- a root on the floor between the feet, IK targets and pole vectors outside the body: the segments
  from them run through open air (between the legs, in front of the knee).  A segment is a bone only
  if most of it lies inside the character (generalised winding number, Jacobson et al. 2013, libigl's
  fast version, which holds on open and multi-part meshes);
- a chibi's leg or arm that is one joint with no child: a leaf inside the body is a bone of its own,
  a point at the joint, and the segment into it from its parent stops short of it, so that the
  surface beyond the leaf is the leaf's and not a tie between the two.
"""

from __future__ import annotations

import re

import numpy as np

# Words of a control joint's name (control_joints).
CONTROL_WORDS = {"ik", "pole", "target", "ctrl", "control"}
# Points sampled along each segment for the inside test, and the share that must be inside.
SAMPLES = 9
INSIDE_SHARE = 0.35
WINDING_INSIDE = 0.5
# A leaf's own segment: this fraction of its parent's bone, on past it.
TAIL = 0.5
# A parent's segment into a leaf that is a bone of its own ends this far along (the rest is the leaf's).
INTO_LEAF = 0.8


def control_joints(names) -> np.ndarray:
    """(J,) bool: joints named as rig controls (IK targets, pole vectors, roll controls), which UsdSkel
    carries with no deform flag: "IK" in any case-sensitive spelling, or an ik/pole/target/ctrl/control
    word."""
    out = []
    for name in names:
        leaf = str(name).rsplit("/", 1)[-1].rsplit(":", 1)[-1]
        words = {w for w in re.split(r"[^a-z]+", leaf.lower()) if w}
        out.append("IK" in leaf or bool(words & CONTROL_WORDS)
                   or any(leaf.lower().startswith(w) or leaf.lower().endswith(w) for w in ("pole", "target")))
    return np.array(out, dtype=bool)


def rigger_bones(positions, parents, vertices, faces, names=None):
    """(starts (B, 3), ends (B, 3), owner (B,)) for a rigger's skeleton over a character's mesh."""
    import igl

    positions = np.asarray(positions, dtype=np.float64)
    parents = np.asarray(parents, dtype=np.int64)
    child = np.flatnonzero(parents >= 0)
    has_child = np.zeros(len(parents), dtype=bool)
    has_child[parents[child]] = True
    t = (np.arange(SAMPLES) + 0.5) / SAMPLES
    seg_points = positions[parents[child]][:, None] + t[None, :, None] * (positions[child] - positions[parents[child]])[:, None]
    queries = np.vstack([seg_points.reshape(-1, 3), positions])
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces):
        winding = np.abs(igl.fast_winding_number(np.ascontiguousarray(vertices, dtype=np.float64),
                                                 np.ascontiguousarray(faces), queries))
    else:
        winding = np.ones(len(queries))
    inside = winding > WINDING_INSIDE
    seg_inside = inside[: len(child) * SAMPLES].reshape(len(child), SAMPLES).mean(axis=1) >= INSIDE_SHARE
    # Every leaf is a bone of its own (exporters drop the tail a bone had in the DCC): a segment on
    # from it along its parent's bone, half as long, where that bone is inside; a point at the joint
    # where the way in from the parent is not (a chibi's leg hung from a root on the floor).
    joint_inside = inside[len(child) * SAMPLES:]
    # A root outside the body (on the floor) deforms nothing; neither does a control or anything in it.
    control = control_joints(names) if names is not None else np.zeros(len(parents), dtype=bool)
    seg_inside &= ~control[child] & ~control[parents[child]]
    seg_inside &= ~((parents[parents[child]] < 0) & ~joint_inside[parents[child]])
    joint_inside &= ~control
    leaf = ~has_child & (parents >= 0) & joint_inside  # not an IK target or pole outside the body
    into = np.full(len(parents), -1)
    into[child] = np.arange(len(child))
    if not seg_inside.any() and not leaf.any():  # nothing inside (a skeleton beside the mesh)
        seg_inside[:] = True
    starts, ends = positions[parents[child]], positions[child].copy()
    tail_from = np.flatnonzero(leaf)
    tail_to = positions[tail_from].copy()
    along = seg_inside[into[tail_from]]
    tail_to[along] += TAIL * (positions[tail_from] - positions[parents[tail_from]])[along]
    # The parent's segment into a point leaf stops short of it (the surface beyond is the leaf's).
    point_leaf = np.zeros(len(parents), dtype=bool)
    point_leaf[tail_from[~along]] = True
    short = point_leaf[child]
    ends[short] = starts[short] + INTO_LEAF * (ends[short] - starts[short])
    keep = seg_inside
    return (np.vstack([starts[keep], positions[tail_from]]), np.vstack([ends[keep], tail_to]),
            np.concatenate([parents[child][keep], tail_from]))
