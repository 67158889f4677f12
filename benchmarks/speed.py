"""Speed at scan scale: `usdautorig IN OUT.usdc` timed as a whole process, and by stage inside it.

    python benchmarks/speed.py [--assets DIR] [--character NAME] [--sizes 100000 300000 ...]
                               [--runs 3] [--no-shared] [--quick] [--json OUT]

One shared character (default CesiumMan, one mesh) is welded and subdivided, shape kept, to about
100k, 300k, 1M and 3M triangles: every triangle split n-fold along its edges into n^2 (n = 2 is
midpoint subdivision; n is chosen to land nearest each size), written as one mesh to ``.usdc``.
The files are made once and cached outside the repository ($USD_AUTORIG_SPEED_CACHE, default
$TMPDIR/usd-autorig-speed), keyed by a hash of the source file and n.

Each file (and each shared character, unless ``--no-shared``) is rigged ``--runs`` times as a child
process doing exactly what the ``usdautorig`` entry point does (plus recording the stage timings of
``pipeline.Rig.timings``); printed: the median wall time of the whole process, its peak RSS (the
child's ru_maxrss), its CPU seconds (user + system, both threads; on a shared machine the wall
time also holds the waits for a core), the median seconds per stage, and the growth exponent of time against triangle
count between the subdivided sizes (least squares on log-log, and between the first and last size
at or above 300k).  Also printed: how far the subdivided character's joints lie from the original's
(percent of height; the issue allows 0.5).

The child runs from compiled bytecode, as an installed package does, cached in the cache folder
(``USD_AUTORIG_SPEED_NO_BYTECODE=1``: compiled afresh each run, as a source checkout under
PYTHONDONTWRITEBYTECODE is).

``--quick`` is a fast check: 100k and 300k only, one run, no shared characters.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import common  # noqa: E402

REPO = common.REPO_ROOT
DEFAULT_SIZES = (100_000, 300_000, 1_000_000, 3_000_000)
# Bumped whenever the subdivided files would come out different.
_FORMAT_VERSION = 1
# Points of the source closer than this fraction of its height are one (UV and normal seams).
_WELD = 1e-6

# The child: the `usdautorig` entry point, with pipeline.rig_file wrapped to write the stage
# timings where the parent reads them.  Nothing is imported before main() that main would not import.
_CHILD = r"""
import json, os, sys
# This checkout, whatever the working folder: `python -c` puts the working folder first on the path,
# and a checkout there (or an editable install's) would be timed instead.
sys.path.insert(0, os.environ["USD_AUTORIG_SPEED_REPO"])
import usd_autorig.pipeline as pipeline
_rig_file = pipeline.rig_file
def rig_file(*args, **kwargs):
    results, reports = _rig_file(*args, **kwargs)
    with open(os.environ["USD_AUTORIG_SPEED_TIMINGS"], "w") as f:
        json.dump([r.timings for r in results], f)
    return results, reports
pipeline.rig_file = rig_file
from usd_autorig.cli import entry
entry()
"""


def cache_dir() -> Path:
    base = os.environ.get("USD_AUTORIG_SPEED_CACHE")
    return Path(base) if base else Path(tempfile.gettempdir()) / "usd-autorig-speed"


# ------------------------------------------------------------------------------------ subdivision


def welded_mesh(path: Path):
    """The character's meshes as one welded world-space triangle mesh: (points, triangles, upAxis,
    metersPerUnit).  Only the parts that shape the skeleton (the visible ones)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    from usd_autorig import read

    stage = read.open_stage(str(path))
    mesh = read.read_character(stage)
    faces = mesh.faces[mesh.shaping_faces]
    points = mesh.vertices
    height = float(np.ptp(points, axis=0).max())
    pairs = cKDTree(points).query_pairs(_WELD * height, output_type="ndarray")
    n = len(points)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    label = connected_components(graph, directed=False)[1]
    _, first, weld = np.unique(label, return_index=True, return_inverse=True)
    tri = weld.ravel()[faces]
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    used, tri = np.unique(tri, return_inverse=True)
    return points[first][used], tri.reshape(-1, 3), mesh.up_axis, mesh.meters_per_unit


def subdivide(points: np.ndarray, triangles: np.ndarray, n: int):
    """Every triangle split into n^2 by cutting each edge into n equal parts (n = 2: midpoint
    subdivision).  Flat, so the shape is exactly kept; points on shared edges are shared."""
    if n == 1:
        return points, triangles
    # Lattice of barycentric integer coordinates (i, j, k), i + j + k = n, for one triangle.
    ij = np.array([(i, j) for i in range(n + 1) for j in range(n + 1 - i)])
    bary = np.column_stack([ij, n - ij.sum(axis=1)])  # weights on corners 0, 1, 2
    index = {(i, j): s for s, (i, j) in enumerate(ij)}
    small = []
    for i in range(n):  # the n^2 small triangles of the lattice (a few hundred at most)
        for j in range(n - i):
            small.append((index[i, j], index[i + 1, j], index[i, j + 1]))
            if i + j < n - 1:
                small.append((index[i + 1, j], index[i + 1, j + 1], index[i, j + 1]))
    small = np.array(small)
    # Key each lattice point of each triangle by the mesh vertices it weighs and by how much,
    # corners in ascending vertex order, so that the triangles sharing an edge agree on its points.
    m, q = len(triangles), len(bary)
    vid = np.broadcast_to(triangles[:, None, :], (m, q, 3))
    w = np.broadcast_to(bary[None], (m, q, 3))
    vid = np.where(w > 0, vid, -1)
    order = np.argsort(vid, axis=2, kind="stable")
    key = np.concatenate([np.take_along_axis(vid, order, 2), np.take_along_axis(w, order, 2)], axis=2)
    unique, inverse = np.unique(key.reshape(-1, 6), axis=0, return_inverse=True)
    inverse = inverse.ravel().reshape(m, q)
    vids, weights = unique[:, :3], unique[:, 3:].astype(np.float64) / n
    new_points = (points[np.maximum(vids, 0)] * np.where(vids >= 0, weights, 0.0)[..., None]).sum(axis=1)
    new_tri = np.take_along_axis(inverse, np.broadcast_to(small.ravel()[None], (m, small.size)), 1)
    return new_points, new_tri.reshape(-1, 3)


def write_mesh(path: Path, points, triangles, up_axis: str, meters_per_unit: float) -> None:
    from pxr import Usd, UsdGeom, Vt

    tmp = path.with_name(path.stem + ".part.usdc")
    stage = Usd.Stage.CreateNew(str(tmp))
    UsdGeom.SetStageUpAxis(stage, up_axis)
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    root = UsdGeom.Xform.Define(stage, "/Character")
    stage.SetDefaultPrim(root.GetPrim())
    mesh = UsdGeom.Mesh.Define(stage, "/Character/Body")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(points, dtype=np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(triangles), 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(triangles, dtype=np.int32).ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    stage.GetRootLayer().Save()
    del stage
    os.replace(tmp, path)


def subdivided_file(source: Path, target: int) -> tuple[Path, int]:
    """The cached subdivided copy of ``source`` nearest ``target`` triangles: (path, triangles)."""
    digest = hashlib.sha256(source.read_bytes() + f"v{_FORMAT_VERSION}".encode()).hexdigest()[:12]
    points, tri, up, mpu = welded_mesh(source)
    n = max(1, round(math.sqrt(target / len(tri))))
    path = cache_dir() / f"{source.stem}-{digest}-n{n}.usdc"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        sub_points, sub_tri = subdivide(points, tri, n)
        write_mesh(path, sub_points, sub_tri, up, mpu)
    return path, len(tri) * n * n


# ------------------------------------------------------------------------------------ timing


def run_once(path: Path, out_dir: Path) -> dict:
    """One whole `usdautorig IN OUT.usdc` process: wall seconds, peak RSS (bytes), stage timings."""
    out = out_dir / f"{path.stem}.rig.usdc"
    timings_file = out_dir / "timings.json"
    if timings_file.exists():
        timings_file.unlink()
    env = dict(os.environ, USD_AUTORIG_SPEED_TIMINGS=str(timings_file), USD_AUTORIG_SPEED_REPO=str(REPO))
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    if not os.environ.get("USD_AUTORIG_SPEED_NO_BYTECODE"):
        # An installed package runs from compiled bytecode (pip compiles it); a source checkout run
        # with PYTHONDONTWRITEBYTECODE would compile every module of ours on every run (0.2-0.3 CPU s
        # here).  The bytecode goes to the cache folder, never into the repository.
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(cache_dir() / "pycache")
    start = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(path), str(out)], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - start
    child.returncode = os.waitstatus_to_exitcode(status)
    err = child.stderr.read().decode(errors="replace").strip()
    child.stderr.close()
    if child.returncode != 0:
        return {"error": f"exit {child.returncode}: {err.splitlines()[-1] if err else ''}"}
    stages = json.loads(timings_file.read_text())[0] if timings_file.exists() else {}
    return {"seconds": wall, "cpu": usage.ru_utime + usage.ru_stime, "rss": usage.ru_maxrss * 1024,
            "stages": stages, "output": str(out)}


def measure(path: Path, runs: int, out_dir: Path) -> dict:
    results = [run_once(path, out_dir) for _ in range(runs)]
    failed = [r for r in results if "error" in r]
    if failed:
        return {"error": failed[0]["error"]}
    names = list(results[0]["stages"])
    return {
        "seconds": statistics.median(r["seconds"] for r in results),
        "cpu": statistics.median(r["cpu"] for r in results),
        "rss": max(r["rss"] for r in results),
        "stages": {k: statistics.median(r["stages"].get(k, 0.0) for r in results) for k in names},
        "runs": [r["seconds"] for r in results],
    }


def joint_offset(original: Path, subdivided: Path) -> tuple[float, str]:
    """Largest distance between the two characters' joints, percent of the original's height, and
    the joint it is at (joints only, in-process)."""
    from usd_autorig import pipeline, read

    rigs = [pipeline.rig(read.open_stage(str(p)), pipeline.RigOptions(weights=False)) for p in (original, subdivided)]
    a, b = (r.skeleton for r in rigs)
    distance = np.linalg.norm(np.asarray(a.positions) - np.asarray(b.positions), axis=1) / rigs[0].frame.height * 100
    worst = int(np.argmax(distance))
    return float(distance[worst]), a.names[worst]


# ------------------------------------------------------------------------------------ report

_STAGE_SHORT = {"read": "read", "clustering": "cluster", "frame": "frame", "ray scene": "scene", "silhouette and body map": "sil+map",
                "slices and joints": "joints", "weights": "weights", "write": "write",
                "weights' proxy, beside the joints": "(threads: proxy", "orientation, beside the joints": "orientation)"}


def _row(name, triangles, m):
    if "error" in m:
        return f"{name:<28} {triangles:>9}  FAILED {m['error']}"
    stages = "  ".join(f"{_STAGE_SHORT.get(k, k)} {v:.2f}" for k, v in m["stages"].items())
    runs = "/".join(f"{s:.2f}" for s in m["runs"])
    return f"{name:<28} {triangles:>9} {m['seconds']:7.2f} {m['cpu']:6.2f} {m['rss'] / 1e9:6.2f}  ({runs})  {stages}"


def growth_exponent(points) -> tuple[float | None, float | None]:
    """(least-squares slope of log time on log triangles, slope between first and last), over the
    sizes at or above 300k triangles."""
    pts = [(t, s) for t, s in points if t >= 250_000]
    if len(pts) < 2:
        return None, None
    x = np.log([t for t, _ in pts])
    y = np.log([s for _, s in pts])
    fit = float(np.polyfit(x, y, 1)[0])
    ends = float((y[-1] - y[0]) / (x[-1] - x[0]))
    return fit, ends


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--assets", default=None, help="shared characters folder (default ../shared/assets)")
    ap.add_argument("--character", default="CesiumMan", help="the character to subdivide")
    ap.add_argument("--sizes", type=int, nargs="*", default=None, help="triangle counts to subdivide to")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--no-shared", action="store_true", help="skip the shared characters")
    ap.add_argument("--quick", action="store_true", help="100k and 300k, one run, no shared characters")
    ap.add_argument("--json", default=None, help="write the figures here")
    args = ap.parse_args(argv)
    sizes = args.sizes if args.sizes is not None else (DEFAULT_SIZES[:2] if args.quick else DEFAULT_SIZES)
    runs = 1 if args.quick else args.runs
    assets = common.assets_for_run(args.assets)
    if assets is None:
        return 1
    by_name = {a.name: a for a in assets}
    if args.character not in by_name:
        print(f"error: no character {args.character!r} in {common.shared_assets_dir(args.assets)}", file=sys.stderr)
        return 1
    source = by_name[args.character].usda
    load = os.getloadavg()
    bytecode = "no bytecode cache" if os.environ.get("USD_AUTORIG_SPEED_NO_BYTECODE") else "bytecode cached"
    print(f"usdautorig IN OUT.usdc as a whole process, median of {runs}; {os.cpu_count()} CPUs, "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at start; {bytecode}")
    print(f"{'input':<28} {'triangles':>9} {'seconds':>7} {'CPU s':>6} {'RSS GB':>6}  (runs)  seconds per stage")
    report = {"runs": runs, "load_at_start": load, "shared": {}, "subdivided": {}}
    failed = 0
    with tempfile.TemporaryDirectory(prefix="usd-autorig-speed-out-") as out:
        out_dir = Path(out)
        if not (args.no_shared or args.quick):
            for asset in assets:
                from usd_autorig import read

                triangles = len(read.read_character(read.open_stage(str(asset.usda))).faces)
                m = measure(asset.usda, runs, out_dir)
                failed += "error" in m
                report["shared"][asset.name] = dict(m, triangles=triangles)
                print(_row(asset.name, triangles, m), flush=True)
        growth = []
        files = []
        for target in sizes:
            path, triangles = subdivided_file(source, target)
            files.append(path)
            m = measure(path, runs, out_dir)
            failed += "error" in m
            report["subdivided"][str(triangles)] = dict(m, file=str(path))
            print(_row(f"{args.character} x{triangles / 1e3:.0f}k", triangles, m), flush=True)
            if "error" not in m:
                growth.append((triangles, m["seconds"]))
    fit, ends = growth_exponent(growth)
    if fit is not None:
        print(f"growth exponent of time vs triangles, sizes >= 300k: {fit:.3f} (fit), {ends:.3f} (first to last)")
        report["growth_exponent"] = {"fit": fit, "ends": ends}
    report["joint_offset_percent"] = {}
    for path in files:
        offset, joint = joint_offset(source, path)
        print(f"joints of {path.name} vs the original: largest offset {offset:.3f} % of height ({joint})")
        report["joint_offset_percent"][path.name] = offset
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at end")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
