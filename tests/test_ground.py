"""A ground the character stands on (a base, a plinth, a disc) is no body part: found from the up
axis alone, it shapes nothing and follows the root; a pair of feet as one block is no ground."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from shapes import box
from usd_autorig import ground
from usd_autorig.pipeline import rig_file

UP = np.array([0.0, 1.0, 0.0])



def _figure(feet_block=False):
    """A blocky figure 1.0 tall standing on y = 0: two legs (or one block of both feet), a torso, a head."""
    parts = [box((0.36, 0.35, 0.2), (0.0, 0.6, 0.0)), box((0.2, 0.2, 0.2), (0.0, 0.9, 0.0))]
    if feet_block:
        parts.append(box((0.3, 0.43, 0.16), (0.0, 0.215, 0.0)))
    else:
        parts += [box((0.1, 0.43, 0.12), (x, 0.215, 0.0)) for x in (-0.09, 0.09)]
    return parts


def _mesh(parts):
    m = trimesh.util.concatenate(parts)
    return m.vertices, m.faces


def _faces_of(parts, k):
    counts = [len(p.faces) for p in parts]
    mask = np.zeros(sum(counts), dtype=bool)
    mask[sum(counts[:k]) : sum(counts[: k + 1])] = True
    return mask


@pytest.mark.parametrize("extents", [(0.7, 0.02, 0.7), (0.5, 0.06, 0.4), (1.2, 0.004, 1.2)])
def test_a_base_under_the_feet_is_found(extents):
    parts = _figure()
    for p in parts:
        p.apply_translation([0.0, extents[1], 0.0])
    parts.append(box(extents, (0.03, extents[1] / 2, -0.02)))
    vertices, faces = _mesh(parts)
    plate = ground.ground_plate(vertices, faces, UP)
    assert (plate == _faces_of(parts, len(parts) - 1)).all()


def test_the_up_axis_decides_what_is_the_bottom():
    parts = _figure() + [box((0.7, 0.02, 0.7), (0.0, -0.01, 0.0))]
    vertices, faces = _mesh(parts)
    to_z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    assert ground.ground_plate(vertices @ to_z.T, faces, np.array([0.0, 0.0, 1.0])).any()
    # Seen with the wrong up, the same base is a wall beside the body, no ground.
    assert not ground.ground_plate(vertices @ to_z.T, faces, UP).any()


@pytest.mark.parametrize("case", ["feet block", "no base", "hat brim", "base too small", "body on a stand"])
def test_what_is_no_ground_is_left_in_the_body(case):
    parts = _figure(feet_block=case == "feet block")
    if case == "hat brim":
        parts.append(box((0.7, 0.02, 0.7), (0.0, 1.0, 0.0)))
    if case == "base too small":  # no wider than the feet: a sole, not a base
        parts.append(box((0.3, 0.02, 0.14), (0.0, -0.01, 0.0)))
    if case == "body on a stand":  # a thin slab half the height below the body: no ground under feet
        parts = [p.apply_translation([0.0, 0.6, 0.0]) or p for p in parts]
        parts.append(box((0.7, 0.02, 0.7), (0.0, -0.01, 0.0)))
    vertices, faces = _mesh(parts)
    assert not ground.ground_plate(vertices, faces, UP).any()


def test_the_ground_follows_the_root_alone():
    from usd_autorig.weights import SkinWeights

    skin = SkinWeights(indices=np.array([[3, 5], [2, 1], [7, 4]], dtype=np.int32),
                       weights=np.array([[0.6, 0.4], [1.0, 0.0], [0.5, 0.5]], dtype=np.float32))
    out = ground.follow_root(skin, np.array([True, False, True]), root=0)
    assert out.indices[0, 0] == 0 and out.weights[0].tolist() == [1.0, 0.0]
    assert out.indices[2, 0] == 0 and out.weights[2].tolist() == [1.0, 0.0]
    assert out.indices[1].tolist() == [2, 1] and out.weights[1].tolist() == [1.0, 0.0]
    assert skin.indices[0, 0] == 3  # the input is not changed


@pytest.mark.shared
@pytest.mark.parametrize("name", ["RobotExpressive", "CesiumMan"])
def test_a_character_on_a_plinth_rigs_as_it_does_without_one(shared_assets, tmp_path, name):
    """Without the ground found, RobotExpressive on a plinth was rigged facing backwards with exit 0
    (the disc read as its feet: left and right swapped, mean error 31 % of height); CesiumMan's
    facing fell back to the file's convention."""
    from pxr import Usd, UsdSkel
    from test_checks import add_hat_brim

    on_plinth = tmp_path / f"{name}_plinth.usda"
    add_hat_brim(shared_assets / f"{name}.usda", on_plinth, height=-0.01, radius=0.35, thickness=0.02)
    plain, _ = rig_file(str(shared_assets / f"{name}.usda"), str(tmp_path / "plain.usda"))
    rigs, _ = rig_file(str(on_plinth), str(tmp_path / "out.usda"))
    r, p = rigs[0], plain[0]
    assert r.frame.forward @ p.frame.forward > 0.99, r.frame.describe()
    assert "detected from the feet" in r.frame.forward_source
    height = json.loads((shared_assets / f"{name}.joints.json").read_text())["height"]
    moved = np.linalg.norm(np.asarray(r.skeleton.positions) - np.asarray(p.skeleton.positions), axis=1) / height
    assert moved.max() < 0.005, moved.max()
    assert any("ground it stands on" in w and "HatBrim" in w for w in r.warnings)
    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    binding = UsdSkel.BindingAPI(stage.GetDefaultPrim().GetChild("HatBrim"))
    n = binding.GetJointIndicesPrimvar().GetElementSize()
    idx = np.array(binding.GetJointIndicesAttr().Get()).reshape(-1, n)
    w = np.array(binding.GetJointWeightsAttr().Get()).reshape(-1, n)
    assert (idx[:, 0] == 0).all() and np.allclose(w[:, 0], 1.0)
