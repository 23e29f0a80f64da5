"""The measuring loop: partial credit never beyond the truth, a bracket that always adds up.

The bounder here is a stand-in with linear functions (a network with no hidden layer is
linear, so its atoms are, up to onnxruntime's float32 rounding, which a generous margin
covers); the truth is dense sampling through onnxruntime, with a binomial tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

import ivspec
from ivspec.engine import bisect as bs
from ivspec.engine.measure import children, eligible, measure, unsplit
from ivspec.engine.result import Reason
from ivspec.network import random_mlp
from ivspec.problem import And, AtomRef, Case, Measure, Or, Problem


@dataclass(frozen=True, eq=False)
class Linear:
    lower_coef: np.ndarray
    lower_const: np.ndarray
    upper_coef: np.ndarray
    upper_const: np.ndarray


@dataclass(frozen=True, eq=False)
class Bounds:
    lower: np.ndarray
    upper: np.ndarray
    influence: np.ndarray
    linear: Linear | None


class LinearNetBounder:
    """Sound linear bounds of the atoms of a network with no hidden layer."""

    def __init__(self, network, coeffs, consts, with_linear=True, interrupt_at=None):
        (layer,) = network.layers
        self.coef = coeffs @ layer.weight  # (m, n)
        self.const = coeffs @ layer.bias + consts
        self.abs_c = np.abs(coeffs)
        self.w, self.b = np.abs(layer.weight), np.abs(layer.bias)
        self.with_linear = with_linear
        self.calls, self.interrupt_at = 0, interrupt_at
        self.deadline = None

    def bound(self, lo, hi, linear=False, whole_interval=True):
        self.calls += 1
        if self.calls == self.interrupt_at:
            raise KeyboardInterrupt
        big = np.maximum(np.abs(lo), np.abs(hi))  # (B, n)
        # float32 input rounding and onnxruntime's sums: far below 1e-5 of the magnitudes
        eps = 1e-5 * ((big @ self.w.T + self.b) @ self.abs_c.T) + 1e-30  # (B, m)
        const = self.const[None] - eps
        coef = np.broadcast_to(self.coef, (lo.shape[0], *self.coef.shape))
        spread = np.abs(coef) * (hi - lo)[:, None, :]
        mid = (0.5 * lo + 0.5 * hi) @ self.coef.T
        lower = mid + const - 0.5 * spread.sum(axis=2) - 1e-9 * (1 + np.abs(mid))
        upper = mid + self.const[None] + eps + 0.5 * spread.sum(axis=2) + 1e-9 * (1 + np.abs(mid))
        fn = Linear(coef, const, coef, self.const[None] + eps) if linear else None
        return Bounds(lower, upper, spread.sum(axis=1), fn if self.with_linear else None)


FORMULAS = {
    "atom": AtomRef(0),
    "or": Or((AtomRef(0), AtomRef(1))),
    "and": And((AtomRef(0), AtomRef(1))),
    "or of and": Or((And((AtomRef(0), AtomRef(1))), AtomRef(2))),
}


def _setup(seed, formula, **bounder):
    net = random_mlp([3, 3], seed=seed)
    rng = np.random.default_rng(seed)
    coeffs = rng.normal(size=(3, 3))
    consts = rng.normal(size=3) * 0.3
    lo, hi = -np.ones((1, 3)), np.ones((1, 3))
    case = Case(lo, hi, coeffs, consts, np.array([True, False, True]), formula)
    b = LinearNetBounder(net, coeffs, consts, **bounder)
    task = bs.CaseTask(0, b, formula, case.strict, lo, hi, np.ones(1))
    return net, case, task


def _run(task, hooks=None, **kw):
    args = dict(n_inputs=3, timeout=60.0, max_depth=30, max_subareas=400, batch=16)
    args.update(kw)
    return measure([task], split_rule="influence", hooks=hooks or bs.Hooks(), **args)


def _sampled_safe(net, case, points=200_000, seed=0):
    x = np.random.default_rng(seed).uniform(case.lo[0], case.hi[0], (points, 3))
    y = net.run_onnx(x.astype(np.float32).astype(np.float64))
    return float(case.holds(y).mean()), points


def _tolerance(p, n):
    """Five binomial standard deviations (at least that of one point): a false alarm
    about once in 3 million runs."""
    return 5.0 * math.sqrt(max(p * (1 - p), 1.0 / n) / n)


@pytest.mark.parametrize("shape", list(FORMULAS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_credit_never_exceeds_the_sampled_truth(shape, seed):
    net, case, task = _setup(seed, FORMULAS[shape])
    out = _run(task)
    p, n = _sampled_safe(net, case)
    tol = _tolerance(p, n)
    assert out.safe <= p + tol
    assert out.unsafe <= (1 - p) + tol


def test_partial_credit_adds_to_whole_boxes():
    _, _, with_fn = _setup(0, FORMULAS["or"])
    _, _, without = _setup(0, FORMULAS["or"], with_linear=False)
    a, b = _run(with_fn, max_subareas=200), _run(without, max_subareas=200)
    assert a.safe + a.unsafe > b.safe + b.unsafe + 0.05


def test_deterministic():
    outs = [_run(_setup(3, FORMULAS["or of and"])[2]) for _ in range(2)]
    assert outs[0].safe == outs[1].safe and outs[0].unsafe == outs[1].unsafe
    for x, y in zip(outs[0].leaves.arrays(3), outs[1].leaves.arrays(3), strict=True):
        assert np.array_equal(x, y)


def _covers(out, case):
    """The sub-areas not proven safe weigh at least the failure volume (unsafe + undecided)."""
    lo, hi, _, _ = out.leaves.arrays(3)
    weight = Measure.of_region([(case.lo, case.hi)])
    covered = float(weight.volumes(lo, hi).sum() / weight.total)
    return covered >= out.unsafe + out.undecided - 1e-12


class StopAfter(bs.Hooks):
    def __init__(self, calls):
        self.calls = calls

    def keep_going(self, outcome, elapsed):
        self.calls -= 1
        return self.calls > 0


@pytest.mark.parametrize("how", ["progress", "timeout", "ctrl-c", "budget", "done"])
def test_stopped_runs_report_a_consistent_bracket(how):
    _, case, task = _setup(4, FORMULAS["or"], interrupt_at=5 if how == "ctrl-c" else None)
    kw = {"max_subareas": 10**6, "max_depth": 12}
    hooks = StopAfter(4) if how == "progress" else None
    if how == "timeout":
        kw["timeout"] = 1e-9
    if how == "budget":
        kw["max_subareas"] = 40
    out = _run(task, hooks, **{**kw, **({"max_depth": 5} if how == "done" else {})})
    expected = {
        "progress": Reason.INTERRUPTED,
        "timeout": Reason.TIMEOUT,
        "ctrl-c": Reason.INTERRUPTED,
        "budget": Reason.BUDGET,
        "done": None,
    }[how]
    assert out.stop is expected
    assert 0 <= out.safe and 0 <= out.unsafe and out.safe + out.unsafe <= 1 + 1e-12
    assert _covers(out, case)


def test_eligible_atoms_by_formula_shape():
    t, u, f = bs.TRUE, bs.UNKNOWN, bs.FALSE
    atoms = np.array([[u, t, u], [u, u, u], [u, f, f]], dtype=np.int8)
    both = And((AtomRef(0), AtomRef(1)))
    # safe: under And an atom counts only where its sibling is proven TRUE
    assert eligible(both, atoms, t).tolist() == [
        [True, False, False],
        [False, False, False],
        [False, False, False],
    ]
    either = Or((AtomRef(0), AtomRef(2)))
    assert eligible(either, atoms, t)[:, [0, 2]].all()
    # unsafe: the dual (under Or an atom counts where its siblings are proven FALSE)
    assert eligible(either, atoms, f).tolist() == [
        [False, False, False],
        [False, False, False],
        [True, False, False],
    ]
    assert eligible(both, atoms, f)[:, [0, 1]].all()


def test_measure_mode_through_check(monkeypatch):
    """verify routes measure mode to the loop; the result's areas cover its failure rate."""
    from ivspec.engine import bounds

    net, case, _ = _setup(5, FORMULAS["or"])
    problem = Problem.unscaled("p", (case,))
    monkeypatch.setattr(
        bounds, "make_bounder", lambda network, c, d, **kw: LinearNetBounder(network, c, d)
    )
    seen = []
    r = ivspec.check(
        net, problem, mode="measure", max_subareas=300, batch=16, progress=seen.append
    ).properties[0]
    v = r.volume
    assert seen and all(0 <= s.unsafe <= s.decided <= 1 for s in seen)
    covered = Measure.of_problem(problem).volumes(r.unsafe_lo, r.unsafe_hi).sum() / 8.0
    assert covered >= r.failure_rate - 1e-9
    p, n = _sampled_safe(net, case)
    assert v.safe <= p + _tolerance(p, n) and v.unsafe <= 1 - p + _tolerance(p, n)


def test_progress_shows_the_bracket():
    from ivspec.cli.progress import describe
    from ivspec.engine.result import Progress

    p = Progress("p", 0, 1, 100, decided=0.5, counterexamples=0, elapsed_s=1, budget_s=9)
    assert "50.0% decided" in describe(p)
    q = Progress("p", 0, 1, 100, 0.5, 0, 1, 9, unsafe=0.125)
    assert "37.5% safe  12.5% unsafe  50.0% undecided" in describe(q)


@pytest.mark.parametrize(
    ("seed", "shape"),
    [(2, "or"), (8, "or"), (4, "and"), (5, "and"), (0, "or of and"), (1, "atom")],
)
def test_real_bounder_credit_never_exceeds_the_sampled_truth(seed, shape):
    """The symbolic bounder's linear functions on small ReLU nets, end to end (instances
    where neither safe nor unsafe volume is all of the box)."""
    net = random_mlp([3, 8, 8, 3], seed=seed)
    rng = np.random.default_rng(seed)
    formula = FORMULAS[shape]
    case = Case(
        -np.ones((1, 3)), np.ones((1, 3)), rng.normal(size=(3, 3)), rng.normal(size=3) * 0.3,
        np.array([True, False, True]), formula,
    )  # fmt: skip
    problem = Problem.unscaled("p", (case,))
    r = ivspec.check(net, problem, mode="measure", max_subareas=1500, batch=64, estimate=0)
    v = r.properties[0].volume
    p, n = _sampled_safe(net, case)
    assert v.safe <= p + _tolerance(p, n) and v.unsafe <= 1 - p + _tolerance(p, n)
    assert v.safe > 0.04 and v.unsafe > 0.02  # both were credited: the test can fail


def test_split_scores_add_the_relaxations_looseness_to_the_gap():
    """The gap's and the looseness's shares, each normalised on a box; a bounder without
    looseness (the stand-in here) leaves the gap as it is."""
    from ivspec.engine.measure import split_scores

    rows = np.array([True, True])
    atoms = np.zeros((2, 1), dtype=np.int8)
    lo, hi = np.zeros((2, 2)), np.ones((2, 2))
    hidden = (np.full((2, 3), -1.0), np.ones((2, 3)))
    gap = np.array([[3.0, 1.0], [0.0, 0.0]])

    @dataclass
    class WithHidden:
        influence: np.ndarray
        hidden: tuple

    bounds = WithHidden(gap, hidden)

    class Loose:
        def relaxation_influence(self, lo, hi, hidden):
            return np.array([[0.0, 2.0], [1.0, 1.0]])

    got = split_scores(Loose(), bounds, atoms, rows, lo, hi)
    assert np.allclose(got, [[0.75, 1.25], [0.5, 0.5]])
    assert np.array_equal(split_scores(object(), bounds, atoms, rows, lo, hi), bounds.influence)


def test_leaves_keep_the_halfspaces_they_are_given():
    leaves = bs.Leaves()
    box = np.zeros((2, 3)), np.ones((2, 3))
    leaves.add(*box, True, 0)
    assert leaves.halfspaces(3) is None
    coef, const = np.arange(6.0).reshape(2, 3), np.array([0.5, -np.inf])
    leaves.add(*box, False, 1, coef, const)
    leaves.add(*box, False, 1, np.zeros((2, 3)), np.full(2, -np.inf))
    got_coef, got_const = leaves.halfspaces(3)
    assert got_const.tolist() == [-np.inf, -np.inf, 0.5, -np.inf, -np.inf, -np.inf]
    assert np.array_equal(got_coef[2:4], coef) and not got_coef[[0, 1, 4, 5]].any()
    assert got_coef.shape == (6, 3) and leaves.arrays(3)[0].shape == (6, 3)
    with pytest.raises(ValueError, match="proven unsafe"):
        leaves.add(*box, True, 0, coef, const)


@pytest.mark.parametrize(("seed", "shape"), [(2, "or"), (8, "or"), (0, "or of and")])
def test_undecided_leaves_carry_their_best_safe_halfspace(seed, shape):
    """Measure mode records, with each partly credited undecided sub-area, the halfspace
    it was credited by: onnxruntime finds the property holding wherever it is positive."""
    net = random_mlp([3, 8, 8, 3], seed=seed)
    rng = np.random.default_rng(seed)
    case = Case(
        -np.ones((1, 3)), np.ones((1, 3)), rng.normal(size=(3, 3)), rng.normal(size=3) * 0.3,
        np.array([True, False, True]), FORMULAS[shape],
    )  # fmt: skip
    problem = Problem.unscaled("p", (case,))
    r = ivspec.check(net, problem, mode="measure", max_subareas=400, batch=64, estimate=0)
    r = r.properties[0]
    coef, const = r.unsafe_safe_coef, r.unsafe_safe_const
    has = np.isfinite(const)
    assert has.sum() >= 10 and not (has & r.unsafe_proven).any()
    assert not coef[~has].any() and np.isneginf(const[~has]).all()
    positive = 0
    for i in np.flatnonzero(has)[:60]:
        x = rng.uniform(r.unsafe_lo[i], r.unsafe_hi[i], (4000, 3))
        x = np.clip(x.astype(np.float32), r.unsafe_lo[i], r.unsafe_hi[i])  # float32, in the box
        value = x @ coef[i] + const[i]
        inside = value > 1e-9 * (np.abs(x) @ np.abs(coef[i]) + abs(const[i]))
        if inside.any():
            positive += 1
            assert case.holds(net.run_onnx(x[inside])).all()
    assert positive >= 0.9 * min(60, has.sum())  # credited: the halfspace meets the box


def test_decide_and_uniform_leaves_carry_no_halfspace():
    net, case, _ = _setup(2, FORMULAS["or"])
    problem = Problem.unscaled("p", (case,))
    for options in (dict(mode="decide", max_subareas=300), dict(uniform=64)):
        r = ivspec.check(net, problem, estimate=0, **options).properties[0]
        assert r.unsafe_safe_coef is None and r.unsafe_safe_const is None


def test_unsplit_gives_back_the_parent_of_siblings_both_left():
    rng = np.random.default_rng(5)
    lo = rng.uniform(-1, 0, (6, 3))
    hi = lo + rng.uniform(0.1, 1, (6, 3))
    box = {
        "lo": lo, "hi": hi, "weight": np.ones(6), "safe": np.full(6, 0.5), "unsafe": np.zeros(6),
        "gain": np.ones(6), "depth": np.zeros(6, dtype=np.int64), "sc": rng.normal(size=(6, 3)),
        "sk": rng.normal(size=6), "uc": np.zeros((6, 3)), "uk": np.zeros(6),
        "pair": np.full(6, -1),
    }  # fmt: skip
    kids = children(box, rng.integers(0, 3, 6), first_pair=10)
    assert np.array_equal(kids["pair"], np.repeat(np.arange(10, 16), 2))
    kids["safe"][0::2] = 0.0  # the first child of each pair: no credit from the halfspace
    keep = np.ones(12, dtype=bool)
    keep[[3, 8]] = False  # pairs 11 and 14 lost a child (it was popped)
    rows = {name: kids[name][keep] for name in ("lo", "hi", "safe", "sc", "sk", "pair")}
    rows["pair"][:2] = -1  # pair 10's children as root boxes: a root never pairs
    out = unsplit(rows)
    assert out["lo"].shape == (2 + 2 + 3, 3)  # 2 roots, 2 lone children, 3 parents
    parents = out["pair"] == -1
    at = [3, 4, 6]  # rows k0 k1 k2 (P12) (P13) k9 (P15): a parent in its first child's row
    np.testing.assert_array_equal(out["lo"][at], lo[[2, 3, 5]])  # pairs 12, 13, 15
    np.testing.assert_array_equal(out["hi"][at], hi[[2, 3, 5]])
    np.testing.assert_array_equal(out["sc"][at], box["sc"][[2, 3, 5]])
    assert (out["safe"][at] > 0).all()  # the second child's credit: the halfspace is kept
    assert parents.sum() == 2 + 3
    np.testing.assert_array_equal(out["pair"][[2, 5]], [11, 14])  # lone children stay
    # the union kept: every point of a child left lies in some box of the output
    x = rng.uniform(rows["lo"], rows["hi"], (50, *rows["lo"].shape)).reshape(-1, 3)
    inside = ((out["lo"][None] <= x[:, None]) & (x[:, None] <= out["hi"][None])).all(axis=2)
    assert inside.any(axis=1).all()
    assert unsplit({k: v[:0] for k, v in rows.items()})["lo"].shape == (0, 3)


def test_measure_records_the_unbounded_frontier_as_parents(monkeypatch):
    """A run stopped on its budget leaves children never bounded; siblings both left are
    recorded as their parent: the leaves cover the same volume with fewer boxes."""
    import ivspec.engine.measure as measure_module

    _, case, task = _setup(4, FORMULAS["or"])
    merged = _run(task, max_subareas=300, batch=16)
    monkeypatch.setattr(measure_module, "unsplit", lambda rows: rows)
    _, _, task = _setup(4, FORMULAS["or"])
    halves = _run(task, max_subareas=300, batch=16)
    assert (merged.safe, merged.unsafe) == (halves.safe, halves.unsafe)
    assert _covers(merged, case)
    assert merged.leaves.count < 0.8 * halves.leaves.count
    weight = Measure.of_region([(case.lo, case.hi)])
    volume = [float(weight.volumes(*o.leaves.arrays(3)[:2]).sum()) for o in (merged, halves)]
    assert volume[0] == pytest.approx(volume[1], rel=1e-12)
