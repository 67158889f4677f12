"""The frontal silhouette on open surfaces: holes in a scan are no capes."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import UsdGeom

from benchmarks import holes
from usd_autorig.pipeline import RigOptions, rig
from usd_autorig.read import open_stage


def _joints_moved(path, punch) -> float:
    """Largest joint displacement (% of height) once ``punch(stage)`` has removed faces."""
    whole = rig(open_stage(str(path)), RigOptions(weights=False))
    stage = holes.in_memory_copy(path)
    punch(stage)
    holed = rig(stage, RigOptions(weights=False))
    return float(np.linalg.norm(holed.skeleton.positions - whole.skeleton.positions, axis=1).max()
                 / whole.frame.height * 100)


def test_a_hole_in_the_belly_is_no_cape(example_usda):
    """Rays in through a hole meet only the far wall, from inside: thin like a cape, but walled in
    by the body all round.  Before, the patch was dropped as a sheet and the crotch climbed into it
    (the hips 29 % of height off)."""

    def punch(stage):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/CapsuleHero/Geo/Body"))
        points = np.asarray(mesh.GetPointsAttr().Get())
        centroids = points[np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)].mean(axis=1)
        # An 8 cm hole in the front of the belly, 8 cm above the crotch of a 1.75 m character.
        drop = (np.abs(centroids[:, 0]) < 0.04) & (np.abs(centroids[:, 1] - 0.9) < 0.04) & (centroids[:, 2] > 0)
        assert drop.sum() > 20
        holes.drop_faces(mesh, drop)

    assert _joints_moved(example_usda, punch) < 0.1


@pytest.mark.parametrize("name", ["CesiumMan", "Quaternius_Knight", "KayKit_Mannequin"])
def test_a_scan_with_scattered_missing_faces_rigs_as_the_whole(shared_assets, name):
    """One face in two hundred removed at random from every mesh: the joints stay within 3 % of
    height (a low-poly character's faces are large: its holes are too).  Before, the first was
    refused and the others moved by 37 and 62 % of height."""
    rng = np.random.default_rng(0)

    def punch(stage):
        holes.punch_scattered(stage, rng, 0.005, 1.0)

    assert _joints_moved(shared_assets / f"{name}.usda", punch) < 3.0


def test_a_gap_over_a_contact_is_opened_and_a_hole_through_the_body_is_filled():
    from usd_autorig.silhouette import open_enclosed_gaps

    mask = np.zeros((100, 60), bool)
    mask[0:100, 20:40] = True  # a body 100 rows tall
    mask[0:60, 10:50] = True  # legs together below 0.6
    mask[5:50, 28:32] = False  # the gap between the legs, walled in by feet 5 rows thick
    mask[80:86, 26:34] = False  # a hole right through the chest: 80 rows of body under it
    out = open_enclosed_gaps(mask, min_pixels=20)
    assert not out[0:5, 29:31].all()  # the feet's contact is cut: the gap opens to the floor
    assert not out[20, 29]
    assert out[80:86, 26:34].all()  # the chest's hole is filled, the torso not cut under it
    assert out[60:80, 20:40].all()
