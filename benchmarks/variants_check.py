"""Measuring a lowered-arm variant against its source (``check_variant``) and picturing it
(``render_front``): what ``python benchmarks/variants.py --check --png DIR`` reports.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom

from benchmarks import common
from benchmarks.variants_lowering import SIDES, _asset, arm_direction, elevation_below_horizontal, read_skin, variant_name

# Roles whose segments are neither the arms nor the head: vertices weighted only to these must not move.
BODY_ROLES = frozenset(
    {"hips", "spine", "chest", "l_hip", "l_knee", "l_ankle", "l_toe", "r_hip", "r_knee", "r_ankle", "r_toe"}
)
TORN_EDGE_GROWTH_PCT = 10.0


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
