"""The predictors benchmarks/accuracy.py scores: the rigger (``predict_rig``, optionally with the
character turned about up first) and the two stand-ins of its hidden ``--predictor``: ``gt`` (the
artist's joints, error 0) and ``bbox`` (fixed fractions of the mesh's bounding box, the floor any
method has to beat).  Each returns a :class:`Prediction` and the seconds it took.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from usd_autorig import template

from benchmarks import common


def predicted_roles(result) -> dict[str, tuple[float, float, float]]:
    """A pipeline Rig -> {role: world xyz} for every role whose template joint it has."""
    skeleton = result.skeleton
    positions = np.asarray(skeleton.positions, dtype=np.float64)
    out = {}
    for role, joint in template.ROLE_TO_JOINT.items():
        if joint in skeleton.names:
            out[role] = tuple(float(c) for c in positions[skeleton.index(joint)])
    return out


# ---------------------------------------------------------------------------------------- predictors


@dataclass
class Prediction:
    roles: dict  # role -> xyz
    forward: np.ndarray | None  # the detected world forward, None if the predictor has none
    forward_given: bool = False  # the predictor was handed the artist's forward (not a detection)
    confidence: dict | None = None  # role -> the rig's confidence in that joint
    min_confidence: float | None = None  # the rig's weakest joint's confidence
    overall_confidence: float | None = None  # the rig's overall confidence


def predict_rig(asset: common.Asset, joints: dict, turn: float = 0.0) -> tuple[Prediction, float]:
    """The rigger's joints; ``turn`` degrees about up turns the character away from its file's
    convention first (in the session layer: the file is untouched), and the joints and forward
    found are turned back, to be scored against the artist's."""
    from usd_autorig.pipeline import rig
    from usd_autorig.read import open_stage

    stage = open_stage(str(asset.usda))
    back = _turn_stage(stage, joints, turn) if turn else None
    start = time.perf_counter()
    result = rig(stage)
    elapsed = time.perf_counter() - start
    frame = getattr(result, "frame", None)
    forward = None if frame is None else np.asarray(frame.forward, dtype=np.float64)
    roles = predicted_roles(result)
    if back is not None:
        roles = {role: tuple(float(c) for c in np.asarray(p) @ back) for role, p in roles.items()}
        forward = None if forward is None else forward @ back
    conf = getattr(result, "confidence", None)
    roles_conf = min_conf = overall = None
    if conf is not None:
        from usd_autorig import confidence

        names = result.skeleton.names
        roles_conf = {role: float(conf[names.index(j)]) for role, j in template.ROLE_TO_JOINT.items() if j in names}
        min_conf, overall = float(np.min(conf)), confidence.overall(conf)
    return Prediction(roles, forward, confidence=roles_conf, min_confidence=min_conf,
                      overall_confidence=overall), elapsed


def _turn_stage(stage, joints: dict, degrees: float) -> np.ndarray:
    """Turn every root prim by ``degrees`` about the world up axis (a rotate op outermost, in the
    session layer); returns the 3x3 matrix turning world points back (row vectors: p @ back)."""
    from pxr import Gf, Usd, UsdGeom

    up = common.up_vector(joints)
    turn = Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(*up), degrees))
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        for prim in stage.GetPseudoRoot().GetChildren():
            xformable = UsdGeom.Xformable(prim)
            if not xformable:
                raise ValueError(f"{prim.GetPath()}: not xformable, cannot be turned")
            order = xformable.GetOrderedXformOps()
            op = xformable.AddTransformOp(opSuffix="benchmarkTurn")
            op.Set(turn)
            xformable.SetXformOpOrder([op] + list(order), xformable.GetResetXformStack())
    rot = np.array([[turn[i][j] for j in range(3)] for i in range(3)])
    return rot.T  # rotations: the inverse is the transpose


def predict_gt(asset: common.Asset, joints: dict) -> tuple[Prediction, float]:
    start = time.perf_counter()
    roles = {role: tuple(p) for role, p in common.artist_roles(joints).items()}
    return Prediction(roles, common.forward_vector(joints), forward_given=True), time.perf_counter() - start


# Fixed fractions for the bbox baseline: (left, up) with left a fraction of the bbox width from its
# centre (+ = the character's left) and up a fraction of the height from the floor; depth = the
# bbox's middle.  Adult proportions (Drillis & Contini, template.py) for a T-pose whose span is ~1.08
# x height: shoulder joint 0.10 H out, elbow +0.186 H, wrist +0.146 H; shoulder height 0.818 H,
# hip 0.53 H, knee 0.285 H, ankle 0.039 H.
BBOX_FRACTIONS: dict[str, tuple[float, float]] = {
    "hips": (0.0, 0.53), "spine": (0.0, 0.60), "chest": (0.0, 0.70), "neck": (0.0, 0.83), "head": (0.0, 0.87),
    "l_shoulder": (0.05, 0.81), "l_upperarm": (0.09, 0.81), "l_elbow": (0.26, 0.81), "l_wrist": (0.40, 0.81),
    "l_hip": (0.045, 0.50), "l_knee": (0.045, 0.285), "l_ankle": (0.045, 0.039), "l_toe": (0.045, 0.01),
}
BBOX_FRACTIONS.update({"r_" + r[2:]: (-x, y) for r, (x, y) in list(BBOX_FRACTIONS.items()) if r.startswith("l_")})


def predict_bbox(asset: common.Asset, joints: dict) -> tuple[Prediction, float]:
    from usd_autorig.read import open_stage, read_character

    start = time.perf_counter()
    mesh = read_character(open_stage(str(asset.usda)))
    up, fwd, left = common.up_vector(joints), common.forward_vector(joints), common.left_vector(joints)
    basis = np.stack([left, up, fwd])  # rows
    local = mesh.vertices @ basis.T
    lo, hi = local.min(axis=0), local.max(axis=0)
    mid, size = (lo + hi) / 2, hi - lo
    roles = {}
    for role, (fx, fy) in BBOX_FRACTIONS.items():
        q = np.array([mid[0] + fx * size[0], lo[1] + fy * size[1], mid[2]])
        roles[role] = tuple(q @ basis)
    return Prediction(roles, fwd, forward_given=True), time.perf_counter() - start


PREDICTORS: dict[str, Callable] = {"rig": predict_rig, "gt": predict_gt, "bbox": predict_bbox}
