"""Lowering a character's arms (benchmarks/variants.py's geometry and skinning).

* The arm: the upper-arm joint and every joint below it; its direction runs upper arm -> wrist, or
  -> elbow, or (Kenney's minis, neither) -> the centroid of the vertices the artist skinned to it.
* The rotation: about the character's forward axis through the upper-arm joint, solved in 3-D so
  that the direction ends exactly the wanted degrees below the horizontal plane.
* The mesh follows by linear blend skinning with the artist's own weights, in world space.

Part of the variants' cache key (``variants._input_hash``): a change here remakes the variants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom

from benchmarks import common

SIDES = ("l", "r")


def variant_name(name: str, degrees: float) -> str:
    return f"{name}_arms{degrees:g}"


# ----------------------------------------------------------------------------------------- geometry


def rotation_matrix(axis, angle_rad: float) -> np.ndarray:
    """Rodrigues: the 3x3 (column-vector) rotation by ``angle_rad`` about ``axis`` (right hand)."""
    k = common.unit(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle_rad) * K + (1 - math.cos(angle_rad)) * (K @ K)


def elevation_below_horizontal(direction, up) -> float:
    """Degrees the direction points below the plane perpendicular to ``up`` (negative: above)."""
    d = common.unit(direction)
    return math.degrees(math.asin(float(np.clip(-(d @ common.unit(up)), -1.0, 1.0))))


@dataclass(frozen=True)
class ArmMove:
    """One arm's rotation: p -> center + R (p - center) for every joint in ``joints``."""

    side: str
    upperarm: str
    end: str  # the joint the direction is measured to, or "arm vertices"
    joints: frozenset[str]
    center: np.ndarray
    rotation: np.ndarray  # (3, 3), column-vector convention
    angle_deg: float  # signed, about ``axis``
    axis: np.ndarray
    elevation_before: float
    elevation_after: float

    def apply(self, points: np.ndarray) -> np.ndarray:
        return self.center + (np.asarray(points, dtype=np.float64) - self.center) @ self.rotation.T


def arm_direction(joints: dict, side: str, skin: "Skin | None" = None) -> tuple[str, np.ndarray] | None:
    """(what it was measured to, upper arm -> wrist / elbow / arm-vertex centroid), or None: no arm."""
    semantic = joints["semantic"]
    upper = semantic.get(f"{side}_upperarm")
    if upper is None:
        return None
    origin = np.asarray(joints["joints"][upper], dtype=np.float64)
    for role in (f"{side}_wrist", f"{side}_elbow"):
        if role in semantic:
            return semantic[role], np.asarray(joints["joints"][semantic[role]]) - origin
    if skin is None:
        return None
    arm = common.descendants(joints, upper)
    w = skin.weight_on(arm)
    if not (w >= 0.5).any():
        return None
    centroid = np.average(skin.points_world[w >= 0.5], axis=0, weights=w[w >= 0.5])
    return "arm vertices", centroid - origin


def lowering_move(joints: dict, side: str, degrees: float, skin: "Skin | None" = None) -> ArmMove | None:
    """The rotation about forward through the upper arm that leaves the arm ``degrees`` below horizontal."""
    found = arm_direction(joints, side, skin)
    if found is None:
        return None
    end, d = found
    up, fwd, left = common.up_vector(joints), common.forward_vector(joints), common.left_vector(joints)
    outward = left if side == "l" else -left
    s, v = float(d @ outward), float(d @ up)
    length = float(np.linalg.norm(d))
    r = math.hypot(s, v)  # the part of the arm a rotation about forward turns
    want = length * math.sin(math.radians(degrees))  # the drop below the shoulder we want
    if r < want - 1e-12 or s <= 0:
        raise ValueError(
            f"{joints['name']}: {side} arm cannot be turned about forward to {degrees:g} degrees below "
            f"horizontal (it points {'inward' if s <= 0 else 'mostly forward'})"
        )
    now = math.atan2(-v, s)  # frontal-plane angle below the outward axis
    target = math.asin(min(1.0, want / r))
    delta = target - now  # > 0 lowers
    # About -forward for the left arm (turns left toward -up), about +forward for the right arm.
    axis = -fwd if side == "l" else fwd
    R = rotation_matrix(axis, delta)
    upper = joints["semantic"][f"{side}_upperarm"]
    center = np.asarray(joints["joints"][upper], dtype=np.float64)
    after = R @ d
    return ArmMove(
        side=side,
        upperarm=upper,
        end=end,
        joints=frozenset(common.descendants(joints, upper)),
        center=center,
        rotation=R,
        angle_deg=math.degrees(delta),
        axis=axis,
        elevation_before=elevation_below_horizontal(d, up),
        elevation_after=elevation_below_horizontal(after, up),
    )


# ------------------------------------------------------------------------------------------ skinning


@dataclass
class Skin:
    """Every mesh prim of a character in world space with its artist weights, concatenated."""

    prim_paths: list[str]
    offsets: np.ndarray  # (P + 1,)
    points_world: np.ndarray  # (N, 3) float64
    local_to_world: list[np.ndarray]  # per prim (4, 4), row-vector convention
    indices: np.ndarray  # (N, 8) int into joint_names
    weights: np.ndarray  # (N, 8)
    joint_names: list[str]
    faces: list[np.ndarray]  # per prim (M, 3) triangles, local indices

    def weight_on(self, joint_set) -> np.ndarray:
        """(N,) each vertex's total weight on the joints in ``joint_set``."""
        member = np.array([name in joint_set for name in self.joint_names], dtype=np.float64)
        return (self.weights * member[self.indices]).sum(axis=1)

    def part(self, i: int) -> slice:
        return slice(int(self.offsets[i]), int(self.offsets[i + 1]))

    def edges(self) -> np.ndarray:
        """(E, 2) unique mesh edges, global vertex indices."""
        out = []
        for i, tri in enumerate(self.faces):
            e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]) + self.offsets[i]
            out.append(np.sort(e, axis=1))
        return np.unique(np.concatenate(out), axis=0) if out else np.zeros((0, 2), dtype=np.int64)


def read_skin(stage: Usd.Stage, weights_path: str | Path) -> Skin:
    from usd_autorig.read import triangulate

    npz = np.load(weights_path, allow_pickle=False)
    joint_names = [str(n) for n in npz["joint_names"]]
    cache = UsdGeom.XformCache(Usd.TimeCode.Default())
    paths, pts, mats, idx, wts, faces = [], [], [], [], [], []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        path = str(prim.GetPath())
        mesh = UsdGeom.Mesh(prim)
        points = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64).reshape(-1, 3)
        key = f"{path}.indices"
        if key not in npz.files:
            raise ValueError(f"{weights_path}: no weights for mesh prim {path}")
        i8, w8 = np.asarray(npz[key]), np.asarray(npz[f"{path}.weights"], dtype=np.float64)
        if len(i8) != len(points):
            raise ValueError(f"{weights_path}: {path} has {len(i8)} weight rows for {len(points)} points")
        m = np.asarray(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
        paths.append(path)
        pts.append(points @ m[:3, :3] + m[3, :3])
        mats.append(m)
        idx.append(i8.astype(np.int64))
        wts.append(w8)
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
        fvi = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
        faces.append(triangulate(counts, fvi))
    if not paths:
        raise ValueError(f"{stage.GetRootLayer().identifier}: no mesh prims")
    return Skin(
        prim_paths=paths,
        offsets=np.cumsum([0] + [len(p) for p in pts]),
        points_world=np.concatenate(pts),
        local_to_world=mats,
        indices=np.concatenate(idx),
        weights=np.concatenate(wts),
        joint_names=joint_names,
        faces=faces,
    )


def skin_points(skin: Skin, moves: list[ArmMove]) -> np.ndarray:
    """Linear blend skinning: sum_j w_j T_j(p), T_j the move of j's arm or the identity."""
    p = skin.points_world
    out = p.copy()
    for move in moves:
        w = skin.weight_on(move.joints)
        out += w[:, None] * (move.apply(p) - p)  # weights sum to 1, T is affine
    return out


# ------------------------------------------------------------------------------------ the arms' moves


def _asset(asset_dir, name) -> common.Asset:
    asset = common.find_asset(asset_dir, name)
    if asset.weights is None:
        raise FileNotFoundError(f"{asset.usda.parent}: no {name}.weights.npz")
    return asset


def plan_moves(joints: dict, degrees: float, skin: Skin | None) -> list[ArmMove]:
    moves = [m for side in SIDES if (m := lowering_move(joints, side, degrees, skin)) is not None]
    if not moves:
        raise ValueError(f"{joints['name']}: no arm to lower (no l_upperarm / r_upperarm)")
    if len(moves) == 2 and moves[0].joints & moves[1].joints:
        raise ValueError(f"{joints['name']}: the two arms share joints {sorted(moves[0].joints & moves[1].joints)}")
    return moves
