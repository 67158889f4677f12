"""The facing where the feet do not tell: characters with symmetric stump feet, turned about up."""

from __future__ import annotations

import json

import numpy as np
import pytest

from usd_autorig import facing, frame
from usd_autorig.read import open_stage, read_character

UP = {"Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


def _turn(points, up, degrees):
    """Rotate points about the world up axis through the origin (Rodrigues)."""
    a = np.radians(degrees)
    k = np.array([[0, -up[2], up[1]], [up[2], 0, -up[0]], [-up[1], up[0], 0]])
    rot = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k
    return points @ rot.T, rot


@pytest.mark.parametrize("name", ["Quaternius_Alien", "Quaternius_Goblin", "Quaternius_Skeleton"])
@pytest.mark.parametrize("degrees", [0, 90, 180])
def test_stump_footed_characters_face_the_right_way_however_turned(shared_assets, name, degrees):
    gt = json.loads((shared_assets / f"{name}.joints.json").read_text())
    mesh = read_character(open_stage(str(shared_assets / f"{name}.usda")))
    up = UP[mesh.up_axis.upper()]
    vertices, rot = _turn(mesh.vertices, up, degrees)
    fr = frame.detect_frame(vertices, mesh.faces[mesh.shaping_faces], mesh.up_axis)
    expected = rot @ np.asarray(gt["forward"], dtype=float)
    assert fr.forward @ expected > 0.9, fr.describe()
    # The feet say nothing on these: another cue decided, and the source says which.
    assert "feet inconclusive" in fr.forward_source or "feet, " in fr.forward_source, fr.forward_source
    assert "convention" not in fr.forward_source


def test_the_source_reports_agreement_between_cues(shared_assets):
    mesh = read_character(open_stage(str(shared_assets / "Quaternius_Male_Casual.usda")))
    fr = frame.detect_frame(mesh.vertices, mesh.faces[mesh.shaping_faces], mesh.up_axis)
    assert fr.forward_source.startswith("detected from the feet")
    assert "face parts agree" in fr.forward_source and "throat agrees" in fr.forward_source


@pytest.mark.parametrize("source, said", [
    ("given", None),
    ("detected from the feet (-8.1% of height); face parts agree; throat agrees", None),
    ("detected from the face parts (-5.9% of height); throat agrees; feet inconclusive", None),
    ("detected from the feet (-8.2% of height); face parts agree; throat disagrees", "cues disagree"),
    ("detected from the throat (-4.5% of height); feet, face parts inconclusive", "throat alone"),
    ("file convention (feet, face parts and throat inconclusive)", "not seen on the body"),
    ("feet (weak evidence)", "not seen on the body"),
])
def test_a_facing_not_sure_is_said(source, said):
    line = facing.doubt(source)
    assert (line is None) if said is None else (said in line and ("--forward" in line or "disagree" in line))


def test_a_character_faced_by_its_throat_alone_is_flagged(shared_assets):
    from usd_autorig.pipeline import RigOptions, rig

    r = rig(open_stage(str(shared_assets / "Quaternius_Alien.usda")), RigOptions(weights=False))
    assert any("throat alone" in w for w in r.warnings), r.warnings
