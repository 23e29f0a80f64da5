"""Smoke run of bench/activation_throughput.py at a tiny size."""

from __future__ import annotations

import runpy

from tests.conftest import REPO


def test_activation_bench_runs_small(capsys):
    module = runpy.run_path(str(REPO / "bench" / "activation_throughput.py"))
    assert module["main"](["--boxes", "512", "--symbolic-boxes", "128", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    assert "| `interval` |" in out and "| `symbolic` |" in out and "Tanh / ReLU" in out
