"""The character's frame: up from the stage or given, left-right from the span, forward's sign from
the body's cues, and the similarity into the normalised frame (feet on y = 0, height 1)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shapes import uv_sphere
from usd_autorig import frame, proxy
from usd_autorig.errors import InputError, UsageError
from usd_autorig.read import open_stage, read_character


@pytest.fixture(scope="module")
def hero(example_usda, example_joints):
    mesh = read_character(open_stage(str(example_usda)))
    truth = json.loads(example_joints.read_text())
    return mesh.vertices, mesh.faces[mesh.shaping_faces], np.asarray(truth["forward"], dtype=float)


def _about_y(degrees):
    a = np.radians(degrees)
    return np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])


@pytest.mark.parametrize("text, expected", [
    ("+Z", (0, 0, 1)), ("-y", (0, -1, 0)), ("X", (1, 0, 0)), (" 0,0,2 ", (0, 0, 1)), ("1,1,0", (0.7071, 0.7071, 0)),
])
def test_parse_axis_reads_names_and_vectors_as_unit_vectors(text, expected):
    assert np.allclose(frame.parse_axis(text, "up"), expected, atol=1e-4)


@pytest.mark.parametrize("text", ["W", "0,0", "0,0,0", "nan,0,1", "up"])
def test_parse_axis_refuses_what_is_no_axis_naming_the_option(text):
    with pytest.raises(UsageError, match="--forward"):
        frame.parse_axis(text, "forward")


def test_parse_axis_passes_none_through():
    assert frame.parse_axis(None, "up") is None


@pytest.mark.parametrize("degrees", [0, 90, 180, 270, 35])
def test_forward_is_found_however_the_character_is_turned_about_up(hero, degrees):
    vertices, faces, forward = hero
    rot = _about_y(degrees)
    fr = frame.detect_frame(vertices @ rot.T, faces, "Y")
    assert fr.forward @ (rot @ forward) > 0.99, fr.describe()
    assert np.allclose(fr.up, [0, 1, 0])
    # Left is the character's own left: up x forward.
    assert np.allclose(fr.left, np.cross(fr.up, fr.forward))
    assert fr.forward_source.startswith("detected")


def test_a_z_up_stage_gets_a_z_up_frame(hero):
    vertices, faces, forward = hero
    to_z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # Y-up -> Z-up
    fr = frame.detect_frame(vertices @ to_z.T, faces, "Z")
    assert np.allclose(fr.up, [0, 0, 1])
    assert fr.forward @ (to_z @ forward) > 0.99
    assert fr.up_source == "stage upAxis Z"


def test_normalised_frame_puts_the_feet_on_zero_and_the_head_at_one(hero):
    vertices, faces, _ = hero
    # Moved and scaled: the normalised frame must not see it.
    moved = vertices * 3.0 + np.array([10.0, -4.0, 2.5])
    fr = frame.detect_frame(moved, faces, "Y")
    local = fr.to_local(moved)
    assert local[:, 1].min() == pytest.approx(0.0, abs=1e-9)
    assert local[:, 1].max() == pytest.approx(1.0, abs=1e-9)
    assert fr.height == pytest.approx(3.0 * (vertices[:, 1].max() - vertices[:, 1].min()))
    assert np.allclose(fr.to_world(local), moved)
    ref = frame.detect_frame(vertices, faces, "Y")
    assert np.allclose(local, ref.to_local(vertices), atol=1e-9)


def test_a_given_forward_is_laid_flat_and_wins(hero):
    vertices, faces, _ = hero
    fr = frame.detect_frame(vertices, faces, "Y", forward=np.array([1.0, 0.5, 0.0]))
    assert np.allclose(fr.forward, [1, 0, 0])
    assert fr.forward_source == "given"
    with pytest.raises(UsageError, match="parallel to up"):
        frame.detect_frame(vertices, faces, "Y", forward=np.array([0.0, 2.0, 0.0]))


def test_a_given_up_overrides_the_stage(hero):
    vertices, faces, forward = hero
    to_z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    # The stage says Y, the geometry is Z-up: --up Z is what makes it right.
    fr = frame.detect_frame(vertices @ to_z.T, faces, "Y", up=frame.parse_axis("Z", "up"))
    assert np.allclose(fr.up, [0, 0, 1]) and fr.up_source == "given"
    assert fr.forward @ (to_z @ forward) > 0.99


def test_a_flat_mesh_has_no_height_and_is_refused():
    vertices = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(InputError, match="no extent along up"):
        frame.detect_frame(vertices, np.array([[0, 1, 2]]), "Y", where="/Flat")


# -- a clustered surface: the frame measured on the surface itself (``surface``)


def _body(n=120):
    """A closed ellipsoid, wider sideways (x) than deep (z), standing on y = 0: about 2 n^2 triangles."""
    pts, tris = uv_sphere(n)
    return pts * [0.4, 1.0, 0.15] + [0.3, 1.0, -0.2], tris


def test_a_clustered_surface_measured_on_the_surface_itself_gives_its_frame():
    pts, tri = _body()
    full = frame.detect_frame(pts, tri, "Y", forward=np.array([0.0, 0.0, 1.0]))
    coarse = proxy.cluster(pts, tri, len(tri) // 6)
    assert len(coarse.faces) < len(tri) // 3
    plain = frame.detect_frame(coarse.points, coarse.faces, "Y", forward=np.array([0.0, 0.0, 1.0]))
    measured = frame.detect_frame(coarse.points, coarse.faces, "Y", forward=np.array([0.0, 0.0, 1.0]),
                                  surface=(pts, tri))
    # The clustering's points fall short of the extremes; measured on the surface, they do not.
    assert plain.height < full.height
    assert measured.height == full.height
    assert np.allclose(measured.origin, full.origin, rtol=0, atol=1e-12)


def test_the_chunked_moments_match_the_centre_and_spread_of_a_small_surface():
    pts, tri = _body(40)
    up = np.array([0.0, 1.0, 0.0])
    e1, e2 = frame._plane_basis(up)
    tri_pts = pts[tri]
    areas = 0.5 * np.linalg.norm(np.cross(tri_pts[:, 1] - tri_pts[:, 0], tri_pts[:, 2] - tri_pts[:, 0]), axis=1)
    horizontal = tri_pts.mean(axis=1) * [1.0, 0.0, 1.0]
    center = np.average(horizontal, axis=0, weights=areas)
    flat = np.stack([(horizontal - center) @ e1, (horizontal - center) @ e2], axis=1)
    cov = np.cov(flat.T, aweights=areas, bias=True)
    heights, got_center, got_cov = frame._moments(pts, tri, up, e1, e2, chunk=1000)  # several chunks
    assert np.allclose(got_center, center, atol=1e-12)
    assert np.allclose(got_cov, cov, atol=1e-12)
    assert np.isclose(heights.min(), 0.0) and np.isclose(heights.max(), 2.0)


def test_the_side_axis_is_read_on_the_surface():
    pts, tri = _body()
    coarse = proxy.cluster(pts, tri, len(tri) // 6)
    measured = frame.detect_frame(coarse.points, coarse.faces, "Y", surface=(pts, tri))
    full = frame.detect_frame(pts, tri, "Y")
    assert abs(abs(measured.left @ full.left) - 1.0) < 1e-9  # the wide axis, whichever way it faces
    assert abs(measured.left[0]) > 0.999
