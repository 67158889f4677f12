"""Seams closed where separate shells touch: a head on a neck, clothes over skin, hair on the head,
a robot's plates on its body.  The two surfaces share no vertex, so each got its own weights from
its own solve, and where they differ the seam opens in a pose.  Where the two sides should move
together, both meet halfway (weights_contact.close_seams: each touching point and the point under
it on the other shell move to their mean, round after round), so the seam stays closed while the
rest of each shell keeps the weights its own solve gave it (forcing the whole shell, as a stiff
coupling in the solve does, drags a collar's weights down the jacket).

Which touching shells should move together: where one lies on the other, on the tree of most
contact grown from the body (support_tree: clothes on the skin, a hat on the head, a foot on its
shin, a chibi's head on its torso), or where the bones that dominate the two sides are one bone or
one's ancestor within two links (related_owners: a collar piece and the arm beside it on the chest).
Two shells that merely touch at rest (the toes of two feet, an arm against a big head, two thighs
side by side) are neither, and part in a pose as they do in the artists' rigs.

Measured (benchmarks/weights.py, seams the artists' rigs keep closed, max over the shared
characters): this 1.66 % of height (coarse agreement 88.8 %); only where one side holds no bone
(the default) 5.47 % (90.1 %); a one-sided band (the follower's points take the surface under them,
fading out over 1 % of height) 3.44 % (89.0 %); that band joining every touching shell, the larger
leading, 2.06 % (88.7 %, before weights_template.between_legs); without closing seams 21.1 %
(90.2 %).  Joining the articulations between parts that hold bones is what costs the agreement: on
low-poly chibis and robots their touching points carry much of the surface, and the artists mostly
let those seams open.  They are left open, but their touching points keep only the bones of the
joint's chain (keep_chain_bones), so they open only where that joint turns: 5.47 % still, at
KayKit_Mannequin 3.22 -> 0.00 %, coarse 90.06 %.  What stays open where the artists keep it shut is
a piece at a joint that the artist moves with the other bone (a robot's shoulder ball with the
clavicle, its hip balls with the body, CryptovoxelsAvatar's thigh's lower end with the shin), and
torso pieces of a robot whose artist weights the whole torso to one bone above the spine.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .weights_contact import close_seams, contact_pairs


def body_shell(points, label, root=None, tri=None):
    """The body's shell: the one nearest the root joint (the hips), else the largest by vertices."""
    used = np.unique(tri) if tri is not None and len(tri) else np.arange(len(points))
    if root is not None and len(used):
        return int(label[used[np.argmin(np.linalg.norm(points[used] - root, axis=1))]])
    return int(np.bincount(label[used]).argmax())


def support_tree(label, point, corners, body):
    """(label count,) parent shell of every shell, -1 for a root: what each separate shell lies on.

    Shells are joined by how many of their points touch (contact_pairs, both ways); each shell's
    parent is its neighbour on the maximum spanning tree of that graph rooted at the body (Prim's
    tree on the contact counts): a sleeve lies on its arm, a foot on its shin, a hat on the head.  A
    contact off the tree joins two shells that only touch (the toes of two feet side by side, an arm
    against a big head): the pose parts them, as the artists' rigs do.  A group of shells touching
    nothing that leads to the body is rooted at its own largest shell."""
    from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree

    count = label.max() + 1
    parent = np.full(count, -1, dtype=np.int64)
    if len(point) == 0:
        return parent
    a, b = label[point], label[corners[:, 0]]
    pair = np.unique(np.c_[np.minimum(a, b), np.maximum(a, b)], axis=0, return_counts=True)
    (lo, hi), touches = pair[0].T, pair[1]
    # Most contact first: the spanning tree of least 1 / touches is the one of most touches.
    graph = sp.coo_matrix((1.0 / touches, (lo, hi)), shape=(count, count)).tocsr()
    tree = minimum_spanning_tree(graph)
    tree = tree + tree.T
    n_groups, group = connected_components(tree, directed=False)
    size = np.bincount(label, minlength=count)
    for g in range(n_groups):
        members = np.flatnonzero(group == g)
        if len(members) < 2:
            continue
        root = body if group[body] == g else int(members[np.argmax(size[members])])
        _, pred = breadth_first_order(tree, root, directed=False, return_predecessors=True)
        parent[members] = np.where(pred[members] >= 0, pred[members], -1)
    return parent


def tree_depth(parent):
    """(label count,) how many parent links each shell lies below its root."""
    depth = np.zeros(len(parent), dtype=np.int64)
    at = parent.copy()
    while (at >= 0).any():
        depth += at >= 0
        at = np.where(at >= 0, parent[np.maximum(at, 0)], -1)
    return depth


def settle_rigid_followers(label, w, fixed, loose, parent, point, corners, bary, related=None):
    """A rigid shell that holds no bone (``loose``: an ear piece on a robot's head, a hood's piece, a
    button) takes its one bone from the surface it lies on, where its own solve gave it a bone
    unrelated to that surface's (``related``, (owners, owners) bool; None: any other bone): heated
    by its nearest bone alone, a piece on the side of a big head takes the arm beside it.  A piece
    whose bone is the surface's or a near one keeps it (a robot's shoulder ball on its chest is the
    arm's).  The bone is the one carrying most weight under its touching points; shells nearer the
    body settle first (a pin on a hat on the head).  In place on ``w``; returns the shells changed."""
    depth = tree_depth(parent)
    rigid = np.bincount(label, weights=fixed, minlength=len(parent)) > 0
    chosen = rigid & loose & (parent >= 0)
    changed = np.zeros(0, dtype=np.int64)
    for d in range(1, int(depth.max(initial=0)) + 1):
        level = chosen & (depth == d)
        at = level[label[point]]
        if not at.any():
            continue
        under = np.einsum("pk,pkj->pj", bary[at], w[corners[at]])
        shell = label[point[at]]
        shells, inverse = np.unique(shell, return_inverse=True)
        total = np.zeros((len(shells), w.shape[1]))
        np.add.at(total, inverse, under)
        bone = total.argmax(axis=1)
        own = w[point[at]].argmax(axis=1)[np.unique(inverse, return_index=True)[1]]  # one-hot: the shell's
        away = bone != own if related is None else ~related[own, bone]
        shells, bone = shells[away], bone[away]
        if not len(shells):
            continue
        bone_of = np.full(len(parent), -1)
        bone_of[shells] = bone
        rows = np.flatnonzero(np.isin(label, shells) & fixed)
        w[rows] = 0.0
        w[rows, bone_of[label[rows]]] = 1.0
        changed = np.concatenate([changed, shells])
    return changed


def close_touching_seams(points, tri, label, w, fixed, root=None, loose=None, related=None, which="all",
                         owner_parents=None, limb=None):
    """Close the seams between touching shells that should move together (module docstring), in place
    on the solved weights ``w`` (points, owners); returns the contact count joined.

    ``fixed`` (points,) bool: the rigid shells (weights_contact.make_rigid); ``loose`` (label count,)
    bool: shells that hold no bone (weights_contact.loose_shells), of which a rigid one first takes
    its bone from the shell it lies on (settle_rigid_followers); ``root``: the root joint, to find the
    body's shell by; ``related`` (owners, owners) bool: related_owners.  ``which``: "all" such seams,
    or only "loose" ones, where one side holds no bone (hair, clothes, a hood's or a robot's pieces):
    the seams between two parts holding bones (a chibi's head on its torso, an arm sunk into the
    body) are articulations, where closing them costs agreement with the artists (module docstring);
    with ``owner_parents`` (owner_parent_columns), the touching points of every seam left open keep
    only the bones of the chain between its two sides (keep_chain_bones); ``limb`` (owners,) bool:
    the limb bones, whose rigid pieces meet halfway where they touch at their joint."""
    if len(tri) == 0:
        return 0
    loose = np.zeros(label.max() + 1, dtype=bool) if loose is None else loose
    point, corners, bary = contact_pairs(points, tri, label)
    if len(point) == 0:
        return 0
    parent = support_tree(label, point, corners, body_shell(points, label, root, tri))
    a, b = label[point], label[corners[:, 0]]
    on = parent[a] == b
    settle_rigid_followers(label, w, fixed, loose, parent, point[on], corners[on], bary[on], related)
    joined = (parent[a] == b) | (parent[b] == a)
    own, under = w[point].argmax(axis=1), np.einsum("pk,pkj->pj", bary, w[corners]).argmax(axis=1)
    if related is not None:
        joined |= related[own, under]
    closed = joined.copy()
    if which == "loose":
        closed &= loose[a] | loose[b]
        # A rigid piece holding no bone stays rigid (below), so on a part that holds bones it joins
        # only the surface of its own bone: one that kept a bone of its own beside the surface's (a
        # robot's shoulder ball on the chest) is an articulation too, and the surface around it would
        # take its bone (RobotExpressive's agreement 94.0 -> 96.1 %, its closed seams 3.7 -> 5.0 %).
        piece = (np.bincount(label, weights=fixed, minlength=len(parent)) > 0) & loose
        closed &= ~(((piece[a] & ~loose[b]) | (piece[b] & ~loose[a])) & (own != under))
    # A rigid piece holding no bone (settled above: a prop in the hand, an ear piece) stays rigid, the
    # surface under it takes its weights; rigid parts holding a bone meet halfway (kept rigid too, the
    # seams the artists keep closed opened 1.2 -> 5.5 % of height with "all", at an earlier step).
    if owner_parents is not None and limb is not None:
        # Two rigid limb pieces meeting at their joint (a voxel character's thigh and knee pieces, a
        # robot's upper arm and forearm) meet halfway at the contact, the joint's blend of parent and
        # child, and stay rigid beyond it: CryptovoxelsAvatar's kept seams 5.47 -> 2.70 % of height
        # (its knee), coarse agreement 87.9 -> 88.3 %, Quaternius_Robot 95.0 -> 94.9 %,
        # RobotExpressive 96.1 -> 95.9 %, mean 90.06 % unchanged.  With only one side rigid (an arm
        # piece on a chibi's body): mean 89.96 %, KayKit_Mannequin 91.9 -> 91.2 %.  Limbs only: a
        # chibi's rigid head on its rigid torso (a rigger's skeleton, where nothing lies between)
        # is an articulation its artist lets open (--skin-only coarse 86.7 -> 86.4 % with it).
        pieces = fixed[point] & fixed[corners].all(axis=1) & ~loose[a] & ~loose[b] & limb[own] & limb[under]
        closed |= joined & pieces & ((owner_parents[own] == under) | (owner_parents[under] == own))
    # At the seams left open (articulations, limbs that merely touch) only the bones of the chain
    # between the two sides stay (first, so the seams closed next meet the weights it leaves).  Only
    # the articulations: KayKit_Barbarian's kept seams 0.71 % of height; every open seam (its upper
    # arm against its big head): 0.46 %, KayKit_Knight 0.60 -> 0.63 %, nothing else changed.
    k = np.flatnonzero(~closed)
    if owner_parents is not None and len(k):
        keep_chain_bones(w, point[k], corners[k], bary[k], owner_parents)
    j = np.flatnonzero(closed)
    close_seams(w, point[j], corners[j], bary[j], fixed & loose[label])
    return len(j)


def keep_chain_bones(w, point, corners, bary, owner_parents):
    """At a seam left open (an articulation, two touching parts that each hold a bone: a chibi's head
    on its torso, a robot's or a blocky character's limb pieces; or two limbs that merely touch, an
    arm against a big head), the touching points on both sides keep only the bones on the chain
    between the two sides' bones (the bones that dominate the point and the surface under it),
    besides their own strongest bone; the weight other bones leaked to them by diffusion goes to
    the point's own strongest bone.  The seam then opens only where the joints of that chain turn,
    as the artists' rigs let it, and stays shut when the spine twists, the arm beside a chibi's head
    is raised or the elbow of an arm touching the head bends.  A point keeps its dominant bone, so
    no point's segment changes; a point touching several parts keeps the bones common to all their
    chains.  In place
    on ``w`` (points, owners); ``owner_parents`` (owners,): each owner's parent column, -1 at a
    root (owner_parent_columns).

    Measured (benchmarks/weights.py, the seams the artists' rigs keep closed): KayKit_Mannequin
    3.22 -> 0.00 %, KayKit_Knight 1.97 -> 0.63 %, KayKit_Barbarian 1.50 -> 0.46 %, Quaternius_Cowboy
    0.37 -> 0.00 %, Quaternius_Female_Casual 0.16 -> 0.02 % of height; coarse agreement 90.07 ->
    90.06 % (the loose seams closed after it meet other weights: KayKit_Knight 94.3 -> 94.1 %; run
    after them instead, it reopens the seams they closed, a neck under its hair), deformation 0.482
    -> 0.481 %.  Dropping the foreign bones from the whole shell's contacts by the shell's dominant
    bone instead (the body's is the hips, whose chain reaches every spine bone) closed less (KayKit_Mannequin
    0.69 %); letting a point lose its dominant bone too cost CryptovoxelsAvatar 1.8 points of
    agreement (its chest points beside a shoulder piece took the clavicle)."""
    if len(point) == 0:
        return w
    own = w[point].argmax(axis=1)
    under = np.einsum("pk,pkj->pj", bary, w[corners]).argmax(axis=1)
    ancestors = _ancestor_matrix(owner_parents)
    pairs, pair_of = np.unique(np.c_[own, under], axis=0, return_inverse=True)
    pair_of = pair_of.ravel()
    x, y = pairs[:, 0], pairs[:, 1]
    common = ancestors[x] & ancestors[y]
    depth = ancestors.sum(axis=1)
    meet = np.where(common, depth[None, :], -1).argmax(axis=1)  # the deepest common ancestor
    chain = ancestors[x] ^ ancestors[y]
    linked = common.any(axis=1)  # two roots of a forest have no common ancestor
    chain[np.flatnonzero(linked), meet[linked]] = True
    chain[np.arange(len(pairs)), x] = chain[np.arange(len(pairs)), y] = True
    allowed = np.ones(w.shape, dtype=bool)
    np.logical_and.at(allowed, point, chain[pair_of])
    side, corner = np.nonzero(bary > 0)
    np.logical_and.at(allowed, corners[side, corner], chain[pair_of[side]])
    rows = np.flatnonzero(~allowed.all(axis=1))
    strongest = w[rows].argmax(axis=1)
    allowed[rows, strongest] = True
    kept = np.where(allowed[rows], w[rows], 0.0)
    # What the foreign bones held goes to the point's strongest bone, not spread over the chain (a
    # torso point that took a trace of the arm beside it keeps only that trace).
    kept[np.arange(len(rows)), strongest] += w[rows].sum(axis=1) - kept.sum(axis=1)
    w[rows] = kept
    return w


def _ancestor_matrix(owner_parents):
    """(O, O) bool: [i, j] when owner j is owner i or one of its ancestors."""
    n = len(owner_parents)
    out = np.eye(n, dtype=bool)
    at = np.asarray(owner_parents, dtype=np.int64).copy()
    for _ in range(n):
        live = at >= 0
        if not live.any():
            break
        out[np.flatnonzero(live), at[live]] = True
        at = np.where(live, np.asarray(owner_parents)[np.maximum(at, 0)], -1)
    return out


def owner_parent_columns(owners, parents):
    """(O,) the column (in ``owners``) of each owner's nearest ancestor that is an owner, -1 for none."""
    parents = np.asarray(parents)
    col = {int(j): c for c, j in enumerate(owners)}
    out = np.full(len(owners), -1, dtype=np.int64)
    for c, j in enumerate(owners):
        k = int(parents[int(j)])
        while k >= 0 and k not in col:
            k = int(parents[k])
        out[c] = col.get(k, -1)
    return out


def related_owners(owners, parents, hops=2):
    """(O, O) bool: owners one of which is the other's ancestor within ``hops`` parent links (itself
    included): a bone and its parent, an arm and the chest its clavicle hangs from, the head and the
    chest below the neck; not two thighs (siblings) nor an arm and the head.  (One link measured:
    KayKit_Knight's closed seams 0.46 -> 0.88 % of height, KayKit_Rogue's 0.26 -> 1.01 %.)"""
    parents = np.asarray(parents)
    col = {int(j): c for c, j in enumerate(owners)}
    near = np.eye(len(owners), dtype=bool)
    for c, j in enumerate(owners):
        k = int(j)
        for _ in range(hops):
            k = int(parents[k])
            if k < 0:
                break
            if k in col:
                near[c, col[k]] = near[col[k], c] = True
    return near
