"""Lowered-arm variants of the T-pose ground-truth characters (issue 3: A-pose robustness).

For a T-pose character NAME and an angle D (45 or 70), ``make_variant`` writes NAME_armsD.usda and
NAME_armsD.joints.json: each arm lowered until its direction points D degrees below horizontal.

* The arm: the upper-arm joint (semantic ``l_upperarm`` / ``r_upperarm``) and every joint below it
  (``parents``).  Its direction runs upper arm -> wrist, or -> elbow where there is no wrist, or,
  where the character has neither (Kenney's minis), -> the centroid of the vertices the artist
  skinned to the arm.  The current elevation is measured, not assumed (T-pose arms may be off
  horizontal by some degrees), so the result is the target angle whatever the start.
* The rotation: about the character's forward axis (``forward``) through the upper-arm joint, in the
  sense that lowers each arm (left = up x forward; lowering turns the hand toward -up).  A rotation
  about forward keeps the arm's forward component, so the angle is solved in 3-D: the direction
  ends exactly D degrees below the horizontal plane.
* The mesh follows by linear blend skinning with the artist's own weights (NAME.weights.npz): a
  joint's transform is the arm's rotation if it is in the arm, identity otherwise; a vertex moves to
  sum_j w_j T_j(p).  The points in the usda are each prim's local space, so they are taken to world
  space (UsdGeom.XformCache), skinned, and taken back.
* Every joint in the arm moves with it in the joints.json; ``pose`` becomes "A45" / "A70", and
  ``variant`` records what was done.  ``height`` stays the source's (the unit errors are divided by,
  so a variant's errors compare with its source's); ``mesh_height`` is the new mesh's extent, and
  ``variant.mesh_below_floor_pct`` how far a long arm lowered far now reaches below the feet.

shared/ is read-only: variants go to a cache under the temp dir, keyed by a hash of the inputs and
of this file (``cached_variant``).  ``check_variant`` measures that a variant is sane.

CLI: ``python benchmarks/variants.py [--assets DIR] [--out DIR] [--degrees 45 70] [--check]
[--png DIR] [NAME ...]`` (default: every T-pose character, into the cache).
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import math
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pxr import Usd, UsdGeom, Vt  # noqa: E402

from benchmarks import common  # noqa: E402

VARIANT_DEGREES: tuple[float, ...] = (45.0, 70.0)
SIDES = ("l", "r")
# Roles whose segments are neither the arms nor the head: vertices weighted only to these must not move.
BODY_ROLES = frozenset(
    {"hips", "spine", "chest", "l_hip", "l_knee", "l_ankle", "l_toe", "r_hip", "r_knee", "r_ankle", "r_toe"}
)
TORN_EDGE_GROWTH_PCT = 10.0
CACHE_ROOT = Path(tempfile.gettempdir()) / "usd-autorig-variants"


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


# ------------------------------------------------------------------------------------------ variants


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


def make_variant(asset_dir, name: str, degrees: float, out_dir) -> tuple[Path, Path]:
    """Write NAME_armsD.usda and NAME_armsD.joints.json into ``out_dir``; return their paths."""
    asset = _asset(asset_dir, name)
    joints = asset.joints()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    vname = variant_name(name, degrees)

    stage = Usd.Stage.Open(str(asset.usda))
    skin = read_skin(stage, asset.weights)
    moves = plan_moves(joints, degrees, skin)
    world = skin_points(skin, moves)

    layer = stage.Flatten()
    out_stage = Usd.Stage.Open(layer)
    for i, path in enumerate(skin.prim_paths):
        m = skin.local_to_world[i]
        local = (world[skin.part(i)] - m[3, :3]) @ np.linalg.inv(m[:3, :3])
        mesh = UsdGeom.Mesh(out_stage.GetPrimAtPath(path))
        if mesh.GetPrim().IsInstanceProxy():
            raise ValueError(f"{asset.usda}: {path} is an instance proxy; cannot pose it")
        points = Vt.Vec3fArray.FromNumpy(local.astype(np.float32))
        mesh.GetPointsAttr().Set(points)
        mesh.GetExtentAttr().Set(UsdGeom.Mesh.ComputeExtent(points))
        for attr_name in ("normals", "primvars:normals"):  # none in the shared assets; stale if present
            if mesh.GetPrim().HasAttribute(attr_name):
                mesh.GetPrim().RemoveProperty(attr_name)
    layer.documentation = (
        f"{vname}: {name} with the arms lowered to {degrees:g} degrees below horizontal by "
        f"benchmarks/variants.py (linear blend skinning with the artist's weights). {layer.documentation}"
    ).strip()
    usda_path = out_dir / f"{vname}.usda"
    layer.Export(str(usda_path))

    new = copy.deepcopy(joints)
    new["name"] = vname
    new["pose"] = f"A{degrees:g}"
    for move in moves:
        for j in move.joints:
            new["joints"][j] = [float(c) for c in move.apply(np.asarray(joints["joints"][j]))]
    # "height" stays the source's (the stature errors are divided by, so a variant's errors compare
    # with its source's); the lowered mesh's own extent is recorded beside it.  Long arms lowered far
    # can reach below the feet (Kenney's minis): mesh_below_floor_pct says by how much.
    up = common.up_vector(joints)
    floor = float((skin.points_world @ up).min())
    heights = world @ up
    new["height"] = float(joints["height"])
    new["mesh_height"] = float(heights.max() - heights.min())
    new["variant"] = {
        "of": name,
        "degrees": float(degrees),
        "generator": "benchmarks/variants.py",
        "mesh_below_floor_pct": max(0.0, float(floor - heights.min()) / float(joints["height"]) * 100),
        "arms": {
            m.side: {
                "upperarm": m.upperarm,
                "measured_to": m.end,
                "elevation_before_deg": m.elevation_before,
                "elevation_after_deg": m.elevation_after,
                "rotation_deg": m.angle_deg,
                "axis": [float(c) for c in m.axis],
                "moved_joints": sorted(m.joints),
            }
            for m in moves
        },
    }
    joints_path = out_dir / f"{vname}.joints.json"
    with open(joints_path, "w", encoding="utf-8") as fh:
        json.dump(new, fh, indent=1)
    return usda_path, joints_path


def eligible(joints: dict) -> bool:
    """A T-pose character with at least one upper arm."""
    semantic = joints.get("semantic", {})
    return joints.get("pose") == "T" and any(f"{s}_upperarm" in semantic for s in SIDES)


def _input_hash(asset: common.Asset, degrees: float) -> str:
    h = hashlib.sha256()
    h.update(Path(__file__).read_bytes())
    h.update(Path(common.__file__).read_bytes())
    h.update(f"{degrees:g}".encode())
    for p in (asset.usda, asset.joints_json, asset.weights):
        h.update(Path(p).read_bytes())
    return h.hexdigest()[:16]


def cached_variant(asset: common.Asset, degrees: float, cache_root: str | Path | None = None) -> common.Asset:
    """The variant of ``asset`` at ``degrees``, made once per content hash under the temp dir."""
    root = Path(cache_root) if cache_root is not None else CACHE_ROOT
    vname = variant_name(asset.name, degrees)
    final = root / f"{vname}-{_input_hash(asset, degrees)}"
    usda, joints = final / f"{vname}.usda", final / f"{vname}.joints.json"
    if not (usda.is_file() and joints.is_file()):
        root.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=f".{vname}-", dir=root))
        make_variant(asset.usda.parent, asset.name, degrees, work)
        try:
            os.replace(work, final)  # atomic; a concurrent maker may have won the race
        except OSError:
            shutil.rmtree(work, ignore_errors=True)
    return common.Asset(vname, usda, joints, None, variant_of=asset.name)


def variant_assets(assets, degrees=VARIANT_DEGREES, cache_root=None) -> list[common.Asset]:
    out = []
    for asset in assets:
        if asset.weights is None or not eligible(asset.joints()):
            continue
        for d in degrees:
            out.append(cached_variant(asset, d, cache_root))
    return out


# -------------------------------------------------------------------------------------------- checks


def check_variant(asset_dir, name: str, degrees: float, usda_path, joints_path) -> dict:
    """Measure a variant against its source; ``problems`` lists what is wrong (empty: sane).

    * arm vertices (all weight in an arm) moved rigidly: the same distance from the shoulder pivot,
      and those far from it (> 10% of height) by at least 2% of height;
    * body vertices (weight only on spine/leg segments) did not move;
    * the moved arm direction (upper arm -> wrist / elbow) is ``degrees`` below horizontal;
    * no mesh edge grew by more than TORN_EDGE_GROWTH_PCT of height (a torn or exploded mesh), point
      counts unchanged, and the variant reads with usd_autorig.read (no broken geometry).
    """
    asset = _asset(asset_dir, name)
    joints = asset.joints()
    new_joints = common.load_joints(joints_path)
    src = read_skin(Usd.Stage.Open(str(asset.usda)), asset.weights)
    dst_stage = Usd.Stage.Open(str(usda_path))
    height = float(joints["height"])
    problems: list[str] = []
    out: dict = {"name": variant_name(name, degrees), "degrees": float(degrees), "arms": {}}

    cache = UsdGeom.XformCache(Usd.TimeCode.Default())
    dst = np.empty_like(src.points_world)
    for i, path in enumerate(src.prim_paths):
        prim = dst_stage.GetPrimAtPath(path)
        pts = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(), dtype=np.float64)
        if len(pts) != src.part(i).stop - src.part(i).start:
            problems.append(f"{path}: point count changed")
            return {**out, "problems": problems}
        m = np.asarray(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
        dst[src.part(i)] = pts @ m[:3, :3] + m[3, :3]
    if not np.isfinite(dst).all():
        problems.append("non-finite points")
    moved = np.linalg.norm(dst - src.points_world, axis=1) / height

    segment_of = joints.get("segment_of", {})
    body_joints = {j for j, role in segment_of.items() if role in BODY_ROLES}
    body = src.weight_on(body_joints) >= 1 - 1e-6
    out["body_vertices"] = int(body.sum())
    out["body_max_moved_pct"] = float(moved[body].max() * 100) if body.any() else 0.0
    if not body.any():
        problems.append("no vertex weighted only to spine/legs")
    elif out["body_max_moved_pct"] > 1e-4:
        problems.append(f"body vertices moved up to {out['body_max_moved_pct']:.4f}% of height")

    up = common.up_vector(joints)
    for side in SIDES:
        upper = joints["semantic"].get(f"{side}_upperarm")
        if upper is None:
            continue
        arm = common.descendants(joints, upper)
        center = np.asarray(joints["joints"][upper])
        full = src.weight_on(arm) >= 1 - 1e-6
        r0 = np.linalg.norm(src.points_world - center, axis=1) / height
        r1 = np.linalg.norm(dst - center, axis=1) / height
        far = full & (r0 > 0.10)
        info = {"arm_vertices": int(full.sum())}
        if not far.any():
            problems.append(f"{side} arm: no vertex fully on the arm 10% of height from the shoulder")
        else:
            info["far_min_moved_pct"] = float(moved[far].min() * 100)
            info["far_median_moved_pct"] = float(np.median(moved[far]) * 100)
            info["rigid_error_pct"] = float(np.abs(r1 - r0)[full].max() * 100)
            if info["far_min_moved_pct"] < 2.0:
                problems.append(f"{side} arm: vertices far from the shoulder moved only {info['far_min_moved_pct']:.2f}%")
            if info["rigid_error_pct"] > 1e-3:
                problems.append(f"{side} arm: not rigid about the shoulder ({info['rigid_error_pct']:.4f}%)")
        found = arm_direction(new_joints, side, None)
        if found is not None:
            end, d = found
            info["measured_to"] = end
            info["elevation_deg"] = elevation_below_horizontal(d, up)
            info["end_below_shoulder_pct"] = float(-(d @ up) / height * 100)
            if abs(info["elevation_deg"] - degrees) > 0.01:
                problems.append(f"{side} arm: {end} is {info['elevation_deg']:.3f} degrees below horizontal, not {degrees:g}")
        else:  # direction from the skinned arm vertices of the variant itself
            centroid_w = src.weight_on(arm)
            sel = centroid_w >= 0.5
            d = np.average(dst[sel], axis=0, weights=centroid_w[sel]) - center
            info["measured_to"] = "arm vertices"
            info["elevation_deg"] = elevation_below_horizontal(d, up)
            if abs(info["elevation_deg"] - degrees) > 0.01:
                problems.append(f"{side} arm: arm vertices are {info['elevation_deg']:.3f} degrees below horizontal")
        unmoved = [j for j in arm if np.allclose(new_joints["joints"][j], joints["joints"][j])
                   and np.linalg.norm(np.asarray(joints["joints"][j]) - center) > 1e-6 * height]
        if unmoved:
            problems.append(f"{side} arm: joints not moved: {sorted(unmoved)[:5]}")
        out["arms"][side] = info

    e = src.edges()
    l0 = np.linalg.norm(src.points_world[e[:, 0]] - src.points_world[e[:, 1]], axis=1)
    l1 = np.linalg.norm(dst[e[:, 0]] - dst[e[:, 1]], axis=1)
    ok = l0 > 1e-6 * height
    stretch = l1[ok] / l0[ok]
    out["edge_stretch_max"] = float(stretch.max())
    out["edge_stretch_p999"] = float(np.quantile(stretch, 0.999))
    out["edge_shrink_min"] = float(stretch.min())
    # LBS keeps a connected mesh connected; short shoulder edges with weights spread over both arms
    # and the chest stretch up to ~4x (~4% of height) at 70 degrees.  An edge growing by a tenth of
    # the height is points written to the wrong rows or prims: a torn mesh.
    out["edge_growth_max_pct"] = float(((l1 - l0) / height).max() * 100)
    if out["edge_growth_max_pct"] > TORN_EDGE_GROWTH_PCT:
        problems.append(f"an edge grew by {out['edge_growth_max_pct']:.1f}% of height (torn mesh?)")
    try:
        from usd_autorig.read import open_stage, read_character

        read_character(open_stage(str(usda_path)))
    except Exception as exc:  # noqa: BLE001 - any failure to read is the problem reported
        problems.append(f"usd_autorig.read refuses the variant: {exc}")
    out["problems"] = problems
    return out


# ------------------------------------------------------------------------------------------- picture


def render_front(usda_path, joints_path, png_path, size: int = 800) -> Path:
    """Orthographic front view (x = the character's left to the image's right as the viewer faces
    it... i.e. seen from the front), flat-shaded triangles drawn far to near, semantic joints on top
    (red = the character's left, blue = right, green = centre)."""
    from PIL import Image, ImageDraw

    from usd_autorig.read import open_stage, read_character

    joints = common.load_joints(joints_path)
    mesh = read_character(open_stage(str(usda_path)))
    up, fwd, left = common.up_vector(joints), common.forward_vector(joints), common.left_vector(joints)
    # Seen from the front, the character's left is on the viewer's right.
    def project(p):
        p = np.atleast_2d(p)
        return np.stack([p @ left, p @ up], axis=1), p @ fwd

    xy, depth = project(mesh.vertices)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    scale = 0.92 * size / float((hi - lo).max())
    mid = (lo + hi) / 2

    def to_px(q):
        return np.stack([size / 2 + (q[:, 0] - mid[0]) * scale, size / 2 - (q[:, 1] - mid[1]) * scale], axis=1)

    px = to_px(xy)
    tri = mesh.faces
    a, b, c = (mesh.vertices[tri[:, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    shade = 0.25 + 0.75 * np.abs(n @ fwd)
    order = np.argsort(depth[tri].mean(axis=1))  # far (most negative forward) first
    img = Image.new("RGB", (size, size), "white")
    draw = ImageDraw.Draw(img)
    for t in order:
        g = int(200 * shade[t])
        draw.polygon([tuple(px[v]) for v in tri[t]], fill=(g, g, int(g * 1.05) if g < 243 else 255))
    for role, pos in common.artist_roles(joints).items():
        q = to_px(project(pos)[0])[0]
        color = (220, 30, 30) if role.startswith("l_") else (30, 60, 220) if role.startswith("r_") else (30, 160, 30)
        draw.ellipse([q[0] - 4, q[1] - 4, q[0] + 4, q[1] + 4], fill=color, outline="black")
    draw.text((8, 8), f"{joints['name']}  pose {joints.get('pose')}  front view (viewer's right = character's left)", fill="black")
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    img.save(png_path)
    return png_path


# ----------------------------------------------------------------------------------------------- CLI


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Make lowered-arm variants of the T-pose ground-truth characters.")
    ap.add_argument("names", nargs="*", help="characters (default: every T-pose character)")
    ap.add_argument("--assets", default=None, help=f"ground-truth folder (default: {common.SHARED_ASSETS})")
    ap.add_argument("--out", default=None, help=f"output folder (default: the cache under {CACHE_ROOT})")
    ap.add_argument("--degrees", type=float, nargs="+", default=list(VARIANT_DEGREES))
    ap.add_argument("--check", action="store_true", help="measure each variant and report problems")
    ap.add_argument("--png", default=None, help="also render a front view of each variant into this folder")
    args = ap.parse_args(argv)

    assets = common.find_assets(args.assets)
    if args.names:
        known = {a.name for a in assets}
        missing = [n for n in args.names if n not in known]
        if missing:
            print(f"error: no such character(s): {', '.join(missing)}", file=sys.stderr)
            return 2
        assets = [a for a in assets if a.name in args.names]
    else:
        assets = [a for a in assets if a.weights is not None and eligible(a.joints())]
    bad = 0
    for asset in assets:
        for d in args.degrees:
            if args.out is not None:
                usda, jpath = make_variant(asset.usda.parent, asset.name, d, args.out)
            else:
                v = cached_variant(asset, d)
                usda, jpath = v.usda, v.joints_json
            line = f"{variant_name(asset.name, d):40s} {usda}"
            if args.check:
                res = check_variant(asset.usda.parent, asset.name, d, usda, jpath)
                arms = " ".join(
                    f"{s}:{i.get('elevation_deg', float('nan')):.2f}deg" for s, i in res["arms"].items()
                )
                below = common.load_joints(jpath)["variant"]["mesh_below_floor_pct"]
                line += f"  [{arms}; edge growth max {res['edge_growth_max_pct']:.1f}%"
                line += f"; below floor {below:.1f}%] " if below > 0 else "] "
                line += "OK" if not res["problems"] else "PROBLEMS: " + "; ".join(res["problems"])
                bad += bool(res["problems"])
            if args.png:
                render_front(usda, jpath, Path(args.png) / f"{variant_name(asset.name, d)}.png")
            print(line)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
