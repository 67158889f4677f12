"""Bone-heat skin weights (usd_autorig.weights) on a synthetic humanoid in the normalised frame.

The character is built from separate, overlapping parts (tubes, a subdivided box torso, a sphere
head, box feet, a floating "earring") around a hand-placed template skeleton: x = the character's
left, y = up, z = forward, height 1, feet on y = 0.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from usd_autorig import template
from usd_autorig.raycast import RayScene
from usd_autorig.weights import SkinWeights, bone_segments, compute_weights

NAMES = template.JOINT_NAMES
PARENTS = template.PARENT_INDEX
J = template.INDEX
END_JOINTS = [J[n] for n in NAMES if n.endswith("_End")]
FOREARM_SUBTREE = [J["LeftForeArm"], J["LeftHand"], J["LeftHand_End"]]


def _mirror(left: dict[str, tuple]) -> dict[str, tuple]:
    return {k.replace("Left", "Right"): (-x, y, z) for k, (x, y, z) in left.items()}


CENTRE = {
    "Hips": (0.0, 0.52, 0.0), "Spine": (0.0, 0.59, 0.0), "Spine1": (0.0, 0.66, 0.0),
    "Spine2": (0.0, 0.73, 0.0), "Neck": (0.0, 0.82, 0.0), "Head": (0.0, 0.87, 0.0),
    "HeadTop_End": (0.0, 1.0, 0.0),
}
LEGS = {
    "LeftUpLeg": (0.09, 0.49, 0.0), "LeftLeg": (0.09, 0.27, 0.0), "LeftFoot": (0.09, 0.05, 0.0),
    "LeftToeBase": (0.09, 0.015, 0.09), "LeftToe_End": (0.09, 0.015, 0.15),
}
T_ARMS = {
    "LeftShoulder": (0.04, 0.79, 0.0), "LeftArm": (0.15, 0.79, 0.0), "LeftForeArm": (0.34, 0.79, 0.0),
    "LeftHand": (0.50, 0.79, 0.0), "LeftHand_End": (0.60, 0.79, 0.0),
}
# Arms hanging down beside the torso with a 2 cm gap: the torso's sides are nearer the arm bones
# than the spine, and only visibility keeps the arm's weights off them.
DOWN_ARMS = {
    "LeftShoulder": (0.04, 0.78, 0.0), "LeftArm": (0.19, 0.77, 0.0), "LeftForeArm": (0.19, 0.58, 0.0),
    "LeftHand": (0.19, 0.42, 0.0), "LeftHand_End": (0.19, 0.34, 0.0),
}


def skeleton(arms: dict[str, tuple]) -> np.ndarray:
    table = {**CENTRE, **LEGS, **_mirror(LEGS), **arms, **_mirror(arms)}
    return np.array([table[n] for n in NAMES], dtype=np.float64)


def tube(a, b, radius, spacing=0.012) -> trimesh.Trimesh:
    """A closed capsule from a to b with rings every ~spacing (trimesh's capsule has none along its
    length, which leaves slivers the Laplacian cannot diffuse along)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    length = np.linalg.norm(b - a)
    n_cap = max(3, int(np.ceil(np.pi / 2 * radius / spacing)))
    n_cyl = max(1, int(np.ceil(length / spacing)))
    n_around = max(8, int(np.ceil(2 * np.pi * radius / spacing)))
    lo = np.linspace(-np.pi / 2, 0, n_cap + 1)[1:]
    hi = np.linspace(0, np.pi / 2, n_cap + 1)[1:-1]
    z = np.concatenate([radius * np.sin(lo), np.linspace(0, length, n_cyl + 1)[1:], length + radius * np.sin(hi)])
    rho = np.concatenate([radius * np.cos(lo), np.full(n_cyl, radius), radius * np.cos(hi)])
    theta = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    ring = np.stack([rho[:, None] * np.cos(theta), rho[:, None] * np.sin(theta),
                     np.broadcast_to(z[:, None], (len(z), n_around))], axis=2).reshape(-1, 3)
    verts = np.vstack([[0, 0, -radius], ring, [0, 0, length + radius]])
    r, k = np.meshgrid(np.arange(len(z) - 1), np.arange(n_around), indexing="ij")
    r, k = r.ravel(), k.ravel()
    v00, v01 = 1 + r * n_around + k, 1 + r * n_around + (k + 1) % n_around
    v10, v11 = v00 + n_around, v01 + n_around
    first, last = 1 + np.arange(n_around), 1 + (len(z) - 1) * n_around + np.arange(n_around)
    top = len(verts) - 1
    faces = np.vstack([
        np.stack([v00, v01, v11], 1), np.stack([v00, v11, v10], 1),
        np.stack([np.zeros(n_around, int), np.roll(first, -1), first], 1),
        np.stack([np.full(n_around, top), last, np.roll(last, -1)], 1),
    ])
    mesh = trimesh.Trimesh(verts, faces, process=True)
    if mesh.volume < 0:
        mesh.invert()
    align = trimesh.geometry.align_vectors([0, 0, 1], (b - a) / length)
    mesh.apply_transform(align)
    mesh.apply_translation(a)
    assert mesh.is_watertight
    return mesh


def box(lo, hi, spacing=0.02) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi - lo)
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, spacing)
    m = trimesh.Trimesh(v, f, process=True)
    m.apply_translation((lo + hi) / 2)
    return m


def humanoid(arms: dict[str, tuple]):
    """Parts by name (each a separate mesh) and the skeleton."""
    pos = skeleton(arms)
    left_arm_start = np.array(arms["LeftArm"]) + (np.array(arms["LeftShoulder"]) - arms["LeftArm"]) * 0.3
    arm_end = np.array(arms["LeftHand_End"])
    arm_dir = (arm_end - left_arm_start) / np.linalg.norm(arm_end - left_arm_start)
    arm_end = arm_end - 0.03 * arm_dir
    mirror = np.array([-1.0, 1.0, 1.0])
    parts = {
        "torso": box((-0.14, 0.47, -0.08), (0.14, 0.81, 0.08)),
        "neck": tube((0, 0.77, 0), (0, 0.86, 0), 0.035),
        "head": trimesh.creation.icosphere(subdivisions=3, radius=0.075),
        "left_arm": tube(left_arm_start, arm_end, 0.03),
        "right_arm": tube(left_arm_start * mirror, arm_end * mirror, 0.03),
        "left_leg": tube((0.09, 0.50, 0), (0.09, 0.06, 0), 0.055),
        "right_leg": tube((-0.09, 0.50, 0), (-0.09, 0.06, 0), 0.055),
        "left_foot": box((0.05, 0.0, -0.04), (0.13, 0.05, 0.17)),
        "right_foot": box((-0.13, 0.0, -0.04), (-0.05, 0.05, 0.17)),
        "earring": trimesh.creation.icosphere(subdivisions=1, radius=0.012),
    }
    parts["head"].apply_translation((0, 0.925, 0))
    parts["earring"].apply_translation((0.11, 0.93, 0))
    return parts, pos


def concatenate(parts: dict[str, trimesh.Trimesh]):
    """(vertices, faces, {part name: vertex slice}) as the reader would produce them."""
    slices, start = {}, 0
    for name, mesh in parts.items():
        slices[name] = slice(start, start + len(mesh.vertices))
        start += len(mesh.vertices)
    merged = trimesh.util.concatenate(list(parts.values()))
    return np.asarray(merged.vertices), np.asarray(merged.faces, dtype=np.int64), slices


def dense(sw: SkinWeights) -> np.ndarray:
    out = np.zeros((len(sw.indices), len(NAMES)))
    np.add.at(out, (np.repeat(np.arange(len(sw.indices)), sw.indices.shape[1]), sw.indices.ravel()),
              sw.weights.ravel())
    return out


def rotation_y(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def skin(vertices, sw: SkinWeights, transforms: np.ndarray) -> np.ndarray:
    """Linear blend skinning: transforms (J, 3, 4) column-vector [R | t] per joint."""
    homog = np.c_[vertices, np.ones(len(vertices))]
    per = np.einsum("nkij,nj->nki", transforms[sw.indices], homog)  # (N, K, 3)
    return np.einsum("nk,nki->ni", sw.weights.astype(np.float64), per)


def forearm_bend(pos, deg=90.0) -> np.ndarray:
    transforms = np.tile(np.eye(3, 4), (len(NAMES), 1, 1))
    elbow = pos[J["LeftForeArm"]]
    rot = rotation_y(deg)
    for j in FOREARM_SUBTREE:
        transforms[j, :, :3] = rot
        transforms[j, :, 3] = elbow - rot @ elbow
    return transforms


@pytest.fixture(scope="module")
def t_pose():
    parts, pos = humanoid(T_ARMS)
    vertices, faces, slices = concatenate(parts)
    scene = RayScene(vertices, faces)
    sw = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene)
    return vertices, faces, slices, pos, scene, sw


def check_valid(sw: SkinWeights, n: int, k: int = 4):
    assert sw.indices.shape == (n, k) and sw.weights.shape == (n, k)
    assert sw.indices.dtype == np.int32 and sw.weights.dtype == np.float32
    assert np.all((sw.indices >= 0) & (sw.indices < len(NAMES)))
    assert np.all(sw.weights >= 0)
    np.testing.assert_allclose(sw.weights.sum(axis=1), 1.0, atol=1e-5)
    assert np.all(np.diff(sw.weights, axis=1) <= 0), "rows not sorted by weight descending"
    assert sw.weights[:, 0].min() > 0
    assert sw.weights[sw.weights > 0].min() >= 1e-3 * (1 - 1e-6), "tiny weights are not dropped"
    on_end = np.isin(sw.indices, END_JOINTS) & (sw.weights > 0)
    assert not on_end.any(), "a leaf *_End joint got weight"


def test_bone_segments_are_owned_by_the_parent():
    pos = skeleton(T_ARMS)
    starts, ends, owner = bone_segments(pos, PARENTS, NAMES)
    assert len(owner) == len(NAMES) - 1  # one bone per parent -> child edge
    assert not np.isin(owner, END_JOINTS).any()
    by_end = {tuple(e): o for e, o in zip(ends, owner)}
    assert by_end[tuple(pos[J["LeftHand"]])] == J["LeftForeArm"]
    assert by_end[tuple(pos[J["HeadTop_End"]])] == J["Head"]
    assert by_end[tuple(pos[J["LeftUpLeg"]])] == J["Hips"]
    np.testing.assert_array_equal(starts, pos[owner])
    assert set(owner) == set(range(len(NAMES))) - set(END_JOINTS)


def test_rows_are_valid(t_pose):
    vertices, _, _, _, _, sw = t_pose
    check_valid(sw, len(vertices))


def test_left_forearm_belongs_to_forearm_and_hand(t_pose):
    vertices, _, slices, pos, _, sw = t_pose
    w = dense(sw)
    arm = np.arange(len(vertices))[slices["left_arm"]]
    x = vertices[arm, 0]
    forearm = arm[(x > pos[J["LeftForeArm"], 0] + 0.04) & (x < pos[J["LeftHand"], 0])]
    assert len(forearm) > 50
    share = w[forearm, J["LeftForeArm"]] + w[forearm, J["LeftHand"]]
    assert share.min() > 0.5
    assert w[forearm, J["LeftForeArm"]].mean() > 0.7
    hand = arm[x > pos[J["LeftHand"], 0] + 0.03]
    assert w[hand, J["LeftHand"]].mean() > 0.7
    upper = arm[(x > pos[J["LeftArm"], 0] + 0.02) & (x < pos[J["LeftForeArm"], 0] - 0.05)]
    assert w[upper, J["LeftArm"]].mean() > 0.7


def test_elbow_blends_smoothly(t_pose):
    """Heat diffusion, not nearest-bone: at the elbow both bones share the vertices."""
    vertices, _, slices, pos, _, sw = t_pose
    w = dense(sw)
    arm = np.arange(len(vertices))[slices["left_arm"]]
    elbow = arm[np.abs(vertices[arm, 0] - pos[J["LeftForeArm"], 0]) < 0.01]
    assert len(elbow) > 10
    assert np.all(w[elbow, J["LeftArm"]] > 0.15)
    assert np.all(w[elbow, J["LeftForeArm"]] > 0.15)


def test_no_forearm_weight_off_the_left_arm(t_pose):
    vertices, _, slices, _, _, sw = t_pose
    w = dense(sw)
    for part in ("torso", "right_arm", "left_leg", "right_leg", "left_foot", "right_foot", "head", "neck"):
        assert np.all(w[slices[part], J["LeftForeArm"]] == 0), part
        assert np.all(w[slices[part], J["LeftHand"]] == 0), part


def test_body_regions(t_pose):
    vertices, _, slices, pos, _, sw = t_pose
    w = dense(sw)
    head = w[slices["head"]]
    assert np.all(head[:, J["Head"]] + head[:, J["Neck"]] > 0.99)
    assert head[:, J["Head"]].mean() > 0.75
    crown = vertices[slices["head"], 1] > 0.95
    assert head[crown, J["Head"]].min() > 0.9
    leg = np.arange(len(vertices))[slices["left_leg"]]
    y = vertices[leg, 1]
    thigh = leg[(y < pos[J["LeftUpLeg"], 1] - 0.08) & (y > pos[J["LeftLeg"], 1] + 0.03)]
    assert len(thigh) > 100
    # Heat from the pelvis bone (Hips -> LeftUpLeg) fades down the thigh: at most ~15 % at its top.
    assert np.all(w[thigh, J["LeftUpLeg"]] + w[thigh, J["LeftLeg"]] > 0.8)
    assert w[thigh, J["LeftUpLeg"]].mean() > 0.75
    shin = leg[(y < pos[J["LeftLeg"], 1] - 0.05) & (y > pos[J["LeftFoot"], 1] + 0.08)]
    assert w[shin, J["LeftLeg"]].mean() > 0.75
    right = {J[n] for n in NAMES if n.startswith("Right")}
    assert w[slices["left_leg"]][:, sorted(right)].max() == 0
    torso = w[slices["torso"]]
    allowed = [J[n] for n in ("Hips", "Spine", "Spine1", "Spine2", "Neck", "LeftShoulder", "RightShoulder",
                              "LeftArm", "RightArm", "LeftUpLeg", "RightUpLeg")]
    assert np.delete(torso, allowed, axis=1).max() == 0
    belly = vertices[slices["torso"], 1] < 0.6
    trunk = [J[n] for n in ("Hips", "Spine", "Spine1", "Spine2", "LeftUpLeg", "RightUpLeg")]
    assert torso[belly][:, trunk].sum(axis=1).mean() > 0.9


def test_bending_the_elbow_moves_only_forearm_and_hand(t_pose):
    vertices, _, slices, pos, _, sw = t_pose
    moved = np.linalg.norm(skin(vertices, sw, forearm_bend(pos)) - vertices, axis=1)
    for part in ("torso", "right_arm", "left_leg", "right_leg", "left_foot", "right_foot", "head", "neck",
                 "earring"):
        assert moved[slices[part]].max() < 1e-6, part
    arm = np.arange(len(vertices))[slices["left_arm"]]
    x = vertices[arm, 0]
    hand = arm[x > pos[J["LeftHand"], 0]]
    # Rigidly, a hand vertex 0.16-0.25 from the elbow moves sqrt(2) times that under a 90 degree turn.
    assert moved[hand].min() > 0.15
    shoulder = arm[x < pos[J["LeftArm"], 0] + 0.05]
    assert moved[shoulder].max() < 0.01
    # Identity transforms leave every vertex where it is (rows sum to 1).
    rest = skin(vertices, sw, np.tile(np.eye(3, 4), (len(NAMES), 1, 1)))
    np.testing.assert_allclose(rest, vertices, atol=1e-5)


def test_floating_part_near_the_head_follows_the_head(t_pose):
    _, _, slices, _, _, sw = t_pose
    w = dense(sw)[slices["earring"]]
    assert np.all(w[:, J["Head"]] > 0.9)


def test_unreferenced_vertices_take_their_nearest_bone(t_pose):
    vertices, faces, _, pos, scene, _ = t_pose
    extra = np.array([[0.55, 0.79, 0.0], [-0.09, 0.35, 0.0], [0.0, 2.0, 0.0]])
    sw = compute_weights(np.vstack([vertices, extra]), faces, pos, PARENTS, NAMES, scene=scene)
    check_valid(sw, len(vertices) + 3)
    tail = sw.indices[-3:, 0], sw.weights[-3:, 0]
    assert list(tail[0]) == [J["LeftHand"], J["RightUpLeg"], J["Head"]]
    np.testing.assert_allclose(tail[1], 1.0)


def test_duplicate_vertices_are_welded(t_pose):
    """Split the left arm at the elbow as a UV seam does: the halves still diffuse into each other."""
    vertices, faces, slices, pos, scene, sw = t_pose
    arm = slices["left_arm"]
    in_arm = (faces >= arm.start).all(axis=1) & (faces < arm.stop).all(axis=1)
    beyond = in_arm & (vertices[faces].mean(axis=1)[:, 0] > pos[J["LeftForeArm"], 0])
    seam = np.intersect1d(faces[beyond].ravel(), faces[in_arm & ~beyond].ravel())
    assert len(seam) >= 8
    copy = np.full(len(vertices), -1)
    copy[seam] = len(vertices) + np.arange(len(seam))
    split = faces.copy()
    sub = split[beyond]
    split[beyond] = np.where(copy[sub] >= 0, copy[sub], sub)
    split_vertices = np.vstack([vertices, vertices[seam]])
    sw2 = compute_weights(split_vertices, split, pos, PARENTS, NAMES, scene=scene)
    check_valid(sw2, len(split_vertices))
    a, b = dense(sw), dense(sw2)
    np.testing.assert_allclose(b[: len(vertices)], a, atol=1e-4)
    np.testing.assert_array_equal(b[len(vertices):], b[seam])


def test_visibility_keeps_arm_weights_off_the_torso():
    parts, pos = humanoid(DOWN_ARMS)
    vertices, faces, slices = concatenate(parts)
    arm_joints = [J["LeftArm"], J["LeftForeArm"], J["LeftHand"]]
    seen = dense(compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=RayScene(vertices, faces)))
    blind = dense(compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=None))
    torso = slices["torso"]
    below_shoulder = vertices[torso, 1] < 0.72  # above, the upper arm is inside the torso box
    # Without the visibility test the torso's sides take the arm (so the test can fail) ...
    assert blind[torso][below_shoulder][:, arm_joints].max() > 0.3
    # ... with it they do not (a trace under half a per cent may stay where the arm touches the torso's
    # side: weights_band.keep_chain_bones keeps the bones of the chain to the arm there).
    assert seen[torso][below_shoulder][:, arm_joints].max() < 5e-3
    arm = slices["left_arm"]
    y = vertices[arm, 1]
    forearm = (y < pos[J["LeftForeArm"], 1] - 0.04) & (y > pos[J["LeftHand"], 1])
    assert (seen[arm][forearm][:, J["LeftForeArm"]] + seen[arm][forearm][:, J["LeftHand"]]).min() > 0.5
    assert seen[arm][forearm][:, J["LeftForeArm"]].mean() > 0.7


def open_sleeve(x0, x1, radius=0.05) -> trimesh.Trimesh:
    """An open tube (a single sheet, no caps) along the left arm's line."""
    sleeve = tube((x0, 0.79, 0), (x1, 0.79, 0), radius)
    x = sleeve.vertices[sleeve.faces][:, :, 0]
    sleeve.update_faces((x.min(axis=1) >= x0) & (x.max(axis=1) <= x1))
    sleeve.remove_unreferenced_vertices()
    return sleeve


def test_sleeve_sees_its_bones_through_the_skin():
    """A loose open sleeve over a left arm modelled only down to the elbow (the body under clothes is
    often deleted).  Over the forearm and hand the sleeve sees the bones clearly; over the upper arm
    only through the arm's skin, which must count: otherwise the covered part would get no heat and
    take the weights of the forearm part by diffusion."""
    parts, pos = humanoid(T_ARMS)
    start = np.array(T_ARMS["LeftArm"]) + (np.array(T_ARMS["LeftShoulder"]) - T_ARMS["LeftArm"]) * 0.3
    parts["left_arm"] = tube(start, (0.32, 0.79, 0), 0.03)  # ends at the elbow
    parts["sleeve"] = open_sleeve(0.2, 0.62)
    vertices, faces, slices = concatenate(parts)
    sw = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=RayScene(vertices, faces))
    check_valid(sw, len(vertices))
    w = dense(sw)
    rows = np.arange(len(vertices))[slices["sleeve"]]
    x = vertices[rows, 0]
    upper, fore, hand = rows[(x > 0.2) & (x < 0.28)], rows[(x > 0.4) & (x < 0.48)], rows[x > 0.54]
    assert w[upper, J["LeftArm"]].mean() > 0.6
    assert w[fore, J["LeftForeArm"]].mean() > 0.6
    assert w[hand, J["LeftHand"]].mean() > 0.6


def test_floating_part_is_heated_by_its_nearest_bones(t_pose):
    """A blade floating in front of the left arm: its rays all leave it through its own surface, so it
    sees no bone; such a component is heated by its nearest bones rather than left to diffusion."""
    parts, pos = humanoid(T_ARMS)
    parts["blade"] = tube((0.2, 0.79, 0.12), (0.6, 0.79, 0.12), 0.02)
    vertices, faces, slices = concatenate(parts)
    sw = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=RayScene(vertices, faces))
    check_valid(sw, len(vertices))
    w = dense(sw)
    rows = np.arange(len(vertices))[slices["blade"]]
    x = vertices[rows, 0]
    upper, fore = rows[(x > 0.2) & (x < 0.28)], rows[(x > 0.38) & (x < 0.48)]
    assert w[upper, J["LeftArm"]].mean() > 0.6
    assert (w[fore, J["LeftForeArm"]] + w[fore, J["LeftHand"]]).mean() > 0.6
    assert w[fore, J["LeftForeArm"]].mean() > 0.4
    # The blade does not change the arm's own weights (the arm's rays never reach it).
    _, _, base_slices, _, _, base = t_pose
    assert base_slices["left_arm"] == slices["left_arm"]
    np.testing.assert_allclose(w[slices["left_arm"]], dense(base)[slices["left_arm"]], atol=1e-6)


def test_max_influences_and_degenerate_input():
    parts, pos = humanoid(T_ARMS)
    vertices, faces, _ = concatenate({"left_arm": parts["left_arm"], "torso": parts["torso"]})
    # A zero-area face, a face with a repeated index and an exact duplicate vertex.
    vertices = np.vstack([vertices, vertices[:2]])
    n = len(vertices)
    faces = np.vstack([faces, [[0, 1, n - 2]], [[3, 3, 4]]])
    sw = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=None, max_influences=2)
    check_valid(sw, n, k=2)
    np.testing.assert_array_equal(dense(sw)[n - 2:], dense(sw)[:2])
    empty = compute_weights(np.zeros((0, 3)), np.zeros((0, 3), int), pos, PARENTS, NAMES)
    assert empty.indices.shape == (0, 4)
    # Points only, no faces at all: every row is the nearest bone.
    mid = (pos[[J["LeftForeArm"], J["Spine"]]] + pos[[J["LeftHand"], J["Spine1"]]]) / 2
    pts = compute_weights(mid + [0, 0, 0.01], np.zeros((0, 3), int), pos, PARENTS, NAMES)
    assert list(pts.indices[:, 0]) == [J["LeftForeArm"], J["Spine"]]


def test_rejects_bad_input():
    pos = skeleton(T_ARMS)
    with pytest.raises(ValueError):
        compute_weights(np.zeros((3, 3)), np.array([[0, 1, 5]]), pos, PARENTS, NAMES)
    with pytest.raises(ValueError):
        compute_weights(np.full((3, 3), np.nan), np.array([[0, 1, 2]]), pos, PARENTS, NAMES)
    with pytest.raises(ValueError):
        compute_weights(np.zeros((3, 3)), np.array([[0, 1, 2]]), pos[:5], PARENTS, NAMES)


# ------------------------------------------------------------------ issue 12: shells, rigid parts, limits


def rotation_x(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def subtree_turn(pos, joint: str, rot: np.ndarray) -> np.ndarray:
    """(J, 3, 4) transforms turning ``joint`` and everything below it by ``rot`` about the joint."""
    transforms = np.tile(np.eye(3, 4), (len(NAMES), 1, 1))
    inside = {J[joint]}
    for j, p in enumerate(PARENTS):  # parents come first
        if p in inside:
            inside.add(j)
    pivot = pos[J[joint]]
    for j in inside:
        transforms[j, :, :3] = rot
        transforms[j, :, 3] = pivot - rot @ pivot
    return transforms


def seam_gap(vertices, faces, sw, transforms) -> float:
    """The largest distance that opens between a point of one shell and the point under it on another
    shell it touched at rest."""
    from scipy.sparse.csgraph import connected_components
    import scipy.sparse as sp
    from usd_autorig.weights_contact import contact_pairs

    n = len(vertices)
    graph = sp.coo_matrix((np.ones(2 * len(faces)), (faces[:, :2].ravel(), faces[:, 1:].ravel())), shape=(n, n))
    label = connected_components(graph, directed=False)[1]
    point, corners, bary = contact_pairs(vertices, faces, label, tol=0.0025)
    assert len(point) > 20, "the shells do not touch: the test would prove nothing"
    return contact_opening(vertices, sw, transforms, point, corners, bary)


def contact_opening(vertices, sw, transforms, point, corners, bary) -> float:
    """How far the contacts (``point`` on the triangle ``corners`` at ``bary``) open under ``transforms``."""
    rest = np.linalg.norm(vertices[point] - np.einsum("pk,pkc->pc", bary, vertices[corners]), axis=1)
    posed = skin(vertices, sw, transforms)
    moved = np.linalg.norm(posed[point] - np.einsum("pk,pkc->pc", bary, posed[corners]), axis=1)
    return float((moved - rest).max())


def test_seam_between_two_shells_stays_closed():
    """A head sphere sunk into a separate neck tube: with contacts, the head's points on the neck take
    the neck's weights under them, so nodding the head opens no seam (without, it opens)."""
    parts, pos = humanoid(T_ARMS)
    vertices, faces, _ = concatenate({k: parts[k] for k in ("torso", "neck", "head")})
    scene = RayScene(vertices, faces)
    nod = subtree_turn(pos, "Head", rotation_x(30))
    tied = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene, contacts=True)
    loose = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene, contacts=False)
    check_valid(tied, len(vertices))
    opened, closed = seam_gap(vertices, faces, loose, nod), seam_gap(vertices, faces, tied, nod)
    assert closed < 0.005  # issue 12: at most 0.5 % of height
    assert opened > 2 * closed  # the seam the contacts close


def test_touching_seams_close_and_the_rest_keeps_its_weights():
    """The same head on its neck with its seams closed (weights_band): the seam stays closed, and the
    head's points away from the neck keep the weights of its own solve."""
    parts, pos = humanoid(T_ARMS)
    vertices, faces, _ = concatenate({k: parts[k] for k in ("torso", "neck", "head")})
    scene = RayScene(vertices, faces)
    nod = subtree_turn(pos, "Head", rotation_x(30))
    closed_w = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene, seams="all")
    loose = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene, seams="none")
    check_valid(closed_w, len(vertices))
    opened, closed = seam_gap(vertices, faces, loose, nod), seam_gap(vertices, faces, closed_w, nod)
    assert closed < 0.005 and opened > 2 * closed
    top = vertices[:, 1] > pos[J["Head"], 1] + 0.05  # the crown, far from the neck
    assert top.sum() > 20
    np.testing.assert_allclose(closed_w.weights[top], loose.weights[top], atol=1e-6)
    np.testing.assert_array_equal(closed_w.indices[top], loose.indices[top])


def test_rigid_prop_moves_with_its_bone():
    """A box held in the left hand (a separate shell) moves with the hand alone, rigidly."""
    parts, pos = humanoid(T_ARMS)
    prop = trimesh.creation.box(extents=(0.03, 0.12, 0.03))
    prop.apply_translation((0.55, 0.79, 0.04))
    parts["prop"] = trimesh.Trimesh(*_subdivided(prop))
    vertices, faces, slices = concatenate(parts)
    sw = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=RayScene(vertices, faces))
    check_valid(sw, len(vertices))
    rows = np.arange(len(vertices))[slices["prop"]]
    assert np.all(sw.indices[rows, 0] == J["LeftHand"]) and np.all(sw.weights[rows, 0] == 1.0)
    posed = skin(vertices, sw, forearm_bend(pos))[rows]
    rest = vertices[rows]
    np.testing.assert_allclose(np.linalg.norm(posed[:, None] - posed[None], axis=2),
                               np.linalg.norm(rest[:, None] - rest[None], axis=2), atol=1e-6)
    assert np.linalg.norm(posed - rest, axis=1).min() > 0.1  # it did move


def _subdivided(mesh):
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=0.012)
    return v, f


@pytest.mark.parametrize("k", [1, 2, 3])
def test_influence_limit(t_pose, k):
    vertices, faces, _, pos, scene, full = t_pose
    sw = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene, max_influences=k)
    check_valid(sw, len(vertices), k=k)
    # The kept joints are the k heaviest of the four, renormalised.
    np.testing.assert_array_equal(sw.indices[:, 0], full.indices[:, 0])
    if k > 1:
        assert (sw.weights[:, 1] > 0).sum() > 100  # blends survive the limit


def test_rigger_bones_leave_out_a_floor_root_and_ik_controls():
    """A rigger's skeleton: a root on the floor, IK targets, a one-joint arm with no child.  The root
    and the controls get no weight; the leaf arm does."""
    parts, pos = humanoid(T_ARMS)
    vertices, faces, slices = concatenate(parts)
    names = list(NAMES) + ["root", "LeftFootIK", "LeftHandPole"]
    extra = np.array([[0.0, 0.0, 0.0], [0.09, 0.05, 0.0], [0.34, 0.79, -0.3]])
    rigger_pos = np.vstack([pos, extra])
    root = len(NAMES)
    parents = [p if p >= 0 else root for p in PARENTS] + [-1, root, root]
    # The forearm a leaf (no child): the hand hangs from the root on the floor instead.
    parents[J["LeftHand"]] = root
    parents[J["LeftHand_End"]] = J["LeftHand"]
    sw = compute_weights(vertices, faces, rigger_pos, np.array(parents), names, scene=RayScene(vertices, faces),
                         bones="rigger")
    used = set(np.unique(sw.indices[sw.weights > 0]))
    assert not used & {root, root + 1, root + 2}
    assert J["LeftForeArm"] in used  # a leaf inside the body is a bone of its own
    w = dense(sw)  # every index is a template joint (asserted just above)
    arm = np.arange(len(vertices))[slices["left_arm"]]
    assert (w[arm, J["LeftForeArm"]] > 0.5).sum() > 50


def test_buttock_goes_to_the_hips_and_the_front_of_the_thigh_stays():
    """hip_owner: behind the top of the thigh bone (under the buttock, above the crotch) the hips heat,
    in front of it and further down the thigh the thigh does."""
    from usd_autorig.weights import bone_segments
    from usd_autorig.weights_template import hip_owner

    _, pos = humanoid(T_ARMS)
    starts, ends, owner = bone_segments(pos, PARENTS, NAMES)
    owners = np.unique(owner)
    col = {j: c for c, j in enumerate(owners)}
    thigh = int(np.flatnonzero((owner == J["LeftUpLeg"]) & np.all(ends == pos[J["LeftLeg"]], axis=1))[0])
    hip, knee = pos[J["LeftUpLeg"]], pos[J["LeftLeg"]]
    down = knee - hip
    points = np.array([hip + 0.1 * down + [0, 0, -0.03],   # the buttock
                       hip + 0.1 * down + [0, 0, 0.03],    # the groin's front
                       hip + 0.5 * down + [0, 0, -0.03]])  # the back of the thigh
    seg = np.full((3, 1), thigh)
    target = np.full((3, 1), col[J["LeftUpLeg"]])
    got = hip_owner(points, seg, target.copy(), starts, ends, owner, owners, PARENTS, NAMES, crotch=None)
    assert got[:, 0].tolist() == [col[J["Hips"]], col[J["LeftUpLeg"]], col[J["LeftUpLeg"]]]
    below = hip_owner(points, seg, target.copy(), starts, ends, owner, owners, PARENTS, NAMES, crotch=points[0, 1] + 0.01)
    assert (below[:, 0] == col[J["LeftUpLeg"]]).all()  # under the crotch: no buttock


def test_a_flap_beside_a_limb_sees_its_bone_across_the_gap(monkeypatch):
    """A closed flap (a holster) hanging beside a limb: its outer points' rays to the limb's bone leave
    the flap and enter the limb across a gap of air, then reach the bone (ACROSS_GAP); with the gap
    crossing off they see nothing (HIDDEN)."""
    import usd_autorig.weights as W

    limb = box((-0.05, 0.0, -0.05), (0.05, 0.4, 0.05))
    flap = box((0.07, 0.1, -0.03), (0.09, 0.3, 0.03))
    vertices, faces, _ = concatenate({"limb": limb, "flap": flap})
    scene = RayScene(vertices, faces)
    starts, ends = np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, 0.4, 0.0]])
    outer = np.array([[0.09, 0.2, 0.0]])  # on the flap's outer face, its inward normal towards the bone
    normal = np.array([[1.0, 0.0, 0.0]])
    normals = W._scene_normals(scene)
    sight = W._nearest_bones(outer, normal, starts, ends, scene, normals)[2]
    assert sight[0, 0] == W.ACROSS_GAP
    monkeypatch.setattr(W, "CROSS_GAPS", False)
    assert W._nearest_bones(outer, normal, starts, ends, scene, normals)[2][0, 0] == W.HIDDEN


def test_a_point_between_the_legs_goes_to_the_hips(monkeypatch):
    """A flap hanging between the thighs, about as near both: the hips' (weights_template.between_legs),
    not torn between the two legs nor given to one of them."""
    from usd_autorig import weights_template

    parts, pos = humanoid(T_ARMS)
    parts["flap"] = trimesh.Trimesh(*_subdivided(trimesh.creation.box(extents=(0.03, 0.1, 0.03))))
    parts["flap"].apply_translation((0.0, 0.40, 0.0))
    vertices, faces, slices = concatenate(parts)
    rows = np.arange(len(vertices))[slices["flap"]]
    scene = RayScene(vertices, faces)
    sw = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene)
    check_valid(sw, len(vertices))
    assert np.all(sw.indices[rows, 0] == J["Hips"])
    monkeypatch.setattr(weights_template, "BETWEEN_LEGS", 0.0)
    monkeypatch.setattr(weights_template, "HANG_ACROSS", False)  # a loose flap across both legs hangs anyway
    torn = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene)
    assert np.isin(torn.indices[rows, 0], [J["LeftUpLeg"], J["RightUpLeg"]]).mean() > 0.8  # without the rule


def test_the_belly_between_the_hips_and_spine_joints_turns_with_the_spine(t_pose):
    """The torso's front between the hips joint and the spine's is the spine's (its bone from the hips
    is the spine's: weights_template.spine_segment_owner), so twisting the spine turns it, while the
    pelvis below the hips joint stays the hips'; the hips owning that bone, it stayed behind."""
    vertices, faces, slices, pos, scene, sw = t_pose
    torso = np.arange(len(vertices))[slices["torso"]]
    y = vertices[torso, 1]
    front = vertices[torso, 2] > 0.07
    between = (y > pos[J["Hips"], 1] + 0.01) & (y < pos[J["Spine"], 1] - 0.01)
    belly = torso[front & between & (np.abs(vertices[torso, 0]) < 0.04)]
    assert len(belly) > 3
    hips_owned = dense(compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene, spine=False))
    ours = dense(sw)
    assert (ours[belly].argmax(axis=1) == J["Spine"]).mean() > 0.9
    assert (hips_owned[belly].argmax(axis=1) == J["Hips"]).mean() > 0.9
    legs = ("UpLeg", "Leg", "Foot", "ToeBase", "Toe_End")
    turned = [j for j in range(len(NAMES)) if j != J["Hips"] and not NAMES[j].endswith(legs)]  # by a spine twist
    assert ours[belly][:, turned].sum(axis=1).min() > hips_owned[belly][:, turned].sum(axis=1).max()


def _voxel_shell(filled, pitch, origin):
    """One closed skin around the filled voxels (marching cubes), as a Trimesh in world units; ``origin``
    the first voxel's centre, the skin on the voxels' faces."""
    from trimesh.voxel import ops

    mesh = ops.matrix_to_marching_cubes(np.pad(filled, 1), pitch=pitch)
    mesh.apply_translation(np.asarray(origin, float) - pitch)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


@pytest.mark.parametrize("one_skin", [True, False])
def test_the_underside_of_the_shoulder_past_the_armpit_is_the_arm(one_skin):
    """clavicle_owner with the arm joint further out along the clavicle than the torso's side: under
    the shoulder, past the torso's wall (weights_template.armpit_reach), a skin running on from the
    torso into the arm is the arm's root (the upper arm's), while the chest's side inside the wall and
    a torso block whose arm is a part of its own keep the chest."""
    from usd_autorig.weights import bone_segments
    from usd_autorig.weights_mesh import _components, _scene_normals
    from usd_autorig.weights_template import clavicle_owner

    pitch = 0.01
    x = (np.arange(120) + 0.5) * pitch - 0.6
    y = (np.arange(40) + 0.5) * pitch + 0.45
    z = (np.arange(16) + 0.5) * pitch - 0.08
    gx, gy, _ = np.meshgrid(x, y, z, indexing="ij")
    torso = (np.abs(gx) < 0.14) & (gy < 0.81)
    arms = (gy > 0.75) & (gy < 0.81) & (np.abs(gx) >= 0.14)
    origin = (x[0], y[0], z[0])
    if one_skin:
        mesh = _voxel_shell(torso | arms, pitch, origin)
    else:  # the arms parts of their own, a hair apart from the block
        mesh = trimesh.util.concatenate([_voxel_shell(torso, pitch, origin),
                                         _voxel_shell(arms & (np.abs(gx) > 0.15), pitch, origin)])
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64)
    scene = RayScene(vertices, faces)
    pos = skeleton({**T_ARMS, "LeftShoulder": (0.04, 0.79, 0.0), "LeftArm": (0.21, 0.78, 0.0)})
    starts, ends, owner = bone_segments(pos, PARENTS, NAMES)
    owners = np.unique(owner)
    col = {j: c for c, j in enumerate(owners)}
    clavicle = int(np.flatnonzero(owner == J["LeftShoulder"])[0])
    probes = np.array([[0.18, 0.75, 0.0],    # under the shoulder, past the torso's side
                       [0.12, 0.76, 0.08],   # the chest's front inside the side
                       [0.18, 0.81, 0.0]])   # the top of the shoulder
    points = vertices[np.argmin(np.linalg.norm(vertices[None] - probes[:, None], axis=2), axis=1)]
    everything = np.vstack([points, vertices])
    label = _components(len(vertices), faces)
    label = np.concatenate([label[np.argmin(np.linalg.norm(vertices[None] - probes[:, None], axis=2), axis=1)], label])
    seg = np.full((len(everything), 1), clavicle)
    owner_col = np.searchsorted(owners, owner)
    got = clavicle_owner(everything, seg, starts, ends, owner, owners, owner_col, PARENTS, NAMES, scene,
                         _scene_normals(scene), label)[:3, 0]
    plain = clavicle_owner(everything, seg, starts, ends, owner, owners, owner_col, PARENTS, NAMES)[:3, 0]
    assert plain.tolist() == [col[J["Spine2"]], col[J["Spine2"]], col[J["LeftShoulder"]]]
    under = col[J["LeftArm"]] if one_skin else col[J["Spine2"]]
    assert got.tolist() == [under, col[J["Spine2"]], col[J["LeftShoulder"]]]


def test_a_belt_is_heated_by_the_bones_inside_it_not_the_arm_beside_it(monkeypatch):
    """A low-poly belt box around the hips (8 corners, a separate shell the hips' bones pass inside, as
    KenneyMini's) with the arms hanging beside it: its corners see no bone and are about as near the
    forearm's bone as the hips', yet only the bones inside it heat it (weights_contact.own_bones);
    without the rule the arms take it whole."""
    from usd_autorig import weights_contact

    parts, pos = humanoid(DOWN_ARMS)
    parts["belt"] = trimesh.creation.box(extents=(0.32, 0.06, 0.4))
    parts["belt"].apply_translation((0.0, 0.5, 0.0))
    vertices, faces, slices = concatenate(parts)
    belt = np.arange(len(vertices))[slices["belt"]]
    scene = RayScene(vertices, faces)
    arm = [J[n] for n in NAMES if n.startswith(("LeftArm", "LeftFore", "LeftHand", "RightArm", "RightFore", "RightHand"))]
    sw = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene)
    check_valid(sw, len(vertices))
    assert dense(sw)[belt][:, arm].sum(axis=1).max() < 0.05
    monkeypatch.setattr(weights_contact, "OWN_BONES", False)
    leaky = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene)
    assert np.isin(leaky.indices[belt, 0], arm).mean() > 0.5


def test_the_belly_begins_at_the_hip_joints_even_with_the_root_below_them(monkeypatch):
    """A stylised body's root half way down the legs' hidden stretch, under the hip joints: the
    spine's bone from it (weights_template.belly_from_hip_joints) starts at the hip joints' height, so
    the pelvis between the root and the hip joints is more the hips' and less the belly's (the spine's)."""
    from usd_autorig import weights_template

    parts, pos = humanoid(T_ARMS)
    pos[J["Hips"], 1] = 0.45  # under the hip joints (0.49)
    vertices, faces, slices = concatenate(parts)
    scene = RayScene(vertices, faces)
    torso = np.arange(len(vertices))[slices["torso"]]
    front = torso[(vertices[torso, 2] > 0.07) & (np.abs(vertices[torso, 0]) < 0.05)
                  & (vertices[torso, 1] > 0.475) & (vertices[torso, 1] < 0.49)]
    assert len(front) > 2
    starts, ends, owner = bone_segments(pos, PARENTS, NAMES)
    owner = weights_template.spine_segment_owner(owner, PARENTS, NAMES)
    moved = weights_template.belly_from_hip_joints(starts, ends, owner, PARENTS, NAMES)
    belly = int(np.flatnonzero(np.all(ends == pos[J["Spine"]], axis=1))[0])
    assert moved[belly, 1] == pytest.approx(0.49) and np.delete(moved, belly, 0).tolist() == np.delete(starts, belly, 0).tolist()
    ours = dense(compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene))
    monkeypatch.setattr(weights_template, "belly_from_hip_joints", lambda starts, *a: starts)
    root_up = dense(compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene))
    # The box's front lies far from every bone, so its weights are diffused: the shift is a few percent.
    assert (ours[front, J["Hips"]] - root_up[front, J["Hips"]]).min() > 0.01
    assert (root_up[front, J["Spine"]] - ours[front, J["Spine"]]).min() > 0.01


def test_a_cape_behind_both_legs_hangs_from_the_trunk(monkeypatch):
    """A separate cape behind the back reaching down to the calves (KayKit_Rogue's): no bone inside it
    and most of its points nearest a thigh or a shin, a fifth nearest the trunk; it reaches both sides,
    so it hangs from the trunk (weights_template.hanging_shells) and no leg tears it apart."""
    from usd_autorig import weights_template

    parts, pos = humanoid(DOWN_ARMS)
    cape = trimesh.creation.box(extents=(0.26, 0.6, 0.02))
    cape.apply_translation((0.0, 0.45, -0.11))
    for _ in range(4):
        cape = cape.subdivide()
    parts["cape"] = cape
    vertices, faces, slices = concatenate(parts)
    rows = np.arange(len(vertices))[slices["cape"]]
    starts, ends, owner = bone_segments(pos, PARENTS, NAMES)
    axis = ends - starts
    t = np.clip(np.einsum("nbk,bk->nb", vertices[rows, None] - starts, axis) / np.einsum("bk,bk->b", axis, axis), 0, 1)
    nearest = owner[np.linalg.norm(starts + t[..., None] * axis - vertices[rows, None], axis=2).argmin(axis=1)]
    trunk = [J[n] for n in weights_template.TRUNK]
    assert np.isin(nearest, trunk).mean() < weights_template.HANGING_SHARE  # the share alone would not hang it
    sw = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=RayScene(vertices, faces))
    check_valid(sw, len(vertices))
    assert dense(sw)[rows][:, trunk].sum(axis=1).min() > 0.99
    monkeypatch.setattr(weights_template, "HANG_ACROSS", False)
    torn = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=RayScene(vertices, faces))
    legs = [J[n] for n in NAMES if n.startswith(("LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg"))]
    assert np.isin(torn.indices[rows, 0], legs).mean() > 0.3  # without the rule the legs take it
