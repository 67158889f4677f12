"""Seams closed by a contact band: where a separate shell lies on another (a head on a neck, clothes
over skin, a robot's forearm piece on its upper arm), the follower's points that touch take the
weights of the leader's surface under them, and the change fades out smoothly into the follower's
own solve further away.  Both sides of a seam then carry the same weights, so it stays closed in a
pose, while the rest of each shell keeps the weights its own solve gave it (forcing the whole shell,
as a stiff coupling in the solve does, drags a collar's weights down the jacket).

Who follows whom: each shell follows the one it lies on, the tree of most contact grown from the
body (support_tree): clothes follow the skin, a hat the head, a chibi's head the torso it sits on
(whichever is larger), a foot its shin.  Two shells that merely touch at rest (the toes of two feet,
an arm against a big head) are off that tree and part in a pose, as they do in the artists' rigs.
A chain (a button on a shirt on the skin) settles in a few passes, each leader's band taken from
the weights its own band already has.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .weights_contact import TOUCH_DISTANCE, contact_pairs

# The change fades to nothing this far (fraction of height) from the band along the follower.
BAND_FADE = 0.01
# Band points whose change is blended (Shepard's inverse-distance weighting) at a point nearby.
BAND_NEIGHBOURS = 8
# Passes over the contacts (a chain of shells leading one another settles in as many).
BAND_PASSES = 3
# A follower's face corner that a leader's point touches is in the band too, however far the corner
# lies from the leader (a low-poly brim's big triangle resting on the head), up to this distance.
CORNER_REACH = 0.02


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


def band_pairs(points, tri, label, contacts, follows, lead):
    """(point (P,), corners (P, 3), barycentric (P, 3)): every follower point of the band and the point
    under it on the shell it follows.  ``contacts`` are contact_pairs'; ``follows`` (P,) bool: the
    touching point's shell follows the shell under it; ``lead``: the other way round."""
    import igl

    point, corners, bary = contacts
    if len(point) == 0:
        return point, corners, bary
    # The other way round: a leader's point touching a follower's face puts that face's corners in the
    # band, each taking the leader's weights at its own closest point on the leader.
    extra_p, extra_c, extra_b = [], [], []
    if lead.any():
        corner_pts = np.unique(np.c_[corners[lead].ravel(), np.repeat(label[point[lead]], 3)], axis=0)
        corner_pts = corner_pts[~np.isin(corner_pts[:, 0], point[follows])]
        face_shell = label[tri[:, 0]]
        for s in np.unique(corner_pts[:, 1]):
            q = corner_pts[corner_pts[:, 1] == s, 0]
            fs = tri[face_shell == s]
            d2, fi, closest = igl.point_mesh_squared_distance(points[q], points, fs)
            near = np.asarray(d2) <= CORNER_REACH ** 2
            if not near.any():
                continue
            f = fs[np.asarray(fi)[near]]
            a, b, c = (np.ascontiguousarray(points[f[:, i]]) for i in range(3))
            bc = np.asarray(igl.barycentric_coordinates(np.ascontiguousarray(np.asarray(closest)[near]), a, b, c))
            bc = np.clip(np.nan_to_num(bc, nan=1.0 / 3), 0.0, 1.0)
            extra_p.append(q[near])
            extra_c.append(f)
            extra_b.append(bc / np.maximum(bc.sum(axis=1, keepdims=True), 1e-12))
    point = np.concatenate([point[follows]] + extra_p)
    corners = np.concatenate([corners[follows]] + extra_c)
    bary = np.concatenate([bary[follows]] + extra_b)
    # One leader per band point: the first found (a point touching two shells keeps one).
    point, first = np.unique(point, return_index=True)
    return point, corners[first], bary[first]


def apply_band(points, label, w, point, corners, bary, fade=None):
    """Band points take their leader's weights; the change fades out over ``fade`` along each follower
    shell (in place on ``w``, (n, owners))."""
    if len(point) == 0:
        return w
    fade = BAND_FADE if fade is None else fade
    own = w.copy()
    # Follower shells only: a point's nearest band points must be of its own shell (the shell's label,
    # far apart on a fourth axis, keeps shells out of each other's neighbourhoods).
    follower = np.zeros(label.max() + 1, dtype=bool)
    follower[label[point]] = True
    rows = np.flatnonzero(follower[label])
    lift = 10.0 * (1.0 + np.abs(points).max())
    tree = cKDTree(np.c_[points[point], label[point] * lift])
    k = min(BAND_NEIGHBOURS, len(point))
    dist, near = tree.query(np.c_[points[rows], label[rows] * lift], k=k, distance_upper_bound=fade)
    dist, near = dist.reshape(len(rows), k), near.reshape(len(rows), k)
    reached = np.isfinite(dist[:, 0])
    rows, dist, near = rows[reached], dist[reached], near[reached]
    valid = np.isfinite(dist)
    near = np.where(valid, near, 0)
    exact = dist[:, 0] <= 1e-12
    idw = np.where(valid, 1.0 / np.maximum(dist, 1e-12) ** 2, 0.0)
    idw[exact] = 0.0
    idw[exact, 0] = 1.0
    idw /= idw.sum(axis=1, keepdims=True)
    s = np.clip(dist[:, 0] / fade, 0.0, 1.0)
    alpha = 1.0 - s * s * (3.0 - 2.0 * s)
    for _ in range(BAND_PASSES):
        target = np.einsum("pk,pkj->pj", bary, w[corners])
        delta = target - own[point]
        change = np.einsum("rk,rkj->rj", idw, delta[near]) * alpha[:, None]
        w[rows] = np.clip(own[rows] + change, 0.0, None)
        w[rows] /= np.maximum(w[rows].sum(axis=1, keepdims=True), 1e-300)
    return w


def settle_rigid_followers(label, w, fixed, loose, parent, point, corners, bary):
    """A rigid shell that holds no bone (``loose``: an ear piece on a robot's head, a hair card, a
    button) takes its one bone from the surface it lies on, not from its own solve: heated by its
    nearest bone alone, a piece on the side of a big head takes the arm beside it.  The bone is the
    one carrying most weight under its band points; shells nearer the body settle first (a pin on a
    hat on the head).  In place on ``w``; returns the shells changed."""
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
        bone_of = np.full(len(parent), -1)
        bone_of[shells] = bone
        rows = np.flatnonzero(np.isin(label, shells) & fixed)
        w[rows] = 0.0
        w[rows, bone_of[label[rows]]] = 1.0
        changed = np.concatenate([changed, shells])
    return changed


def close_by_band(points, tri, label, w, fixed, root=None, loose=None, related=None):
    """The contact band over a solved shell set (in place on ``w``); returns the band's point count.

    Two touching shells are joined where one lies on the other (support_tree, rooted at the body's
    shell, the one nearest ``root``) or where the bones dominating their two sides are ``related``
    ((owners, owners) bool, related_owners: a robot's plates on its body, hair on the head), not where
    two limbs merely touch.  The shell farther from the body follows (of two as far, the smaller).  A
    rigid shell that holds no bone (``loose``, (label count,) bool) first takes its bone from under it.
    (Rigid shells that hold a bone, a chibi's head or a robot's limb piece, follow too: left out,
    measured coarse 88.7 -> 89.4 % but the artists' closed seams 3.4 -> 5.5 % of height.)"""
    if len(tri) == 0:
        return 0
    loose = np.zeros(label.max() + 1, dtype=bool) if loose is None else loose
    contacts = contact_pairs(points, tri, label)
    point, corners, bary = contacts
    parent = support_tree(label, point, corners, body_shell(points, label, root, tri))
    a, b = label[point], label[corners[:, 0]]
    joined = (parent[a] == b) | (parent[b] == a)
    if related is not None and len(point):
        joined |= related[w[point].argmax(axis=1), np.einsum("pk,pkj->pj", bary, w[corners]).argmax(axis=1)]
    area = np.bincount(label, minlength=len(parent)).astype(float)
    key = tree_depth(parent) + 0.5 * (1.0 - area / max(area.max(), 1.0))  # the follower's is larger
    follows = joined & (key[a] > key[b])
    lead = joined & (key[b] > key[a])
    point, corners, bary = band_pairs(points, tri, label, contacts, follows, lead)
    if loose is not None and len(point):
        settle_rigid_followers(label, w, fixed, loose, parent, point, corners, bary)
    apply_band(points, label, w, point, corners, bary)
    return len(point)


def related_owners(owners, parents, hops=1):
    """(O, O) bool: owners one of which is the other's ancestor within ``hops`` parent links (itself
    included): a bone and its parent, not two thighs (siblings) nor an arm and the head.  (Two links,
    the arm and the chest its clavicle hangs from, measured worse: KayKit_Barbarian's closed seams
    1.2 -> 2.7 % of height.)"""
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
