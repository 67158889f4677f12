"""``usdautorig batch``: goes on past failures, says what happened to each file, exits with the worst
code, and writes the same bytes a single ``usdautorig IN OUT`` writes to the same path -- in this
process, on local worker processes, and through a Dask LocalCluster."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from usd_autorig import batch
from usd_autorig.pipeline import RigOptions

TIMEOUT = 600
SHARED_THREE = ("CesiumMan", "KayKit_Rogue", "Quaternius_Female_Casual")


def need_distributed():
    """dask.distributed, which the test extra installs: skipping the cluster test in CI would prove nothing."""
    try:
        import distributed
    except ImportError:
        message = "dask.distributed is not installed (pip install 'usd-autorig[cluster]')"
        if os.environ.get("CI"):
            pytest.fail(f"{message} (CI is set: the test extra must bring it)")
        pytest.skip(message)
    return distributed


def run_cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usd_autorig.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=TIMEOUT)


def copies(example: Path, directory: Path, names) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    out = []
    for name in names:
        shutil.copyfile(example, directory / f"{name}.usda")
        out.append(directory / f"{name}.usda")
    return out


def single_run_bytes(inputs, out_dir: Path) -> dict[str, bytes]:
    """What ``usdautorig IN OUT_DIR/NAME.usda`` writes, run by run, at the very paths the batch wrote."""
    got = {}
    for path in inputs:
        out = out_dir / f"{Path(path).stem}.usda"
        out.unlink()
        proc = run_cli(path, out)
        assert proc.returncode == 0, proc.stderr
        got[out.name] = out.read_bytes()
    return got


def assert_same_as_single_runs(inputs, out_dir: Path):
    batch_bytes = {p.name: p.read_bytes() for p in sorted(out_dir.glob("*.usda"))}
    assert set(batch_bytes) == {f"{Path(p).stem}.usda" for p in inputs}
    single = single_run_bytes(inputs, out_dir)
    for name, data in batch_bytes.items():
        assert data == single[name], f"{name}: the batch wrote other bytes than a single run"


@pytest.fixture()
def mixed(tmp_path, example_usda):
    """Two good characters, a broken file and a missing one."""
    good = copies(example_usda, tmp_path / "in", ["hero_a", "hero_b"])
    broken = tmp_path / "in" / "broken.usda"
    broken.write_text("#usda 1.0\ndef Mesh \"M\" {\n  point3f[] points = [(0,0,0), (1,0\n")
    missing = tmp_path / "in" / "missing.usda"
    out = tmp_path / "out"
    out.mkdir()
    return good, broken, missing, out


def test_batch_goes_on_past_failures_and_exits_with_the_worst_code(mixed, tmp_path):
    good, broken, missing, out = mixed
    reports = tmp_path / "reports"
    reports.mkdir()
    summary = tmp_path / "summary.csv"
    proc = run_cli("batch", good[0], broken, missing, good[1], "-o", out, "--report-dir", reports,
                   "--summary", summary)
    assert proc.returncode == 3, proc.stdout + proc.stderr  # rejected (3) outranks usage (2)
    rows = list(csv.DictReader(summary.open()))
    assert [Path(r["file"]).name for r in rows] == ["hero_a.usda", "broken.usda", "missing.usda", "hero_b.usda"]
    assert [r["result"] for r in rows] == ["rigged", "rejected", "usage", "rigged"]
    assert [int(r["exit_code"]) for r in rows] == [0, 3, 2, 0]
    assert "broken.usda" in rows[1]["reason"] and "no such file" in rows[2]["reason"]
    assert sorted(p.name for p in out.iterdir()) == ["hero_a.usda", "hero_b.usda"]  # nothing half-written
    # The table on stdout names every file and its result; each failure is one line on stderr.
    for name, result in (("hero_a.usda", "rigged"), ("broken.usda", "rejected"), ("missing.usda", "usage")):
        assert any(name in line and result in line for line in proc.stdout.splitlines()), proc.stdout
    assert len([line for line in proc.stderr.splitlines() if line.startswith("usdautorig batch:")]) == 2
    # Every file gets a report, the refused ones with their reason.
    broken_report = json.loads((reports / "broken.json").read_text())
    assert broken_report["result"] == "rejected" and broken_report["exit_code"] == 3
    assert "broken.usda" in broken_report["reason"] and broken_report["characters"] == []
    assert json.loads((reports / "hero_a.json").read_text())["result"] == "rigged"
    assert_same_as_single_runs(good, out)


def test_all_rigged_exits_zero_with_a_json_summary(tmp_path, example_usda):
    inputs = copies(example_usda, tmp_path / "in", ["one"])
    out = tmp_path / "out"
    out.mkdir()
    summary = tmp_path / "summary.json"
    proc = run_cli("batch", *inputs, "-o", out, "--summary", summary)
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(summary.read_text())
    assert [(r["result"], r["exit_code"], r["reason"]) for r in rows] == [("rigged", 0, "")]
    assert rows[0]["seconds"] > 0


def test_two_inputs_with_one_name_are_refused_before_any_work(tmp_path, example_usda):
    a = copies(example_usda, tmp_path / "a", ["hero"])[0]
    b = copies(example_usda, tmp_path / "b", ["hero"])[0]
    out = tmp_path / "out"
    out.mkdir()
    proc = run_cli("batch", a, b, "-o", out)
    assert proc.returncode == 2
    assert "same name" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert list(out.iterdir()) == []


def test_missing_output_directory_is_a_usage_error(tmp_path, example_usda):
    proc = run_cli("batch", example_usda, "-o", tmp_path / "nowhere")
    assert proc.returncode == 2 and "does not exist" in proc.stderr


def test_local_worker_processes_write_the_single_run_bytes(tmp_path, example_usda):
    inputs = copies(example_usda, tmp_path / "in", ["hero_a", "hero_b"])
    out = tmp_path / "out"
    out.mkdir()
    proc = run_cli("batch", *inputs, "-o", out, "-j", "2")
    assert proc.returncode == 0, proc.stderr
    assert_same_as_single_runs(inputs, out)


def test_dask_local_cluster_runs_the_same_jobs(mixed, tmp_path, capsys):
    distributed = need_distributed()
    good, broken, _, out = mixed
    summary = tmp_path / "summary.csv"
    # Threads in this process: starting worker processes costs more than the two jobs here.
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        code = batch.main([str(good[0]), str(broken), str(good[1]), "-o", str(out),
                           "--scheduler", cluster.scheduler_address, "--summary", str(summary)])
    assert code == 3
    rows = list(csv.DictReader(summary.open()))
    assert [r["result"] for r in rows] == ["rigged", "rejected", "rigged"]
    assert "2 of 3 rigged" in capsys.readouterr().out
    assert_same_as_single_runs(good, out)


def test_an_unreachable_scheduler_is_one_usage_line(tmp_path, example_usda, capsys):
    need_distributed()
    code = batch.main([str(example_usda), "-o", str(tmp_path), "--scheduler", "tcp://127.0.0.1:9"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot connect" in err[0]


def test_exit_code_is_the_worst_files():
    def row(code):
        return batch.Row("f", "o", batch.RESULTS[code], code, 0.0, None, "")

    assert batch.exit_code([row(0), row(0)]) == 0
    assert batch.exit_code([row(0), row(2), row(3)]) == 3
    assert batch.exit_code([row(3), row(4), row(2)]) == 4
    assert batch.exit_code([]) == 0


@pytest.mark.shared
def test_shared_characters_batch_as_single_runs(shared_assets, tmp_path):
    inputs = [shared_assets / f"{name}.usda" for name in SHARED_THREE]
    out = tmp_path / "out"
    out.mkdir()
    proc = run_cli("batch", *inputs, "-o", out)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert_same_as_single_runs(inputs, out)


def crash_on_poison(job):
    """A worker that dies on one file as a segfault would (no exception, no cleanup)."""
    if "poison" in job.input:
        os._exit(139)
    return batch.rig_job(job)


def test_a_worker_that_dies_fails_only_its_own_file(tmp_path, example_usda):
    inputs = copies(example_usda, tmp_path / "in", ["hero_a", "poison", "hero_b"])
    out = tmp_path / "out"
    out.mkdir()
    jobs = [batch.Job(input=str(p), output=str(out / p.name), options=RigOptions()) for p in inputs]
    rows = batch.run_local(jobs, 2, lambda row: None, work=crash_on_poison)
    assert [r.result for r in rows] == ["rigged", "failed", "rigged"]
    assert rows[1].exit_code == 4 and "worker process died" in rows[1].reason and "poison" in rows[1].reason
    assert sorted(p.name for p in out.iterdir()) == ["hero_a.usda", "hero_b.usda"]


def test_bad_arguments_are_one_usage_line(capsys, tmp_path):
    assert batch.main(["-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["usdautorig batch: error: the following arguments are required: IN (see usdautorig batch --help)"]
    assert batch.main(["x.usda", "-o", str(tmp_path), "-j", "0"]) == 2
    assert "needs at least one worker" in capsys.readouterr().err
    # A summary that could not be written at the end is refused before any work.
    assert batch.main(["x.usda", "-o", str(tmp_path), "--summary", str(tmp_path / "no" / "s.csv")]) == 2
    assert "--summary directory" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
