"""Real models that are not humanoids (../shared/assets/nonhumanoid/): each refused with exit 3,
one line saying what was missing, and nothing written."""

from __future__ import annotations

import os

import pytest

from conftest import SHARED_ASSETS
from usd_autorig import cli

NONHUMANOID = SHARED_ASSETS / "nonhumanoid"
# What each must be refused for: the part of a humanoid its refusal names as missing.
MODELS = {
    "Khronos_Duck": "no gap between the legs",  # a body on one base, no legs
    "Khronos_2CylinderEngine": "does not come down to two feet",
    "Khronos_Suzanne": "no gap between the legs",  # a head only
    "Three_Flower": "its skeleton fails the check",  # a stem and two leaves read as limbs
    "Three_LeePerrySmith": "no gap between the legs",  # a head scan
    "Three_Nefertiti": "no gap between the legs",  # a bust, seen from the front (its mirror plane)
}


@pytest.fixture(scope="module")
def nonhumanoid_dir():
    if not NONHUMANOID.is_dir():
        message = f"{NONHUMANOID} not found: the non-humanoid tests need the project's shared folder beside the repo"
        if os.environ.get("CI"):
            pytest.fail(message + " (CI is set: failing instead of skipping)")
        pytest.skip(message)
    return NONHUMANOID


@pytest.mark.shared
def test_every_model_in_the_folder_is_tested(nonhumanoid_dir):
    assert {p.stem for p in nonhumanoid_dir.glob("*.usda")} == set(MODELS)


@pytest.mark.shared
@pytest.mark.parametrize("name", sorted(MODELS))
def test_a_real_model_that_is_not_a_humanoid_is_refused(nonhumanoid_dir, tmp_path, capsys, name):
    out = tmp_path / "out.usda"
    assert cli.main([str(nonhumanoid_dir / f"{name}.usda"), str(out)]) == 3
    assert not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert f"{name}.usda" in err[0] and "not a humanoid" in err[0] and MODELS[name] in err[0], err[0]
