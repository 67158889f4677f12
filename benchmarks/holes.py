"""Open surfaces: how far the joints move when the shared characters lose faces, as scans do.

    python benchmarks/holes.py [--assets DIR] [--scattered F] [--round N R] [--seeds S ...] [--json OUT]

Each character is rigged whole, then again with faces removed (in memory; the files are only read),
and the largest distance any joint moved is reported, in % of the character's height:

- ``scattered``: every face dropped with probability F (default 0.005: one in two hundred), as a
  scan's pinholes;
- ``round``: N holes (default 5), every face whose centroid lies within R of height (default 0.03)
  of a random surface point, as a scan's missing patches (a hole that size on a thin neck or wrist
  takes the surface all round it).

Per model and seed: the characters that failed to rig (with the reason), the median and the largest
of the per-character largest moves.  Exit code 1 if a character failed on its whole mesh.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pxr import Usd, UsdGeom, Vt  # noqa: E402

from usd_autorig.errors import AutoRigError  # noqa: E402

from benchmarks import common  # noqa: E402


def in_memory_copy(path) -> Usd.Stage:
    """An in-memory stage holding a copy of the layer at ``path`` (the file is only read)."""
    source = Usd.Stage.Open(str(path))  # held: its layer must outlive the transfer
    stage = Usd.Stage.CreateInMemory()
    stage.GetRootLayer().TransferContent(source.GetRootLayer())
    return stage


def _meshes(stage: Usd.Stage):
    return [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]


def drop_faces(mesh: UsdGeom.Mesh, drop: np.ndarray) -> None:
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get())
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get())
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray(counts[~drop].tolist()))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray(indices[np.repeat(~drop, counts)].tolist()))


def _face_centroids(mesh: UsdGeom.Mesh, cache: UsdGeom.XformCache) -> np.ndarray:
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get())
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get())
    points = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
    matrix = np.asarray(cache.GetLocalToWorldTransform(mesh.GetPrim()))
    world = points @ matrix[:3, :3] + matrix[3, :3]
    face = np.repeat(np.arange(len(counts)), counts)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, face, world[indices])
    return sums / counts[:, None]


def punch_scattered(stage: Usd.Stage, rng: np.random.Generator, fraction: float, height: float) -> None:
    for mesh in _meshes(stage):
        drop_faces(mesh, rng.random(len(mesh.GetFaceVertexCountsAttr().Get())) < fraction)


def punch_round(stage: Usd.Stage, rng: np.random.Generator, count: int, radius: float, height: float) -> None:
    cache = UsdGeom.XformCache()
    meshes = _meshes(stage)
    centroids = [_face_centroids(m, cache) for m in meshes]
    every = np.concatenate(centroids)
    centres = every[rng.choice(len(every), size=min(count, len(every)), replace=False)]
    for mesh, c in zip(meshes, centroids):
        nearest = np.min(np.linalg.norm(c[:, None, :] - centres[None], axis=2), axis=1)
        drop_faces(mesh, nearest <= radius * height)


def moved(asset: common.Asset, punch, rng) -> tuple[float | None, str]:
    """Largest joint move (% of height) once ``punch`` removed faces, or (None, why it failed)."""
    from usd_autorig.pipeline import RigOptions, rig
    from usd_autorig.read import open_stage

    whole = rig(open_stage(str(asset.usda)), RigOptions(weights=False))
    stage = in_memory_copy(asset.usda)
    punch(stage, rng, whole.frame.height)
    try:
        holed = rig(stage, RigOptions(weights=False))
    except AutoRigError as exc:
        return None, str(exc).split(": ", 1)[-1]
    move = np.linalg.norm(holed.skeleton.positions - whole.skeleton.positions, axis=1) / whole.frame.height * 100
    return float(move.max()), holed.skeleton.names[int(np.argmax(move))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Joint moves when the shared characters lose faces.")
    ap.add_argument("--assets", default=None, help=f"ground-truth folder (default: {common.SHARED_ASSETS})")
    ap.add_argument("--scattered", type=float, default=0.005, metavar="F", help="share of faces dropped at random")
    ap.add_argument("--round", type=float, nargs=2, default=(5, 0.03), metavar=("N", "R"),
                    help="N round holes of radius R (fraction of height)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1], metavar="S")
    ap.add_argument("--json", default=None, metavar="OUT", help="write every number to this JSON file")
    args = ap.parse_args(argv)
    assets = common.assets_for_run(args.assets)
    if assets is None or not common.pipeline_importable():
        return 2
    count, radius = int(args.round[0]), float(args.round[1])
    models = {
        f"scattered {args.scattered:g}": lambda st, rng, h: punch_scattered(st, rng, args.scattered, h),
        f"round {count} x {radius:g}": lambda st, rng, h: punch_round(st, rng, count, radius, h),
    }
    results, status = {}, 0
    for label, punch in models.items():
        for seed in args.seeds:
            rng = np.random.default_rng(seed)
            rows = {}
            for asset in assets:  # a score of characters
                try:
                    rows[asset.name] = moved(asset, punch, rng)
                except AutoRigError as exc:  # the whole character did not rig: not this benchmark's case
                    rows[asset.name] = (None, f"whole mesh failed: {exc}")
                    status = 1
            results[f"{label}, seed {seed}"] = rows
    for key, rows in results.items():
        moves = [m for m, _ in rows.values() if m is not None]
        print(f"\n{key}:")
        for name, (m, what) in rows.items():
            print(f"  {name:<34} " + (f"{m:6.2f}  {what}" if m is not None else f"FAILED  {what}"))
        print(f"  rigged {len(moves)}/{len(rows)}; largest joint move: median {np.median(moves):.2f}%, "
              f"max {max(moves):.2f}% of height" if moves else f"  rigged 0/{len(rows)}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        payload = {key: {n: {"max_move_pct": m, "joint_or_reason": w} for n, (m, w) in rows.items()}
                   for key, rows in results.items()}
        Path(args.json).write_text(json.dumps(common.json_safe(payload), indent=1), encoding="utf-8")
    return status


if __name__ == "__main__":
    sys.exit(main())
