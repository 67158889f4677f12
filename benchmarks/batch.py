"""Batch throughput: every character rigged by single runs, by ``usdautorig batch -j N`` and through a
Dask LocalCluster, wall seconds (median over ``--runs``), whether every mode wrote the same bytes,
and the seconds per stage summed over the characters (from the batch's reports).

    python benchmarks/batch.py                       # the shared characters, 3 runs of each mode
    python benchmarks/batch.py --runs 1 --modes j2 dask

Outputs of the modes go to sibling folders, so the relative sublayer path in each OUT is the same
and the bytes compare.
"""

from __future__ import annotations

import argparse
import contextlib
import glob
import io
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script: the repository root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import SHARED_ASSETS  # noqa: E402

MODES = ("single", "j1", "j2", "dask")
STAGES = ("read", "frame", "ray scene", "silhouette and body map", "slices and joints", "weights", "write")


def run_mode(mode: str, inputs: list[str], out: Path, reports: Path | None = None) -> tuple[float, int]:
    """Rig ``inputs`` into ``out`` one way; (wall seconds, files rigged)."""
    out.mkdir(parents=True, exist_ok=True)
    cli = [sys.executable, "-m", "usd_autorig.cli"]
    start = time.perf_counter()
    if mode == "single":
        rigged = sum(subprocess.run([*cli, path, str(out / Path(path).name)], capture_output=True).returncode == 0
                     for path in inputs)
        return time.perf_counter() - start, rigged
    extra = ["--report-dir", str(reports)] if reports is not None else []
    summary = out / "summary.json"
    if mode in ("j1", "j2"):
        subprocess.run([*cli, "batch", *inputs, "-o", str(out), "-j", mode[1:], "--summary", str(summary), *extra],
                       capture_output=True)
    else:
        from distributed import LocalCluster

        from usd_autorig import batch

        # The cluster's start is part of what a user waits for.
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
                contextlib.redirect_stdout(io.StringIO()):  # the batch's own table: the summary has it
            batch.main([*inputs, "-o", str(out), "--scheduler", cluster.scheduler_address, "--summary",
                        str(summary), *extra])
    seconds = time.perf_counter() - start
    rows = json.loads(summary.read_text()) if summary.exists() else []
    summary.unlink(missing_ok=True)
    return seconds, sum(r["exit_code"] == 0 for r in rows)


def same_bytes(folders: list[Path]) -> tuple[int, int]:
    """(files identical in every folder, files in the first)."""
    names = sorted(p.name for p in folders[0].glob("*.usd*"))
    same = sum(all((f / n).is_file() and (f / n).read_bytes() == (folders[0] / n).read_bytes() for f in folders)
               for n in names)
    return same, len(names)


def stage_totals(reports: Path) -> dict[str, float]:
    totals = dict.fromkeys(STAGES, 0.0)
    for path in reports.glob("*.json"):
        for character in json.loads(path.read_text())["characters"]:
            for stage, seconds in character["timings"].items():
                totals[stage] = totals.get(stage, 0.0) + seconds
    return totals


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--assets", default=str(SHARED_ASSETS), help="folder of NAME.usda characters")
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--modes", nargs="+", default=["single", "j2", "dask"], choices=MODES)
    args = p.parse_args(argv)
    inputs = sorted(glob.glob(os.path.join(args.assets, "*.usda")))
    if not inputs:
        print(f"error: no *.usda in {args.assets}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="autorig-batch-") as scratch:
        root = Path(scratch)
        walls: dict[str, list[float]] = {m: [] for m in args.modes}
        rigged: dict[str, int] = {}
        reports = root / "reports"
        reports.mkdir()
        for run in range(args.runs):
            for mode in args.modes:
                folder = root / f"{mode}-{run}"
                wants_reports = run == 0 and mode != "single" and not any(reports.iterdir())
                seconds, rigged[mode] = run_mode(mode, inputs, folder, reports if wants_reports else None)
                walls[mode].append(seconds)
        print(f"{len(inputs)} characters from {args.assets}; {args.runs} run(s) of each mode; "
              f"{os.cpu_count()} cores")
        print(f"{'mode':8s} {'rigged':>7s} {'median s':>9s}  all runs")
        for mode in args.modes:
            runs = " ".join(f"{s:.1f}" for s in walls[mode])
            print(f"{mode:8s} {rigged[mode]:>7d} {statistics.median(walls[mode]):>9.1f}  {runs}")
        folders = sorted(f for f in root.iterdir() if f.is_dir() and f.name != "reports")
        same, total = same_bytes(folders)
        print(f"same bytes in all {len(folders)} output folders: {same} of {total} files")
        if any(reports.iterdir()):
            totals = stage_totals(reports)
            print("seconds per stage, summed over the characters: "
                  + ", ".join(f"{stage} {seconds:.1f}" for stage, seconds in totals.items()))
    return 0 if same == total else 1


if __name__ == "__main__":
    sys.exit(main())
