"""``ivspec.iter_check``, the stream ``ivspec check`` renders: results as properties end,
and what an interrupted run records for the properties it stopped in or before."""

from __future__ import annotations

import json
import signal

import numpy as np
import pytest

import ivspec
from ivspec.cli import ExitCode
from ivspec.engine.result import Reason, Verdict
from ivspec.engine.verify import interrupted_result
from ivspec.lang import open_problems
from ivspec.network import load_network

NAMES = ["far_left_pushes_right", "far_right_pushes_left", "never_left_when_left", "centred_stays"]


def _outcome(result) -> dict:
    """What a result records of its property, its time aside."""
    return {
        "name": result.name,
        "verdict": result.verdict,
        "reason": result.reason,
        "volume": result.volume,
        "failure_rate": result.failure_rate,
        "subareas": result.subareas,
        "counterexamples": len(result.counterexamples),
        "tolerated": result.tolerated,
        "lo": result.unsafe_lo.tolist(),
        "hi": result.unsafe_hi.tolist(),
        "proven": result.unsafe_proven.tolist(),
        "case": result.unsafe_case.tolist(),
    }


def test_the_stream_yields_each_result_as_its_property_ends(model, props):
    seen = []

    def progress(p):
        seen.append(p.property)

    stream = ivspec.iter_check(model, props, progress=progress)
    first = next(stream)
    assert first.name == NAMES[0] and first.ran
    assert set(seen) <= {NAMES[0]}, "the later properties have not started"
    rest = list(stream)
    assert [r.name for r in rest] == NAMES[1:]
    report = ivspec.check(model, props)
    assert [_outcome(r) for r in report.properties] == [_outcome(r) for r in [first, *rest]]


def test_loading_errors_come_from_the_call_not_the_first_result(model, props, tmp_path):
    with pytest.raises(ivspec.SpecError, match="no such file"):
        ivspec.iter_check(model, tmp_path / "nowhere.ivs")
    with pytest.raises(ivspec.IvspecError) as info:
        ivspec.iter_check(model, props, properties=["nothing_*"])
    assert info.value.diagnostics[0].code == "E903"


def test_property_patterns_select_what_runs(model, props):
    names = [
        r.name
        for r in ivspec.iter_check(model, props, timeout=5, properties=["far_*", "centred_stays"])
    ]
    assert names == [NAMES[0], NAMES[1], NAMES[3]]


def test_stop_before_a_property_leaves_it_and_the_rest_not_run(model, props):
    asked = []

    def stop() -> bool:
        asked.append(True)
        return len(asked) > 1  # the first property runs, then the run is stopped

    results = list(ivspec.iter_check(model, props, stop=stop))
    assert [r.ran for r in results] == [True, False, False, False]
    assert results[0].verdict is Verdict.VERIFIED
    for result in results[1:]:
        assert result.verdict is Verdict.UNKNOWN and result.reason is Reason.INTERRUPTED
        assert result.failure_rate == 1.0 and result.subareas == 0


def test_an_interrupt_in_the_engine_and_before_the_property_record_the_same(
    model, props, monkeypatch
):
    """Stopped during its first search or never reached, a property records the same: its
    whole region undecided, its root boxes the unproven areas (they cover the failure
    rate 1, so a shield built from either report agrees)."""
    never_reached = list(ivspec.iter_check(model, props, stop=lambda: True))

    def ctrl_c(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("ivspec.engine.falsify.Falsifier.search_boxes", ctrl_c)
    stopped_inside = list(ivspec.iter_check(model, props))
    assert stopped_inside[0].ran and not any(r.ran for r in never_reached)
    assert stopped_inside[0].reason is Reason.INTERRUPTED and stopped_inside[0].time_s > 0
    assert [_outcome(r) for r in stopped_inside] == [_outcome(r) for r in never_reached]
    net = load_network(model)
    for result, problem in zip(
        never_reached, open_problems(props, net.n_inputs, net.n_outputs), strict=True
    ):
        assert _outcome(result) == _outcome(interrupted_result(problem))
        boxes = np.concatenate([c.lo for c in problem.cases])
        assert np.array_equal(result.unsafe_lo, boxes) and not result.unsafe_proven.any()


def test_ctrl_c_between_properties_lists_the_rest_not_run(cli, monkeypatch, model, props, tmp_path):
    """Ctrl-C while a property's result line is shown: that property keeps its verdict, the
    later ones are not run, and their areas (the whole region) are in the .npz."""
    from ivspec.cli.progress import ProgressRenderer

    original = ProgressRenderer.done

    def ctrl_c_after_the_first(self, result, index, total):
        original(self, result, index, total)
        if index == 0:
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(ProgressRenderer, "done", ctrl_c_after_the_first)
    json_path, npz = tmp_path / "r.json", tmp_path / "a.npz"
    call = cli("check", model, props, "--json", json_path, "--unsafe-areas", npz)
    assert call.code == ExitCode.UNKNOWN, call.err
    assert "1 verified, 0 violated, 3 unknown (3 not run)" in call.out
    data = json.loads(json_path.read_text())
    assert data["summary"]["not_run"] == NAMES[1:]
    assert [p["verdict"] for p in data["properties"]] == ["verified"] + ["unknown"] * 3
    areas = np.load(npz)
    net = load_network(model)
    problems = open_problems(props, net.n_inputs, net.n_outputs)
    for k, problem in enumerate(problems[1:], start=1):
        mine = areas["property"] == k
        assert mine.sum() == sum(c.lo.shape[0] for c in problem.cases)
        assert not areas["proven"][mine].any()
