"""Per-joint confidence: in [0, 1] in skeleton order, lower where the evidence is worse, and
``--min-confidence`` refusing a rig whose weakest joint is below it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from test_checks import placed, verdict  # noqa: F401  (the placed example's stages)
from usd_autorig import bodymap, checks, cli, confidence, pipeline, read, template

I = template.INDEX


@pytest.fixture(scope="module")
def example(example_usda):
    return placed(example_usda)


def sure(positions, example, notes=(), tried=1):
    placement, scene, cut, bmap = example
    bmap = dataclasses.replace(bmap, notes=tuple(notes))
    return confidence.joint_confidence(positions, scene, bmap, placement, verdict(positions, example), tried)


def test_confidence_is_one_figure_per_joint_in_the_unit_interval(example):
    c = sure(example[0].positions, example)
    assert c.values.shape == (len(template.JOINT_NAMES),)
    assert np.isfinite(c.values).all() and (c.values >= 0).all() and (c.values <= 1).all()
    assert 0 < c.overall <= 1 and c.weakest()[0] in template.JOINT_NAMES
    assert set(c.factors) >= {"inside the surface", "symmetric", "body map reach", "checks' margins"}


def test_a_joint_pushed_out_of_the_body_is_less_sure(example):
    p = example[0].positions.copy()
    before = sure(p, example).values
    p[I["LeftLeg"], 2] += 0.2  # the knee in front of the leg
    after = sure(p, example)
    assert after.values[I["LeftLeg"]] < 0.5 * before[I["LeftLeg"]]
    assert after.factors["inside the surface"][I["LeftLeg"]] < 0.5
    assert after.values[I["RightLeg"]] < before[I["RightLeg"]]  # its mirror image disagrees now
    # A joint far from it keeps its own evidence (only the failed check's margin lowers it).
    base = sure(example[0].positions, example)
    for factor in ("inside the surface", "symmetric", "slices agree"):
        assert after.factors[factor][I["Neck"]] == pytest.approx(base.factors[factor][I["Neck"]])
    assert after.factors["checks' margins"][I["Neck"]] < base.factors["checks' margins"][I["Neck"]]


def test_how_far_the_body_map_reached_lowers_the_joints_it_placed(example):
    p = example[0].positions
    plain = sure(p, example).values
    reached = sure(p, example, notes=["left arm cut free of the body along a depth seam from height 0.40 up to the armpit at 0.60"])
    assert reached.values[I["LeftForeArm"]] < plain[I["LeftForeArm"]]
    assert reached.values[I["RightForeArm"]] == pytest.approx(plain[I["RightForeArm"]])
    assert any("left arm was cut free" in w for w in reached.warnings)
    tried = sure(p, example, tried=3).values
    assert (tried < plain).all()


def test_the_rig_carries_checks_confidence_and_warnings(example_usda):
    rig = pipeline.rig(read.open_stage(str(example_usda)), pipeline.RigOptions(weights=False))
    assert len(rig.checks) == 10 and all(c.passed for c in rig.checks)
    assert rig.confidence.shape == (len(rig.skeleton.names),)
    assert isinstance(rig.warnings, tuple)
    assert "confidence" in rig.diagnostics and "checks" in rig.diagnostics


def test_min_confidence_refuses_a_rig_below_it_naming_the_weakest_joint(example_usda, tmp_path, capsys):
    rig = pipeline.rig(read.open_stage(str(example_usda)), pipeline.RigOptions(weights=False))
    name = rig.skeleton.names[int(np.argmin(rig.confidence))]
    weakest = float(rig.confidence.min())
    out = tmp_path / "out.usda"
    assert cli.main([str(example_usda), str(out), "--min-confidence", f"{min(weakest + 0.05, 1.0):.3f}"]) == 3
    assert not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name in err[0] and f"{weakest:.2f}" in err[0], err
    assert cli.main([str(example_usda), str(out), "--min-confidence", f"{max(weakest - 0.05, 0.0):.3f}"]) == 0
    assert out.exists()
    assert cli.main([str(example_usda), str(tmp_path / "b.usda"), "--min-confidence", "1.5"]) == 2


def test_a_leg_followed_up_inside_a_robe_is_less_sure(example):
    placement, scene, cut, bmap = example
    p = placement.positions
    robed = dict(placement.chains)
    robed["leg_left"] = dataclasses.replace(robed["leg_left"], stop_reason="followed up inside a robe")
    robed_placement = dataclasses.replace(placement, chains=robed)
    plain = confidence.joint_confidence(p, scene, bmap, placement, verdict(p, example))
    hidden = confidence.joint_confidence(p, scene, bmap, robed_placement, verdict(p, example))
    assert hidden.values[I["LeftLeg"]] < plain.values[I["LeftLeg"]]
    assert hidden.values[I["RightLeg"]] == pytest.approx(plain.values[I["RightLeg"]])
    assert any("inside a robe" in w for w in hidden.warnings)
