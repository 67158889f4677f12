"""The seams between touching shells (usd_autorig.weights_band): which shell lies on which, rigid
pieces that hold no bone, and seams kept closed on the synthetic humanoid of tests/test_weights.py."""

from __future__ import annotations

import numpy as np
import trimesh

from test_weights import (J, NAMES, PARENTS, T_ARMS, check_valid, compute_weights, concatenate, contact_opening,
                          humanoid, rotation_x, subtree_turn, tube)
from usd_autorig.raycast import RayScene


def seam_gap_between(vertices, faces, sw, transforms, a, b, parts) -> float:
    """seam_gap over the contacts between parts ``a`` and ``b`` only."""
    from usd_autorig.weights_contact import contact_pairs

    label = np.repeat(np.arange(len(parts)), [len(m.vertices) for m in parts.values()])
    names = list(parts)
    point, corners, bary = contact_pairs(vertices, faces, label, tol=0.0025)
    pair = {names.index(a), names.index(b)}
    mine = np.array([{label[p], label[c[0]]} == pair for p, c in zip(point, corners)], dtype=bool)
    point, corners, bary = point[mine], corners[mine], bary[mine]
    assert len(point) > 20, "the parts do not touch: the test would prove nothing"
    return contact_opening(vertices, sw, transforms, point, corners, bary)


def test_support_tree_follows_what_a_shell_lies_on_not_what_it_touches():
    """Two feet each lying on its shin, toes touching: each foot's parent is its shin, and the shins
    hang from the body; the toes' contact is off the tree (weights_band.support_tree)."""
    from usd_autorig.weights_band import support_tree, tree_depth

    # Shells: 0 body, 1 left shin, 2 right shin, 3 left foot, 4 right foot; one vertex each is enough.
    label = np.arange(5)
    pairs = [(1, 0)] * 12 + [(2, 0)] * 12 + [(3, 1)] * 9 + [(4, 2)] * 9 + [(3, 4)] * 2
    point = np.array([p for p, _ in pairs])
    corners = np.array([[c, c, c] for _, c in pairs])
    parent = support_tree(label, point, corners, body=0)
    assert parent.tolist() == [-1, 0, 0, 1, 2]
    assert tree_depth(parent).tolist() == [0, 1, 1, 2, 2]


def test_a_rigid_piece_without_a_bone_takes_its_bone_from_the_surface_under_it():
    """A robot's ear piece on the side of a big head, made rigid to the arm beside it by its own solve,
    moves with the head it lies on (weights_band.settle_rigid_followers)."""
    from usd_autorig.weights_band import settle_rigid_followers

    label = np.array([0, 0, 0, 1, 1, 1])
    w = np.array([[0.0, 1.0]] * 3 + [[1.0, 0.0]] * 3)  # columns: arm, head
    fixed = np.array([False] * 3 + [True] * 3)
    loose = np.array([False, True])
    parent = np.array([-1, 0])
    point, corners, bary = np.array([3, 4]), np.array([[0, 1, 2], [0, 1, 2]]), np.full((2, 3), 1 / 3)
    settle_rigid_followers(label, w, fixed, loose, parent, point, corners, bary)
    assert w[3:].tolist() == [[0.0, 1.0]] * 3
    w[3:] = [1.0, 0.0]
    settle_rigid_followers(label, w, fixed, np.array([False, False]), parent, point, corners, bary)
    assert w[3:].tolist() == [[1.0, 0.0]] * 3  # a piece holding a bone keeps its own


def test_hair_on_the_neck_keeps_its_seam_closed_by_default():
    """Hair modelled apart (a sheet over the back of the neck, no bone inside it, resting on the skin)
    meets the neck's surface under it by default (weights_band.close_touching_seams), so nodding the
    head opens no seam there; left to their own solves, the two open it."""
    parts, pos = humanoid(T_ARMS)
    sheet = tube((0, 0.79, 0), (0, 0.85, 0), 0.0365)
    c = sheet.triangles_center
    keep = (np.abs(np.arctan2(c[:, 0], -c[:, 2])) < np.pi / 3) & (c[:, 1] > 0.79) & (c[:, 1] < 0.85)
    hair = trimesh.Trimesh(sheet.vertices, sheet.faces[keep])
    hair.remove_unreferenced_vertices()
    parts = {"torso": parts["torso"], "neck": parts["neck"], "head": parts["head"], "hair": hair}
    vertices, faces, _ = concatenate(parts)
    scene = RayScene(vertices, faces)
    nod = subtree_turn(pos, "Head", rotation_x(30))
    kept = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene)
    apart = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene, seams="none")
    check_valid(kept, len(vertices))
    closed = seam_gap_between(vertices, faces, kept, nod, "hair", "neck", parts)
    opened = seam_gap_between(vertices, faces, apart, nod, "hair", "neck", parts)
    assert closed < 0.001 and opened > 5 * closed


def test_an_articulation_keeps_only_its_chain_bones_at_the_seam():
    """A chibi's head (rigid on the head bone) on its torso, whose top took some of the arm and the
    hips by diffusion: at the contact the torso keeps only the bones between the chest and the head,
    so raising the arm or turning the spine no longer opens the seam, while nodding the head still
    does (an articulation); a point keeps its own strongest bone (weights_band.keep_chain_bones)."""
    from usd_autorig.weights_band import keep_chain_bones, owner_parent_columns

    # Owner columns: 0 hips, 1 chest (child of the hips), 2 head (of the chest), 3 arm (of the chest).
    parents = owner_parent_columns(np.array([0, 1, 2, 3]), np.array([-1, 0, 1, 1]))
    assert parents.tolist() == [-1, 0, 1, 1]
    w = np.array([[0.0, 0.0, 1.0, 0.0]] * 2            # rows 0-1: the head's touching points
                 + [[0.1, 0.6, 0.0, 0.3]] * 3          # rows 2-4: the torso's top under them
                 + [[0.1, 0.3, 0.0, 0.6]])             # row 5: an armpit point, the arm's
    point, corners, bary = np.array([0, 1, 5]), np.array([[2, 3, 4], [2, 3, 4], [0, 0, 1]]), np.full((3, 3), 1 / 3)
    before = w.copy()
    keep_chain_bones(w, point, corners, bary, parents)
    assert np.allclose(w[:2], before[:2]) and np.allclose(w[2:5], [0.0, 1.0, 0.0, 0.0])
    assert w[5].argmax() == 3 and np.isclose(w[5].sum(), 1.0)

    def moved(rows, turned):  # the share of each row that a turn of these owners (and below) moves
        return w[rows][:, turned].sum(axis=1)

    descendants = {"arm": [3], "spine": [1, 2, 3], "head": [2]}
    under = w[[2, 3, 4]].mean(axis=0)
    for pose, opens in (("arm", False), ("spine", False), ("head", True)):
        gap = abs(moved([0], descendants[pose])[0] - under[descendants[pose]].sum())
        assert (gap > 0.5) == opens, pose
    before_gap = abs(before[0, [3]].sum() - before[[2, 3, 4]].mean(axis=0)[[3]].sum())
    assert before_gap > 0.2  # the arm's leak opened it before


def test_two_rigid_limb_pieces_meet_at_their_joint_and_stay_rigid_beyond_it():
    """A blocky character's thigh and shin, two separate boxes meeting at the knee, each moving rigidly
    with its bone: their touching points take the knee's blend, so bending the knee opens no seam
    there, while the rest of each box stays wholly its bone's (weights_band.close_touching_seams)."""
    from test_weights import box, rotation_x, subtree_turn

    parts, pos = humanoid(T_ARMS)
    knee = pos[J["LeftLeg"], 1]
    # The shin a little narrower, its top just inside the thigh's bottom: touching, no shared point.
    parts = {"torso": parts["torso"],
             "thigh": box((0.05, knee, -0.04), (0.13, 0.465, 0.04)),
             "shin": box((0.055, 0.05, -0.035), (0.125, knee + 0.001, 0.035))}
    vertices, faces, slices = concatenate(parts)
    scene = RayScene(vertices, faces)
    sw = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene)
    apart = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene, seams="none")
    check_valid(sw, len(vertices))
    bend = subtree_turn(pos, "LeftLeg", rotation_x(-90))
    closed = seam_gap_between(vertices, faces, sw, bend, "thigh", "shin", parts)
    opened = seam_gap_between(vertices, faces, apart, bend, "thigh", "shin", parts)
    assert closed < 0.005 and opened > 10 * closed  # issue 12: at most 0.5 % of height
    for name, bone in (("thigh", "LeftUpLeg"), ("shin", "LeftLeg")):
        rows = np.arange(len(vertices))[slices[name]]
        away = rows[np.abs(vertices[rows, 1] - knee) > 0.01]
        assert len(away) > 20
        assert np.all(sw.indices[away, 0] == J[bone]) and np.all(sw.weights[away, 0] == 1.0)
