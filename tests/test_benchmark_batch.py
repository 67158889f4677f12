"""benchmarks/batch.py: the modes it times write the same bytes, and it says so (or says they differ)."""

from __future__ import annotations

import shutil

from benchmarks import batch as B


def test_benchmark_runs_two_modes_and_finds_the_same_bytes(tmp_path, example_usda, capsys):
    assets = tmp_path / "assets"
    assets.mkdir()
    shutil.copyfile(example_usda, assets / "hero.usda")
    assert B.main(["--assets", str(assets), "--runs", "1", "--modes", "single", "j1"]) == 0
    out = capsys.readouterr().out
    assert "same bytes in all 2 output folders: 1 of 1 files" in out
    assert "seconds per stage" in out and "slices and joints" in out
    lines = {line.split()[0]: line.split() for line in out.splitlines() if line.startswith(("single", "j1"))}
    assert lines["single"][1] == "1" and lines["j1"][1] == "1"  # rigged


def test_same_bytes_counts_a_difference(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    (a / "x.usda").write_text("one")
    (b / "x.usda").write_text("one")
    (a / "y.usda").write_text("two")
    (b / "y.usda").write_text("other")
    assert B.same_bytes([a, b]) == (1, 2)
