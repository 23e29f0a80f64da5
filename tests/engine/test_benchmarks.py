"""A fast subset of the shared VNN-COMP instances, decided correctly (bench/ runs them all)."""

from __future__ import annotations

import csv
import sys

import pytest

from ivspec.api import check
from ivspec.engine.result import Verdict
from tests.conftest import require_shared

RL = [
    "cartpole_case_unsafe_0",  # unsat
    "cartpole_case_safe_14",  # unsat
    "cartpole_case_unsafe_36",  # sat
    "lunarlander_case_safe_80",  # unsat
    "lunarlander_case_unsafe_54",  # unsat
    "lunarlander_case_unsafe_28",  # sat
]
ACAS = [
    ("1_7", "3"),
    ("1_9", "4"),
    ("2_1", "2"),
    ("5_8", "2"),  # sat: found by the search
    ("2_7", "3"),
    ("3_3", "4"),
    ("4_6", "4"),  # unsat: proven in a few sub-areas
]


def _truth(family: str) -> dict[str, tuple[str, str]]:
    folder = require_shared("benchmarks", family)
    out = {}
    with open(folder / "ground_truth.csv", newline="") as fh:
        for rec in csv.DictReader(fh):
            key = (
                f"{rec['net']}/{rec['prop']}"
                if "net" in rec
                else rec["vnnlib"].rsplit("/", 1)[-1].removesuffix(".vnnlib")
            )
            out[key] = (str(folder / rec["onnx"]), str(folder / rec["vnnlib"]), rec["expected"])
    return out


def _decide(onnx: str, vnnlib: str, expected: str, timeout: float) -> None:
    report = check(onnx, vnnlib, timeout=timeout)
    (result,) = report.properties
    want = Verdict.VIOLATED if expected == "sat" else Verdict.VERIFIED
    assert result.verdict is want, (vnnlib, result.verdict, result.reason)
    if want is Verdict.VIOLATED:
        ce = result.counterexamples[0]
        assert not result.problem.cases[ce.case].holds(ce.output[None])[0]


@pytest.mark.parametrize("name", RL)
def test_rl_instances(name):
    onnx, vnnlib, expected = _truth("rl")[name]
    _decide(onnx, vnnlib, expected, timeout=30)


@pytest.mark.parametrize(("net", "prop"), ACAS)
def test_acasxu_instances(net, prop):
    onnx, vnnlib, expected = _truth("acasxu")[f"{net}/{prop}"]
    _decide(onnx, vnnlib, expected, timeout=30)


def _bench(name: str):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "bench" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_benchmark_script_smoke():
    require_shared("benchmarks", "rl")
    bench = _bench("engine_benchmarks")
    lines = []
    rows = bench.run("rl", "interval", 1, 10.0, r"cartpole_case_safe_14$", lines.append)
    assert len(rows) == 1 and rows[0].outcome == "ok" and lines
    assert "| interval | rl | 1 | 1 |" in bench.totals(rows, "interval")[0]


def test_scaling_script_smoke(tmp_path, monkeypatch):
    scaling = _bench("scaling")
    monkeypatch.setattr(scaling, "SHAPES", [("1x8", [8]), ("2x8", [8, 8])])
    rows = scaling.measure({"interval": 64, "symbolic": 16}, 1, ["interval", "symbolic"])
    assert len(rows) == 4 and all(per > 0 and n > 0 for _, _, per, n in rows)
    scaling.plot(rows, tmp_path / "s.png")
    assert (tmp_path / "s.png").stat().st_size > 0
