"""Issue 12's scorer of skin weights against an artist's, defined literally (the same scorer is run on
characters the project has not seen, so nothing here looks at which character it is).

- **Coarse agreement**: every joint of both rigs is given a coarse body segment (torso = hips + spine
  + chest; head = neck + head; upper arm = shoulder + upper arm; forearm; hand (+ fingers); thigh;
  shin; foot (+ toes)), the artist's from joints.json ``segment_of``.  A segment one rig lacks falls
  to the one above it that both rigs have, in both rigs.  Agreement is the share of the surface area
  (a vertex's area: a third of its triangles') whose dominant bone's segment is the artist's dominant
  bone's segment.
- **Deformation error**: both rigs posed the same way, one pose at a time (:data:`POSES`), each rotation
  about each rig's own joint, its axis from the artist's bones; linear blend skinning; the per-vertex
  distance between the two results in % of height (mean and 95th percentile over poses and vertices).
- **Seam gap**: in those poses, the largest distance that opens between points of two shells
  (connected surfaces) that touched at rest (within :data:`TOUCH` of height), % of height.
- **Kept seam gap**: the same over the touching points the pose should keep together: those whose
  two sides the artist's own rig moves together in that pose (opens by at most :data:`SEAM_KEPT`
  of height).  The literal measure also counts limbs that merely touch at rest (the toes of two
  feet side by side, an arm against a big head, a chibi's head on its torso), which any rig must
  pull apart in a pose: the artists' own rigs open those by 7-36 % of height.  The issue's intent
  is a separate shell on the body (a head on a neck, clothes over skin, hair) that follows the
  surface under it.  The artist's motion decides it, per point and per pose, rather than a rule of
  ours: the artist's coarse segment on both sides (the other candidate) would still count a hood
  piece the artist leaves on the head while the shoulder under it turns, and would drop a sleeve's
  cuff on a forearm whose artist weights blend forearm and hand.  The threshold is a fifth of the
  acceptance (0.5 %), so a seam the artist already opens a little does not count as kept.
- **Deformation by body part** (beside the literal one): the same poses, each turning the joints
  whose body part (fine role) lies at or below the posed one, not the joint's descendants in each
  rig's hierarchy.  Some artists hang the foot from the root for IK (the Quaternius rigs' Foot.R
  under "Bone"): literally, the artist's foot stays planted while ours follows the knee, and that
  foot alone decides those characters' knee and hip poses (Quaternius_Male_Casual's knee pose:
  11.4 % of height on the feet, under 2 % elsewhere).
- **Unweighted**: vertices whose weights do not sum to 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

SIDES = ("l", "r")
# Fine roles (FORMAT.md) -> coarse segments.
COARSE: dict[str, str] = {"hips": "torso", "spine": "torso", "chest": "torso", "neck": "head", "head": "head"}
# Each coarse segment's parent: where it falls when a rig lacks it.
COARSE_PARENT: dict[str, str | None] = {"torso": None, "head": "torso"}
for _s in SIDES:
    COARSE.update({f"{_s}_shoulder": f"{_s}_upperarm", f"{_s}_upperarm": f"{_s}_upperarm",
                   f"{_s}_elbow": f"{_s}_forearm", f"{_s}_wrist": f"{_s}_hand", f"{_s}_hip": f"{_s}_thigh",
                   f"{_s}_knee": f"{_s}_shin", f"{_s}_ankle": f"{_s}_foot", f"{_s}_toe": f"{_s}_foot"})
    COARSE_PARENT.update({f"{_s}_upperarm": "torso", f"{_s}_forearm": f"{_s}_upperarm",
                          f"{_s}_hand": f"{_s}_forearm", f"{_s}_thigh": "torso", f"{_s}_shin": f"{_s}_thigh",
                          f"{_s}_foot": f"{_s}_shin"})
del _s
SEGMENTS: tuple[str, ...] = tuple(COARSE_PARENT)

# (label, role of the joint turned, degrees, how its axis is made from the artist's bones).
# "bend": the bone from the role's joint towards the next role down its chain turns towards
# ``toward``; "twist": about the bone from the role's joint up its chain.
POSES: tuple[tuple[str, str, float, str, str], ...] = (
    ("left elbow 90", "l_elbow", 90.0, "bend_parent", "forward"),
    ("right knee 90", "r_knee", 90.0, "bend_parent", "back"),
    ("left shoulder raised 60", "l_upperarm", 60.0, "bend", "up"),
    ("spine twisted 30", "spine", 30.0, "twist", "up"),
    ("right hip flexed 45", "r_hip", 45.0, "bend", "forward"),
    ("head nodded 30", "head", 30.0, "bend_parent", "forward"),
)
# The roles below each role along its chain (the first present one gives the bone's direction).
CHAIN_DOWN = {"spine": ("chest", "neck", "head"), "head": ()}
CHAIN_UP = {"head": ("neck", "chest", "spine", "hips"), "spine": ("hips",)}
for _s in SIDES:
    CHAIN_DOWN.update({f"{_s}_upperarm": (f"{_s}_elbow", f"{_s}_wrist"), f"{_s}_elbow": (f"{_s}_wrist",),
                       f"{_s}_hip": (f"{_s}_knee", f"{_s}_ankle", f"{_s}_toe"), f"{_s}_knee": (f"{_s}_ankle", f"{_s}_toe")})
    CHAIN_UP.update({f"{_s}_elbow": (f"{_s}_upperarm", f"{_s}_shoulder"), f"{_s}_knee": (f"{_s}_hip",)})
del _s

# Two shells touch where a point of one lies within this fraction of height of the other's surface.
TOUCH = 0.0025
# A touching point is a seam a pose should keep closed when the artist's own rig opens it by no more
# than this (% of height) in that pose (see the module docstring).
SEAM_KEPT = 0.1
# Points this close (fraction of height) are one point (UV seams split vertices within one shell).
WELD = 1e-6


@dataclass(frozen=True)
class RigSide:
    """One rig as the scorer sees it: world joints, hierarchy, each joint's fine role (None: none), and
    the joint standing for each role it has (for the poses)."""

    names: tuple[str, ...]
    parents: np.ndarray  # (J,) -1 for a root
    positions: np.ndarray  # (J, 3) world
    joint_role: tuple[str | None, ...]
    role_joint: dict[str, int]

    def descendants(self, j: int) -> np.ndarray:
        inside = np.zeros(len(self.names), dtype=bool)
        inside[j] = True
        for _ in range(len(self.names)):  # parents need not come first
            grown = inside | ((self.parents >= 0) & inside[np.maximum(self.parents, 0)])
            if (grown == inside).all():
                break
            inside = grown
        return inside

    def present(self) -> set[str]:
        return {COARSE[r] for r in self.joint_role if r is not None}


def artist_side(joints: dict, names) -> RigSide:
    """The artist's rig over the npz's joint order (joints absent from joints.json get no role)."""
    seg_of, parents, pos = joints.get("segment_of", {}), joints.get("parents", {}), joints["joints"]
    names = [str(n) for n in names]
    all_names = names + [j for j in pos if j not in names]
    index = {n: i for i, n in enumerate(all_names)}
    roles = []
    for j in all_names:  # a skinning joint segment_of leaves out: its nearest ancestor's role
        seen, k = set(), j
        while k is not None and k not in seg_of and k not in seen:
            seen.add(k)
            k = parents.get(k)
        roles.append(seg_of.get(k) if k is not None else None)
    par = np.array([index.get(parents.get(j), -1) if parents.get(j) is not None else -1 for j in all_names])
    xyz = np.array([pos.get(j, [np.nan] * 3) for j in all_names], dtype=np.float64)
    role_joint = {r: index[j] for r, j in joints.get("semantic", {}).items() if j in index}
    return RigSide(tuple(all_names), par, xyz, tuple(roles), role_joint)


def fallback(present_a: set[str], present_b: set[str]) -> dict[str, str]:
    """Every coarse segment -> the segment it is scored as: itself if both rigs have it, else the
    first one above it both have (the torso at the top)."""
    both = present_a & present_b
    out = {}
    for s in SEGMENTS:
        t = s
        while t is not None and t not in both:
            t = COARSE_PARENT[t]
        out[s] = t if t is not None else "torso"
    return out


def vertex_areas(vertices, faces) -> np.ndarray:
    """A third of the area of each vertex's triangles."""
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        return np.zeros(len(vertices))
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    return np.bincount(faces.ravel(), weights=np.repeat(area / 3.0, 3), minlength=len(vertices))


def dominant_joint(indices, weights) -> np.ndarray:
    return np.take_along_axis(np.asarray(indices), np.argmax(np.asarray(weights), axis=1)[:, None], 1)[:, 0]


def coarse_agreement(ours: RigSide, o_idx, o_w, artist: RigSide, a_idx, a_w, area, scored) -> dict:
    """Area share of the scored vertices whose dominant bones' coarse segments agree."""
    merged = fallback(ours.present(), artist.present())

    def seg_of_joint(side):
        return np.array([SEGMENTS.index(merged[COARSE[r]]) if r is not None else -1 for r in side.joint_role])

    o_seg = seg_of_joint(ours)[dominant_joint(o_idx, o_w)]
    a_seg = seg_of_joint(artist)[dominant_joint(a_idx, a_w)]
    ok = scored & (a_seg >= 0)
    total = area[ok].sum()
    agree = area[ok & (o_seg == a_seg)].sum()
    return {"coarse": float(agree / total) if total > 0 else float("nan"),
            "merged_segments": {s: m for s, m in merged.items() if s != m}}


def _rotation(axis, degrees) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    t = np.radians(degrees)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * (k @ k)


def pose_axis(artist: RigSide, role: str, kind: str, toward: str, up, forward):
    """The rotation axis of a pose from the artist's bones, or None if the artist lacks them."""
    if role not in artist.role_joint:
        return None
    p = artist.positions[artist.role_joint[role]]
    direction = {"up": up, "forward": forward, "back": -forward}[toward]
    down = next((artist.positions[artist.role_joint[r]] for r in CHAIN_DOWN[role] if r in artist.role_joint), None)
    if down is None:  # no role below (a one-bone arm): the joint's farthest descendant
        below = artist.descendants(artist.role_joint[role])
        d = np.linalg.norm(np.where(below[:, None], artist.positions - p, 0.0), axis=1)
        d = np.where(np.isfinite(d), d, 0.0)
        down = artist.positions[int(np.argmax(d))] if d.max() > 0 else None
    if kind == "twist":
        return None if down is None else down - p
    if kind == "bend_parent":  # the bone that ends at the joint (the upper arm for the elbow)
        other = next((artist.positions[artist.role_joint[r]] for r in CHAIN_UP[role] if r in artist.role_joint), None)
        bone = None if other is None else p - other
    else:  # the bone that starts at the joint
        bone = None if down is None else down - p
    if bone is None or np.linalg.norm(bone) == 0:
        return None
    axis = np.cross(bone, direction)  # turning the bone about bone x direction moves it towards direction
    return axis if np.linalg.norm(axis) > 1e-9 * np.linalg.norm(bone) else None


def moved_share(side: RigSide, role: str, indices, weights) -> np.ndarray:
    """Per vertex, the summed weight of the joints that the pose of ``role`` turns."""
    moving = side.descendants(side.role_joint[role])
    return (np.asarray(weights, np.float64) * moving[np.asarray(indices)]).sum(axis=1)


# Fine roles (FORMAT.md) -> the role above them in the body, for deformation_by_role.
ROLE_ABOVE: dict[str, str | None] = {"hips": None, "spine": "hips", "chest": "spine", "neck": "chest", "head": "neck"}
for _s in SIDES:
    ROLE_ABOVE.update({f"{_s}_shoulder": "chest", f"{_s}_upperarm": f"{_s}_shoulder", f"{_s}_elbow": f"{_s}_upperarm",
                       f"{_s}_wrist": f"{_s}_elbow", f"{_s}_hip": "hips", f"{_s}_knee": f"{_s}_hip",
                       f"{_s}_ankle": f"{_s}_knee", f"{_s}_toe": f"{_s}_ankle"})
del _s


def moved_share_by_role(side: RigSide, role: str, indices, weights) -> np.ndarray:
    """moved_share over the joints whose body part lies at or below ``role`` (the foot moves with the
    knee even where the rig hangs the foot from its root, as IK rigs do), rather than over the joint's
    descendants in the rig's own hierarchy."""
    def below(r):
        while r is not None:
            if r == role:
                return True
            r = ROLE_ABOVE.get(r)
        return False

    moving = np.array([below(r) for r in side.joint_role], dtype=bool)
    return (np.asarray(weights, np.float64) * moving[np.asarray(indices)]).sum(axis=1)


def pose_points(points, share, rotation, pivot) -> np.ndarray:
    """LBS with one rigid transform on the turned joints and identity elsewhere."""
    turned = (points - pivot) @ rotation.T + pivot
    return points + share[:, None] * (turned - points)


def shells(vertices, faces, height) -> np.ndarray:
    """Connected surface of each vertex (coincident points welded)."""
    n = len(vertices)
    pairs = cKDTree(vertices).query_pairs(WELD * height, output_type="ndarray")
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], pairs.reshape(-1, 2)])
    graph = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def touching_pairs(vertices, faces, label, height):
    """Points of one shell within TOUCH of another shell's surface: (vertex (P,), face (P,), barycentric
    (P, 3) of its closest point on the other shell's face, rest distance (P,))."""
    import igl

    tol = TOUCH * height
    face_shell = label[faces[:, 0]]
    out_v, out_f, out_b, out_d = [], [], [], []
    for s in np.unique(face_shell):
        fs = np.flatnonzero(face_shell == s)
        corners = vertices[faces[fs]].reshape(-1, 3)
        lo, hi = corners.min(axis=0) - tol, corners.max(axis=0) + tol
        cand = np.flatnonzero((label != s) & np.all((vertices >= lo) & (vertices <= hi), axis=1))
        if len(cand) == 0:
            continue
        sub_faces = faces[fs]
        d2, fi, closest = igl.point_mesh_squared_distance(vertices[cand], vertices, sub_faces)
        near = d2 <= tol * tol
        if not near.any():
            continue
        f = fs[np.asarray(fi)[near]]
        tri = vertices[faces[f]]
        bary = igl.barycentric_coordinates(np.asarray(closest)[near], tri[:, 0].copy(), tri[:, 1].copy(), tri[:, 2].copy())
        out_v.append(cand[near])
        out_f.append(f)
        out_b.append(np.asarray(bary))
        out_d.append(np.sqrt(np.asarray(d2)[near]))
    if not out_v:
        return np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(out_v), np.concatenate(out_f), np.concatenate(out_b), np.concatenate(out_d)


def deformation(vertices, faces, height, up, forward, ours: RigSide, o_idx, o_w, artist: RigSide, a_idx, a_w,
                scored, touch) -> dict:
    """Deformation error (ours vs the artist's) and seam gaps (ours, and the artist's for reference)."""
    dists, by_role, gaps, art_gaps, kept_gaps, done, skipped = [], [], [0.0], [0.0], [0.0], [], []
    kept_points = np.zeros(0, dtype=np.int64)
    tv, tf, tb, td = touch
    for label, role, degrees, kind, toward in POSES:
        axis = pose_axis(artist, role, kind, toward, up, forward)
        if axis is None or role not in ours.role_joint:
            skipped.append(label)
            continue
        rot = _rotation(axis, degrees)
        posed = {}
        for key, side, idx, w in (("ours", ours, o_idx, o_w), ("artist", artist, a_idx, a_w)):
            share = moved_share(side, role, idx, w)
            posed[key] = pose_points(vertices, share, rot, side.positions[side.role_joint[role]])
        dists.append(np.linalg.norm(posed["ours"] - posed["artist"], axis=1)[scored] / height * 100)
        part = [pose_points(vertices, moved_share_by_role(side, role, idx, w), rot, side.positions[side.role_joint[role]])
                for side, idx, w in ((ours, o_idx, o_w), (artist, a_idx, a_w))]
        by_role.append(np.linalg.norm(part[0] - part[1], axis=1)[scored] / height * 100)
        done.append(label)
        if len(tv):
            opened = {}
            for key, sink in (("ours", gaps), ("artist", art_gaps)):
                p = posed[key]
                other = np.einsum("pk,pkc->pc", tb, p[faces[tf]])
                opened[key] = (np.linalg.norm(p[tv] - other, axis=1) - td) / height * 100
                sink.append(float(opened[key].max()))
            # The seams this pose should keep closed: where the artist's rig keeps them closed.
            kept = opened["artist"] <= SEAM_KEPT
            if kept.any():
                kept_gaps.append(float(opened["ours"][kept].max()))
            kept_points = np.union1d(kept_points, np.flatnonzero(kept))
    d = np.concatenate(dists) if dists else np.zeros(0)
    dr = np.concatenate(by_role) if by_role else np.zeros(0)
    nan = float("nan")
    return {"deform_mean": float(d.mean()) if len(d) else nan,
            "deform_p95": float(np.percentile(d, 95)) if len(d) else nan,
            "deform_role_mean": float(dr.mean()) if len(dr) else nan,
            "deform_role_p95": float(np.percentile(dr, 95)) if len(dr) else nan,
            "seam_gap": max(gaps), "artist_seam_gap": max(art_gaps), "touching_points": int(len(tv)),
            "kept_seam_gap": max(kept_gaps), "kept_points": int(len(kept_points)),
            "poses": done, "poses_skipped": skipped}


def unweighted(indices, weights) -> int:
    w = np.asarray(weights, dtype=np.float64)
    return int((~(np.abs(w.sum(axis=1) - 1.0) < 1e-3) | (w.max(axis=1) <= 0)).sum())
