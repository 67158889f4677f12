"""The leg joints along a leg chain: the ankle where the slices widen into the foot, the knee by
the table's thigh-to-shank ratio, the hip at the femoral head on a realistic body."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from usd_autorig import template
from usd_autorig.joints_legs import _FOOT_WIDENING, _chain_at_height, _crossing, _femoral_head, _hidden_crotch, _leg_joints
from usd_autorig.raycast import RayScene
from usd_autorig.slices import Chain, Slice


def _slice(center, depth, width=0.08):
    x, y, z = center
    polygon = np.array([[x - width / 2, y, z - depth / 2], [x + width / 2, y, z - depth / 2],
                        [x + width / 2, y, z + depth / 2], [x - width / 2, y, z + depth / 2]])
    return Slice(center=np.asarray(center, float), axis=np.array([0.0, -1.0, 0.0]), polygon=polygon,
                 barycenter=np.asarray(center, float), radius=width / 2, hit_share=1.0,
                 extent=np.array([width, 0.0, depth]))


def _leg(crotch=0.45, foot_top=0.05, step=0.01, x=0.1):
    ys = np.arange(crotch, -1e-9, -step)
    points = np.c_[np.full(len(ys), x), ys, np.zeros(len(ys))]
    # Shin 0.08 deep; from foot_top down the slices reach forward over the foot, 0.2 deep.
    slices = tuple(_slice(p, 0.2 if p[1] < foot_top else 0.08) for p in points)
    return Chain(points=points, slices=slices)


def test_crossing_interpolates_where_a_rising_value_passes_the_threshold():
    assert _crossing(1.0, 3.0, 2.0) == pytest.approx(0.5)
    assert _crossing(1.0, 3.0, 0.5) == 0.0
    assert _crossing(1.0, 3.0, 5.0) == 1.0
    assert _crossing(3.0, 1.0, 2.0) == 0.0  # falling, already past
    assert _crossing(1.0, 1.0, 2.0) == 1.0  # flat, never reaches


def test_chain_at_height_interpolates_and_stays_straight_beyond_the_ends():
    points = np.array([[0.0, 1.0, 0.0], [0.2, 0.5, 0.1], [0.2, 0.0, 0.3]])
    assert np.allclose(_chain_at_height(points, 0.75), [0.1, 0.75, 0.05])
    assert np.allclose(_chain_at_height(points, 1.4), [0.0, 1.4, 0.0])
    assert np.allclose(_chain_at_height(points, -0.2), [0.2, -0.2, 0.3])


def test_the_femoral_head_rises_above_the_crotch_only_on_realistic_bodies():
    stylised = template.STYLISED_CROTCH - 0.1
    assert _femoral_head(stylised) == pytest.approx(stylised)
    assert _femoral_head(template.CROTCH) == pytest.approx(template.HIP_JOINT)
    between = (template.STYLISED_CROTCH + template.REALISTIC_CROTCH) / 2
    assert between < _femoral_head(between) < between * template.HIP_JOINT / template.CROTCH


def test_leg_joints_put_the_ankle_at_the_foot_and_the_knee_by_the_table():
    crotch = 0.45
    leg = _leg(crotch=crotch, foot_top=0.055)
    hip, knee, ankle, toe, toe_end = _leg_joints(leg, crotch, hip_y=0.5)
    assert np.allclose(hip, [0.1, 0.5, 0.0])
    # Between the last shin slice (y 0.06, 0.08 deep) and the first foot slice (y 0.05, 0.2 deep),
    # where the depth passes _FOOT_WIDENING times the shin's.
    t = (_FOOT_WIDENING * 0.08 - 0.08) / (0.2 - 0.08)
    assert ankle[1] == pytest.approx(0.06 - t * 0.01) and ankle[0] == pytest.approx(0.1)
    expected_knee = 0.5 - template.LegRatios().knee * (0.5 - ankle[1])
    assert knee[1] == pytest.approx(expected_knee) and knee[0] == pytest.approx(0.1)
    # The toes ahead of the ankle, on the sole's front edge at its end.
    assert toe[1] < ankle[1] and toe[2] > 0 and toe_end[2] == pytest.approx(0.1)


def test_without_a_foot_the_ankle_takes_the_table_height():
    crotch = 0.45
    leg = _leg(crotch=crotch, foot_top=-1.0)  # a stump: no widening at all
    _, _, ankle, _, _ = _leg_joints(leg, crotch)
    assert ankle[1] == pytest.approx(template.ANKLE_HEIGHT / 0.53 * crotch, abs=1e-6)


def _skirted_legs(crotch):
    """Two legs meeting at ``crotch`` under a skirt that hangs to 0.3."""
    parts = []
    for x in (-0.08, 0.08):
        leg = trimesh.creation.cylinder(radius=0.06, height=crotch, sections=24)
        leg.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
        leg.apply_translation([x, crotch / 2, 0.0])
        parts.append(leg)
    pelvis = trimesh.creation.box(extents=(0.3, 0.2, 0.16))
    pelvis.apply_translation([0.0, crotch + 0.1, 0.0])
    skirt = trimesh.creation.cylinder(radius=0.2, height=crotch + 0.1 - 0.3, sections=32)
    skirt.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    skirt.apply_translation([0.0, 0.3 + (crotch + 0.1 - 0.3) / 2, 0.0])
    skirt.faces = skirt.faces[:, ::-1]  # only its surface matters to the fans
    mesh = trimesh.util.concatenate(parts + [pelvis, skirt])
    return RayScene(mesh.vertices, mesh.faces)


def test_the_hidden_crotch_is_found_from_inside_the_thigh_under_a_skirt():
    scene = _skirted_legs(crotch=0.46)
    # The silhouette shows a crotch at the skirt's hem (0.3); inside the thigh the legs meet at 0.46.
    found = _hidden_crotch(scene, np.array([0.08, 0.2, 0.0]), crotch_y=0.3)
    assert found == pytest.approx(0.46, abs=0.03)
    # Where the silhouette's crotch is the real one, it stays.
    assert _hidden_crotch(scene, np.array([0.08, 0.2, 0.0]), crotch_y=0.45) == pytest.approx(0.45)


@pytest.mark.parametrize("name", ["CryptovoxelsAvatar", "Quaternius_Skeleton"])
def test_knees_of_legs_built_of_pieces_are_between_the_pieces(shared_assets, name):
    """CryptovoxelsAvatar's knee pieces and the skeleton's bones: the knee where the thigh's part
    meets the shin's (3.9 and 2.5-2.6 % of height off by the table's ratio)."""
    from benchmarks import accuracy, common
    from usd_autorig import pipeline
    from usd_autorig.read import open_stage

    asset = next(a for a in common.find_assets(shared_assets) if a.name == name)
    result = pipeline.rig(open_stage(str(asset.usda)), pipeline.RigOptions(weights=False))
    score = accuracy.score_character(asset.joints(), accuracy.predicted_roles(result))
    assert score["errors"]["l_knee"] <= 2.3 and score["errors"]["r_knee"] <= 2.3, score["errors"]
