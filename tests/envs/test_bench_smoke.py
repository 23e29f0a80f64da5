"""Smoke runs of the env benchmarks at tiny sizes."""

from __future__ import annotations

import runpy

from tests.conftest import REPO


def _main(name: str):
    return runpy.run_path(str(REPO / "bench" / name))["main"]


def test_env_throughput_quick(capsys):
    results = _main("env_throughput.py")(["--quick"])
    assert len(results) == 4
    assert all(r["wall_steps_per_s"] > 0 and r["steps"] > 0 for r in results.values())
    assert "steps/s" in capsys.readouterr().out


def test_controller_bench_tiny(capsys):
    results = _main("controller.py")(["--episodes", "6"])
    five = results["directional, tolerance 5 cm"]["success_rate"]
    two = results["directional, tolerance 2 cm"]["success_rate"]
    assert 0.0 <= two <= five <= 1.0
    assert "episodes: 6" in capsys.readouterr().out
