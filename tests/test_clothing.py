"""Clothing and props over a known body: the joints must stay where the body's are.

The example character is dressed in what studio characters wear -- a single-sided skirt (short and
to mid-shin), a robe with a thickness down to the ankles, a cape hanging down the back, a hat wider than the shoulders, a staff held in a hand -- and rigged; its
joints are scored against the example's own construction.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import trimesh
from pxr import Usd, UsdGeom, Vt

from usd_autorig import template
from usd_autorig.pipeline import RigOptions, rig
from usd_autorig.read import open_stage


def _sheet(vertices, faces) -> trimesh.Trimesh:
    return trimesh.Trimesh(vertices=np.asarray(vertices, float), faces=np.asarray(faces), process=False)


def skirt(y_top=1.0, y_bottom=0.62, r_top=0.19, r_bottom=0.30, n=48, rings=8):
    """An open, single-sided cone surface: no thickness, no caps."""
    theta = np.linspace(0, 2 * np.pi, n, endpoint=False)
    t = np.linspace(0, 1, rings)
    y = y_top + (y_bottom - y_top) * t
    r = r_top + (r_bottom - r_top) * t
    v = np.stack([np.outer(r, np.sin(theta)), np.repeat(y[:, None], n, 1), np.outer(r, np.cos(theta)) * 0.8], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(rings - 1), np.arange(n), indexing="ij")
    a, b, c, d = i * n + j, i * n + (j + 1) % n, (i + 1) * n + j, (i + 1) * n + (j + 1) % n
    return _sheet(v, np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)]))


def robe(y_bottom, thickness=0.015):
    """A robe from the waist down to ``y_bottom``: a cloth of some thickness (two cone surfaces, the
    inner one facing in), open at the hem."""
    outer = skirt(1.0, y_bottom, 0.20, 0.37, rings=16)
    inner = skirt(1.0, y_bottom, 0.20 - thickness, 0.37 - thickness, rings=16)
    return trimesh.util.concatenate([outer, _sheet(inner.vertices, inner.faces[:, ::-1])])


def cape(y_top=1.42, y_bottom=0.25, z=-0.16, half_width=0.26, cols=12, rows=16):
    """A single-sided sheet hanging down the back."""
    x = np.linspace(-half_width, half_width, cols)
    y = np.linspace(y_top, y_bottom, rows)
    xx, yy = np.meshgrid(x, y)
    zz = z - 0.03 * (xx / half_width) ** 2
    v = np.stack([xx, yy, zz], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a, b, c, d = i * cols + j, i * cols + j + 1, (i + 1) * cols + j, (i + 1) * cols + j + 1
    return _sheet(v, np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)]))


def hat(y=1.70, brim=0.36):
    crown = trimesh.creation.cylinder(radius=0.11, height=0.16).apply_translation([0, 0, 0])
    crown.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    crown.apply_translation([0, y + 0.1, 0])
    disc = trimesh.creation.cylinder(radius=brim, height=0.02)
    disc.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    disc.apply_translation([0, y + 0.02, 0])
    return trimesh.util.concatenate([crown, disc])


def staff(hand):
    """A staff standing on the floor, held in the hand."""
    rod = trimesh.creation.cylinder(radius=0.018, segment=[[hand[0], 0.0, hand[2] + 0.03], [hand[0], 1.6, hand[2] + 0.03]])
    return rod


def _dressed(tmp_path, example_usda, parts: dict) -> str:
    path = tmp_path / "dressed.usda"
    shutil.copy(example_usda, path)
    stage = Usd.Stage.Open(str(path))
    for name, mesh in parts.items():
        prim = UsdGeom.Mesh.Define(stage, f"/CapsuleHero/Geo/{name}")
        prim.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(mesh.vertices, dtype=np.float32)))
        prim.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(mesh.faces)))
        prim.CreateFaceVertexIndicesAttr(Vt.IntArray([int(i) for i in mesh.faces.ravel()]))
    stage.GetRootLayer().Save()
    return str(path)


def _errors(path, gt):
    result = rig(open_stage(path), RigOptions(weights=False))
    out = {}
    for role in template.CORE_ROLES:
        ours = result.skeleton.positions[result.skeleton.index(template.ROLE_TO_JOINT[role])]
        out[role] = float(np.linalg.norm(ours - np.asarray(gt["joints"][gt["semantic"][role]])) / gt["height"] * 100)
    return out


@pytest.fixture(scope="module")
def truth(example_joints):
    return json.loads(example_joints.read_text())


@pytest.fixture(scope="module")
def bare(example_usda, truth):
    return _errors(str(example_usda), truth)


@pytest.mark.parametrize("outfit", ["cape", "hat", "staff", "skirt", "long_skirt", "robe_to_the_ankles"])
def test_clothes_and_props_leave_the_joints_in_place(outfit, tmp_path, example_usda, truth, bare):
    hand = np.asarray(truth["joints"][truth["semantic"]["r_wrist"]])
    parts = {"cape": {"Cape": cape()}, "hat": {"Hat": hat()}, "staff": {"Staff": staff(hand)},
             "skirt": {"Skirt": skirt()},
             # Hems at mid-shin and at the ankles: the legs are followed up inside to where they meet.
             "long_skirt": {"Skirt": skirt(1.0, 0.30, 0.19, 0.36, rings=16)},
             "robe_to_the_ankles": {"Robe": robe(0.045)}}[outfit]
    errors = _errors(_dressed(tmp_path, example_usda, parts), truth)
    mean = float(np.mean(list(errors.values())))
    worst = max(errors, key=errors.get)
    assert mean <= np.mean(list(bare.values())) + 1.5, f"{outfit}: mean {mean:.2f}% (bare {np.mean(list(bare.values())):.2f}%)"
    assert errors[worst] <= 10.0, f"{outfit}: {worst} off by {errors[worst]:.1f}% of height"
