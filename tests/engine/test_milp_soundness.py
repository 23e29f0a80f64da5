"""Soundness against an exact MILP that shares no code with the engine.

Random small ReLU networks (2-6 inputs, 1-3 hidden layers), random boxes and random
CNF formulas over random linear atoms. For every instance the worst violation margin
``max_x -rho(x)`` (rho: And = min, Or = max of the atom values) is computed exactly
with scipy's HiGHS MILP (big-M ReLUs, M from a plain interval pass written here),
and the engine's verdict must agree: VERIFIED only if the maximum is <= 0, VIOLATED
only if it is >= 0 (and the counterexample replays), up to a float32-sized tolerance.
Instances whose maximum lies within 1e-6 of 0 are skipped.
"""

from __future__ import annotations

import numpy as np
import pytest

scipy_optimize = pytest.importorskip("scipy.optimize")

from ivspec.api import check  # noqa: E402
from ivspec.engine.result import Verdict  # noqa: E402
from ivspec.network import mlp_network  # noqa: E402
from ivspec.problem import And, AtomRef, Case, Or, Problem  # noqa: E402

EDGE = 1e-6
SEEDS = 30


def _interval_pass(weights, biases, lo, hi):
    """Pre-activation bounds of every hidden layer (plain interval arithmetic, padded)."""
    bounds = []
    a_lo, a_hi = lo, hi
    for w, b in zip(weights[:-1], biases[:-1], strict=False):
        c, r = (a_lo + a_hi) / 2, (a_hi - a_lo) / 2
        zc, zr = w @ c + b, np.abs(w) @ r
        pad = 1e-9 * (1 + np.abs(zc) + zr)
        z_lo, z_hi = zc - zr - pad, zc + zr + pad
        bounds.append((z_lo, z_hi))
        a_lo, a_hi = np.maximum(z_lo, 0), np.maximum(z_hi, 0)
    return bounds


def milp_max_violation(weights, biases, lo, hi, coeffs, consts, clauses):
    """max over the box of min over clauses... of the violation; CNF: rho = min_c max_{i in c}.

    -rho = max_c min_{i in c} (-atom_i): the worst clause is a separate MILP each.
    """
    best = -np.inf
    for clause in clauses:
        best = max(best, _milp_clause(weights, biases, lo, hi, coeffs, consts, clause))
    return best


def _milp_clause(weights, biases, lo, hi, coeffs, consts, clause):
    """max t s.t. t <= -(c_i . y(x) + d_i) for i in clause, x in the box, y the exact network."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    n = lo.size
    pre = _interval_pass(weights, biases, lo, hi)
    sizes = [w.shape[0] for w in weights[:-1]]
    # variables: x (n) | per hidden layer: a (h), d (h) | t
    offsets, k = [], n
    for h in sizes:
        offsets.append(k)
        k += 2 * h
    nvar = k + 1
    rows, lbs, ubs = [], [], []
    lower = np.full(nvar, -np.inf)
    upper = np.full(nvar, np.inf)
    integrality = np.zeros(nvar)
    lower[:n], upper[:n] = lo, hi
    prev = (0, n)  # (offset, size) of the previous layer's activation variables

    def affine_row(w_row, start, size):
        row = np.zeros(nvar)
        row[start : start + size] = w_row
        return row

    for layer, h in enumerate(sizes):
        w, b = weights[layer], biases[layer]
        z_lo, z_hi = pre[layer]
        a0, d0 = offsets[layer], offsets[layer] + h
        for j in range(h):
            ai, di = a0 + j, d0 + j
            zrow = affine_row(w[j], *prev)  # z = zrow . v + b[j]
            integrality[di] = 1
            lower[di], upper[di] = 0, 1
            if z_hi[j] <= 0:
                lower[ai], upper[ai] = 0, 0
                continue
            if z_lo[j] >= 0:  # a = z
                r = zrow.copy()
                r[ai] -= 1
                rows.append(r), lbs.append(-b[j]), ubs.append(-b[j])
                lower[ai], upper[ai] = 0, z_hi[j]
                continue
            lower[ai], upper[ai] = 0, z_hi[j]
            r = -zrow.copy()  # a - z >= 0
            r[ai] += 1
            rows.append(r), lbs.append(b[j]), ubs.append(np.inf)
            r = -zrow.copy()  # a - z - l d <= -l   (a <= z - l (1 - d))
            r[ai] += 1
            r[di] -= z_lo[j]
            rows.append(r), lbs.append(-np.inf), ubs.append(b[j] - z_lo[j])
            r = np.zeros(nvar)  # a - u d <= 0
            r[ai], r[di] = 1, -z_hi[j]
            rows.append(r), lbs.append(-np.inf), ubs.append(0.0)
        prev = (a0, h)
    w, b = weights[-1], biases[-1]
    for i in clause:  # t + c_i . (W a + b) + d_i <= 0
        r = affine_row(coeffs[i] @ w, *prev)
        r[-1] = 1
        rows.append(r), lbs.append(-np.inf), ubs.append(-(coeffs[i] @ b + consts[i]))
    c = np.zeros(nvar)
    c[-1] = -1  # maximise t
    res = milp(
        c,
        constraints=LinearConstraint(np.array(rows), lbs, ubs),
        integrality=integrality,
        bounds=Bounds(lower, upper),
        options={"mip_rel_gap": 1e-9, "time_limit": 20},
    )
    assert res.status == 0, res.message
    return -res.fun


def _instance(seed):
    rng = np.random.default_rng(seed)
    n_in = int(rng.integers(2, 7))
    hidden = [int(rng.integers(3, 9)) for _ in range(int(rng.integers(1, 4)))]
    n_out = int(rng.integers(2, 4))
    sizes = [n_in, *hidden, n_out]
    pairs = zip(sizes, sizes[1:], strict=False)
    weights = [rng.normal(0, np.sqrt(2 / a), (b, a)) for a, b in pairs]
    biases = [rng.normal(0, 0.2, b) for b in sizes[1:]]
    net = mlp_network(weights, biases, np.float32)
    weights = [layer.weight for layer in net.layers]  # the float32 values, exactly
    biases = [layer.bias for layer in net.layers]
    centre = rng.uniform(-1, 1, n_in)
    radius = rng.uniform(0.02, 0.5, n_in)
    radius[rng.random(n_in) < 0.15] = 0.0  # some inputs pinned
    lo, hi = centre - radius, centre + radius
    m = int(rng.integers(1, 4))
    coeffs = rng.normal(size=(m, n_out)).round(3)
    sample = net.forward(lo + rng.random((200, n_in)) * (hi - lo))
    values = sample @ coeffs.T
    spread = values.max(axis=0) - values.min(axis=0) + 1e-3
    if rng.random() < 0.5:  # likely to hold: above the sampled minimum by a margin
        consts = -values.min(axis=0) + rng.uniform(0.02, 0.3, m) * spread
    else:  # likely broken somewhere
        consts = -np.quantile(values, rng.uniform(0.02, 0.98), axis=0)
    strict = rng.random(m) < 0.5
    clauses = (
        [[0]] if m == 1 else ([list(range(m))] if rng.random() < 0.5 else [[i] for i in range(m)])
    )
    formula = (
        And(
            tuple(
                Or(tuple(AtomRef(i) for i in c)) if len(c) > 1 else AtomRef(c[0]) for c in clauses
            )
        )
        if len(clauses) > 1
        else (
            Or(tuple(AtomRef(i) for i in clauses[0]))
            if len(clauses[0]) > 1
            else AtomRef(clauses[0][0])
        )
    )
    problem = Problem(
        f"rand{seed}",
        (Case(lo[None], hi[None], coeffs, consts, strict, formula),),
        tuple(f"x{i}" for i in range(n_in)),
        tuple(f"y{j}" for j in range(n_out)),
        np.ones(n_in),
        np.zeros(n_in),
        np.ones(n_out),
        np.zeros(n_out),
    )
    return net, problem, weights, biases, lo, hi, coeffs, consts, clauses


@pytest.mark.parametrize("search", [True, False], ids=["search", "bounds-only"])
@pytest.mark.parametrize("method", ["symbolic", "interval"])
def test_verdicts_agree_with_milp(method, search, monkeypatch):
    if not search:  # verdicts from bounds alone: only proven-unsafe sub-areas get confirmed
        from ivspec.engine.falsify import Falsifier

        monkeypatch.setattr(Falsifier, "search_boxes", lambda *a, **k: 0)
        monkeypatch.setattr(Falsifier, "screen_and_confirm", lambda *a, **k: 0)
    decided = checked = 0
    for seed in range(SEEDS):
        net, problem, weights, biases, lo, hi, coeffs, consts, clauses = _instance(seed)
        worst = milp_max_violation(weights, biases, lo, hi, coeffs, consts, clauses)
        x = lo + np.random.default_rng(seed).random((500, lo.size)) * (hi - lo)
        values = net.forward(x) @ coeffs.T + consts
        # -rho = max over clauses of (- max over the clause's atoms)
        sampled = max(float((-values[:, c].max(axis=1)).max()) for c in clauses)
        assert sampled <= worst + 1e-6  # the MILP really is a maximum (HiGHS tolerances)
        if abs(worst) < EDGE:
            continue
        checked += 1
        r = check(net, problem, method=method, timeout=3, max_depth=40).properties[0]
        scale = 1e-5 * (1 + np.abs(consts).max())
        if r.verdict is Verdict.VERIFIED:
            assert worst <= scale, (seed, worst)
        if r.verdict is Verdict.VIOLATED:
            assert worst >= -scale, (seed, worst)
            ce = r.counterexamples[0]
            q = ce.input
            fed = np.float32(q).astype(np.float64)
            assert np.array_equal(fed, q)
            # inside the box, or (a pinned value with no float32) the float32 it rounds to
            assert np.all(((q >= lo) & (q <= hi)) | ((lo == hi) & (fed == np.float32(lo))))
            assert not problem.cases[0].holds(net.run_onnx(ce.input[None]))[0]
        decided += r.verdict is not Verdict.UNKNOWN
    assert checked >= SEEDS - 5
    assert decided >= checked - (2 if search else 6)
