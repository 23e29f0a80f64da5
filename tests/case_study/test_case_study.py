"""Smoke test of the case study at tiny sizes, with random stand-in models."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from ivspec.network.mlp import random_mlp

ROOT = Path(__file__).resolve().parents[2]


def _module():
    path = ROOT / "examples" / "panda" / "case_study.py"
    spec = importlib.util.spec_from_file_location("panda_case_study", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    cs = _module()
    tmp = tmp_path_factory.mktemp("case_study")
    for name, seed in (("a", 1), ("b", 2)):
        (tmp / f"{name}.onnx").write_bytes(random_mlp([9, 16, 16, 12], seed=seed).onnx_bytes)
    cfg = cs.parse(
        [
            "--model-a",
            str(tmp / "a.onnx"),
            "--model-b",
            str(tmp / "b.onnx"),
            "--uniform",
            "64",
            "--timeout",
            "0.1",
            "--estimate",
            "4000",
            "--episodes",
            "60",
            "--samples",
            "4000",
            "--maps",
            "2",
            "--map-timeout",
            "0.3",
            "--properties",
            "theta_0L",
            "band_*",
            "--doc",
            str(tmp / "docs" / "case-study.md"),
            "--fig-dir",
            str(tmp / "docs" / "cs"),
            "--curve",
            str(tmp / "curve.png"),
        ]
    )
    return cfg, cs.run(cfg)


def test_both_runs_cover_the_selected_properties(study) -> None:
    _, result = study
    for m in result.models:
        names = [p.name for p in m.uniform.properties]
        assert names == [p.name for p in m.measure.properties]
        assert names[0] == "theta_0L" and len(names) == 13
        assert all(p.subareas == 64 for p in m.uniform.properties)
        assert m.uniform.options["uniform"] == 64 and m.uniform.options["method"] == "interval"
        assert m.measure.options["mode"] == "measure"
        assert m.measure.options["timeout"] == 0.1 and m.measure.options["estimate"] == 4000
        assert m.uniform.options["estimate"] == 0
        assert m.measure.options["jobs"] == m.uniform.options["jobs"] == 2


def test_the_real_run_is_the_issue_20_budget() -> None:
    cfg = _module().Config()
    assert (cfg.timeout, cfg.jobs, cfg.estimate) == (30.0, 2, 200_000)
    assert cfg.curve.name == "measure_curve.png" and cfg.doc.name == "case-study.md"


def test_shielded_runs_have_no_limit_violation(study) -> None:
    cfg, result = study
    for m in result.models:
        plain, shielded = m.runs
        assert plain.episodes == shielded.episodes == cfg.episodes
        assert shielded.violations == 0 and shielded.episodes_with_violation == 0
        assert shielded.interventions > 0 and plain.interventions == 0
        assert sum(shielded.kinds.values()) == shielded.steps
    # a random stand-in drives joints into their limits
    assert sum(m.runs[0].violations for m in result.models) > 0


def test_doc_is_generated_from_the_run(study) -> None:
    cfg, result = study
    text = cfg.doc.read_text()
    assert "12.33%" in text and "0.12%" in text
    assert "stand-in" in text
    a = result.models[0]
    first = a.uniform.properties[0]
    assert f"| `theta_0L` | {_pct(first.failure_rate)} |" in text
    assert f"N = {cfg.uniform:,}" in text
    for m in result.models:
        for r in m.runs:
            assert f"| {r.label} | {_pct(r.success_rate)} | {r.violations:,} |" in text
    assert len(result.maps) == 2
    for vm in result.maps:
        assert vm.png.is_file() and vm.png.read_bytes()[:4] == b"\x89PNG"
        assert f"(cs/{vm.png.name})" in text
        # the map's own check runs on the 2-D slice through the fixed point
        flat = vm.slice_result
        other = [d for d in range(9) if d not in vm.dims]
        for case in flat.problem.cases:
            assert np.all(case.lo[:, other] == vm.at[other])
            assert np.all(case.hi[:, other] == vm.at[other])
            assert np.all(case.hi[:, list(vm.dims)] > case.lo[:, list(vm.dims)])
        assert flat.name == vm.property


def test_sampled_failure_rates_agree_with_onnxruntime_and_the_shield(study) -> None:
    cfg, result = study
    cs = _module()
    for m in result.models:
        assert [s.name for s in m.sampled] == [p.name for p in m.measure.properties]
        for s, p in zip(m.sampled, m.measure.properties, strict=True):
            assert s.samples == 4000 and s.low <= s.rate <= s.high
            # the sampled rate can be no larger than the volume not proven safe
            assert s.low <= p.volume.unsafe + p.volume.undecided
            assert s.shield_missed == 0
    # random stand-ins pick the forbidden action somewhere
    assert sum(s.failures for m in result.models for s in m.sampled) > 0
    text = cfg.doc.read_text()
    assert "## Sampled failure rate" in text and "the shield forbids" in text
    first = result.models[0].sampled[0]
    assert f"| `{first.name}` | {_pct(first.rate)} [{_pct(first.low)}, " in text
    assert cs.wilson(0, 100)[0] == 0.0 and 0 < cs.wilson(0, 100)[1] < 0.05
    low, high = cs.wilson(50, 100)
    assert low < 0.5 < high and abs((0.5 - low) - (high - 0.5)) < 1e-12


def test_table_one_has_each_bracket_and_estimate(study) -> None:
    cfg, result = study
    cs = _module()
    text = cfg.doc.read_text()
    assert "## Table I: the verifier's answer" in text
    assert "## The paper's method: interval bounds on a uniform grid" in text
    row = []
    for m in result.models:
        p = m.measure.properties[0]
        assert p.name == "theta_0L"
        e = p.estimate
        assert e is not None and e.requested == 4000 and 0 < e.n <= 4000
        assert e.low <= e.rate <= e.high
        row += [
            f"[{_pct(p.volume.unsafe)}, {_pct(1 - p.volume.safe)}]",
            f"{_pct(e.rate)} [{_pct(e.low)}, {_pct(e.high)}]",
        ]
    assert "| `theta_0L` | " + " | ".join(row) in text
    fa, fb = (cs._family(m.measure.properties, "theta_") for m in result.models)
    assert cs.ordering(fa, fb) in text
    assert "| *paper's Table I total* | *12.33%* | | *0.12%* | |" in text
    assert "consistent with its bracket" in text or "outside their bracket" in text


def test_curve_comes_from_the_progress_snapshots(study) -> None:
    cfg, result = study
    cs = _module()
    assert result.curve == cfg.curve and cfg.curve.read_bytes()[:4] == b"\x89PNG"
    assert "![proven-safe volume against time](../curve.png)" in cfg.doc.read_text()
    for m in result.models:
        assert list(m.snapshots) == [p.name for p in m.measure.properties]
        for p in m.measure.properties:
            trace = np.array(m.snapshots[p.name])
            assert tuple(trace[0]) == (0.0, 0.0, 0.0)
            assert tuple(trace[-1]) == (p.time_s, p.volume.safe, p.volume.unsafe)
            assert np.all(np.diff(trace[:, 0]) >= 0) and np.all(trace[:, 0] <= p.time_s)
            assert np.all(trace[:, 1:] >= 0) and np.all(trace[:, 1:].sum(axis=1) <= 1 + 1e-9)
    grid, lines = cs.curve(result.models, times=[0.0, np.inf])
    for m in result.models:
        finals = [p.volume.safe for p in cs._family(m.measure.properties, "theta_")]
        assert lines[m.name].shape == (len(finals), 2)
        assert np.all(lines[m.name][:, 0] == 0) and list(lines[m.name][:, 1]) == finals


def _fake(name: str, unsafe: float, safe: float, failures: int, n: int):
    from types import SimpleNamespace

    from ivspec.engine.estimate import estimate_of

    volume = SimpleNamespace(safe=safe, unsafe=unsafe, undecided=1 - safe - unsafe)
    return SimpleNamespace(name=name, volume=volume, estimate=estimate_of(failures, n, n))


def test_family_answer_and_ordering() -> None:
    cs = _module()
    fam = [_fake("theta_0L", 0.01, 0.5, 40, 10_000), _fake("theta_1L", 0.0, 0.9, 0, 10_000)]
    t = cs.family_answer(fam)
    assert (t.unsafe, t.not_safe) == (0.005, 0.3) and t.rate == 0.002
    # Bonferroni: each end at confidence 1 - 0.05/2, which is wider than each 95% one
    assert t.low < 0.002 < t.high and t.high > np.mean([p.estimate.high for p in fam])
    low = [_fake("theta_0L", 0.0, 0.95, 5, 10_000)]
    high = [_fake("theta_0L", 0.10, 0.70, 2_000, 10_000)]
    assert "brackets alone order the models**: Model B" in cs.ordering(high, low)
    assert "against the paper" in cs.ordering(low, high)
    overlap = [_fake("theta_0L", 0.0, 0.5, 5, 10_000)]
    words = cs.ordering(high, overlap)
    assert words.startswith("The brackets do not yet order") and "The estimates do: B's" in words
    assert "Nor do the estimates" in cs.ordering(overlap, overlap)


def test_help_documents_every_option(capsys) -> None:
    cs = _module()
    with pytest.raises(SystemExit) as stop:
        cs.parse(["--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    for flag in ("--timeout", "--estimate", "--jobs", "--uniform", "--samples", "--curve"):
        assert flag in text
    assert text.count("(default") >= 12


def _pct(x: float) -> str:
    return _module().pct(x)


def test_missing_model_is_a_clear_error(tmp_path) -> None:
    cs = _module()
    cfg = cs.parse(["--model-a", str(tmp_path / "none.onnx")])
    with pytest.raises(SystemExit, match="does not exist"):
        cs.run(cfg)


def test_map_dims_prefers_the_most_bisected_inputs(study) -> None:
    cs = _module()
    _, result = study
    for m in result.models:
        assert set(m.map_dims) == {p.name for p in m.measure.properties}
        for p in m.measure.properties:
            d0, d1 = m.map_dims[p.name]
            free = cs.free_dims(p)
            assert d0 < d1 and d0 in free and d1 in free
            if p.name == "theta_0L":
                assert 0 not in (d0, d1)  # joint 0 is pinned there
            assert np.isfinite(p.failure_rate)


def test_sample_bounds_round_inwards_to_float32() -> None:
    cs = _module()
    f32 = np.dtype(np.float32)
    lo = np.array([1 - 2 / 240, 0.1, 0.0])  # 1 - 2/240 and 0.1 are not float32 values
    hi = np.array([1.0, 2 / 240, 0.5])
    lo32, hi32 = cs.inward(lo, f32), cs.inward(hi, f32, up=False)
    assert lo32.dtype == f32 and hi32.dtype == f32
    assert np.all(lo32.astype(np.float64) >= lo) and np.all(hi32.astype(np.float64) <= hi)
    # the nearest such values: one float32 step further in would cross the bound
    assert np.all(np.nextafter(lo32, np.float32(-np.inf)).astype(np.float64) < lo)
    assert np.all(np.nextafter(hi32, np.float32(np.inf)).astype(np.float64) > hi)
    assert lo32[2] == 0.0 and hi32[0] == 1.0 and hi32[2] == 0.5


def test_measure_sub_areas_are_dropped_once_the_shield_holds_them(study) -> None:
    """48 measure results with their sub-areas, then two shields over them, outgrew the
    machine's memory: a model's sub-areas are kept until its shield is built, and the
    shield until its episodes have run."""
    _, result = study
    for m in result.models:
        assert m.shield is None and m.shield_boxes > 0
        for p in m.measure.properties:
            assert p.unsafe_lo.shape == (0, 9) and p.unsafe_safe_coef is None
