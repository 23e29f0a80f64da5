"""Which tighter bounds pay off in measure mode (issue 20, items 3-5): a float64 probe.

A plain numpy CROWN of a ReLU MLP (no rounding care: an experiment, not a bound the
engine may use), checked against ``Bounder.bound``, then, on random boxes of the Panda
net's ``theta_0L`` / ``theta_4L`` region (model B, 9-64-64-12; "action k is never
chosen", an ``Or`` of the atoms ``y_j - y_k > 0``), for each box width:

- ``base``: the engine's CROWN (layer-2 bounds by back-substitution, triangle upper
  relaxation, lower slope 1 if ``u > -l`` else 0);
- ``alpha`` (b): per-atom-row lower slopes of every unstable neuron of both hidden layers
  in the final pass, optimised by Adam on the atom's lower bound (``bound``) or on the
  surrogate ``value at the centre / spread`` (``score``), 5 or 20 steps;
- ``alpha+mid`` (c): the same after the layer-2 bounds themselves were tightened, each
  neuron's bound with its own alpha of layer 1;
- ``margin`` (d): one function ``sum_j lambda_j atom_j``, lambda in the simplex (the
  engine's ``margin_weights`` at the centre, then projected gradient steps), folded in
  before the backward pass;
- ``union`` (e): the share of the box under the union of the atoms' halfspaces against
  the best single one, by Monte Carlo, and the true share where the property holds;
- ``split``: what the same work buys as bisection instead (1-4 levels of the engine's
  influence split of every box left open, measure mode's credit inheritance), the
  yardstick every tightening must beat to pay.

"Proven" is the share of boxes some atom's (or the margin's) lower bound proves whole;
"credit" is the mean over all boxes of the share measure mode would credit
(``positive_share`` of the best lower linear function; 1 on proven boxes).

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 .venv/bin/python research/tightness_probe.py
    .venv/bin/python research/tightness_probe.py --boxes 50 --widths 0.2 --props theta_0L
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from ivspec.engine.bounds import Bounder, margin_weights  # noqa: E402
from ivspec.engine.volume import positive_share  # noqa: E402
from ivspec.lang import open_problems  # noqa: E402
from ivspec.network import load_network  # noqa: E402
from ivspec.network.network import AffineLayer  # noqa: E402
from ivspec.problem import Or, flatten  # noqa: E402

MODEL = "examples/panda/model_b.onnx"
SPEC = "specs/panda_workspace.ivs"
LEARNING_RATE = 0.1
"""Adam's step on the slopes (alpha-CROWN's default ``lr_alpha``)."""
LAMBDA_RATE = 0.05
"""Adam's step on the margin's weights before the projection onto the simplex."""


# --- the network and its relaxation -------------------------------------------------------


@dataclasses.dataclass
class Net:
    """A 2-hidden-layer ReLU MLP with the atoms folded into its last layer."""

    weights: list[np.ndarray]  # W1, W2 (hidden), then the fold C W3
    biases: list[np.ndarray]


@dataclasses.dataclass
class Relu:
    """One hidden layer's pre-activation bounds and ReLU relaxation on every box."""

    lo: np.ndarray  # (B, n)
    hi: np.ndarray
    unstable: np.ndarray  # lo < 0 < hi
    up_slope: np.ndarray  # a <= up_slope z + offset
    offset: np.ndarray
    low_slope: np.ndarray  # the adaptive choice: a >= low_slope z


def relax(lo: np.ndarray, hi: np.ndarray) -> Relu:
    """The engine's relaxation: triangle upper, lower slope 1 if ``hi > -lo`` else 0."""
    unstable = (lo < 0) & (hi > 0)
    active = lo >= 0
    s = np.where(unstable, hi / np.where(unstable, hi - lo, 1.0), 0.0)
    up = np.where(active, 1.0, s)
    offset = np.where(unstable, -s * lo, 0.0)
    low = np.where(active | (unstable & (hi > -lo)), 1.0, 0.0)
    return Relu(lo, hi, unstable, up, offset, low)


def interval(w: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Interval bounds of ``w a + b`` for ``a`` in ``[lo, hi]``."""
    c, r = (lo + hi) / 2, (hi - lo) / 2
    cz, rz = c @ w.T + b, r @ np.abs(w).T
    return cz - rz, cz + rz


def backward(start, const, layers, rels, alphas=None):
    """Walk rows ``start`` (B, R, n_K) over the last hidden layer's activations back to the
    input. ``layers``/``rels``/``alphas`` from the deepest hidden layer down; ``alphas[j]``
    (B, R, n) lower slopes of unstable neurons (None: the adaptive choice).
    Returns (A (B, R, n0), k (B, R), tape) with ``row >= A x + k`` on the box."""
    a, k, tape = start, const, []
    for j, ((w, b), rel) in enumerate(zip(layers, rels, strict=True)):
        low = rel.low_slope[:, None, :]
        if alphas is not None and alphas[j] is not None:
            low = np.where(rel.unstable[:, None, :], alphas[j], low)
        pos = a > 0
        slope = np.where(pos, low, rel.up_slope[:, None, :])
        az = a * slope
        k = k + np.einsum("brn,bn->br", np.where(pos, 0.0, a), rel.offset) + az @ b
        tape.append((a, pos, slope, rel))
        a = az @ w
    return a, k, tape


def lower_value(a, k, c, r):
    """min over the box of ``a x + k``: (B, R)."""
    return np.einsum("brn,bn->br", a, c) - np.einsum("brn,bn->br", np.abs(a), r) + k


def gradient(tape, layers, g_a, g_k):
    """Given d obj / d A (B, R, n0) and d obj / d k (B, R) at the input, the gradients of
    the slopes (one per hidden layer, deepest first) and of the start rows."""
    g_alpha = [None] * len(tape)
    g_k3 = g_k[:, :, None]
    for j in range(len(tape) - 1, -1, -1):
        a, pos, slope, rel = tape[j]
        w, b = layers[j]
        g_az = g_a @ w.T + g_k3 * b
        g_alpha[j] = np.where(pos & rel.unstable[:, None, :], g_az * a, 0.0)
        g_a = g_az * slope + np.where(pos, 0.0, g_k3 * rel.offset[:, None, :])
    return g_alpha, g_a


def objective_grad(a, k, c, r, w, objective):
    """Objective per row and its gradient in (A, k): the lower bound, or the surrogate
    ``(A c + k) / (|A| w)`` (the halfspace's value at the centre over its spread)."""
    if objective == "bound":
        return lower_value(a, k, c, r), c[:, None, :] - np.sign(a) * r[:, None, :], np.ones(k.shape)
    f = np.einsum("brn,bn->br", a, c) + k
    spread = np.einsum("brn,bn->br", np.abs(a), w) + 1e-12
    score = f / spread
    g_a = (
        c[:, None, :] / spread[:, :, None]
        - (f / spread**2)[:, :, None] * np.sign(a) * w[:, None, :]
    )
    return score, g_a, 1.0 / spread


class Adam:
    """Adam (0.9, 0.999) over a list of arrays, one state per element."""

    def __init__(self, shapes):
        self.m = [np.zeros(s) for s in shapes]
        self.v = [np.zeros(s) for s in shapes]
        self.t = 0

    def step(self, params, grads, rate, ascent=True):
        self.t += 1
        out = []
        for i, (p, g) in enumerate(zip(params, grads, strict=True)):
            self.m[i] = 0.9 * self.m[i] + 0.1 * g
            self.v[i] = 0.999 * self.v[i] + 0.001 * g * g
            mh, vh = self.m[i] / (1 - 0.9**self.t), self.v[i] / (1 - 0.999**self.t)
            d = rate * mh / (np.sqrt(vh) + 1e-12)
            out.append(p + d if ascent else p - d)
        return out


def optimise_alpha(start, const, layers, rels, c, r, steps, objective):
    """Per-row slopes of every unstable neuron, ``steps`` Adam steps on ``objective``;
    returns the (A, k) of the best iterate per row (by the objective)."""
    b, rows = start.shape[0], start.shape[1]
    alphas = [
        np.broadcast_to(rel.low_slope[:, None, :], (b, rows, rel.lo.shape[1])) for rel in rels
    ]
    alphas = [x.astype(np.float64) for x in alphas]
    w = 2 * r
    best_a, best_k = backward(start, const, layers, rels, alphas)[:2]
    best_obj = objective_grad(best_a, best_k, c, r, w, objective)[0]
    adam = Adam([x.shape for x in alphas])
    for _ in range(steps):
        a, k, tape = backward(start, const, layers, rels, alphas)
        obj, g_a, g_k = objective_grad(a, k, c, r, w, objective)
        better = obj > best_obj
        best_obj = np.where(better, obj, best_obj)
        best_a = np.where(better[:, :, None], a, best_a)
        best_k = np.where(better, k, best_k)
        g_alpha, _ = gradient(tape, layers, g_a, g_k)
        alphas = [np.clip(x, 0.0, 1.0) for x in adam.step(alphas, g_alpha, LEARNING_RATE)]
    a, k, _ = backward(start, const, layers, rels, alphas)
    obj = objective_grad(a, k, c, r, w, objective)[0]
    better = obj > best_obj
    return np.where(better[:, :, None], a, best_a), np.where(better, k, best_k)


def unit_rows(w, b, n_boxes):
    """Start rows +z and -z of every neuron of a layer: (B, 2n, n_in), (B, 2n)."""
    rows = np.concatenate([w, -w])
    return np.broadcast_to(rows, (n_boxes, *rows.shape)), np.broadcast_to(
        np.concatenate([b, -b]), (n_boxes, 2 * b.size)
    )


def hidden_bounds(net: Net, lo, hi, mid_steps: int = 0):
    """The two hidden layers' relaxations: layer 1 by interval (exact), layer 2 by
    back-substitution intersected with the interval step (its rows' own slopes optimised
    ``mid_steps`` steps when > 0)."""
    (w1, w2, _), (b1, b2, _) = net.weights, net.biases
    c, r = (lo + hi) / 2, (hi - lo) / 2
    l1, u1 = interval(w1, b1, lo, hi)
    rel1 = relax(l1, u1)
    il2, iu2 = interval(w2, b2, np.maximum(l1, 0), np.maximum(u1, 0))
    start, const = unit_rows(w2, b2, lo.shape[0])
    if mid_steps:
        a, k = optimise_alpha(start, const, [(w1, b1)], [rel1], c, r, mid_steps, "bound")
    else:
        a, k, _ = backward(start, const, [(w1, b1)], [rel1])
    low = lower_value(a, k, c, r)
    n = b2.size
    l2, u2 = np.maximum(il2, low[:, :n]), np.minimum(iu2, -low[:, n:])
    return rel1, relax(l2, u2)


def atom_bounds(net: Net, lo, hi, rels, steps=0, objective="bound"):
    """Lower and upper bounds of the folded atoms and the lower linear functions."""
    (w1, w2, wf), (b1, b2, bf) = net.weights, net.biases
    rel1, rel2 = rels
    c, r = (lo + hi) / 2, (hi - lo) / 2
    n_boxes, m = lo.shape[0], bf.size
    layers, rr = [(w2, b2), (w1, b1)], [rel2, rel1]
    il, iu = interval(wf, bf, np.maximum(rel2.lo, 0), np.maximum(rel2.hi, 0))
    if steps:  # alpha on the lower rows only: the safe side
        start = np.broadcast_to(wf, (n_boxes, *wf.shape))
        a, k = optimise_alpha(
            start, np.broadcast_to(bf, (n_boxes, m)), layers, rr, c, r, steps, objective
        )
        low = np.maximum(il, lower_value(a, k, c, r))
        up = iu
    else:
        start, const = unit_rows(wf, bf, n_boxes)
        a2, k2, _ = backward(start, const, layers, rr)
        both = lower_value(a2, k2, c, r)
        low, up = np.maximum(il, both[:, :m]), np.minimum(iu, -both[:, m:])
        a, k = a2[:, :m], k2[:, :m]
    return low, up, a, k


def project_simplex(v):
    """Euclidean projection of each row of ``v`` onto the probability simplex."""
    u = np.sort(v, axis=1)[:, ::-1]
    css = np.cumsum(u, axis=1) - 1.0
    idx = np.arange(1, v.shape[1] + 1)
    cond = u - css / idx > 0
    rho = cond.shape[1] - 1 - np.argmax(cond[:, ::-1], axis=1)
    theta = css[np.arange(v.shape[0]), rho] / (rho + 1)
    return np.maximum(v - theta[:, None], 0.0)


def margin(net: Net, lo, hi, rels, lam, steps: int):
    """Lower bound and lower linear function of ``lam @ atoms`` (lam (B, m) in the
    simplex), lam improved by ``steps`` projected Adam steps on the bound."""
    (w1, w2, wf), (b1, b2, bf) = net.weights, net.biases
    c, r = (lo + hi) / 2, (hi - lo) / 2
    layers, rr = [(w2, b2), (w1, b1)], [rels[1], rels[0]]
    best = None
    adam = Adam([lam.shape])
    for step in range(steps + 1):
        start, const = (lam @ wf)[:, None, :], (lam @ bf)[:, None]
        a, k, tape = backward(start, const, layers, rr)
        low = lower_value(a, k, c, r)[:, 0]
        if best is None:
            best = (low, a[:, 0], k[:, 0])
        else:
            better = low > best[0]
            best = (
                np.where(better, low, best[0]),
                np.where(better[:, None], a[:, 0], best[1]),
                np.where(better, k[:, 0], best[2]),
            )
        if step == steps:
            break
        g_a = c[:, None, :] - np.sign(a) * r[:, None, :]
        g_k = np.ones(k.shape)
        _, g_start = gradient(tape, layers, g_a, g_k)
        g_lam = g_start[:, 0] @ wf.T + bf
        lam = project_simplex(adam.step([lam], [g_lam], LAMBDA_RATE)[0])
    return best


# --- measuring ------------------------------------------------------------------------------


def credited(low, a, k, lo, hi, with_best=False):
    """(proven (B,), share (B,)): some row's lower bound > 0, and the best row's
    ``positive_share`` of its lower function (1 where proven); ``with_best``: also that
    row's (coef, const)."""
    proven = (low > 0).any(axis=1)
    n_boxes, m = low.shape
    shares = positive_share(
        a.reshape(n_boxes * m, -1),
        k.reshape(-1),
        np.repeat(lo, m, axis=0),
        np.repeat(hi, m, axis=0),
    ).reshape(n_boxes, m)
    out = proven, np.where(proven, 1.0, shares.max(axis=1))
    if not with_best:
        return out
    best = shares.argmax(axis=1)
    rows = np.arange(n_boxes)
    return (*out, a[rows, best], k[rows, best])


def split_credit(fnet, lo, hi, levels):
    """Bisection instead of tighter bounds: the boxes not yet proven split ``levels`` times
    (each time on the input of largest ``|A| * width`` summed over the atoms, the engine's
    influence rule), the engine's CROWN on the leaves, each leaf credited the better of its
    own best halfspace and the share of its parent's inside it (measure mode's
    inheritance). Yields per level (proven volume share, credited share, leaves bounded)
    per original box."""
    n_boxes = lo.shape[0]
    owner, volume = np.arange(n_boxes), np.ones(n_boxes)
    done = np.zeros(n_boxes)  # volume proven at an earlier level (credit 1)
    low, _, a, k = atom_bounds(fnet, lo, hi, hidden_bounds(fnet, lo, hi))
    proven, share, coef, const = credited(low, a, k, lo, hi, with_best=True)
    for _ in range(levels):
        np.add.at(done, owner[proven], volume[proven])
        keep = ~proven
        if not keep.any():  # every box proven: nothing left to split
            owner, volume, proven = owner[keep], volume[keep], proven[keep]
            yield done.copy(), done.copy(), 0
            continue
        lo, hi, a = lo[keep], hi[keep], a[keep]
        owner, volume, coef, const = owner[keep], volume[keep], coef[keep], const[keep]
        rows = np.arange(lo.shape[0])
        dims = (np.abs(a).sum(axis=1) * (hi - lo)).argmax(axis=1)
        mid = (lo[rows, dims] + hi[rows, dims]) / 2
        clo, chi = np.repeat(lo, 2, axis=0), np.repeat(hi, 2, axis=0)
        chi[0::2][rows, dims] = mid
        clo[1::2][rows, dims] = mid
        pc, pk = np.repeat(coef, 2, axis=0), np.repeat(const, 2)
        inherited = positive_share(pc, pk, clo, chi)
        lo, hi = clo, chi
        owner, volume = np.repeat(owner, 2), np.repeat(volume, 2) / 2
        low, _, a, k = atom_bounds(fnet, lo, hi, hidden_bounds(fnet, lo, hi))
        proven, share, coef, const = credited(low, a, k, lo, hi, with_best=True)
        take = ~proven & (inherited > share)
        share = np.where(take, inherited, share)
        coef, const = np.where(take[:, None], pc, coef), np.where(take, pk, const)
        proven_vol, credit = done.copy(), done.copy()
        np.add.at(proven_vol, owner, np.where(proven, volume, 0.0))
        np.add.at(credit, owner, volume * share)
        yield proven_vol, credit, lo.shape[0]


def monte_carlo(a, k, lo, hi, forward, coeffs, points, truth_points, rng):
    """(union share, best single share, true share) per box by sampling."""
    n_boxes, truth_points = lo.shape[0], min(truth_points, points)
    union, single, true = np.empty(n_boxes), np.empty(n_boxes), np.empty(n_boxes)
    for b in range(0, n_boxes, 50):
        s = slice(b, min(b + 50, n_boxes))
        u = rng.random((s.stop - s.start, points, lo.shape[1]))
        x = lo[s, None, :] + u * (hi - lo)[s, None, :]
        v = np.einsum("bpn,bmn->bpm", x, a[s]) + k[s, None, :] > 0
        union[s] = v.any(axis=2).mean(axis=1)
        single[s] = v.mean(axis=1).max(axis=1)
        xt = x[:, :truth_points].reshape(-1, lo.shape[1])
        y = forward(xt)
        holds = ((y @ coeffs.T) > 0).any(axis=1).reshape(s.stop - s.start, truth_points)
        true[s] = holds.mean(axis=1)
    return union, single, true


def load(prop: str):
    net = load_network(REPO / MODEL)
    problems = open_problems(REPO / SPEC, net.n_inputs, net.n_outputs)
    case = next(p for p in problems if p.name == prop).cases[0]
    f = flatten(case.formula)
    assert isinstance(f, Or) and len(f.children) == case.coeffs.shape[0]
    layers = net.layers
    ws = [layer.weight for layer in layers[:-1]] + [case.coeffs @ layers[-1].weight]
    bs = [layer.bias for layer in layers[:-1]] + [case.coeffs @ layers[-1].bias + case.consts]
    return net, case, Net(ws, bs)


def float64_twin(net):
    """The same network declared as run in float64 (onnxruntime's error ~1e-16)."""
    layers = tuple(AffineLayer.dense(x.weight, x.bias, x.relu, np.float64) for x in net.layers)
    return dataclasses.replace(net, layers=layers, dtype=np.dtype(np.float64))


def forward64(net):
    def run(x):
        for layer in net.layers:
            x = x @ layer.weight.T + layer.bias
            if layer.relu:
                x = np.maximum(x, 0.0)
        return x

    return run


def boxes(case, width, n, rng):
    span = case.hi[0] - case.lo[0]
    lo = case.lo[0] + rng.random((n, span.size)) * span * (1 - width)
    return lo, lo + span * width


def check_engine(prop, n, rng):
    """Max |lower - engine lower| on ``n`` boxes 0.1 wide, for the float64 twin and for the
    real float32 model (whose engine bound leaves room for onnxruntime's float32 error),
    the share of boxes each proves whole, and the time of one engine call."""
    net, case, fnet = load(prop)
    lo, hi = boxes(case, 0.1, n, rng)
    low = atom_bounds(fnet, lo, hi, hidden_bounds(fnet, lo, hi))[0]
    out = {"probe: boxes proven whole": float((low > 0).any(axis=1).mean())}
    for name, model in (("float64 twin", float64_twin(net)), ("float32 model", net)):
        eng = Bounder(model, case.coeffs, case.consts).bound(lo, hi).lower
        out[f"{name}: max |lower - engine lower|"] = float(np.max(np.abs(eng - low)))
        out[f"{name}: boxes the engine proves whole"] = float((eng > 0).any(axis=1).mean())
    bounder = Bounder(net, case.coeffs, case.consts)
    bounder.bound(lo[:64], hi[:64], linear=True)
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        bounder.bound(lo, hi, linear=True)
        best = min(best, time.perf_counter() - t)
    out["engine bound(linear=True), float32 model: us a box (best of 3)"] = best / n * 1e6
    return out


def flops(rows_by_depth: dict[int, int], sizes=(9, 64, 64)) -> int:
    """Multiply-adds per box of walking ``rows`` start rows from hidden layer ``depth``'s
    output (1 or 2) to the input."""
    per = {1: sizes[1] * sizes[0], 2: sizes[2] * sizes[1] + sizes[1] * sizes[0]}
    return sum(rows * per[d] for d, rows in rows_by_depth.items())


def cost(variant: str, steps: int, mid_rows: float = 128, m: int = 11) -> float:
    """Backward-pass multiply-adds per box relative to the engine's CROWN (a pass of 2 x 64
    rows for layer 2, one of 2m rows for the atoms). An optimisation step is a walk and its
    reverse (2 walks) of the rows it optimises; the final evaluation one more. ``mid_rows``:
    the layer-2 rows optimised (only unstable neurons' bounds change a relaxation)."""
    base = flops({1: 128, 2: 2 * m})
    extra = {
        "alpha": flops({2: m}) * (2 * steps + 1),
        "mid": flops({1: mid_rows}) * (2 * steps + 1),
        "margin": flops({2: 1}) * (2 * steps + 1),
    }[variant]
    return (base + extra) / base


class Tally:
    """Per variant: proven and credited shares per box (own, and with base's functions),
    numpy seconds, and MACs relative to base, the extra work done only on the boxes base
    leaves open (a split's: every box bounded, the leaves and the levels above)."""

    def __init__(self):
        self.proven, self.share, self.joint, self.seconds, self.cost = {}, {}, {}, {}, {}

    def add(self, name, proven, share, base, seconds, rel_cost):
        p0, s0 = base
        for store, value in (
            (self.proven, proven),
            (self.share, share),
            (self.joint, np.where(p0 | (proven == 1), 1.0, np.maximum(share, s0))),
        ):
            store.setdefault(name, []).append(value)
        self.seconds[name] = self.seconds.get(name, 0.0) + seconds
        if not name.startswith("split"):  # run only where base leaves the box open
            rel_cost = 1.0 + (1.0 - p0.mean()) * (rel_cost - 1.0)
        self.cost.setdefault(name, []).append(rel_cost)


def run_chunk(net, case, fnet, lo, hi, steps_list, tally, rng, mc, split_levels):
    t = time.perf_counter()
    rels = hidden_bounds(fnet, lo, hi)
    low, _, a, k = atom_bounds(fnet, lo, hi, rels)
    t_base = time.perf_counter() - t
    base = credited(low, a, k, lo, hi)
    tally.add("base", *base, base, t_base, 1.0)
    unstable = [rel.unstable.sum(axis=1) for rel in rels]
    for layer, count in enumerate(unstable, 1):
        tally.proven.setdefault(f"mc: unstable neurons of layer {layer} per box", []).append(count)
    mid_rows = 2 * float(unstable[1].mean())  # only unstable neurons' bounds matter
    top = max(steps_list)
    for objective in ("bound", "score"):
        for steps in steps_list:
            t = time.perf_counter()
            lw, _, a2, k2 = atom_bounds(fnet, lo, hi, rels, steps, objective)
            dt = time.perf_counter() - t + t_base
            tally.add(f"alpha {objective} {steps}", *credited(lw, a2, k2, lo, hi), base, dt,
                      cost("alpha", steps))  # fmt: skip
    for steps in steps_list:
        t = time.perf_counter()
        rels_mid = hidden_bounds(fnet, lo, hi, mid_steps=steps)
        t_mid = time.perf_counter() - t
        lw, _, a3, k3 = atom_bounds(fnet, lo, hi, rels_mid)
        tally.add(f"mid {steps}", *credited(lw, a3, k3, lo, hi), base,
                  time.perf_counter() - t, cost("mid", steps, mid_rows))  # fmt: skip
        for objective in ("score", "bound") if steps == top else ("score",):
            t = time.perf_counter()
            lw, _, a3, k3 = atom_bounds(fnet, lo, hi, rels_mid, steps, objective)
            dt = time.perf_counter() - t + t_mid
            name = f"mid {steps} + alpha {objective} {steps}"
            tally.add(
                name,
                *credited(lw, a3, k3, lo, hi),  # fmt: skip
                base,
                dt,
                cost("mid", steps, mid_rows) + cost("alpha", steps) - 1,
            )
    lam0 = margin_weights(net, case, lo, hi)
    for steps in (0, *steps_list):
        t = time.perf_counter()
        mlow, ma, mk = margin(fnet, lo, hi, rels, lam0, steps)
        dt = time.perf_counter() - t + t_base
        tally.add(f"margin {steps}", *credited(mlow[:, None], ma[:, None], mk[:, None], lo, hi),
                  base, dt, cost("margin", steps))  # fmt: skip
    t = time.perf_counter()
    bounded = lo.shape[0]
    for level, (proven_vol, credit, leaves) in enumerate(
        split_credit(fnet, lo, hi, split_levels), 1
    ):
        bounded += leaves
        tally.add(f"split {level}x (proven = volume)", proven_vol, credit, base,
                  time.perf_counter() - t, bounded / lo.shape[0])  # fmt: skip
    union, single, true = monte_carlo(a, k, lo, hi, forward64(net), case.coeffs, mc[0], mc[1], rng)
    p0 = base[0]
    for name, value in (
        ("union of the atoms' halfspaces (MC)", np.where(p0, 1.0, union)),
        ("best single halfspace (MC)", np.where(p0, 1.0, single)),
        ("best single halfspace (positive_share)", base[1]),
        ("true share where the property holds (MC)", true),
        ("boxes where union > best single + 0.01", (union > single + 0.01) & ~p0),
        ("boxes not proven where the property holds at every sample", (true == 1.0) & ~p0),
    ):
        tally.proven.setdefault("mc: " + name, []).append(value)


def run_width(prop, width, n, rng, steps_list, mc, split_levels, chunk=250):
    net, case, fnet = load(prop)
    lo, hi = boxes(case, width, n, rng)
    tally = Tally()
    for s in range(0, n, chunk):
        run_chunk(
            net,
            case,
            fnet,
            lo[s : s + chunk],
            hi[s : s + chunk],
            steps_list,
            tally,
            rng,
            mc,
            split_levels,
        )
    return tally


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--boxes", type=int, default=2000)
    ap.add_argument("--widths", type=float, nargs="+", default=[0.1, 0.15, 0.2, 0.3])
    ap.add_argument("--props", nargs="+", default=["theta_0L", "theta_4L"])
    ap.add_argument("--steps", type=int, nargs="+", default=[5, 20])
    ap.add_argument("--mc-points", type=int, default=4000)
    ap.add_argument("--truth-points", type=int, default=500)
    ap.add_argument("--check-boxes", type=int, default=1000)
    ap.add_argument("--split-levels", type=int, default=4)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for prop in args.props:
        print(f"## {prop}: engine check on {args.check_boxes} boxes 0.1 wide")
        found = check_engine(prop, args.check_boxes, rng)
        for name, value in found.items():
            print(f"  {name}: {value:.3g}")
        if not found["float64 twin: max |lower - engine lower|"] <= 1e-6:
            raise SystemExit("the probe's CROWN does not reproduce the engine's bounds")
    for prop in args.props:
        for width in args.widths:
            tally = run_width(
                prop,
                width,
                args.boxes,
                rng,
                args.steps,
                (args.mc_points, args.truth_points),
                args.split_levels,
            )
            base_t = tally.seconds["base"]
            print(f"\n### {prop}, width {width}, {args.boxes} boxes\n")
            print(f"base (this probe's numpy CROWN): {base_t / args.boxes * 1e6:.0f} us a box\n")
            print("| variant | proven whole | mean credit | credit, best with base | "
                  "MACs / base | numpy time / base |")  # fmt: skip
            print("|---|---|---|---|---|---|")
            for name in tally.share:
                p = np.concatenate(tally.proven[name]).mean()
                sh = np.concatenate(tally.share[name]).mean()
                j = np.concatenate(tally.joint[name]).mean()
                c = np.mean(tally.cost[name])
                print(f"| {name} | {p:.4f} | {sh:.4f} | {j:.4f} | {c:.1f} | "
                      f"{tally.seconds[name] / base_t:.1f} |")  # fmt: skip
            for name, values in tally.proven.items():
                if name.startswith("mc: "):
                    print(f"  {name[4:]}: {np.concatenate(values).mean():.4f}")
            sys.stdout.flush()
    print(f"\ntotal {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
