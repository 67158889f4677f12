"""``usdautorig batch IN... -o OUT_DIR``: rig many files, on local processes or a Dask cluster.

Each file is one job that runs exactly what ``usdautorig IN OUT`` runs (:func:`cli.run`), so OUT
holds the same bytes as a single run to the same path.  A failed file is recorded and the batch
goes on; the summary table (file, result, seconds, confidence, reason) ends the run and may be
written as CSV or JSON.  The exit code is the worst of the files' (4 our bug > 3 rejected > 2
usage), 0 only if every file was rigged.

Local workers are separate processes started by ``spawn``/``forkserver``: pxr holds threads and
locks that a forked child would inherit in an unknown state.  ``--scheduler ADDRESS`` submits the
same jobs to a Dask distributed scheduler; its workers need usd-autorig installed.
"""

from __future__ import annotations

import argparse
import csv
import json
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass

from .cli import _Parser, _check_side_output, add_rig_arguments, fit_line, rig_options, run
from .errors import AutoRigError, UsageError

EPILOG = """\
Each IN is rigged to OUT_DIR/NAME.EXT (NAME the input's file name without its extension; EXT the
input's, or --ext).  The batch exits 0 if every file was rigged, else with the worst per-file code:
4 if any file hit a bug of ours, else 3 if any was rejected, else 2 (a usage problem such as a
missing input).  Two inputs with the same NAME are a usage error before any work is done.
"""
SUMMARY_FIELDS = ("file", "output", "result", "exit_code", "seconds", "confidence", "reason")
RESULTS = {0: "rigged", 2: "usage", 3: "rejected", 4: "failed", 130: "interrupted"}


@dataclass(frozen=True)
class Job:
    """One file's work, picklable for a worker process or a Dask worker."""

    input: str
    output: str
    options: object  # pipeline.RigOptions
    flatten: bool = False
    replace: bool = False
    report: str | None = None
    preview: str | None = None


@dataclass
class Row:
    file: str
    output: str
    result: str
    exit_code: int
    seconds: float
    confidence: float | None
    reason: str


def rig_job(job: Job) -> Row:
    """Run one job; never raises for a bad file (the reason is in the row)."""
    outcome = run(job.input, job.output, job.options, flatten=job.flatten, replace=job.replace,
                  report=job.report, preview=job.preview)
    return Row(file=job.input, output=job.output, result=RESULTS.get(outcome.exit_code, "failed"),
               exit_code=outcome.exit_code, seconds=round(outcome.seconds, 3), confidence=outcome.confidence,
               reason=outcome.reason or "")


class _BatchParser(_Parser):
    def error(self, message):  # exit 2, one line, pointing at this subcommand's help
        raise UsageError(f"{message} (see usdautorig batch --help)")


def build_parser() -> argparse.ArgumentParser:
    p = _BatchParser(prog="usdautorig batch", description="Rig many humanoid USD characters; go on past failures.",
                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("inputs", metavar="IN", nargs="+", help="input stages")
    p.add_argument("-o", "--output-dir", required=True, metavar="OUT_DIR", help="directory for the rigged stages")
    p.add_argument("--ext", default=None, choices=(".usda", ".usdc", ".usd", ".usdz"),
                   help="output extension (default: the input's; .usdz inputs give .usda unless --flatten)")
    p.add_argument("-j", "--jobs", type=int, default=1, metavar="N", help="local worker processes (default 1)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="submit the jobs to this Dask distributed scheduler (tcp://host:8786) instead")
    p.add_argument("--report-dir", default=None, metavar="DIR", help="write NAME.json (--report) for every file")
    p.add_argument("--preview-dir", default=None, metavar="DIR", help="write NAME.png (--preview) for every rig")
    p.add_argument("--summary", default=None, metavar="FILE.csv|FILE.json", help="write the summary table")
    add_rig_arguments(p)
    return p


def plan(args) -> list[Job]:
    """The jobs, or a UsageError before any work: clashing names, missing directories."""
    for directory, what in ((args.output_dir, "-o"), (args.report_dir, "--report-dir"),
                            (args.preview_dir, "--preview-dir")):
        if directory is not None and not os.path.isdir(directory):
            raise UsageError(f"{directory}: {what} directory does not exist")
        if directory is not None and not os.access(directory, os.W_OK):
            raise UsageError(f"{directory}: {what} directory is not writable")
    if args.jobs < 1:
        raise UsageError(f"-j {args.jobs}: needs at least one worker")
    if args.summary is not None:
        ext = os.path.splitext(args.summary)[1].lower()
        if ext not in (".csv", ".json"):
            raise UsageError(f"{args.summary}: --summary must end in .csv or .json")
        _check_side_output(args.summary, "--summary", ext, args.inputs)
    options = rig_options(args)
    jobs, seen = [], {}
    for path in args.inputs:
        name, ext = os.path.splitext(os.path.basename(path))
        ext = args.ext or (".usda" if ext.lower() == ".usdz" and not args.flatten else ext.lower() or ".usda")
        if name in seen:
            raise UsageError(f"{path}: has the same name as {seen[name]}: both would be written to "
                             f"{os.path.join(args.output_dir, name + ext)}")
        seen[name] = path
        jobs.append(Job(input=path, output=os.path.join(args.output_dir, name + ext), options=options,
                        flatten=args.flatten, replace=args.replace,
                        report=os.path.join(args.report_dir, name + ".json") if args.report_dir else None,
                        preview=os.path.join(args.preview_dir, name + ".png") if args.preview_dir else None))
    return jobs


def run_local(jobs: list[Job], workers: int, progress, work=None) -> list[Row]:
    """``work`` (default :func:`rig_job`) is what each worker runs on a job: tests pass one that crashes."""
    work = work or rig_job
    if workers == 1:  # no process to start: the same call, in this process
        rows = []
        for job in jobs:
            rows.append(work(job))
            progress(rows[-1])
        return rows
    rows: dict[int, Row] = {}
    lost = _pool_run(jobs, range(len(jobs)), workers, work, rows, progress)
    # A worker that died (a crash in a native library, the OOM killer) broke the pool and took every
    # job then queued with it: each of those runs again alone, so only the file that kills its worker
    # fails, and says so.
    for k in lost:
        if _pool_run(jobs, [k], 1, work, rows, progress):
            rows[k] = _lost(jobs[k], "the worker process died while rigging it (a crash, or out of memory)")
            progress(rows[k])
    return [rows[k] for k in range(len(jobs))]


def _pool_run(jobs, indices, workers, work, rows, progress) -> list[int]:
    """Run ``jobs[k]`` for k in ``indices`` on a fresh process pool; return the ks a dead worker lost."""
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    lost = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(method)) as pool:
        futures = {pool.submit(work, jobs[k]): k for k in indices}
        for future in as_completed(futures):
            k = futures[future]
            try:
                rows[k] = future.result()
            except BrokenProcessPool:
                lost.append(k)
                continue
            progress(rows[k])
    return sorted(lost)


def run_dask(jobs: list[Job], address: str, progress) -> list[Row]:
    try:
        from distributed import Client, as_completed as dask_completed
    except ImportError:
        raise UsageError("--scheduler needs dask.distributed: pip install 'usd-autorig[cluster]'") from None
    try:
        client = Client(address, timeout="30s")
    except (OSError, TimeoutError) as exc:
        raise UsageError(f"--scheduler {address}: cannot connect: {exc}") from None
    rows: dict[int, Row] = {}
    try:
        # pure=False: the same file rigged twice is two jobs (OUT may have been removed meanwhile).
        futures = client.map(rig_job, jobs, pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        for future in dask_completed(futures):
            k = index[future.key]
            try:
                rows[k] = future.result()
            except Exception as exc:  # a worker lost, or the job could not be unpickled there
                rows[k] = _lost(jobs[k], f"the cluster lost the job: {type(exc).__name__}: {exc}")
            progress(rows[k])
    finally:
        client.close()
    return [rows[k] for k in range(len(jobs))]


def _lost(job: Job, why: str) -> Row:
    return Row(file=job.input, output=job.output, result="failed", exit_code=4, seconds=0.0, confidence=None,
               reason=f"{job.input}: {why}")


def exit_code(rows: list[Row]) -> int:
    return max((r.exit_code for r in rows), default=0)


def format_table(rows: list[Row]) -> str:
    header = ("file", "result", "seconds", "confidence", "reason")
    body = [(os.path.basename(r.file), r.result, f"{r.seconds:.2f}",
             "" if r.confidence is None else f"{r.confidence:.2f}", fit_line(r.reason, 120)) for r in rows]
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths)).rstrip()]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.ljust(w) for c, w in zip(b, widths)).rstrip() for b in body]
    return "\n".join(lines)


def write_summary(path: str, rows: list[Row]) -> None:
    from .write import atomic_output

    with atomic_output(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
        if path.lower().endswith(".json"):
            json.dump([asdict(r) for r in rows], f, indent=1)
            f.write("\n")
        else:
            writer = csv.DictWriter(f, fieldnames=SUMMARY_FIELDS)
            writer.writeheader()
            writer.writerows(asdict(r) for r in rows)


def main(argv) -> int:
    start = time.perf_counter()
    try:
        args = build_parser().parse_args(argv)
        jobs = plan(args)
        from tqdm import tqdm

        # disable=None: quiet when stderr is not a terminal (a batch log stays clean).
        bar = tqdm(total=len(jobs), unit="file", file=sys.stderr, disable=None, dynamic_ncols=True)

        def progress(row: Row):
            bar.set_postfix_str(f"{os.path.basename(row.file)}: {row.result}", refresh=False)
            bar.update(1)

        try:
            if args.scheduler:
                rows = run_dask(jobs, args.scheduler, progress)
            else:
                rows = run_local(jobs, args.jobs, progress)
        finally:
            bar.close()
        if args.summary:
            write_summary(args.summary, rows)
    except AutoRigError as exc:
        print(fit_line(f"usdautorig batch: error: {exc}"), file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("usdautorig batch: interrupted; files already rigged are whole, no other was written", file=sys.stderr)
        return 130
    print(format_table(rows))
    rigged = sum(r.exit_code == 0 for r in rows)
    wall = time.perf_counter() - start
    print(f"usdautorig batch: {rigged} of {len(rows)} rigged, {len(rows) - rigged} failed; "
          f"{wall:.1f} s wall, {sum(r.seconds for r in rows):.1f} s of rigging")
    for r in rows:
        if r.exit_code:
            print(fit_line(f"usdautorig batch: {r.reason}"), file=sys.stderr)
    return exit_code(rows)
