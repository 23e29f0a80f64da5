"""Smoke run of bench/bounds_throughput.py at a tiny size."""

from __future__ import annotations

import runpy

from tests.conftest import REPO


def test_throughput_bench_runs_small(capsys):
    module = runpy.run_path(str(REPO / "bench" / "bounds_throughput.py"))
    module["main"](["--boxes", "3000", "--repeat", "1", "--jobs", "2"])
    out = capsys.readouterr().out
    assert "boxes/s" in out and "ratio:" in out
    assert "sound bounds contain the baseline's: True" in out
