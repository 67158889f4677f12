"""Shared fixtures: the ground-truth folder beside the repo, and the example character."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # the benchmarks are scripts beside the package, not part of it
    sys.path.insert(0, str(REPO))

SHARED_ASSETS = REPO.parent / "shared" / "assets"
EXAMPLE = REPO / "examples" / "capsule_hero.usda"
EXAMPLE_JOINTS = REPO / "examples" / "capsule_hero.joints.json"


def _need_shared():
    if SHARED_ASSETS.is_dir() and any(SHARED_ASSETS.glob("*.joints.json")):
        return SHARED_ASSETS
    message = "../shared/assets not found: shared ground-truth tests need the project's shared folder beside the repo"
    if os.environ.get("CI"):
        pytest.fail(f"{message} (CI is set: every shared test would skip and prove nothing)")
    pytest.skip(message)


@pytest.fixture(scope="session")
def shared_assets() -> Path:
    return _need_shared()


@pytest.fixture(scope="session")
def example_usda() -> Path:
    return EXAMPLE


@pytest.fixture(scope="session")
def example_joints() -> Path:
    return EXAMPLE_JOINTS
