"""``--preview``: the review image shows the weights as colours, the skeleton, and rings the joints
the method is unsure of."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from PIL import Image

from usd_autorig import review
from usd_autorig.pipeline import rig
from usd_autorig.read import open_stage
from usd_autorig.weights import SkinWeights


@pytest.fixture(scope="module")
def example_rig(example_usda):
    return rig(open_stage(str(example_usda)))


def test_vertex_colours_blend_the_joint_colours_by_weight():
    palette = review.joint_palette(3)
    skin = SkinWeights(indices=np.array([[1, 0], [0, 2], [0, 0]], np.int32),
                       weights=np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 0.0]], np.float32))
    colours = review.vertex_colours(skin, 3, 3)
    np.testing.assert_allclose(colours[0], palette[1])
    np.testing.assert_allclose(colours[1], (palette[0] + palette[2]) / 2, atol=1e-6)
    np.testing.assert_allclose(colours[2], np.array(review._UNWEIGHTED) / 255)


def test_consecutive_joints_get_distinct_colours():
    palette = review.joint_palette(27)
    assert np.linalg.norm(np.diff(palette, axis=0), axis=1).min() > 0.2


def _ring_pixels(image: Image.Image) -> int:
    a = np.asarray(image).astype(int)
    return int(((a[..., 0] > 230) & (a[..., 1] < 60) & (a[..., 2] < 30)).sum())


def test_preview_shows_front_and_side_in_weight_colours(example_rig, tmp_path):
    path = review.write_preview(str(tmp_path / "p.png"), [example_rig], title="capsule_hero")
    image = Image.open(path).convert("RGB")
    assert image.height >= 600 and image.width > image.height  # two views side by side
    a = np.asarray(image).astype(int)
    saturated = (a.max(axis=2) - a.min(axis=2)) > 60
    assert saturated.mean() > 0.05, "the mesh is not coloured by its weights"
    hues = {tuple(p // 32) for p in a[saturated][::50]}
    assert len(hues) > 10, "the weights show as too few colours to tell joints apart"


def test_low_confidence_joints_are_ringed(example_rig):
    count = len(example_rig.skeleton.names)
    sure = dataclasses.replace(example_rig, confidence=np.ones(count))
    unsure = np.ones(count)
    unsure[example_rig.skeleton.names.index("LeftHand")] = review.LOW_CONFIDENCE / 2
    doubtful = dataclasses.replace(example_rig, confidence=unsure)
    assert _ring_pixels(review.render([sure])) < 50
    assert _ring_pixels(review.render([doubtful])) > 300


def test_preview_alone_from_the_command_line(tmp_path, example_usda):
    import subprocess
    import sys

    png = tmp_path / "p.png"
    proc = subprocess.run([sys.executable, "-m", "usd_autorig.cli", str(example_usda), str(tmp_path / "o.usda"),
                           "--preview", str(png)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert Image.open(png).format == "PNG"
    proc = subprocess.run([sys.executable, "-m", "usd_autorig.cli", str(example_usda), str(tmp_path / "o2.usda"),
                           "--preview", str(tmp_path / "p.jpg")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and ".png" in proc.stderr and not (tmp_path / "o2.usda").exists()
