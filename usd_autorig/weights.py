"""Skin weights by bone heat: Baran & Popovic (2007), "Automatic Rigging and Animation of 3D
Characters", SIGGRAPH, section 4 (and Pinocchio's ``attachment.cpp``).

Each bone owner j gets the weight field w_j that solves the heat equilibrium

    (-L + H) w_j = H p_j

on the surface: L is the cotangent Laplace-Beltrami operator (Meyer et al. 2003), H is diagonal with
H_ii = c / d_i^2 for d_i the distance from vertex i to the nearest bone that it *sees* (the segment to
the bone is not blocked by the mesh), and p_j,i is 1 when that bone belongs to j (split evenly when
several bones are equally near).  With L = -M^-1 K (K the positive semi-definite cotangent stiffness
matrix, M the lumped mass matrix), multiplying by M makes the system symmetric positive definite,
(K + M H) w_j = M H p_j: one sparse factorisation serves all owners.  The weights are a
partition of unity because sum_j p_j = 1 and K 1 = 0.

Visibility.  The paper tests that the segment from a vertex to its bone lies inside the character;
Pinocchio checks that the mesh does not block it and that the bone lies behind the vertex's surface
(``vectorInCone``).  Here a ray must start into the vertex's own surface (within 60 degrees of the
inward normal) and is then *clear* if it hits nothing on the way to the bone, or passes *through
skin* if its first hit enters another surface rather than leaving one (leaving a surface is what a
ray does when it crosses open air to another limb).  A vertex uses the bones it sees clearly; only
if it sees none clearly, the ones it reaches through skin: clothing over a body sees its bones only
through the skin, while a torso vertex must not take the shoulder bone inside a sunk-in arm part.
Normals are oriented outward per connected component (by the sign of its volume), so inside-out
parts do not invert the test.  Bones farther than VISIBLE_RANGE times the nearest are not used.

Everything works in the normalised character frame (height 1), so the epsilons below are fractions of
the character's height.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .raycast import RayScene
from .weights_band import close_touching_seams, owner_parent_columns, related_owners
from .weights_bones import rigger_bones
from .weights_mesh import (  # noqa: F401  (re-exported: tests and the voxel method use them here)
    MIN_TRIANGLE_AREA, WELD_DISTANCE, _components, _non_degenerate, _outward_face_normals, _scene_normals,
    _vertex_normals, _weld)
from .weights_contact import close_seams, contact_pairs, loose_shells, make_rigid, own_bones, shell_bones
from .weights_template import (between_legs, clavicle_owner, hanging_shells, hip_owner, limb_owners, owner_axes,
                               rigid_units, spine_bones, trunk_bones)
from .weights_solve import _cotan_laplacian, _solve_heat  # noqa: F401  (the voxel method smooths with it)
from .weights_mirror import symmetrize
from .weights_voxel import compute_voxel_weights

# Rays start this far along their direction and ignore hits this close to the vertex, so a vertex does
# not occlude itself on its own (float32 in Embree) triangles.
RAY_OFFSET = 1e-4
# A vertex is heated by the nearest bone it sees only if that bone is within this factor of its
# nearest bone's distance (Pinocchio: 1.0001, the nearest only; beyond it diffusion decides).
VISIBLE_RANGE = 2.0
# What a vertex's ray to a candidate bone found (_nearest_bones).
HIDDEN, CLEAR, THROUGH_SKIN, ACROSS_GAP = 0, 1, 2, 3
# Whether a ray that leaves a surface may cross the gap into another and on to its bone (_across_gap).
CROSS_GAPS = True
# Half-angle (degrees) of the cone about the inward normal in which a vertex's bone must lie
# (Pinocchio's vectorInCone uses 60).
BEHIND_CONE = 60.0
# Bones this close to the nearest share the vertex (Pinocchio's factor: two equally near bones both
# heat it instead of an arbitrary one winning).
SHARED_FACTOR = 1.0001
# The paper's c for a vertex that sees its bone.  A vertex that sees none of its candidate bones gets
# no heat (c = 0), as in Pinocchio: its weights come from its neighbours by diffusion alone.  Heating it
# by its nearest bone instead would leak exactly the wrong limb into it (a torso side hidden behind the
# arm that hangs beside it is nearest the arm's bones).
C_VISIBLE = 1.0
C_HIDDEN = 0.0
# A connected component in which fewer than this fraction of vertices see a bone gets no help from
# visibility (a layer whose rays all leave through the surface beneath, an inside-out open sheet): it is
# heated by its nearest bones as if it saw them (c = C_VISIBLE).  This also keeps H > 0 somewhere in
# every component, so the system is positive definite.
LAYER_VISIBLE_FRACTION = 0.1
# Bones tested for visibility per vertex (nearest first).  Ties at a joint (Spine2 is the end of
# Spine1's bone and the start of three of its own) are at most four bones on the template.
CANDIDATE_BONES = 4
# Floor on d: a vertex on a bone would otherwise get an infinite H.
MIN_BONE_DISTANCE = 1e-4
# A weight below this fraction of its row is dropped before renormalising.
MIN_WEIGHT = 1e-3
# Vertices per chunk of the vertex-to-bone distance computation (bounds memory at ~1M vertices).
_CHUNK = 1 << 15


@dataclass(frozen=True)
class SkinWeights:
    indices: np.ndarray  # (N, K) int32 joint indices, rows sorted by weight descending
    weights: np.ndarray  # (N, K) float32, rows sum to 1 (zero-padded), K = max_influences


def bone_segments(positions, parents, names=None):
    """Bones as Pinocchio sees them: one segment from each joint to each of its children, owned by the
    parent (LeftForeArm -> LeftHand belongs to LeftForeArm).  Leaves (the ``*_End`` joints) own none.

    Returns ``(starts (B, 3), ends (B, 3), owner (B,) int64 joint index)``, ordered by child joint.
    """
    positions = np.asarray(positions, dtype=np.float64)
    parents = np.asarray(parents, dtype=np.int64)
    if positions.ndim != 2 or positions.shape[1] != 3 or len(positions) != len(parents):
        raise ValueError(f"positions {positions.shape} do not match {len(parents)} parents")
    if names is not None and len(names) != len(parents):
        raise ValueError(f"{len(names)} names for {len(parents)} joints")
    child = np.flatnonzero(parents >= 0)
    owner = parents[child]
    return positions[owner].copy(), positions[child].copy(), owner


def compute_weights(vertices, faces, positions, parents, names=None, scene: RayScene | None = None,
                    max_influences: int = 4, laplacian: str = "cotan", contacts: bool = False,
                    rigid: bool = True, clavicle: bool = True, layers: bool = True, bones: str = "template",
                    seams: str = "loose", hips: bool = True, mirror: bool = False, spine: bool = True) -> SkinWeights:
    """Bone-heat skin weights (Baran & Popovic 2007) for every vertex, top ``max_influences`` joints.

    ``vertices`` are all bound points (N, 3) and ``faces`` (M, 3) their triangles, in the normalised
    frame; ``scene`` is the shaping geometry used for the visibility test (None: every bone visible).
    Duplicate points are welded for the solve; points in no (non-degenerate) triangle take the
    nearest bone they see (else the nearest) directly.  Every row sums to 1.

    ``laplacian``: "cotan" (clamped cotangents) or "robust" (Sharp & Crane 2020).  ``clavicle``: a
    template clavicle heats only the top of the shoulder (clavicle_owner).  ``rigid``: separate shells
    that one bone mostly moves move with it alone (weights_contact.make_rigid).  ``bones``: "template"
    (bone_segments) or "rigger" for a skeleton we did not make (weights_bones.rigger_bones).  ``layers``:
    a loose layer hanging from the trunk (a cape, a hood) is heated by trunk bones only.  ``contacts``: points
    of a shell lying on a larger one take its weights (off by default: benchmarks/weights.py measured
    the seam gap 37 -> 7.7 % of height but agreement 88.3 -> 86.8 %, deformation 0.555 -> 0.629 %).
    ``seams``: which seams between touching shells that should move together meet halfway
    (weights_band.close_touching_seams): "loose" (default: where one side holds no bone), "all", or
    "none".  Measured against "none": the seams the artists keep closed 21.1 -> 5.5 % ("all": 1.7 %)
    of height, agreement 90.2 -> 90.1 % (88.8 %), deformation 0.486 -> 0.482 % (0.496 %).  ``hips``: the buttock heats the hips (weights_template.hip_owner).
    ``mirror``: mirrored vertices share their weights (weights_mirror.symmetrize), off by default: on,
    coarse 90.1 -> 90.2 %, RiggedFigure 78.8 -> 81.1, Quaternius_Knight 82.5 -> 81.1, deformation 0.482 -> 0.483 %;
    on average a coin flip at each boundary vertex the two sides split on, not a better boundary.
    ``spine``: the hips-to-spine bone is the spine's (weights_template.spine_segment_owner).
    """
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if not np.isfinite(vertices).all():
        raise ValueError("vertices are not finite")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError("face indices out of range")
    if max_influences < 1:
        raise ValueError("max_influences must be at least 1")
    starts, ends, owner = bone_segments(positions, parents, names)
    if bones == "rigger":  # a skeleton we did not make (--skin-only): weights_bones
        starts, ends, owner = rigger_bones(positions, parents, vertices, faces, names)
    if len(owner) == 0:
        raise ValueError("the skeleton has no bones")
    body = _body_joint(positions, owner, names)  # the hips, which own the most bones before the next line
    if spine and bones == "template":
        starts, owner = spine_bones(starts, ends, owner, parents, names)
    owners, owner_col = np.unique(owner, return_inverse=True)  # the joints that get weight
    n = len(vertices)
    if n == 0:
        return SkinWeights(np.zeros((0, max_influences), np.int32), np.zeros((0, max_influences), np.float32))

    weld, points = _weld(vertices)
    tri = weld[faces]
    tri = tri[_non_degenerate(points, tri)]
    active = np.zeros(len(points), dtype=bool)
    active[tri.ravel()] = True
    label = _components(len(points), tri)

    normals = scene_normals = None
    if scene is not None:
        normals = _vertex_normals(points, tri, label)
        scene_normals = _scene_normals(scene)
    seg, seg_dist, sight = _nearest_bones(points, normals, starts, ends, scene, scene_normals)
    trunk = trunk_bones(owner, names) if layers else np.zeros(0, dtype=np.int64)
    inside = shell_bones(points, tri, label, starts, ends)  # the bones inside each separate shell
    no_bone = loose_shells(points, tri, label, starts, ends, inside)  # the shells none is inside
    if len(trunk) >= seg.shape[1] and len(tri):
        # A separate shell with no bone inside it (a cape, a hood, hair) hangs from the trunk: its
        # bones are the spine's and the head's, not the thighs' its hem reaches down to.
        # ... if it hangs from there at all: part of it nearest a trunk bone, or reaching both sides
        # (a cape behind both legs), not a hand's piece (weights_template.hanging_shells).
        hanging = hanging_shells(label, seg[:, 0], no_bone, owner, names)
        loose = np.flatnonzero(hanging[label] & active)
        if len(loose):
            normal = None if normals is None else normals[loose]
            sub = _nearest_bones(points[loose], normal, starts[trunk], ends[trunk], scene, scene_normals)
            seg[loose], seg_dist[loose], sight[loose] = trunk[sub[0]], sub[1], sub[2]
    # A bone much farther than the nearest does not heat the vertex even if it sees it: on top of the
    # head a vertex may see a shoulder through the skull and not the head bone beside it.
    own = own_bones(label, seg, inside)  # a belt's corners: not the arm beside it
    in_range = (seg_dist <= VISIBLE_RANGE * seg_dist[:, :1] + 1e-12) & own
    clear = (sight == CLEAR) & in_range
    through = (sight == THROUGH_SKIN) & in_range
    # Clear sight first; a path into another surface only when no bone is in clear sight (clothing
    # over skin).  Otherwise a torso vertex would take the shoulder bone inside a sunk-in arm part.
    visible = np.where(clear.any(axis=1)[:, None], clear, through)
    seen = visible.any(axis=1)

    c = np.where(seen, C_VISIBLE, C_HIDDEN)
    if len(tri):
        counts = np.bincount(label[active], minlength=label.max() + 1)
        seeing = np.bincount(label[active], weights=seen[active], minlength=len(counts))
        layer = seeing < LAYER_VISIBLE_FRACTION * np.maximum(counts, 1)
        c = np.where(active & layer[label], C_VISIBLE, c)
        # Across a gap, last: a flap of a surface that sees its bones (a holster hanging beside the
        # thigh) sees the limb's bone across the air; a loose part that sees none (a layer, heated
        # by its nearest bones above) is left as it is.
        across = (sight == ACROSS_GAP) & in_range & ~seen[:, None] & ~layer[label][:, None]
        visible = visible | across
        now = across.any(axis=1)
        c = np.where(now, C_VISIBLE, c)
        seen = seen | now

    # The bones a vertex is heated by: the nearest it sees and those within SHARED_FACTOR of it; a
    # vertex that sees none is heated by its nearest bones regardless of visibility.
    use = np.where(seen[:, None], visible, own)
    ref = np.where(use, seg_dist, np.inf).min(axis=1)
    shared = use & (seg_dist <= ref[:, None] * SHARED_FACTOR + 1e-12)
    rows = np.broadcast_to(np.arange(len(points))[:, None], shared.shape)[shared]
    share = 1.0 / shared.sum(axis=1)
    target = clavicle_owner(points, seg, starts, ends, owner, owners, owner_col, parents, names if clavicle else None,
                            scene, scene_normals, label)
    if hips and bones == "template":
        target = hip_owner(points, seg, target, starts, ends, owner, owners, parents, names,
                           _crotch_height(body, scene))
        target = between_legs(seg, seg_dist, target, owner, owners, parents, names)
    p = sp.csr_matrix(
        (share[rows], (rows, target[shared])), shape=(len(points), len(owners))
    )  # duplicates (two bones of one owner) are summed
    heat = c / np.maximum(ref, MIN_BONE_DISTANCE) ** 2

    w = p.toarray()
    if len(tri):
        coupling = None
        if contacts:
            point, corners, bary = contact_pairs(points, tri, label)
            if len(point):
                coupling = (point, corners, bary)
        w[active] = _solve_heat(points, tri, active, label, heat, p, coupling, laplacian)
        if mirror and bones == "template":
            symmetrize(points, w, positions, names, owners)
        fixed = np.zeros(len(points), dtype=bool)
        if rigid:
            fixed = make_rigid(points, tri, label, w, rigid_units(names, owners),
                               owner_axes(positions, parents, names, owners),
                               body)
        if coupling is not None:
            close_seams(w, *coupling, fixed)
        elif seams != "none":
            close_touching_seams(points, tri, label, w, fixed, body, no_bone,
                                 related_owners(owners, parents), seams, owner_parent_columns(owners, parents),
                                 limb_owners(names, owners))

    cols, weights = _top_influences(w, p, max_influences)
    # Padding slots (weight 0) point at joint 0 rather than at whatever joint was dropped there.
    indices = np.where(weights > 0, owners[cols], 0).astype(np.int32)
    return SkinWeights(indices[weld], weights[weld])


def _body_joint(positions, owner, names):
    """Where the body is (make_rigid): the joint that owns the most bones (the hips: spine and both
    legs), not a rigger's root on the floor; None without names (the largest shell is the body)."""
    if names is None or len(owner) == 0:
        return None
    return np.asarray(positions, dtype=np.float64)[np.bincount(owner).argmax()]


def _crotch_height(hips, scene):
    """Where the legs part: the first surface straight down from the hips joint (None without a scene
    or when nothing is hit)."""
    if scene is None or hips is None:
        return None
    hit = scene.first_hits(hips[None], np.array([[0.0, -1.0, 0.0]]), np.array([1.0]))
    return float(hips[1] - hit.distance[0]) if np.isfinite(hit.distance[0]) else None


def _nearest_bones(points, normals, starts, ends, scene, scene_normals):
    """The CANDIDATE_BONES nearest bones of each point, nearest first: (bone (n, k), distance (n, k),
    sight (n, k) HIDDEN / CLEAR / THROUGH_SKIN; all CLEAR without a scene).  Visibility (module
    docstring) is one batched Embree call per chunk of points over all (point, candidate bone) pairs
    that start into the point's surface."""
    k = min(CANDIDATE_BONES, len(starts))
    axis = ends - starts
    len2 = np.einsum("bk,bk->b", axis, axis)
    inv_len2 = np.where(len2 > 0, 1.0 / np.where(len2 > 0, len2, 1.0), 0.0)  # a zero-length bone is a point
    seg = np.empty((len(points), k), dtype=np.int64)
    dist = np.empty((len(points), k))
    sight = np.full((len(points), k), CLEAR, dtype=np.int8)
    for lo in range(0, len(points), _CHUNK):
        v = points[lo:lo + _CHUNK]
        rel = v[:, None, :] - starts[None]
        t = np.clip(np.einsum("nbk,bk->nb", rel, axis) * inv_len2, 0.0, 1.0)
        closest = starts[None] + t[..., None] * axis[None]
        d = np.linalg.norm(closest - v[:, None, :], axis=2)
        near = np.argpartition(d, k - 1, axis=1)[:, :k] if k < d.shape[1] else np.argsort(d, axis=1)
        near = np.take_along_axis(near, np.argsort(np.take_along_axis(d, near, 1), axis=1), 1)
        length = np.take_along_axis(d, near, 1)
        seg[lo:lo + len(v)] = near
        dist[lo:lo + len(v)] = length
        if scene is None:
            continue
        target = np.take_along_axis(closest, near[..., None], 1)
        unit = (target - v[:, None, :]) / np.maximum(length, 1e-300)[..., None]
        normal = normals[lo:lo + len(v)]
        # The bone must lie behind the point's own surface, within BEHIND_CONE of straight in
        # (Pinocchio's cone test): a ray grazing the surface would leave it unseen within RAY_OFFSET.
        # A point in no triangle has no surface and passes.
        behind = np.einsum("nkc,nc->nk", unit, normal) < -np.cos(np.radians(BEHIND_CONE))
        behind |= ~normal.any(axis=1)[:, None]
        near_bone = length <= 2 * RAY_OFFSET  # on its bone: nothing can block it
        cast = behind & ~near_bone
        ok = near_bone.astype(np.int8) * CLEAR
        if cast.any():
            origin = np.broadcast_to(v[:, None, :], unit.shape)[cast]
            u = unit[cast]
            hits = scene.first_hits(origin + u * RAY_OFFSET, u, length[cast] - RAY_OFFSET)
            hit = hits.hit
            # Entering a surface (a part sunk into this one, skin under this layer) keeps the ray
            # inside the character; leaving one means it crossed air to reach the bone.
            enters = np.zeros(len(u), dtype=bool)
            enters[hit] = np.einsum("mk,mk->m", u[hit], scene_normals[hits.triangle[hit]]) < 0
            ok[cast] = np.where(hit, np.where(enters, THROUGH_SKIN, HIDDEN), CLEAR)
            if CROSS_GAPS:  # only for points that see no bone otherwise (the only ones it can change)
                blind = ~((ok == CLEAR) | (ok == THROUGH_SKIN)).any(axis=1)
                leaves = np.flatnonzero(hit & ~enters & blind[np.nonzero(cast)[0]])
                if len(leaves):
                    sub = ok[cast]
                    sub[leaves] = _across_gap(scene, scene_normals, origin[leaves], u[leaves],
                                              hits.distance[leaves], length[cast][leaves])
                    ok[cast] = sub
        sight[lo:lo + len(v)] = ok
    return seg, dist, sight


def _across_gap(scene, scene_normals, origin, u, first, length):
    """ACROSS_GAP where a ray that left a surface at ``first`` enters another next and then reaches its
    bone unblocked (a holster or a flap hanging beside the thigh: its bone lies across a gap of air,
    inside the limb the flap hangs on), else HIDDEN."""
    out = np.full(len(u), HIDDEN, dtype=np.int8)
    # ``first`` was measured from RAY_OFFSET along the ray (as _nearest_bones casts): past the hit.
    start = origin + u * (first + 2 * RAY_OFFSET)[:, None]
    rest = length - first - 2 * RAY_OFFSET
    go = rest > RAY_OFFSET
    if not go.any():
        return out
    idx = np.flatnonzero(go)
    second = scene.first_hits(start[idx], u[idx], rest[idx])
    into = second.hit.copy()
    into[second.hit] = np.einsum("mk,mk->m", u[idx][second.hit], scene_normals[second.triangle[second.hit]]) < 0
    idx, d2 = idx[into], second.distance[into]
    if not len(idx):
        return out
    start2 = start[idx] + u[idx] * (d2 + RAY_OFFSET)[:, None]
    rest2 = rest[idx] - d2 - RAY_OFFSET
    third = scene.first_hits(start2, u[idx], np.maximum(rest2, RAY_OFFSET))
    out[idx[~third.hit | (rest2 <= RAY_OFFSET)]] = ACROSS_GAP
    return out


def _top_influences(w, p, k):
    """Keep the k largest weights per row, drop those under MIN_WEIGHT of the row, renormalise, sort
    descending; returns (owner column indices (n, k), weights (n, k) float32)."""
    total = w.sum(axis=1)
    bad = ~(np.isfinite(total) & (total > 0))
    if bad.any():  # never leave a vertex unweighted (UsdSkel would send it to the origin)
        w[bad] = p[np.flatnonzero(bad)].toarray()
        total[bad] = 1.0
    w = w / total[:, None]
    kk = min(k, w.shape[1])
    top = np.argpartition(-w, kk - 1, axis=1)[:, :kk] if kk < w.shape[1] else np.tile(np.arange(kk), (len(w), 1))
    val = np.take_along_axis(w, top, 1)
    order = np.argsort(-val, axis=1, kind="stable")
    top, val = np.take_along_axis(top, order, 1), np.take_along_axis(val, order, 1)
    val = val / val.sum(axis=1, keepdims=True)
    val[val < MIN_WEIGHT] = 0.0
    val = val / val.sum(axis=1, keepdims=True)
    indices = np.zeros((len(w), k), dtype=np.int64)
    weights = np.zeros((len(w), k))
    indices[:, :kk], weights[:, :kk] = top, val
    return indices, weights.astype(np.float32)


def _variant(**fixed):
    def method(*args, **kwargs):
        return compute_weights(*args, **{**kwargs, **fixed})
    return method


# The weight methods benchmarks/weights.py --method compares (all with compute_weights' signature).
METHODS = {
    "heat-plain": _variant(rigid=False, clavicle=False, layers=False, seams="none", hips=False, spine=False),
    "heat-open": _variant(seams="none"),
    "heat-contacts": _variant(contacts=True, seams="none"),
    "heat-seams": _variant(seams="all"),
    "heat": compute_weights,
    "robust-heat": _variant(laplacian="robust"),
    "voxel": compute_voxel_weights,
    "heat-rigger": _variant(bones="rigger"),
    "heat-mirror": _variant(mirror=True),
    "heat-hips-belly": _variant(spine=False),  # the belly between the hips and spine joints the hips'
}
