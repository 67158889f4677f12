"""Where separate shells of a character touch: the points of one shell lying on another's surface.

A head modelled apart from its neck, a sleeve's cuff sunk into the arm, a belt on the trousers: the
two surfaces share no vertex, so a weight solve on the surface sees two unrelated pieces and may give
them different weights where they meet, and the seam opens in a pose.  Tying each touching point to
the point under it on the other shell (a stiff spring between their weights) makes the two sides of
a seam carry the same weights, so it stays closed.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

# A point of one shell within this distance (fraction of height) of another shell's surface touches
# it (modellers sink a part into the body or rest it on it; the scorer's touch is 0.0025).
TOUCH_DISTANCE = 0.004


def contact_pairs(points, tri, label, tol: float = TOUCH_DISTANCE):
    """Points of one shell within ``tol`` of another shell's triangles.

    Returns ``(point (P,), corners (P, 3) point indices of the triangle under it, barycentric (P, 3))``;
    one closest-point query (libigl's AABB tree) per shell over the other shells' points inside its
    bounding box.
    """
    empty = np.zeros(0, np.int64), np.zeros((0, 3), np.int64), np.zeros((0, 3))
    if len(tri) == 0:
        return empty
    face_shell = label[tri[:, 0]]
    shells, first = np.unique(face_shell, return_index=True)
    if len(shells) < 2:
        return empty
    import igl  # here, not above: a one-shell character (a scan) never needs libigl's 0.07 s import

    order = np.argsort(face_shell, kind="stable")
    cuts = np.searchsorted(face_shell[order], shells)
    bounds = np.r_[cuts, len(order)]
    referenced = np.zeros(len(points), dtype=bool)
    referenced[tri.ravel()] = True
    out_p, out_c, out_b = [], [], []
    for k, s in enumerate(shells):
        fs = order[bounds[k]:bounds[k + 1]]
        corners = points[tri[fs]].reshape(-1, 3)
        lo, hi = corners.min(axis=0) - tol, corners.max(axis=0) + tol
        cand = np.flatnonzero(referenced & (label != s) & np.all((points >= lo) & (points <= hi), axis=1))
        if len(cand) == 0:
            continue
        d2, fi, closest = igl.point_mesh_squared_distance(points[cand], points, tri[fs])
        near = np.asarray(d2) <= tol * tol
        if not near.any():
            continue
        f = tri[fs[np.asarray(fi)[near]]]
        a, b, c = (np.ascontiguousarray(points[f[:, i]]) for i in range(3))
        bary = np.asarray(igl.barycentric_coordinates(np.ascontiguousarray(np.asarray(closest)[near]), a, b, c))
        out_p.append(cand[near])
        out_c.append(f)
        out_b.append(np.clip(np.nan_to_num(bary, nan=1.0 / 3), 0.0, 1.0))
    if not out_p:
        return empty
    bary = np.concatenate(out_b)
    return np.concatenate(out_p), np.concatenate(out_c), bary / np.maximum(bary.sum(axis=1, keepdims=True), 1e-12)


def coupling_matrix(n, point, corners, bary, strength) -> sp.csr_matrix:
    """G^T diag(strength) G for G's rows e_point - sum_k bary_k e_corner_k: the energy
    strength * |w_point - w_under|^2 of every contact, as an (n, n) positive semi-definite matrix."""
    rows = np.repeat(np.arange(len(point)), 4)
    cols = np.c_[point, corners].ravel()
    vals = np.c_[np.ones(len(point)), -bary].ravel()
    g = sp.csr_matrix((vals, (rows, cols)), shape=(len(point), n))
    return (g.T @ sp.diags(strength) @ g).tocsr()


# A separate shell is a rigid part (an eye, a button, a buckle, a helmet, a shoulder plate, a robot's
# limb piece, a chibi's head) when one bone already carries this share of its weight: it then moves
# with that bone alone.  No size limit: a chibi's head is half its height.  A skirt or a cape spreads
# over several bones (hips and both thighs, spine and neck) and stays skinned.
RIGID_SHARE = 0.7
# ... or this share where the shell lies within the bone's slab, up to SLAB_MARGIN of the bone's length
# (and of the shell's area) outside it.
SLAB_SHARE = 0.4
SLAB_MARGIN = 0.05


def make_rigid(points, tri, label, w, units=(), axes=None, root=None):
    """(n,) bool: the points made rigid.  Give every separate shell that one bone mostly moves wholly to that bone (in place on the
    (points, owners) weights ``w``), so it moves rigidly instead of bending.  The largest shell (the
    body) is never rigid.  ``units``: (columns, target column) groups of bones that move such a
    shell together (a separate head over the neck and head bones moves with the head).  ``axes``
    (weights_template.owner_axes): a shell that lies within its main bone's slab, between the bone's
    joint and its child's (beyond, for a bone that ends in a leaf), needs only SLAB_SHARE: a chibi's
    head above its head joint, a robot's forearm piece between elbow and wrist.  ``root``: the root
    joint, to find the body by (else the largest shell)."""
    rigid = np.zeros(len(points), dtype=bool)
    if len(tri) == 0:
        return rigid
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    area = np.bincount(tri.ravel(), weights=np.repeat(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1) / 3, 3),
                       minlength=len(points))
    shells = np.unique(label[tri[:, 0]])
    total = np.bincount(label, weights=area, minlength=label.max() + 1)
    body = shells[np.argmax(total[shells])]
    if root is not None:  # the body is the shell around the root joint (a chibi's head is larger)
        used = np.flatnonzero(np.isin(label, shells))
        body = label[used[np.argmin(np.linalg.norm(points[used] - root, axis=1))]]
    # Per shell (vectorised: a head of hair may be thousands of cards): each owner's share of its area.
    count = label.max() + 1
    share = sp.csr_matrix((area, (label, np.arange(len(points)))), shape=(count, len(points))) @ w
    share = share / np.maximum(total, 1e-300)[:, None]
    best = share.argmax(axis=1)
    best_share = share[np.arange(count), best]
    for cols, target in units:
        group = share[:, list(cols)].sum(axis=1)
        take = group >= RIGID_SHARE * share.sum(axis=1)
        best[take], best_share[take] = target, group[take]
    needed = np.full(count, RIGID_SHARE)
    if axes is not None:
        start, end, open_end = axes[0][best[label]], axes[1][best[label]], axes[2][best[label]]
        bone = end - start
        length2 = np.einsum("nk,nk->n", bone, bone)
        t = np.einsum("nk,nk->n", points - start, bone) / np.maximum(length2, 1e-300)
        inside = (t >= -SLAB_MARGIN) & ((t <= 1 + SLAB_MARGIN) | open_end) & (length2 > 1e-12)
        in_slab = np.bincount(label, weights=area * inside, minlength=count) >= (1 - SLAB_MARGIN) * total
        needed[in_slab] = SLAB_SHARE
    chosen = (best_share >= needed * share.sum(axis=1)) & (total > 0)
    chosen[body] = False
    chosen[np.setdiff1d(np.arange(count), shells)] = False
    rows = np.flatnonzero(chosen[label])
    w[rows] = 0.0
    w[rows, best[label[rows]]] = 1.0
    rigid[rows] = True
    return rigid


# Rounds of averaging across the contacts (close_seams): a band of touching points settles in a few.
SEAM_ROUNDS = 30


def close_seams(w, point, corners, bary, fixed):
    """Make the two sides of every contact carry the same weights: each touching point and the point
    under it on the other shell move to their mean, round after round (in place on ``w``, (n, owners)).
    Points of a rigid shell (``fixed``) keep theirs: the other side takes them."""
    if len(point) == 0:
        return w
    # Only the rows the contacts touch change: iterate on them alone, with the scatter of every
    # round's moves as two sparse matrices (np.add.at per round cost 5x more on a head of hair).
    rows, local = np.unique(np.concatenate([point, corners.ravel()]), return_inverse=True)
    lp, lc = local[: len(point)], local[len(point):].reshape(corners.shape)
    sub = w[rows]
    free_point = ~fixed[point]
    free_corner = ~fixed[corners]
    both = free_point & free_corner.any(axis=1)
    # Who moves: both halfway when both may, else the free side all the way.
    f_point = np.where(both, 0.5, np.where(free_point, 1.0, 0.0))
    f_under = np.where(both, 0.5, np.where(free_point, 0.0, 1.0))
    share = bary * free_corner  # the under-point's change goes to its free corners by barycentric share
    norm = np.maximum((share ** 2).sum(axis=1, keepdims=True), 1e-12)
    m, n = len(rows), len(point)
    count = np.bincount(lp, minlength=m) + np.bincount(lc.ravel(), weights=(share > 0).ravel(), minlength=m)
    scale = 1.0 / np.maximum(count, 1.0)
    # step = scale * (P^T (-f_point gap) + C^T (f_under gap)), gap = w[point] - bary . w[corners].
    to_point = sp.csr_matrix((scale[lp] * -f_point, (lp, np.arange(n))), shape=(m, n))
    to_corner = sp.csr_matrix(((share / norm * f_under[:, None]).ravel() * scale[lc.ravel()],
                               (lc.ravel(), np.repeat(np.arange(n), 3))), shape=(m, n))
    scatter = (to_point + to_corner).tocsr()
    gather = sp.csr_matrix((np.c_[np.ones(n), -bary].ravel(), (np.repeat(np.arange(n), 4), np.c_[lp, lc].ravel())),
                           shape=(n, m))
    for _ in range(SEAM_ROUNDS):
        sub += scatter @ (gather @ sub)
        np.clip(sub, 0.0, None, out=sub)
    w[rows] = sub
    return w


# A bone passes inside a shell where the shell's winding number at a point of it exceeds this.
INSIDE_WINDING = 0.5


def loose_shells(points, tri, label, starts, ends, inside=None) -> np.ndarray:
    """(label count,) bool: the separate shells (not the largest) that no bone passes inside
    (shell_bones, or ``inside`` as it computed it): a cape, a hood, hair, a skirt's sheet in front of
    the legs."""
    present = np.zeros(label.max() + 1, dtype=bool)
    if len(tri) == 0:
        return present
    present[label[tri[:, 0]]] = True
    inside = shell_bones(points, tri, label, starts, ends) if inside is None else inside
    out = present & ~inside.any(axis=1)
    out[_largest_shell(points, tri, label, len(present))] = False
    return out


def _largest_shell(points, tri, label, count):
    face_shell = label[tri[:, 0]]
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    return int(np.argmax(np.bincount(face_shell, weights=np.linalg.norm(np.cross(b - a, c - a), axis=1),
                                     minlength=count)))


def shell_bones(points, tri, label, starts, ends) -> np.ndarray:
    """(label count, bones) bool: the bones passing inside each separate shell (the largest, the body,
    has none here), by the generalised winding number of each shell at points along every bone
    (Jacobson et al. 2013; libigl's fast version holds on open sheets)."""
    out = np.zeros((label.max() + 1, len(starts)), dtype=bool)
    if len(tri) == 0:
        return out
    t = np.linspace(0.0, 1.0, 9)
    samples = (starts[:, None] + t[None, :, None] * (ends - starts)[:, None]).reshape(-1, 3)
    face_shell = label[tri[:, 0]]
    body = _largest_shell(points, tri, label, len(out))
    # Outside a shell's bounding box its winding number is under 1/2 (it lies in a half-space away from
    # the point), so only shells whose box holds a bone point need the winding test.
    corner = points[tri].reshape(-1, 3)
    shell_of = np.repeat(face_shell, 3)
    lo = np.full((len(out), 3), np.inf)
    hi = np.full((len(out), 3), -np.inf)
    np.minimum.at(lo, shell_of, corner)
    np.maximum.at(hi, shell_of, corner)
    boxed = np.zeros(len(out), dtype=bool)
    for chunk in np.array_split(np.arange(len(out)), max(1, len(out) // 512)):  # bounded memory
        boxed[chunk] = np.all((samples[None] >= lo[chunk, None]) & (samples[None] <= hi[chunk, None]), axis=2).any(axis=1)
    boxed[body] = False
    if not boxed.any():
        return out
    import igl  # here, not above: a one-shell character (a scan) never needs libigl's 0.07 s import

    for s in np.flatnonzero(boxed):
        winding = igl.fast_winding_number(points, np.ascontiguousarray(tri[face_shell == s]), samples)
        out[s] = (np.abs(winding) >= INSIDE_WINDING).reshape(len(starts), len(t)).any(axis=1)
    return out


# A separate shell that bones pass inside (a belt, a glove, a boot, a helmet) is heated by those bones
# only (own_bones): its far corners are not a neighbouring limb's however near it lies.
OWN_BONES = True


def own_bones(label, seg, inside) -> np.ndarray:
    """(n, k) bool: candidate bone ``seg`` may heat the point: always, unless the point's shell (``label``)
    is a separate one that some bones pass inside (``inside``, shell_bones) and this bone is not among
    them (and one of its candidates is).  A wide belt box's
    corners, a fifth of the height from every bone, are otherwise about as near a hanging arm as the
    hips inside it.  Measured (benchmarks/weights.py, hips5's joints): coarse 89.3 -> 90.1 %
    (KenneyMini_male-a 88.3 -> 96.7, whose belt box the arms took; KenneyMini_female-a 92.6 -> 98.2,
    KayKit_Knight 90.7 -> 92.4, RobotExpressive 95.8 -> 96.5; KayKit_Barbarian 92.1 -> 92.0),
    deformation 0.534 -> 0.531 %, kept seams 4.57 -> 4.48 %; --skin-only unchanged (86.7 %); on the
    joints before hips5 90.3 -> 90.8 % (kept seams 4.97 -> 6.01 %, Quaternius_Robot)."""
    if not OWN_BONES:
        return np.ones(seg.shape, dtype=bool)
    keep = inside[label[:, None], seg] | ~inside.any(axis=1)[label][:, None]
    return keep | ~keep.any(axis=1)[:, None]  # none of its candidates inside: all of them, as before
