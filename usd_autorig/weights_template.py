"""Where artists put the template's segments, as rules on our own template skeleton's bones (a
rigger's skeleton, ``--skin-only``, has other names and gets none of them).

- The clavicle takes the top of the shoulder only: below its bone the chest's bone heats.
- A separate head (a chibi's, a helmet) moves with the head over neck and head bones together.
- A loose layer hanging from the trunk (a cape, a hood, hair) is heated by the trunk and head bones.
"""

from __future__ import annotations

import numpy as np

# Template bones that move a separate shell together, the last the one it follows (rigid_units).
RIGID_UNITS = (("Neck", "Head"),)
# Template joints of the trunk and head, the bones a loose layer hangs from (weights_contact.loose_shells).
TRUNK = ("Hips", "Spine", "Spine1", "Spine2", "Neck", "Head")
# Share of a loose layer's points nearest a trunk bone for it to hang from the trunk.
HANGING_SHARE = 0.25
# Template joints that are clavicles (clavicle_owner).
CLAVICLES = ("LeftShoulder", "RightShoulder")
# ... and only its outer part, beyond this fraction of its bone from the chest (the top of the shoulder
# by the arm; the inner part, over the collarbone to the neck, is the chest's in artists' rigs).
CLAVICLE_INNER = 0.5


def trunk_bones(owner, names):
    """Indices of the bones owned by template trunk joints (none without template names)."""
    if names is None:
        return np.zeros(0, dtype=np.int64)
    leaf = _leaf_names(names)
    return np.flatnonzero([leaf[o] in TRUNK for o in owner])


# A loose shell reaching both sides of the body hangs from the trunk whatever share of it is nearest a
# trunk bone (hanging_shells).
HANG_ACROSS = True


def hanging_shells(label, nearest, no_bone, owner, names):
    """(label count,) bool: the shells no bone is inside (``no_bone``, weights_contact.loose_shells)
    that hang from the trunk, so that trunk bones alone heat them: those with HANGING_SHARE of their
    points nearest a trunk bone (``nearest``: each point's nearest bone), and those reaching both sides
    of the body, some points nearest a left limb's bone and some a right one's (a cape behind the back
    and the legs, a necklace, a sheet before both legs).  One sheet across both sides cannot follow
    either limb without tearing between them; what holds it is the trunk between them.  A cape
    reaching down the legs is mostly nearest the thighs and shins, so the share alone depends on how
    deep the spine sits: KayKit_Rogue's cape, a fifth nearest the trunk, went to the legs and arms
    once its Spine joint moved from behind the back to inside it."""
    count = label.max() + 1
    if names is None or len(nearest) == 0:
        return np.zeros(count, dtype=bool)
    near_trunk = np.bincount(label, weights=np.isin(nearest, trunk_bones(owner, names)), minlength=count)
    near_trunk /= np.maximum(np.bincount(label, minlength=count), 1)
    from .template import JOINT_NAMES

    leaf = _leaf_names(names)
    side = np.array([0 if leaf[o] not in JOINT_NAMES or leaf[o] in TRUNK else
                     1 if leaf[o].startswith("Left") else 2 if leaf[o].startswith("Right") else 0 for o in owner])
    reach = np.zeros((count, 3), dtype=bool)
    reach[label, side[nearest]] = True
    return no_bone & ((near_trunk >= HANGING_SHARE) | (HANG_ACROSS & reach[:, 1] & reach[:, 2]))


def limb_owners(names, owners):
    """(O,) bool: owners that are template limb bones (arms, legs: not the trunk and head); all False
    for a skeleton with other names (a rigger's, ``--skin-only``)."""
    from .template import JOINT_NAMES

    if names is None:
        return np.zeros(len(owners), dtype=bool)
    leaf = _leaf_names(names)
    return np.array([leaf[j] in JOINT_NAMES and leaf[j] not in TRUNK for j in owners], dtype=bool)


# The template joint that owns its bone from its parent, the hips (spine_segment_owner).
SPINE = "Spine"


def spine_segment_owner(owner, parents, names):
    """(B,) bone owners (weights.bone_segments: one bone per child joint, in child order) with the bone
    from the hips joint up to the spine joint given to the spine rather than to the hips.  The belly
    between the two joints turns with the spine, as artists paint it (their spine's weights begin at
    the hips joint), and the hips keep the pelvis: their bones to the thighs.  Measured
    (benchmarks/weights.py): coarse 90.06 -> 90.39 % (Quaternius_Alien 85.3 -> 89.3, Quaternius_Knight
    82.5 -> 84.2, Quaternius_Goblin 84.5 -> 86.2, Quaternius_Cowboy 79.9 -> 80.2 %: with less heat
    from the hips the pelvis' sides go to the thighs, as their artists paint them; KayKit_Barbarian
    94.0 -> 93.5 %, whose artist paints them as hips), deformation 0.481 -> 0.477 % (KayKit_Knight's
    spine twist: 0.312 -> 0.267 %; RobotExpressive 0.728 -> 0.756 %, whose artist's spine turns none
    of the torso).  Unchanged without template names."""
    named = _named_bones(names, parents, owner)
    if named is None:
        return owner
    leaf, child = named
    owner = np.array(owner, copy=True)
    belly = np.array([leaf[c] == SPINE for c in child], dtype=bool)
    owner[belly] = child[belly]
    return owner


def rigid_units(names, owners):
    """Bone groups that move a separate shell together (weights_contact.make_rigid): a head modelled
    apart (a chibi's, a helmet) has no neck to bend, it turns with the head over neck and head."""
    if names is None:
        return ()
    leaf = _leaf_names(names)
    col = {leaf[j]: c for c, j in enumerate(owners)}
    return tuple((tuple(col[n] for n in group), col[group[-1]]) for group in RIGID_UNITS if all(n in col for n in group))


def armpit_reach(starts, ends, bones, scene, scene_normals=None):
    """((len(bones),) distance, (len(bones), 3) point): how far the torso's side lies out from each clavicle bone's start along its
    horizontal direction, just under the arm's root (nan where unknown: no scene, or a ray finds no
    wall).  The arm's root radius is the distance up from the arm joint (its end) to the shoulder's
    top, which the joint sits under on the arm's axis even where it is pushed into a torso block; a
    ray from the chest out along the clavicle at that radius below the joint meets the torso's side
    below the armpit, the chest's lateral edge whatever the joint's depth in the shoulder."""
    out, at = np.full(len(bones), np.nan), np.full((len(bones), 3), np.nan)
    if scene is None or not len(bones):
        return out, at
    up = np.array([0.0, 1.0, 0.0])
    top = scene.first_hits(ends[bones], np.broadcast_to(up, (len(bones), 3)))
    radius = top.distance
    flat = (ends[bones] - starts[bones]) * np.array([1.0, 0.0, 1.0])
    length = np.linalg.norm(flat, axis=1)
    ok = np.isfinite(radius) & (length > 0)
    if not ok.any():
        return out, at
    direction = flat[ok] / length[ok, None]
    origin = starts[bones][ok].copy()
    origin[:, 1] = ends[bones][ok, 1] - ARMPIT_BELOW * radius[ok]
    wall = scene.first_hits(origin, direction)
    distance = wall.distance
    if scene_normals is not None:  # the torso's wall is where the ray leaves it, not a part sunk into it
        leaves = np.zeros(len(distance), dtype=bool)
        leaves[wall.hit] = np.einsum("mk,mk->m", direction[wall.hit], scene_normals[wall.triangle[wall.hit]]) > 0
        distance = np.where(leaves, distance, np.nan)
    out[np.flatnonzero(ok)] = distance
    at[np.flatnonzero(ok)] = origin + distance[:, None] * direction
    return out, at


# The torso's side is read this many arm-root radii under the arm joint (armpit_reach): one is the
# arm's underside, a little more is the torso's wall below the armpit.
ARMPIT_BELOW = 1.25


def clavicle_owner(points, seg, starts, ends, owner, owners, owner_col, parents, names, scene=None,
                   scene_normals=None, label=None):
    """(n, k) owner column heating each point through each candidate bone.  A clavicle (a template
    ``*Shoulder`` joint) heats only the points above its bone, the top of the shoulder where artists
    paint it; the chest and armpit below it are its parent's (the chest bone's), out to the torso's
    side (armpit_reach, with a ``scene``).  Beyond it, on a skin that runs on from the torso into the
    arm (``label``: the points' shells), the underside of the shoulder is the arm's root, the upper
    arm's, however far out along the clavicle the arm joint sits.  Measured (benchmarks/weights.py on
    hips5's joints, whose shoulders sit further out): coarse 88.8 -> 89.3 % (Quaternius_Goblin 78.8
    -> 81.2, Male_Casual 81.8 -> 86.1, Alien 87.1 -> 88.4, Knight 83.2 -> 84.7), no character lower;
    on the joints before hips5 90.4 -> 90.3 % (GodotPlatformerRobot 87.6 -> 84.8)."""
    target = owner_col[seg]
    if names is None:
        return target
    parents = np.asarray(parents)
    leaf = _leaf_names(names)
    col = {j: c for c, j in enumerate(owners)}
    bones = np.flatnonzero([leaf[o] in CLAVICLES and parents[o] in col for o in owner])
    kids = np.flatnonzero(parents >= 0)
    child = kids if len(kids) == len(owner) else None
    walls, wall_points = armpit_reach(starts, ends, bones, scene, scene_normals)
    for b, wall, wall_point in zip(bones, walls, wall_points):
        hit = seg == b
        if not hit.any():
            continue
        rows = np.nonzero(hit)[0]
        axis = ends[b] - starts[b]
        t = np.clip((points[rows] - starts[b]) @ axis / max(axis @ axis, 1e-300), 0.0, 1.0)
        below = (points[rows, 1] < starts[b, 1] + t * axis[1]) | (t < CLAVICLE_INNER)
        target[rows[below], np.nonzero(hit)[1][below]] = col[parents[owner[b]]]
        arm = child[b] if child is not None else -1
        flat = axis * np.array([1.0, 0.0, 1.0])
        # A wall inside the clavicle's inner part is an inner shell's (armour, a robot's chest piece),
        # not the torso's side: the chest's own part is that far out anyway.
        if not (np.isfinite(wall) and arm in col and wall > CLAVICLE_INNER * np.linalg.norm(flat)):
            continue
        out = flat / np.linalg.norm(flat)
        reach = (points - starts[b]) @ out
        beyond = below & (reach[rows] > wall)
        if label is not None:
            # One skin from the torso into the arm (the armpit a rigger paints): the wall's shell goes
            # on out past the arm joint.  A torso block with the arm a part of its own keeps its side.
            skin = label[np.argmin(np.linalg.norm(points - wall_point, axis=1))]
            if reach[label == skin].max() <= np.linalg.norm(flat):
                continue
            beyond &= label[rows] == skin
            target[rows[beyond], np.nonzero(hit)[1][beyond]] = col[arm]
    return target


def owner_axes(positions, parents, names, owners):
    """Each owner's main bone as (start (O, 3), end (O, 3), open (O,) bool: it ends in a leaf, so
    what lies beyond its end is still its own), for make_rigid's slab test; None without names."""
    from .template import MAIN_CHILD

    if names is None:
        return None
    positions = np.asarray(positions, dtype=np.float64)
    parents = np.asarray(parents)
    leaf = _leaf_names(names)
    children = {j: [c for c in range(len(parents)) if parents[c] == j] for j in owners}
    has_child = np.zeros(len(parents), dtype=bool)
    has_child[parents[parents >= 0]] = True
    start, end, open_end = [], [], []
    for j in owners:
        kids = children[j]
        if not kids:  # a rigger's leaf bone: on from its parent, with no end
            start.append(positions[j])
            end.append(2 * positions[j] - positions[parents[j]] if parents[j] >= 0 else positions[j])
            open_end.append(True)
            continue
        main = next((c for c in kids if leaf[c] == MAIN_CHILD.get(leaf[j])), kids[0])
        start.append(positions[j])
        end.append(positions[main])
        open_end.append(len(kids) == 1 and not has_child[main])
    return np.array(start), np.array(end), np.array(open_end)


# Template thigh joints (hip_owner).
THIGHS = ("LeftUpLeg", "RightUpLeg")
# The buttock: points behind the thigh bone's top this fraction of its length are the hips' (the
# gluteal fold, where artists end the hips at the back, sits about a fifth of the way to the knee)...
BUTTOCK_SPAN = 0.2
# ... and no lower than the crotch (the fold meets it there), when the crotch is known.
# The side of the hip: points of the hips' bone to a thigh projecting beyond this fraction of it (1:
# beyond the thigh joint, the side of the pelvis) would be the thigh's.  Off (-1): measured at 1.0,
# coarse 89.7 -> 89.5 % (Quaternius' artists paint the pelvis' side as thigh, KayKit's as hips).
GROIN_FROM = -1.0


# Between the legs: a point whose nearer thigh bone is at most this factor nearer than the other
# thigh's lies between them (the crotch's midline, a skirt's middle): the hips', which both hang from.
BETWEEN_LEGS = 1.25


def between_legs(seg, seg_dist, target, owner, owners, parents, names):
    """(n, k) owner columns (in place on ``target``): a point about as near both thigh bones (within
    BETWEEN_LEGS) takes their parent, the hips, instead of either: no thigh paints across the
    midline, and a skirt between the legs is not torn between them."""
    if names is None:
        return target
    parents = np.asarray(parents)
    leaf = _leaf_names(names)
    col = {j: c for c, j in enumerate(owners)}
    thigh = [j for j in range(len(leaf)) if leaf[j] in THIGHS and j in col]
    if len(thigh) != 2 or parents[thigh[0]] != parents[thigh[1]] or parents[thigh[0]] not in col:
        return target
    d = []
    for j in thigh:
        mine = owner[seg] == j
        d.append(np.where(mine, seg_dist, np.inf).min(axis=1))
    near, far = np.minimum(*d), np.maximum(*d)
    torn = np.isfinite(far)  # both thighs among its candidate bones
    torn[torn] = far[torn] <= BETWEEN_LEGS * near[torn]
    slots = torn[:, None] & np.isin(owner[seg], thigh)
    target[slots] = col[parents[thigh[0]]]
    return target


def hip_owner(points, seg, target, starts, ends, owner, owners, parents, names, crotch=None):
    """(n, k) owner columns with the hips/thigh boundary where artists paint it (in place on ``target``,
    which clavicle_owner made): the buttock, behind the top of the thigh bone and above ``crotch``
    (its height, None: unknown), is the hips'; template bones only (a segment per child joint,
    weights.bone_segments)."""
    if names is None:
        return target
    parents = np.asarray(parents)
    leaf = _leaf_names(names)
    col = {j: c for c, j in enumerate(owners)}
    child = np.flatnonzero(parents >= 0)
    if len(child) != len(owner):
        return target
    for b in range(len(owner)):
        hit = seg == b
        if not hit.any():
            continue
        rows, slot = np.nonzero(hit)
        axis = ends[b] - starts[b]
        t = np.clip((points[rows] - starts[b]) @ axis / max(axis @ axis, 1e-300), 0.0, 1.0)
        on_axis = starts[b] + t[:, None] * axis
        if leaf[owner[b]] in THIGHS and parents[owner[b]] in col:
            # Along the bone (not beyond its top, the side of the pelvis above the joint) and behind it.
            along = (points[rows] - starts[b]) @ axis > 0
            buttock = along & (t < BUTTOCK_SPAN) & (points[rows, 2] < on_axis[:, 2])
            if crotch is not None:
                buttock &= points[rows, 1] > crotch
            target[rows[buttock], slot[buttock]] = col[parents[owner[b]]]
        elif leaf[child[b]] in THIGHS and child[b] in col and GROIN_FROM >= 0:
            raw = (points[rows] - starts[b]) @ axis / max(axis @ axis, 1e-300)
            side = raw > GROIN_FROM
            target[rows[side], slot[side]] = col[child[b]]
    return target


def belly_from_hip_joints(starts, ends, owner, parents, names):
    """(B, 3) bone starts with the spine's bone from the hips joint (spine_segment_owner) beginning no
    lower than the hip joints: where a stylised body's root sits below them (halfway down the legs'
    hidden stretch), the pelvis between the root and the hip joints stays the hips' (their bones to
    the thighs cover it), and the belly, the spine's, begins at the hip joints' height as artists
    paint it, wherever the root is."""
    named = _named_bones(names, parents, owner)
    if named is None:
        return starts
    leaf, child = named
    thighs = [c for c in child if leaf[c] in THIGHS]
    belly = [b for b, c in enumerate(child) if leaf[c] == SPINE and owner[b] == c]
    if len(thighs) != 2 or len(belly) != 1:
        return starts
    b = belly[0]
    hip_y = np.mean([ends[np.flatnonzero(child == c)[0], 1] for c in thighs])
    rise = ends[b, 1] - starts[b, 1]
    if not (starts[b, 1] < hip_y < ends[b, 1]) or rise <= 0:
        return starts
    starts = np.array(starts, copy=True)
    starts[b] = starts[b] + (hip_y - starts[b, 1]) / rise * (ends[b] - starts[b])
    return starts


def spine_bones(starts, ends, owner, parents, names):
    """(starts, owner) of the template's bones with the belly the spine's (spine_segment_owner) from
    the hip joints' height up (belly_from_hip_joints)."""
    owner = spine_segment_owner(owner, parents, names)
    return belly_from_hip_joints(starts, ends, owner, parents, names), owner


def _leaf_names(names) -> list[str]:
    """Each joint's own name: the last element of its path, without a namespace prefix."""
    return [str(n).rsplit("/", 1)[-1].rsplit(":", 1)[-1] for n in names]


def _named_bones(names, parents, owner):
    """(leaf names, child joint of each bone) where the bones (weights.bone_segments: one per child
    joint, in child order) carry joint names, else None."""
    if names is None:
        return None
    child = np.flatnonzero(np.asarray(parents) >= 0)
    if len(child) != len(owner):
        return None
    return _leaf_names(names), child
