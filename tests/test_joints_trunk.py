"""The trunk's depth: the middle of the thickest shell along a frontal ray, never a cape behind the
back or a chin in front of the neck; and the neck as the narrowest stretch above the shoulders."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from shapes import box
from usd_autorig import bodymap, frame, silhouette
from usd_autorig.joints_trunk import _core_depth, _neck_band, _torso_depth
from usd_autorig.raycast import RayScene
from usd_autorig.read import open_stage, read_character



@pytest.fixture(scope="module")
def caped_torso():
    # A torso 0.2 deep centred at z = 0.05, a cape 0.02 thick behind it, a chin 0.06 deep in front.
    torso = box((0.3, 0.5, 0.2), (0.0, 0.5, 0.05))
    cape = box((0.4, 0.6, 0.02), (0.0, 0.5, -0.12))
    chin = box((0.1, 0.05, 0.06), (0.0, 0.5, 0.2))
    mesh = trimesh.util.concatenate([torso, cape, chin])
    scene = RayScene(mesh.vertices, mesh.faces)
    lo, hi = mesh.bounds
    return scene, silhouette.frontal_silhouette(scene, lo, hi)


def test_core_depth_is_the_middle_of_the_thickest_shell(caped_torso):
    scene, sil = caped_torso
    assert _core_depth(scene, sil, 0.0, 0.5) == pytest.approx(0.05, abs=1e-4)
    assert _core_depth(scene, sil, 0.1, 0.4) == pytest.approx(0.05, abs=1e-4)


def test_core_depth_through_a_coat_worn_over_the_torso_is_the_bodys_middle():
    # A coat (a closed shell) round the torso's waist: along the ray the hits run coat, torso,
    # torso, coat.  Paired in order they make the two gaps between coat and torso solid, and the
    # middle of the first lay in front of the body (0.165); inside any shell, the ray's one solid
    # stretch runs from the coat's front to its back, whose middle is the torso's.
    torso = box((0.3, 0.5, 0.2), (0.0, 0.5, 0.05))
    coat = box((0.36, 0.2, 0.26), (0.0, 0.4, 0.05))
    mesh = trimesh.util.concatenate([torso, coat])
    scene = RayScene(mesh.vertices, mesh.faces)
    lo, hi = mesh.bounds
    sil = silhouette.frontal_silhouette(scene, lo, hi)
    assert _core_depth(scene, sil, 0.0, 0.4) == pytest.approx(0.05, abs=1e-4)
    # Where the coat stops, the torso alone.
    assert _core_depth(scene, sil, 0.0, 0.65) == pytest.approx(0.05, abs=1e-4)


def test_torso_depth_is_the_horizontal_fans_barycenter(caped_torso):
    scene, sil = caped_torso
    assert _torso_depth(scene, sil, 0.0, 0.4) == pytest.approx(0.05, abs=0.01)


def test_core_depth_beside_the_torso_is_the_capes_and_off_the_body_stays_defined(caped_torso):
    scene, sil = caped_torso
    # Beside the torso only the cape is there, whose two faces the ray crosses: its middle.
    assert _core_depth(scene, sil, 0.18, 0.5) == pytest.approx(-0.12, abs=1e-3)
    # Above everything, no hit at all: the depth of the silhouette nearby, not a NaN.
    assert np.isfinite(_core_depth(scene, sil, 0.0, 0.9))


def test_the_neck_band_lies_between_the_artists_neck_and_head_joints(example_usda, example_joints):
    truth = json.loads(example_joints.read_text())
    mesh = read_character(open_stage(str(example_usda)))
    fr = frame.detect_frame(mesh.vertices, mesh.faces[mesh.shaping_faces], mesh.up_axis)
    local = fr.to_local(mesh.vertices)
    scene = RayScene(local, mesh.faces[mesh.shaping_faces])
    sil = silhouette.frontal_silhouette(scene, local.min(axis=0), local.max(axis=0))
    cut, bmap = next(bodymap.readings(sil))
    neck_y, head_y, neck_x, head_x = _neck_band(cut, bmap)
    neck, head = (fr.to_local(np.array([truth["joints"][j]]))[0] for j in ("Neck", "Head"))
    assert neck[1] - 0.03 <= neck_y <= head_y <= head[1] + 0.03
    assert abs(neck_x) < 0.01 and abs(head_x) < 0.01
