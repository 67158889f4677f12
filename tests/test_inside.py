"""Which points lie inside the surface: parts oriented by their signed volume, not by their winding,
and a point tested along a sphere of directions."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from usd_autorig import inside, template
from usd_autorig.raycast import RayScene


def _scene(*meshes, flip=()):
    parts = []
    for k, m in enumerate(meshes):
        m = m.copy()
        if k in flip:
            m.faces = m.faces[:, ::-1]  # modelled inside out
        parts.append(m)
    mesh = trimesh.util.concatenate(parts)
    return RayScene(mesh.vertices, mesh.faces)


def test_sphere_directions_are_unit_and_favour_no_axis():
    d = inside.sphere_directions(64)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    assert np.allclose(d.mean(axis=0), 0.0, atol=0.03)


def test_each_part_is_oriented_by_its_own_signed_volume():
    a = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    b = trimesh.creation.icosphere(radius=0.1)
    b.apply_translation([0.5, 0.0, 0.0])
    scene = _scene(a, b, flip=(1,))
    orientation = inside.face_orientation(scene)
    assert set(orientation[: len(a.faces)]) == {1.0}
    assert set(orientation[len(a.faces):]) == {-1.0}


@pytest.mark.parametrize("flip", [(), (0,)])
def test_points_inside_a_closed_part_score_one_and_outside_points_less(flip):
    scene = _scene(trimesh.creation.box(extents=(0.3, 0.3, 0.3)), flip=flip)
    share = inside.inside_share(scene, np.array([[0.0, 0.0, 0.0], [0.1, -0.1, 0.05], [0.4, 0.0, 0.0], [0.0, 0.0, 0.6]]))
    assert share[0] == 1.0 and share[1] == 1.0
    assert share[2] <= 0.5 and share[3] <= 0.5


def test_a_point_inside_an_inner_part_stuck_into_an_outer_one_is_inside():
    # A neck stuck into a torso: from inside the torso, the neck's outside is seen first.
    torso = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    neck = trimesh.creation.cylinder(radius=0.05, height=0.4)
    neck.apply_translation([0.0, 0.0, 0.2])
    scene = _scene(torso, neck)
    assert inside.inside_share(scene, np.array([[0.12, 0.0, 0.05]]))[0] == 1.0


def test_bone_scores_are_one_for_a_skeleton_inside_and_low_for_a_bone_that_leaves():
    # Within the test's reach (a fraction of the normalised height) of the surface all round.
    scene = _scene(trimesh.creation.box(extents=(0.3, 0.3, 0.3)))
    rng = np.random.default_rng(0)
    positions = rng.uniform(-0.05, 0.05, size=(len(template.JOINT_NAMES), 3))
    bones, score = inside.bone_inside_scores(positions, scene)
    assert len(bones) == len(template.JOINT_NAMES) - 1
    assert np.allclose(score, 1.0)
    # One hand pulled far outside the body: its bone (and only the bones touching it) drop.
    hand = template.INDEX["LeftHand"]
    positions[hand] = [1.0, 0.0, 0.0]
    _, score = inside.bone_inside_scores(positions, scene)
    low = {bones[k] for k in np.flatnonzero(score < 0.9)}
    assert low and all(hand in bone for bone in low)
    assert (template.INDEX["LeftForeArm"], hand) in low
