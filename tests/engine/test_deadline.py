"""The timeout covers all of a property's engine work, however deep the network."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

import ivspec
from ivspec.engine import bisect as bs
from ivspec.engine.bounds import make_bounder
from ivspec.engine.result import Reason, Report, Verdict
from ivspec.network import mlp_network, random_mlp
from ivspec.problem import AtomRef, Case, Problem
from ivspec.report import report_dict, summary_line


def _deep(layers: int, width: int = 8, seed: int = 0):
    """Orthogonal weights: the values stay of order 1 through any depth."""
    rng = np.random.default_rng(seed)
    ws = [np.linalg.qr(rng.normal(size=(width, width)))[0] for _ in range(layers)]
    bs_ = [rng.normal(size=width) * 0.1 for _ in range(layers)]
    return mlp_network(ws + [np.ones((1, width))], bs_ + [np.zeros(1)])


def _problem(n_in: int, const: float) -> Problem:
    case = Case(
        np.zeros((1, n_in)), np.ones((1, n_in)), np.array([[-1.0]]), [const], [True], AtomRef(0)
    )
    return Problem(
        "deep",
        (case,),
        tuple(f"x{i}" for i in range(n_in)),
        ("y",),
        np.ones(n_in),
        np.zeros(n_in),
        np.ones(1),
        np.zeros(1),
    )


def test_a_bound_call_stops_at_its_deadline():
    net = random_mlp([4, 8, 8, 8, 1], seed=1)
    bounder = make_bounder(net, np.array([[1.0]]), np.array([0.0]))
    box = (np.zeros((3, 4)), np.ones((3, 4)))
    assert bounder.bound(*box).lower.shape == (3, 1)
    for method in ("symbolic", "interval"):
        bounder = make_bounder(net, np.array([[1.0]]), np.array([0.0]), method=method)
        bounder.deadline = time.perf_counter() - 1.0
        with pytest.raises(bs.DeadlinePassed):
            bounder.bound(*box)


class _StopsAfter:
    """A bounder that bounds nothing and passes its deadline on call ``calls``."""

    def __init__(self, calls: int) -> None:
        self.calls = calls

    def bound(self, lo, hi):
        self.calls -= 1
        if self.calls <= 0:
            raise bs.DeadlinePassed
        n = lo.shape[0]
        return bs_bounds(np.full((n, 1), -1.0), np.full((n, 1), 1.0), hi - lo)


def bs_bounds(lower, upper, influence):
    from ivspec.engine.bounds import AtomBounds

    return AtomBounds(lower, upper, influence)


@pytest.mark.parametrize("uniform", [False, True])
def test_boxes_of_a_call_past_the_deadline_stay_undecided(uniform):
    task = bs.CaseTask(
        0,
        _StopsAfter(3),
        AtomRef(0),
        np.array([True]),
        np.zeros((1, 2)),
        np.ones((1, 2)),
        np.ones(1),
    )
    if uniform:
        out = bs.uniform([task], n=64, timeout=60, batch=8, hooks=bs.Hooks())
    else:
        out = bs.bisect(
            [task],
            n_inputs=2,
            timeout=60,
            max_depth=20,
            max_subareas=10**6,
            batch=4,
            split_rule="width",
            decide=True,
            hooks=bs.Hooks(),
        )
    assert out.stop is Reason.TIMEOUT
    assert out.safe == 0.0 and out.undecided == pytest.approx(1.0)
    lo, hi, proven, _ = out.leaves.arrays(2)
    assert not proven.any()
    assert np.prod(hi - lo, axis=1).sum() == pytest.approx(1.0)  # the region, tiled


def test_deep_network_keeps_its_timeout():
    # 1,500 layers: one symbolic bound of one box walks ~10^6 layer steps (seconds);
    # before, neither the warm-up bound nor a running bound call counted or stopped
    net = _deep(1500)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = ivspec.check(net, _problem(8, 1e9), timeout=0.3)  # y < 1e9: holds
    wall = time.perf_counter() - start
    result = report.properties[0]
    assert result.verdict is Verdict.UNKNOWN and result.reason is Reason.TIMEOUT
    assert result.time_s < 0.3 + 2.0, result.time_s
    assert wall < 0.3 + 4.0, wall


def test_preparing_the_network_counts_against_the_timeout(monkeypatch):
    import ivspec.engine.bounds as bounds

    real = bounds.make_bounder

    def slow(*args, **kwargs):
        time.sleep(0.4)  # as building a bounder for a huge network does
        return real(*args, **kwargs)

    monkeypatch.setattr(bounds, "make_bounder", slow)
    net = random_mlp([3, 8, 1], seed=2)
    result = ivspec.check(net, _problem(3, 1e-6), timeout=0.2).properties[0]
    assert result.reason is Reason.TIMEOUT and result.time_s >= 0.4


def test_load_seconds_in_the_text_footer_and_the_json():
    net = random_mlp([3, 8, 1], seed=2)
    base = ivspec.check(net, _problem(3, 1e9), timeout=5)
    assert base.load_seconds is None
    assert "loaded" not in summary_line(base) and "load_seconds" not in report_dict(base)
    report = Report(base.properties, base.model_sha256, load_seconds=1.25)
    assert summary_line(report).endswith("; model loaded in 1.25s")
    assert report_dict(report)["load_seconds"] == 1.25


def test_kernels_are_loaded_before_the_clock_starts():
    # loading the numba kernels is the process's start-up: warm_kernels (called by verify
    # before a property's clock starts) takes every kernel's path, so no property compiles
    from ivspec.engine import fused, kernels, measure
    from ivspec.engine.bounds import warm_kernels

    dispatchers = {
        name: d
        for name in dir(kernels)
        if hasattr(d := getattr(kernels, name), "signatures")
        and d.targetoptions.get("inline") != "always"
    }  # inlined into the others
    if hasattr(fused._bound, "signatures"):  # the fused pass's entry (its helpers: inside)
        dispatchers["fused._bound"] = fused._bound
    if hasattr(measure._merge_siblings, "signatures"):  # measure mode's last step
        dispatchers["measure._merge_siblings"] = measure._merge_siblings
    if not dispatchers:
        pytest.skip("numba JIT disabled")
    warm_kernels()
    before = {name: len(d.signatures) for name, d in dispatchers.items()}
    assert all(before.values()), before
    net = random_mlp([3, 8, 8, 2], seed=3)
    for method in ("symbolic", "interval"):
        ivspec.check(net, _problem_2(), timeout=10, method=method)
    # a measure run stopped with halves never bounded: the siblings' merge runs
    ivspec.check(net, _problem_2(), mode="measure", max_subareas=64, batch=16, estimate=0)
    assert {name: len(d.signatures) for name, d in dispatchers.items()} == before


def _problem_2() -> Problem:
    case = Case(
        np.zeros((1, 3)), np.ones((1, 3)), np.array([[1.0, -1.0]]), [0.0], [True], AtomRef(0)
    )
    return Problem(
        "two",
        (case,),
        ("a", "b", "c"),
        ("u", "v"),
        np.ones(3),
        np.zeros(3),
        np.ones(2),
        np.zeros(2),
    )
