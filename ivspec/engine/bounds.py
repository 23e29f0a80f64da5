"""Sound bounds of linear output atoms ``coeffs @ y + consts`` over many input boxes at once.

``Bounder(network, coeffs, consts, method).bound(lo, hi)`` returns, for every box row, a
lower and an upper bound of every atom that hold for the network onnxruntime runs
(its rounding included, ``AffineLayer.err_*``) and despite this module's own float
arithmetic (every product and sum widened outward by a stated gamma_n). The argument
is written out in ``docs/soundness.md``.

The atoms are folded into the last layer (``C W_L``, ``C b_L + d``) so each atom is
bounded directly, keeping the correlation between the outputs it compares.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ivspec.engine import activations, blas, fused, heads, kernels
from ivspec.engine import reference as ref
from ivspec.engine.bisect import DeadlinePassed
from ivspec.floats import (
    FLOAT32_TINY,
    FLOAT32_UNIT,
    FLOAT64_TINY,
    FLOAT64_UNIT,
    bump,
    fed_box,
    gamma,
    up32,
)
from ivspec.network.network import IDENTITY, Activation, Network
from ivspec.problem import AtomRef, Case, Or, flatten

METHODS = ("symbolic", "interval")
RELAXATION_INPUTS = 256
"""Most inputs for which :meth:`Bounder.relaxation_influence` is computed."""
CHUNK = 4096
"""Boxes bounded together: big enough for GEMMs to run near peak, small enough for cache."""
FUSED_CHUNK = 256
"""Most boxes a call of the fused kernel bounds (one box at a time inside): enough to make
the call's own cost small, few enough that ``jobs`` threads share a batch."""
FUSED_WORK = 2**28
"""Most backward-pass multiply-adds (every neuron unstable) a fused call is given: the
deadline is checked between calls, so a deep or wide network gets fewer boxes a call."""
OVERFLOW_MARGIN = 2.0**-2
"""A box where onnxruntime's values (bounded exactly, before rounding) may pass this share
of the largest float of the model's precision is left unbounded (docs/soundness.md §7): the
rounding contract assumes no overflow; the factor 4 covers this guard's own rounding."""
_ATOM_RANGE = 2.0**100
"""Atoms whose largest coefficient is outside [1/_ATOM_RANGE, _ATOM_RANGE] are scaled by a
power of two (exactly) before folding, so huge coefficients cannot overflow the fold."""


def _check(deadline: float | None) -> None:
    if deadline is not None and time.perf_counter() > deadline:
        raise DeadlinePassed


@dataclass(frozen=True, eq=False)
class LinearBounds:
    """For box b and row i, for every real x in box [lo_b, hi_b] (network units):
         lower_coef[b, i] @ x + lower_const[b, i]  <=  v_i(x)
         v_i(x)  <=  upper_coef[b, i] @ x + upper_const[b, i]
    where v_i(x) is row i's value on the outputs onnxruntime returns for the model fed the
    model-precision rounding of x, and the two sides are meant in EXACT real arithmetic
    (every rounding — the engine's own, onnxruntime's, the float32 rounding of x — is
    already folded into the constants; docs/soundness.md §6). A void box (overflow) has
    coefficients 0 and constants (-inf, +inf)."""

    lower_coef: np.ndarray
    """(B, m, n_in) float64."""
    lower_const: np.ndarray
    """(B, m) float64."""
    upper_coef: np.ndarray
    """(B, m, n_in) float64."""
    upper_const: np.ndarray
    """(B, m) float64."""


@dataclass(frozen=True, eq=False)
class AtomBounds:
    """Bounds of every atom on every box, and where the gap comes from."""

    lower: np.ndarray
    """(B, m) sound lower bound of atom ``coeffs[i] @ y + consts[i]`` on each box."""
    upper: np.ndarray
    """(B, m) sound upper bound."""
    influence: np.ndarray
    """(B, n_in) >= 0: each input's share of the bound gap (for choosing the split);
    zero for zero-width inputs."""
    linear: LinearBounds | None = None
    """The linear functions behind ``lower``/``upper`` (``bound(..., linear=True)`` and
    ``bound_margin``), else None."""
    hidden: tuple[np.ndarray, np.ndarray] | None = None
    """(B, H) sound lower and upper bounds of every hidden pre-activation (the hidden layers'
    neurons one after another, ``Bounder.n_hidden`` in all) on each box, hence on any box
    inside it: what :meth:`Bounder.bound` takes back as ``prior`` for a split's children.
    Symbolic method only, else None."""


@dataclass(frozen=True, eq=False)
class EngineLayer:
    """One affine layer as the engine bounds it: the perturbed map ``W a + b + delta``.

    onnxruntime's value of this layer's pre-activation, for the input ``a`` it really
    receives, is ``W a + b + delta`` with ``|delta| <= err_w @ |a| + err_b`` (exact real
    arithmetic, every entry of ``err_w``/``err_b`` already rounded upward).
    """

    weight: np.ndarray
    """(n_out, n_in) float64 (exactly the model's, or the computed fold ``C W_L``)."""
    bias: np.ndarray
    """(n_out,) float64."""
    activation: Activation
    """What follows the affine map (``IDENTITY`` for the folded atoms)."""
    abs_weight: np.ndarray
    """``|weight|`` (exact)."""
    err_w: np.ndarray
    """(n_out, n_in) >= 0: network (and folding) error per unit of ``|a|``."""
    err_b: np.ndarray
    """(n_out,) >= 0: constant network (and folding) error."""
    scale: float | None
    """If set, ``err_w <= scale * abs_weight`` holds exactly, so one GEMM serves both."""
    peak: float = 0.0
    """onnxruntime's computed values inside the network layer this one stands for are at most
    ``peak * max|a| + peak_bias`` (``AffineLayer.peak`` times ``1 + err_rel``): the overflow
    guard."""
    peak_bias: float = 0.0
    dtype: np.dtype = np.dtype(np.float64)
    """The model's precision (onnxruntime's error of an activation depends on it)."""

    @property
    def n_in(self) -> int:
        return self.weight.shape[1]

    @property
    def n_out(self) -> int:
        return self.weight.shape[0]

    @property
    def relu(self) -> bool:
        """Whether the activation is ReLU."""
        return self.activation.kind == "relu"

    @property
    def exact_activation(self) -> bool:
        """ReLU or none: the activations with the exact fast path (the others go through
        ``activations``)."""
        return self.activation.kind in ("relu", "identity")


def engine_layers(network: Network, coeffs: np.ndarray, consts: np.ndarray) -> list[EngineLayer]:
    """The network's layers with the atoms folded into the last one (docs/soundness.md §3)."""
    with np.errstate(over="ignore", invalid="ignore"):  # overflow leaves inf: boxes unbounded
        return _engine_layers(network, coeffs, consts)


def _engine_layers(network: Network, coeffs: np.ndarray, consts: np.ndarray):
    layers = list(network.layers)
    dtype = network.dtype
    c = np.asarray(coeffs, dtype=np.float64)
    d = np.asarray(consts, dtype=np.float64)
    if not layers[-1].activation.is_identity:  # the atoms read the activation's outputs:
        out = [_hidden(layer, dtype) for layer in layers]  # C @ I + d is exact
        weight = c.copy()
        out.append(
            EngineLayer(
                weight,
                d.copy(),
                IDENTITY,
                np.abs(weight),
                np.zeros_like(weight),
                np.zeros_like(d),
                scale=None,
                peak=1.0,
                peak_bias=0.0,
                dtype=dtype,
            )
        )
        return out
    out = [_hidden(layer, dtype) for layer in layers[:-1]]
    last = layers[-1]
    last_w, last_b = last.weight, last.bias
    last_ew = bump(last.err_rel * last.err_weight, 1)
    last_eb = bump(last.err_rel * last.err_bias + last.err_abs, 2)
    abs_c = np.abs(c)
    k = last_w.shape[0]
    g = gamma(k + 1, FLOAT64_UNIT)  # rounding of the fold C @ W_L and C @ b_L + d
    weight = c @ last_w
    bias = c @ last_b + d
    err_w = bump(abs_c @ bump(last_ew + g * np.abs(last_w), 3), k)
    err_b = bump(abs_c @ bump(last_eb + g * np.abs(last_b), 3) + g * np.abs(d), k + 3)
    out.append(
        EngineLayer(
            weight,
            bias,
            IDENTITY,
            np.abs(weight),
            err_w,
            err_b,
            scale=None,
            peak=_grown(last.peak, last),
            peak_bias=_grown(last.peak_bias, last),
            dtype=dtype,
        )
    )
    return out


def _grown(bound: float, layer) -> float:
    """A bound of exact values, times ``1 + err_rel``: one of onnxruntime's computed ones."""
    return float(bound) * (1.0 + float(layer.err_rel))


def _hidden(layer, dtype) -> EngineLayer:
    abs_w = np.abs(layer.weight)
    exact = np.array_equal(layer.err_weight, abs_w)
    return EngineLayer(
        weight=layer.weight,
        bias=layer.bias,
        activation=layer.activation,
        abs_weight=abs_w,
        err_w=bump(layer.err_rel * layer.err_weight, 1),
        err_b=bump(layer.err_rel * layer.err_bias + layer.err_abs, 2),
        scale=float(layer.err_rel) if exact else None,
        peak=_grown(layer.peak, layer),
        peak_bias=_grown(layer.peak_bias, layer),
        dtype=np.dtype(dtype),
    )


def may_overflow(layer, amax: np.ndarray, limit: float) -> np.ndarray:
    """(B,) whether onnxruntime's values in ``layer`` may reach ``limit`` on a box whose
    layer input is at most ``amax`` (B,) in magnitude (NaN counts as yes)."""
    with np.errstate(over="ignore", invalid="ignore"):
        value = np.asarray(amax, dtype=np.float64) * layer.peak + layer.peak_bias
    return ~(value <= limit)


def overflow_limit(dtype: np.dtype) -> float:
    """The magnitude past which a box is left unbounded (``OVERFLOW_MARGIN``)."""
    return float(np.finfo(np.dtype(dtype)).max) * OVERFLOW_MARGIN


def _void(lower: np.ndarray, upper: np.ndarray, bad: np.ndarray):
    """Boxes where a value overflowed, or onnxruntime's may: no bound at all (-inf, +inf)."""
    bad = bad | ~(np.isfinite(lower).all(axis=1) & np.isfinite(upper).all(axis=1))
    if bad.any():
        lower = np.where(bad[:, None], -np.inf, lower)
        upper = np.where(bad[:, None], np.inf, upper)
    return lower, upper


def _finite_rows(*arrays: np.ndarray) -> np.ndarray:
    """(B,) rows where every value of every array is finite. The max and the min of each
    array first (fast, and NaN propagates through them): finite means all rows are."""
    ok = np.ones(arrays[0].shape[0], dtype=bool)
    for a in arrays:
        if a.size and not (a.max() < np.inf and a.min() > -np.inf):
            ok &= np.isfinite(a).all(axis=1)
    return ok


def _max_abs_rows(
    c: np.ndarray, t: np.ndarray, layer, limit: float, pair: bool
) -> np.ndarray | None:
    """(B,) a bound of ``|a|`` per row (``max |c| + t``, or ``max t`` for the pair form),
    or None when the bound over all rows already keeps ``layer`` clear of ``limit``."""
    top = (
        float(t.max(initial=0.0))
        if pair
        else (
            max(float(c.max(initial=0.0)), -float(c.min(initial=0.0))) + float(t.max(initial=0.0))
        )
    )
    if not may_overflow(layer, np.array([top]), limit)[0]:
        return None
    rows = t.max(axis=1, initial=0.0) if pair else (np.abs(c) + t).max(axis=1, initial=0.0)
    return rows.astype(np.float64)


def atom_exponents(coeffs: np.ndarray, consts: np.ndarray) -> np.ndarray:
    """(m,) int: atom i is bounded as ``2**-e_i`` times itself, which is exact; e_i != 0 only
    where the atom's largest coefficient is outside ``[1/_ATOM_RANGE, _ATOM_RANGE]`` and the
    scaling loses nothing (no coefficient underflows)."""
    both = np.concatenate([np.abs(coeffs), np.abs(consts)[:, None]], axis=1)
    top = both.max(axis=1)
    exps = np.where(
        (top > _ATOM_RANGE) | ((top > 0) & (top < 1 / _ATOM_RANGE)), np.frexp(top)[1], 0
    ).astype(np.int64)
    for i in np.flatnonzero(exps):
        row = both[i]
        if not np.array_equal(np.ldexp(np.ldexp(row, -exps[i]), exps[i]), row):
            exps[i] = 0
    return exps


def _sensitivity(layers: list[EngineLayer]) -> np.ndarray:
    """(n_in,) ``|W_L| ... |W_1|`` summed over the rows, up to a power of two (it only ranks
    inputs): rescaled as it grows, so a deep network does not overflow it."""
    prod = layers[0].abs_weight
    with np.errstate(over="ignore", invalid="ignore"):
        for layer in layers[1:]:
            prod = layer.abs_weight @ prod
            top = float(np.max(prod, initial=0.0))
            if not np.isfinite(top):
                prod = np.where(np.isfinite(prod), 0.0, 1.0)  # the overflowing ones lead
            elif top > 2.0**256:
                prod = np.ldexp(prod, -int(np.frexp(top)[1]))
    return prod.sum(axis=0)


def _downstream(layers: list[EngineLayer]) -> list[np.ndarray]:
    """Each hidden layer's (n_k,) reach on the atoms: ``|W_L| |W_{L-1}| ... |W_{k+1}|``
    (the folded last layer's rows: the atoms) summed over the atoms, all layers scaled by
    one factor (their mean: only ratios matter); ones where that is not finite."""
    reach = layers[-1].abs_weight.sum(axis=0)
    out = []
    with np.errstate(over="ignore", invalid="ignore"):
        for layer in reversed(layers[:-1]):
            out.append(reach)
            reach = reach @ layer.abs_weight
        mean = np.concatenate(out).mean() if out else 0.0
    if not (np.isfinite(mean) and mean > 0):
        return [np.ones_like(r) for r in out[::-1]]
    return [r / mean for r in out[::-1]]


class Bounder:
    """Bounds the atoms ``coeffs @ y + consts`` of ``network`` on batches of boxes."""

    def __init__(
        self,
        network: Network,
        coeffs: np.ndarray,
        consts: np.ndarray,
        method: str = "symbolic",
        jobs: int = 1,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"unknown bounding method {method!r} (expected one of {METHODS})")
        coeffs = np.atleast_2d(np.asarray(coeffs, dtype=np.float64))
        consts = np.asarray(consts, dtype=np.float64).reshape(-1)
        if coeffs.shape != (consts.shape[0], network.n_outputs):
            raise ValueError(
                f"coeffs must be (m, {network.n_outputs}) and consts (m,), "
                f"got {coeffs.shape} and {consts.shape}"
            )
        if jobs < 1:
            raise ValueError("jobs must be at least 1")
        self.network = network
        self.coeffs = coeffs
        self.consts = consts
        self.method = method
        self.jobs = jobs
        self.deadline: float | None = None
        """A ``time.perf_counter()`` value: a :meth:`bound` call still running then raises
        :class:`DeadlinePassed` (checked between layers, and between the fused pass's calls,
        which ``FUSED_WORK`` keeps short, so a deep network stops in time)."""
        # a network ending in Softmax/LogSoftmax: the rows bounded are differences of pairs of
        # logits, turned into sign bounds of the atoms (docs/soundness.md §10)
        self._head = (
            heads.HeadAtoms.of(network.head, network.n_outputs, coeffs, consts)
            if network.head is not None
            else None
        )
        rows, row_consts = coeffs, consts
        if self._head is not None:
            rows = self._head.rows()
            row_consts = np.zeros(rows.shape[0])
        self._rows = rows.shape[0]
        self._exponent = atom_exponents(rows, row_consts)
        self.layers = engine_layers(
            network, np.ldexp(rows, -self._exponent[:, None]), np.ldexp(row_consts, -self._exponent)
        )
        self._limit = overflow_limit(network.dtype)
        self._pool: ThreadPoolExecutor | None = None
        self._sensitivity = _sensitivity(self.layers)  # (n_in,) for the interval split
        self._downstream = _downstream(self.layers)  # (n_k,) per hidden layer, for the split
        # float32 interval steps for float32 models whose activations are all ReLU (or none);
        # the other activations take the float64 path (docs/soundness.md §9)
        exact = all(layer.exact_activation for layer in self.layers)
        self._layers32 = prepare32(self.layers) if network.dtype == np.float32 and exact else None
        # a ReLU network's symbolic bound in one compiled pass per box (ivspec/engine/fused.py)
        self._fused = (
            fused.plan(self.layers)
            if method == "symbolic" and fused.supports(self.layers)
            else None
        )
        if method == "interval":
            self._chunk = CHUNK
        elif self._fused is not None:
            self._chunk = max(1, min(FUSED_CHUNK, FUSED_WORK // fused.work_per_box(self.layers)))
        else:  # the backward pass holds (chunk, 2 width, width) coefficient arrays, and
            # (chunk, 2 width, n_in) at the input: a wide input gets fewer boxes a chunk
            width = max(layer.n_out for layer in self.layers)
            self._chunk = max(8, 2**20 // (2 * width * width))
            self._chunk = max(1, min(self._chunk, 2**24 // (2 * width * network.n_inputs)))

    @property
    def n_atoms(self) -> int:
        return self.coeffs.shape[0]

    @property
    def n_hidden(self) -> int:
        """The width of ``AtomBounds.hidden``: the hidden neurons, all layers together (0 for
        the interval method, which reports none)."""
        return sum(layer.n_out for layer in self.layers[:-1]) if self.method == "symbolic" else 0

    def _unscale(self, lower: np.ndarray, upper: np.ndarray):
        """Bounds of the scaled atoms -> bounds of the atoms (exact, or rounded away from 0
        past the float64 range: a lower bound over it is clipped to the largest float)."""
        if not self._exponent.any():
            return lower, upper
        big = np.finfo(np.float64).max
        with np.errstate(over="ignore"):
            lower = np.minimum(np.ldexp(lower, self._exponent), big)
            upper = np.maximum(np.ldexp(upper, self._exponent), -big)
        return lower, upper

    def _unscale_linear(self, fn: LinearBounds, lower: np.ndarray, upper: np.ndarray):
        """Linear functions of the scaled atoms -> of the atoms: times ``2**e``, exact; a row
        where that is not exact (underflow, overflow) falls back to (0, its bound)."""
        if not self._exponent.any():
            return fn
        e = self._exponent

        def unscale(coef, const, bound):
            with np.errstate(over="ignore", invalid="ignore"):
                c2, k2 = np.ldexp(coef, e[None, :, None]), np.ldexp(const, e[None, :])
                exact = (np.ldexp(c2, -e[None, :, None]) == coef).all(axis=2)
                exact &= np.ldexp(k2, -e[None, :]) == const
            return _or_constant(np.where(exact[:, :, None], c2, np.nan), k2, bound)

        return LinearBounds(
            *unscale(fn.lower_coef, fn.lower_const, lower),
            *unscale(fn.upper_coef, fn.upper_const, upper),
        )

    def _boxes(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo = np.atleast_2d(np.asarray(lo, dtype=np.float64))
        hi = np.atleast_2d(np.asarray(hi, dtype=np.float64))
        n_in = self.network.n_inputs
        if lo.shape != hi.shape or lo.ndim != 2 or lo.shape[1] != n_in:
            raise ValueError(f"lo and hi must both be (B, {n_in}), got {lo.shape}, {hi.shape}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
            raise ValueError("boxes must be finite with lo <= hi")
        return lo, hi

    def bound(
        self,
        lo: np.ndarray,
        hi: np.ndarray,
        linear: bool = False,
        prior: tuple[np.ndarray, np.ndarray] | None = None,
        whole_interval: bool = True,
    ) -> AtomBounds:
        """Bounds on each box ``[lo[i], hi[i]]`` (float64, network units, ``lo <= hi``).

        With ``linear``, ``AtomBounds.linear`` holds the linear functions of the input behind
        them (rows = atoms; docs/soundness.md §6): the backward pass's for ``symbolic``,
        coefficients 0 and the bounds themselves for ``interval``. ``lower``/``upper`` do not
        depend on ``linear``.

        ``prior`` (symbolic method): (B, H) bounds of the hidden pre-activations known sound
        on a box containing box i (``AtomBounds.hidden`` of its parent; ``-inf``/``+inf``
        where nothing is known). Each layer's bounds are intersected with them before its
        unstable neurons are chosen, so a neuron the parent proved stable costs no backward
        pass and the bounds can only get tighter (docs/soundness.md §5).

        ``whole_interval`` False (symbolic method) skips the whole-network interval pass that
        is intersected with the symbolic result, so that it is never looser than the
        interval method's: the last layer's own interval step (from the tightened bounds
        before it) stays the intersection. Measure mode does so: on the Panda net the pass
        never tightened a bound there and cost about a tenth of the time.
        """
        lo, hi = self._boxes(lo, hi)
        if prior is not None and self.method == "symbolic":
            prior = tuple(np.asarray(p, dtype=np.float64) for p in prior)
            if any(p.shape != (lo.shape[0], self.n_hidden) for p in prior):
                raise ValueError(f"prior must be two ({lo.shape[0]}, {self.n_hidden}) arrays")

        def chunk(s):
            part = prior and (prior[0][s], prior[1][s])
            return self._bound_chunk(lo[s], hi[s], linear, part, whole_interval)

        res = self._run(lo, hi, self._rows, linear, chunk, self.method == "symbolic")
        if self._head is None:
            return res
        # a head's atoms: sign bounds from the pairs of logits (§10)
        lower, upper = self._head.signs(res.lower, res.upper)
        fn = self._head.linear(res.lower, res.upper, res.linear, lower, upper) if linear else None
        return AtomBounds(lower, upper, res.influence, fn, res.hidden)

    def relaxation_influence(
        self, lo: np.ndarray, hi: np.ndarray, hidden: tuple[np.ndarray, np.ndarray]
    ) -> np.ndarray | None:
        """(B, n_in) >= 0: each input's share of the ReLU relaxations' looseness on each box,
        for the split choice (not a bound; no rounding care). Every neuron unstable under
        ``hidden`` (``AtomBounds.hidden``, ``l < 0 < u``) weighs the height of its triangle,
        ``u (-l) / (u - l)``, times its reach on the atoms (``_downstream``), spread over the
        inputs in proportion to how much each widens its range: input d's reach on neuron i
        of layer k is ``width_d`` times
        ``(|W_k| D_{k-1} |W_{k-1}| ... D_1 |W_1|)[i, d]``, ``D_j`` the neurons of layer j
        that pass anything (``u > 0`` for ReLU). Computed without that (neurons, boxes,
        inputs) array: each layer's reach totals go forward as ``total_k = (total_{k-1}
        D_{k-1}) |W_k|^T`` and its weights ``height / total`` come back through the same
        products, row vectors (B, n) times matrices, the whole batch at once. None past
        ``RELAXATION_INPUTS`` inputs. (The reach on the atoms: on the Panda net at 80,000
        sub-areas +0.3 / +0.5 / +0.9 points proven safe of ``theta_0L`` / ``theta_4L`` /
        ``theta_2R``; research/measure-notes.md.)"""
        n_in = self.network.n_inputs
        if n_in > RELAXATION_INPUTS or self.method != "symbolic":
            return None
        with np.errstate(over="ignore", invalid="ignore"):  # a width past the float range
            width = np.asarray(hi, dtype=np.float64) - np.asarray(lo, dtype=np.float64)
        width = np.where(np.isfinite(width), width, np.finfo(np.float64).max)
        hidden_layers = self.layers[:-1]
        score = np.zeros(width.shape)
        passes: list[np.ndarray] = []  # D_k (B, n_k) as 0/1: neurons that pass anything
        total = width
        start = 0
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"), blas.single_threaded():
            for k, layer in enumerate(hidden_layers):
                stop = start + layer.n_out
                low, up = hidden[0][:, start:stop], hidden[1][:, start:stop]  # (B, n_k)
                total = (total * passes[-1] if k else total) @ layer.abs_weight.T
                unstable = (low < 0.0) & (up > 0.0) & np.isfinite(low) & np.isfinite(up)
                unstable &= layer.exact_activation  # other activations: their bound-gap share
                height = np.where(unstable, up * -low / (up - low), 0.0) * self._downstream[k]
                back = np.where(total > 0, height / np.where(total > 0, total, 1.0), 0.0)
                for j in range(k, -1, -1):  # back to the inputs through |W_j| and D_{j-1}
                    back = back @ hidden_layers[j].abs_weight
                    if j:
                        back = back * passes[j - 1]
                score += back * width
                passes.append((up > 0.0).astype(np.float64) if layer.relu else np.ones_like(up))
                start = stop
        return np.where(np.isfinite(score), score, 0.0)

    def bound_margin(self, lo: np.ndarray, hi: np.ndarray, weights: np.ndarray) -> AtomBounds:
        """Bounds of the one combined function ``sum_i weights[b, i] * atom_i`` on each box
        (one row), with its linear functions (``.linear``, as in :meth:`bound`).

        The combination is folded into the last layer before the backward pass (per-box
        start rows, docs/soundness.md §8), so it keeps the correlation between the atoms; it
        is not a combination of the atoms' bounds. The bounds hold for any finite weights;
        :func:`margin_weights` picks weights >= 0 summing to 1, which is what makes a positive
        lower bound prove an ``Or`` of the atoms. Symbolic method only. A box whose scaled
        weights (atoms scaled by ``2**-e``, §7) are not exact is void.
        """
        if self.method != "symbolic":
            raise ValueError("bound_margin needs the symbolic method")
        if self._head is not None:
            raise ValueError("bound_margin is not available for a network with a Softmax head")
        lo, hi = self._boxes(lo, hi)
        weights = np.asarray(weights, dtype=np.float64)
        if weights.shape != (lo.shape[0], self.n_atoms) or not np.all(np.isfinite(weights)):
            raise ValueError(f"weights must be finite and ({lo.shape[0]}, {self.n_atoms})")
        e = self._exponent
        with np.errstate(over="ignore", under="ignore"):  # atom i is bounded as 2**-e_i atom_i
            lam = np.ldexp(weights, e)
            ok = np.isfinite(lam).all(axis=1) & (np.ldexp(lam, -e) == weights).all(axis=1)
        lam = np.where(ok[:, None], lam, 0.0)
        return self._run(lo, hi, 1, True, lambda s: self._margin_chunk(lo[s], hi[s], lam[s], ok[s]))

    def _run(self, lo, hi, n_rows: int, linear: bool, chunk_bounds, hidden=False) -> AtomBounds:
        """``chunk_bounds(slice)`` over chunks of the boxes (threads when ``jobs > 1``)."""
        n, n_in = lo.shape
        lower = np.empty((n, n_rows))
        upper = np.empty((n, n_rows))
        influence = np.empty((n, n_in))
        kept = (np.empty((n, self.n_hidden)), np.empty((n, self.n_hidden))) if hidden else None
        if linear:
            fn = LinearBounds(
                np.empty((n, n_rows, n_in)),
                np.empty((n, n_rows)),
                np.empty((n, n_rows, n_in)),
                np.empty((n, n_rows)),
            )
        chunk = self._chunk
        starts = range(0, n, chunk)

        def work(start: int) -> None:
            _check(self.deadline)
            rows = slice(start, min(start + chunk, n))
            with np.errstate(over="ignore", invalid="ignore"):  # overflow voids a box
                lw, up, inf, part, *found = chunk_bounds(rows)
                inf = np.where(np.isfinite(inf), inf, np.finfo(np.float64).max)
            lower[rows], upper[rows], influence[rows] = lw, up, inf
            if kept is not None:
                kept[0][rows], kept[1][rows] = found[0]
            if linear:
                fn.lower_coef[rows], fn.lower_const[rows] = part.lower_coef, part.lower_const
                fn.upper_coef[rows], fn.upper_const[rows] = part.upper_coef, part.upper_const

        if self.jobs == 1 or n <= chunk:
            with blas.single_threaded():
                for start in starts:
                    work(start)
        else:
            list(self._executor().map(work, starts))
        return AtomBounds(lower, upper, influence, fn if linear else None, kept)

    def _executor(self) -> ThreadPoolExecutor:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.jobs, initializer=blas.set_threads, initargs=(1,))
        return self._pool

    def close(self) -> None:
        """Stop the worker threads (also done when the bounder is collected)."""
        pool = getattr(self, "_pool", None)
        if pool is not None:
            pool.shutdown(wait=False)
            self._pool = None

    def __del__(self) -> None:
        self.close()

    def _bound_chunk(
        self, lo: np.ndarray, hi: np.ndarray, linear=False, prior=None, whole_interval=True
    ):
        """(lower, upper, influence, LinearBounds or None[, hidden bounds]) of the atoms on a
        chunk of boxes (the hidden bounds with the symbolic method)."""
        width = hi - lo
        deadline, limit = self.deadline, self._limit
        whole = self.method == "interval" or whole_interval
        if self._layers32 is not None and whole:  # float32 models: float32 GEMMs, u = 2^-24
            lower, upper = interval32(self._layers32, lo, hi, fed32=True, deadline=deadline)
            if self.method == "interval":
                return self._constant(lower, upper, width * self._sensitivity, linear)
        flo, fhi = fed_box(lo, hi, self.network.dtype)
        if self._layers32 is None and whole:
            lower, upper = interval_reference(self.layers, flo, fhi, deadline=deadline, limit=limit)
            if self.method == "interval":
                return self._constant(lower, upper, width * self._sensitivity, linear)
        with np.errstate(over="ignore", invalid="ignore"):
            if self._fused is not None:
                sym_lo, sym_hi, lam, parts, hidden = fused.symbolic_relu(
                    self._fused, flo, fhi, limit, prior, linear
                )
                fn = LinearBounds(*parts) if linear else None
            else:
                sym_lo, sym_hi, lam, fn, hidden = _symbolic(
                    self.layers, flo, fhi, True, deadline, limit, linear, prior=prior
                )
        if whole:
            sym_lo, sym_hi = np.maximum(lower, sym_lo), np.minimum(upper, sym_hi)
        lower, upper = self._unscale(sym_lo, sym_hi)
        if linear:
            fn = self._unscale_linear(self._in_x(fn, lo, hi, flo, fhi), lower, upper)
        return lower, upper, lam * width, fn, hidden

    def _constant(self, lower, upper, influence, linear: bool):
        """Interval results: the bounds, and as linear functions coefficients 0."""
        lower, upper = self._unscale(lower, upper)
        if not linear:
            return lower, upper, influence, None
        zero = np.zeros((*lower.shape, influence.shape[1]))
        return lower, upper, influence, LinearBounds(zero, lower, zero, upper)

    def _margin_chunk(self, lo, hi, lam, ok):
        """``bound_margin`` on a chunk: the backward pass from ``lam @ z_L`` alone."""
        flo, fhi = fed_box(lo, hi, self.network.dtype)
        low, up, lam_in, fn = symbolic_linear(
            self.layers, flo, fhi, start=lam, deadline=self.deadline, limit=self._limit
        )
        low, up = np.where(ok[:, None], low, -np.inf), np.where(ok[:, None], up, np.inf)
        fn = self._in_x(fn, lo, hi, flo, fhi)
        fn = LinearBounds(
            *_or_constant(fn.lower_coef, fn.lower_const, low),
            *_or_constant(fn.upper_coef, fn.upper_const, up),
        )
        return low, up, lam_in * (hi - lo), fn

    def _in_x(self, fn: LinearBounds, lo, hi, flo, fhi) -> LinearBounds:
        """Functions of the fed input x' (the model-precision rounding of x, in the fed box
        ``[flo, fhi]``) -> functions of x itself: ``|x'_j - x_j| <= d_j`` on the box, so
        ``sum_j |coef_j| d_j`` (rounded up) moves each constant outward (§6)."""
        if self.network.dtype == np.float32:  # a value below tiny may be fed as 0 (FTZ, §1)
            unit, sub = FLOAT32_UNIT, FLOAT32_TINY
        else:
            unit, sub = FLOAT64_UNIT, FLOAT64_TINY
        x_max = np.maximum(np.abs(lo), np.abs(hi))
        d = np.minimum(bump(fhi - flo, 1), bump(unit * x_max + sub, 2))
        n0 = lo.shape[1]
        allowance = (n0 + 2) * FLOAT64_TINY  # products that underflow

        def shift(coef):
            return bump(np.einsum("brn,bn->br", np.abs(coef), d) + allowance, n0 + 1)

        return LinearBounds(
            fn.lower_coef,
            np.nextafter(fn.lower_const - shift(fn.lower_coef), -np.inf),
            fn.upper_coef,
            np.nextafter(fn.upper_const + shift(fn.upper_coef), np.inf),
        )


def interval_reference(
    layers: list[EngineLayer],
    lo: np.ndarray,
    hi: np.ndarray,
    deadline: float | None = None,
    limit: float | None = None,
    fused: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Sound interval bounds of the last engine layer (float64 numpy, docs/soundness.md §4;
    with ``fused``, the layers of ops onnxruntime approximates through
    ``activations.interval_image_fused``, §9).

    A box where a value overflows, or where onnxruntime's may reach ``limit``, gets
    ``(-inf, +inf)`` (§7)."""
    limit = overflow_limit(np.float64) if limit is None else limit
    with np.errstate(over="ignore", invalid="ignore"):
        c, r = ref.enclose_box(lo, hi)
        bad = np.zeros(lo.shape[0], dtype=bool)
        for layer in layers:
            _check(deadline)
            bad |= may_overflow(layer, (np.abs(c) + r).max(axis=1, initial=0.0), limit)
            cz, rz = _interval_affine(layer, c, r)
            bad |= ~_finite_rows(cz, rz)  # before a ReLU could hide an overflowed centre
            chain = layer.n_in + 6 if layer.scale is not None else 2 * layer.n_in + 6
            widen = float(np.nextafter(1.0 + 2.0 * gamma(chain, FLOAT64_UNIT), np.inf))
            if layer is layers[-1]:
                return _void(*ref.outward(cz, rz * widen), bad)
            if layer.exact_activation:
                c, r = ref.relu_centre_radius(cz, rz, widen, layer.relu)
            elif fused and layer.activation.ort_op is not None:  # the approximated ops (§9)
                act = layer.activation
                c, r = activations.interval_image_fused(act, cz, rz, widen, layer.dtype)
            else:  # the activation's image of the outward bounds, enclosed again (§9)
                c, r = activations.interval_image(layer.activation, cz, rz * widen, layer.dtype)
    raise AssertionError("unreachable")


def _interval_affine(layer: EngineLayer, c: np.ndarray, r: np.ndarray):
    """Centre and computed radius of one perturbed affine map (before the final widening)."""
    n = layer.n_in
    gc = gamma(n + 1, FLOAT64_UNIT)  # engine rounding of the centre c' = W c + b
    cz = c @ layer.weight.T + layer.bias
    const = bump(layer.err_b + gc * np.abs(layer.bias) + (2 * n + 4) * FLOAT64_TINY, 4)
    if layer.scale is not None:
        s1 = float(np.nextafter(1.0 + layer.scale, np.inf))
        s2 = float(np.nextafter(layer.scale + gc, np.inf))
        t = ref.interval_radius_input(c, r, s1, s2)
        rz = t @ layer.abs_weight.T + const
    else:
        s2 = float(np.nextafter(gc, np.inf))
        rz = (r + s2 * np.abs(c)) @ layer.abs_weight.T + (np.abs(c) + r) @ layer.err_w.T + const
    return cz, rz


def _interval_step(layer: EngineLayer, alo: np.ndarray, ahi: np.ndarray, fused: bool = True):
    """Sound outward bounds of one perturbed affine map on the input box ``[alo, ahi]``."""
    chain = layer.n_in + 6 if layer.scale is not None else 2 * layer.n_in + 6
    widen = float(np.nextafter(1.0 + 2.0 * gamma(chain, FLOAT64_UNIT), np.inf))
    if layer.scale is None or not fused:
        c, r = ref.enclose_box(alo, ahi)
        cz, rz = _interval_affine(layer, c, r)
        return ref.outward(cz, rz * widen)
    # the scale form of _interval_affine, its element-wise steps fused (the same operations)
    n = layer.n_in
    gc = gamma(n + 1, FLOAT64_UNIT)
    const = bump(layer.err_b + gc * np.abs(layer.bias) + (2 * n + 4) * FLOAT64_TINY, 4)
    s1 = float(np.nextafter(1.0 + layer.scale, np.inf))
    s2 = float(np.nextafter(layer.scale + gc, np.inf))
    c, t = kernels.enclose64(alo, ahi, s1, s2)
    return kernels.outward64(c @ layer.weight.T, t @ layer.abs_weight.T, layer.bias, const, widen)


@dataclass
class _Relaxed:
    """One hidden layer's bounds and the relaxation of its activation on every box of a
    chunk."""

    lo: np.ndarray  # (B, n) sound bounds of the pre-activation onnxruntime computes
    hi: np.ndarray
    a_max: np.ndarray  # (B, n) bound of |a| after the activation
    lower_slope: np.ndarray  # a >= lower_slope * z (+ lower_offset)
    upper_slope: np.ndarray  # a <= upper_slope * z + offset
    offset: np.ndarray  # >= 0 for ReLU; any sign with a lower offset
    eta: np.ndarray  # (B, n) error per unit |Lambda| when a backward step crosses this layer
    tiny: np.ndarray | None = None  # (B,) absolute underflow allowance of one such step
    live: np.ndarray | None = None  # neurons not inactive on every box of the batch
    weight: np.ndarray | None = None  # this layer's weight, rows live, columns live before
    compact_arrays: tuple = ()
    lower_offset: np.ndarray | None = None  # None: 0 (ReLU, identity: the one-sided step)
    a_lo: np.ndarray | None = None  # bounds of a (the activations other than ReLU)
    a_hi: np.ndarray | None = None

    def compact(self) -> tuple[np.ndarray, ...]:
        """Slopes, offset and eta on the live neurons (an inactive neuron contributes 0),
        then the lower offset where there is one."""
        lv = self.live
        arrays = [self.lower_slope, self.upper_slope, self.offset, self.eta]
        if self.lower_offset is not None:
            arrays.append(self.lower_offset)
        return tuple(np.ascontiguousarray(a[:, lv]) for a in arrays)


def _relax(layer: EngineLayer, lo: np.ndarray, hi: np.ndarray, fused: bool = True) -> _Relaxed:
    """The activation's relaxation: for ReLU (docs/soundness.md §5) triangle upper, alpha in
    {0, 1} lower; for the others two lines with offsets (§9)."""
    act = layer.activation
    if act.is_identity:
        one = np.ones_like(lo)
        zero = np.zeros_like(lo)
        return _Relaxed(lo, hi, np.maximum(np.abs(lo), np.abs(hi)), one, one, zero, zero)
    if act.is_relu:
        lower_slope, upper_slope, offset = (kernels if fused else ref).relax_relu(lo, hi)
        a_max = np.maximum(hi, 0.0)
        return _Relaxed(lo, hi, a_max, lower_slope, upper_slope, offset, np.zeros_like(lo))
    lines = activations.relax_and_image(act, lo, hi, layer.dtype)
    lower_slope, lower_offset, upper_slope, offset, a_lo, a_hi = lines
    a_max = np.maximum(np.abs(a_lo), np.abs(a_hi))
    return _Relaxed(
        lo,
        hi,
        a_max,
        lower_slope,
        upper_slope,
        offset,
        np.zeros_like(lo),
        lower_offset=lower_offset,
        a_lo=a_lo,
        a_hi=a_hi,
    )


def _network_error(layer: EngineLayer, a_max: np.ndarray):
    """(eps, wa) for one layer given the bound ``a_max`` of ``|a|`` it receives: eps bounds
    onnxruntime's error delta (identity start of a backward pass); ``wa = |W| a_max``
    rounded up, which :func:`_step_error` reuses."""
    wa = bump(a_max @ layer.abs_weight.T, layer.n_in)
    if layer.scale is not None:
        eps = bump(layer.scale * wa + layer.err_b, 3)
    else:
        eps = bump(bump(a_max @ layer.err_w.T, layer.n_in) + layer.err_b, 1)
    return eps, wa


def _step_error(layer: EngineLayer, eps: np.ndarray, wa: np.ndarray, z_max: np.ndarray):
    """eta: eps plus this engine's rounding per unit ``|Lambda|`` in a general backward step
    across the layer, whose pre-activation is at most ``z_max`` in magnitude."""
    n_in, n_out = layer.n_in, layer.n_out
    return bump(
        eps
        + gamma(n_in + n_out + 2, FLOAT64_UNIT) * wa  # Lambda @ W sums n_out terms; |W| @ a n_in
        + gamma(n_out + 2, FLOAT64_UNIT) * np.abs(layer.bias)
        + 2.0 * FLOAT64_UNIT * z_max
        + (2 * n_in + 4) * FLOAT64_TINY,
        8,
    )


def _backward(
    layers: list[EngineLayer],
    relaxed: list[_Relaxed],
    k: int,
    eps_k: np.ndarray,
    c0: np.ndarray,
    r0: np.ndarray,
    fused: bool = True,
    select: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CROWN backward pass from the pre-activation of layer ``k`` to the input.

    Returns sound (lower, upper) of layer k's pre-activation on each box, and the sum
    over rows of ``|Lambda|`` at the input (B, n_in) for the split heuristic.
    ``relaxed[j]`` is hidden layer j's relaxation, j < k; ``eps_k`` is layer k's
    network error bound. ``select`` (B, R): bound only these neurons of layer k on each
    box, or (R,): these on every box (all if None).
    """
    rows = _unit_rows(layers[k], _live_before(relaxed, layers[k]), eps_k, c0.shape[0], select)
    return _walk(layers, relaxed, k, rows, c0, r0, fused)[:3]


def _live_before(relaxed: list[_Relaxed], layer: EngineLayer) -> np.ndarray:
    """The columns of ``layer`` that can carry a nonzero input (the live neurons before)."""
    return relaxed[-1].live if relaxed else np.arange(layer.n_in)


def _unit_rows(layer: EngineLayer, live, eps_k, b: int, select=None):
    """Start rows ``+-`` each neuron of ``layer`` (exact: a unit row times ``W`` is ``W``'s
    row), their constants, the network error ``eps_k`` (§5), and the row block every box
    shares (None for per-box ``select``)."""
    weight = layer.weight[:, live]  # columns of inactive neurons are 0
    if select is None:
        n = layer.n_out
        w = np.concatenate([weight, -weight])  # rows: +z, then -z (exact)
        shared = w
        m = np.broadcast_to(w, (b, 2 * n, w.shape[1]))
        kappa = np.broadcast_to(np.concatenate([layer.bias, -layer.bias]), (b, 2 * n)).copy()
    elif select.ndim == 1:  # the same neurons on every box: one row block, broadcast
        n = select.size
        w = weight[select]
        shared = np.concatenate([w, -w])
        m = np.broadcast_to(shared, (b, 2 * n, w.shape[1]))
        bias = layer.bias[select]
        kappa = np.broadcast_to(np.concatenate([bias, -bias]), (b, 2 * n)).copy()
        eps_k = eps_k[:, select]
    else:
        n = select.shape[1]
        w = weight[select]
        m = np.concatenate([w, -w], axis=1)
        shared = None
        bias = layer.bias[select]
        kappa = np.concatenate([bias, -bias], axis=1)
        eps_k = np.take_along_axis(eps_k, select, axis=1)
    return m, kappa, np.abs(kappa), np.concatenate([eps_k, eps_k], axis=1), n, 1, shared


def _combined_rows(layer: EngineLayer, live, eta, tiny, lam):
    """Start rows ``+-lam[b] @ z`` per box (a combination of the folded atoms, §8): one
    computed affine step ``M = fl(lam W)``, ``fl(lam . b)``, whose rounding and the network
    error ``|lam| . eta`` (``eta``: this layer's error per unit ``|Lambda|``), plus the
    underflow allowance ``tiny`` (B,), start the error."""
    weight = layer.weight[:, live]
    row = lam @ weight  # (B, n_live)
    const = lam @ layer.bias
    err = bump(np.einsum("bm,bm->b", np.abs(lam), eta), lam.shape[1]) + tiny
    m = np.stack([row, -row], axis=1)
    kappa = np.stack([const, -const], axis=1)
    return m, kappa, np.abs(kappa), np.stack([err, err], axis=1), 1, 2, None


def _walk(layers, relaxed, k, rows, c0, r0, fused, linear=False):
    """Walk start ``rows`` (``_unit_rows``/``_combined_rows``) back to the input.

    Returns (lower, upper, |Lambda| summed over rows, linear) where, with ``linear``,
    ``linear = (M, K)``: for every fed input x' of the box, each lower row (the first
    ``n``) satisfies ``row(x') >= M x' + K`` in exact arithmetic, and so does each upper
    row with signs flipped (§6); otherwise ``linear`` is None.
    """
    m, kappa, k_abs, err, n, steps, shared = rows
    b = c0.shape[0]
    relax = kernels.relax_rows if fused else ref.relax_rows
    for j in range(k - 1, -1, -1):
        rel = relaxed[j]
        g_off = 2.0 * gamma(rel.offset.shape[1] + 3, FLOAT64_UNIT)
        bias = layers[j].bias[rel.live]
        # rows every box shares, many against the width behind: one GEMM (the reference
        # path keeps the per-row form, which the tests compare it with)
        first = fused and j == k - 1 and shared is not None
        if first and 2 * (rel.weight.shape[1] + 3) <= shared.shape[0]:
            m_t, d_kappa, d_abs, d_err = _shared_step(shared, rel, bias, g_off)
            m = np.ascontiguousarray(m_t.transpose(0, 2, 1)) if j or linear else None
        else:
            arrays = rel.compact_arrays
            lam, d_kappa, d_abs, d_err = relax(m, *arrays[:4], bias, g_off, *arrays[4:])
            n_rows = lam.shape[1]
            m = (lam.reshape(b * n_rows, -1) @ rel.weight).reshape(b, n_rows, -1)
        kappa = kappa + d_kappa
        k_abs = k_abs + d_abs
        err = err + d_err + rel.tiny[:, None]
        steps += 2
    input_rows = kernels.input_rows if fused else ref.input_rows
    if m is None:  # the shared step's (B, n0, R) landed at the input: read it as it is
        lin, mag, abs_sum = input_rows(m_t, c0, r0, transposed=True)
    else:
        lin, mag, abs_sum = input_rows(m, c0, r0)
    n0 = c0.shape[1]
    # total >= the error eps of the invariant plus |computed kappa - exact sum of its terms|,
    # plus the rounding of lin and of the final sum: kappa - total is a sound constant (§6)
    total = bump(
        bump(err, 4 * steps + max(lay.n_in for lay in layers))
        + gamma(n0 + 3, FLOAT64_UNIT) * mag
        + ((2 * n0 + 4) * FLOAT64_TINY * (1.0 + (np.abs(c0) + r0).sum(axis=1)))[:, None]
        + gamma(2 * steps + 4, FLOAT64_UNIT) * (k_abs + np.abs(lin) + np.abs(kappa)),
        4,
    )
    low = np.nextafter(kappa + lin - total, -np.inf)
    fn = (np.ascontiguousarray(m), np.nextafter(kappa - total, -np.inf)) if linear else None
    return low[:, :n], -low[:, n:], abs_sum, fn


def _shared_step(rows: np.ndarray, rel: _Relaxed, bias: np.ndarray, g_off: float):
    """One backward step across ``rel``'s activation and affine map for start rows (R, n)
    that every box shares, as a single GEMM whose right operand is the rows (§5, shared
    rows).

    With ``R+ = max(R, 0)`` and ``R- = min(R, 0)`` the relaxed rows are
    ``R+ diag(lower slope) + R- diag(upper slope)``, so each box's
    ``M = R+ (s_lo W) + R- (s_up W)`` and its constants come from one product
    ``[s_lo W, s_lo b, 0, s_lo eta; s_up W, s_up b, offset, -s_up eta].T @ [R+ R-].T``,
    (B (n_prev + 3), 2n) @ (2n, R) with the boxes along the long side. No (B, R, n) array
    exists. With a lower offset (§9) it takes the place of the 0, the slopes' magnitudes
    multiply eta, and a fourth row ``[|lower offset|, -|offset|]`` sums the offset terms'
    magnitudes (they may have either sign). Returns (M transposed (B, n_prev, R), d_kappa,
    d_k_abs, d_err).
    """
    ls, us, offset, eta, *rest = rel.compact_arrays
    two_sided = bool(rest)
    weight_t = rel.weight.T
    n, n_prev = rel.weight.shape
    b = ls.shape[0]
    extra = 4 if two_sided else 3
    x = np.empty((b, n_prev + extra, 2 * n))
    for half, slope in ((x[:, :, :n], ls), (x[:, :, n:], us)):
        np.multiply(slope[:, None, :], weight_t[None, :, :], out=half[:, :n_prev])
        np.multiply(slope, bias, out=half[:, n_prev])
    x[:, n_prev + 1, :n] = rest[0] if two_sided else 0.0
    x[:, n_prev + 1, n:] = offset
    if two_sided:
        np.multiply(np.abs(ls), eta, out=x[:, n_prev + 2, :n])
        np.multiply(np.abs(us), eta, out=x[:, n_prev + 2, n:])
        np.abs(rest[0], out=x[:, n_prev + 3, :n])
        np.abs(offset, out=x[:, n_prev + 3, n:])
        np.negative(x[:, n_prev + 3, n:], out=x[:, n_prev + 3, n:])
    else:
        np.multiply(ls, eta, out=x[:, n_prev + 2, :n])
        np.multiply(us, eta, out=x[:, n_prev + 2, n:])
    np.negative(x[:, n_prev + 2, n:], out=x[:, n_prev + 2, n:])
    right = np.concatenate([np.maximum(rows, 0.0), np.minimum(rows, 0.0)], axis=1).T
    out = (x.reshape(b * (n_prev + extra), 2 * n) @ right).reshape(b, n_prev + extra, -1)
    lb, off = out[:, n_prev], out[:, n_prev + 1]
    off_abs = out[:, n_prev + 3] if two_sided else np.abs(off)
    d_err = out[:, n_prev + 2] + g_off * off_abs
    return out[:, :n_prev], off + lb, np.abs(off) + np.abs(lb), d_err


def _tighten(layers, relaxed, k, ilo, ihi, eps, c0, r0, fused):
    """Intersect layer k's interval bounds with backward-pass bounds.

    Rows go to every neuron unstable under the interval bounds on *some* box of the
    batch, for all its boxes. Tightening a neuron that is stable on a box does not
    change its (exact) relaxation, but it tightens the next layer's interval step,
    which the intersection uses: measured on ACAS Xu 3_3 property 2 this union
    needs ~6x fewer boxes than rows for each box's own unstable neurons only, and
    costs ~1.5x less than rows for every neuron.
    """
    layer = layers[k]
    if layer.exact_activation:
        loose = (ilo < 0.0) & (ihi > 0.0)
    else:  # a relaxation that is not exact on some box (§9)
        loose = activations.unstable(layer.activation, ilo, ihi)
    union = np.flatnonzero(np.any(loose, axis=0))
    if not union.size:
        return ilo, ihi
    clo, chi, _ = _backward(layers, relaxed, k, eps, c0, r0, fused, union)
    zlo, zhi = ilo.copy(), ihi.copy()
    zlo[:, union] = np.maximum(ilo[:, union], clo)
    zhi[:, union] = np.minimum(ihi[:, union], chi)
    return zlo, zhi


def symbolic_bounds(
    layers: list[EngineLayer],
    lo: np.ndarray,
    hi: np.ndarray,
    fused: bool = True,
    deadline: float | None = None,
    limit: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full-CROWN bounds of the last engine layer on each box (docs/soundness.md §5).

    Intermediate bounds come layer by layer from a backward pass of their own
    (intersected with an interval step from the layer before), then the atoms'
    rows are walked back once more. Returns (lower, upper, |Lambda| summed over rows).
    A box where a bound is not finite (an overflow), or where onnxruntime's values may
    reach ``limit``, gets ``(-inf, +inf)`` (§7).
    """
    limit = overflow_limit(np.float64) if limit is None else limit
    with np.errstate(over="ignore", invalid="ignore"):
        return _symbolic(layers, lo, hi, fused, deadline, limit)[:3]


def symbolic_linear(
    layers: list[EngineLayer],
    lo: np.ndarray,
    hi: np.ndarray,
    start: np.ndarray | None = None,
    fused: bool = True,
    deadline: float | None = None,
    limit: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, LinearBounds]:
    """As :func:`symbolic_bounds`, with the linear functions behind the bounds, valid for
    every point of the box ``[lo, hi]`` itself (for the Bounder: the fed box; §6).

    ``start`` (B, m): bound one row per box, the combination ``start[b] @ z`` of the last
    layer's outputs, folded in before the backward pass (§8), instead of every output.
    The lower and upper bounds are then the backward pass's alone. Void boxes get
    coefficients 0 and constants (-inf, +inf).
    """
    limit = overflow_limit(np.float64) if limit is None else limit
    with np.errstate(over="ignore", invalid="ignore"):
        return _symbolic(layers, lo, hi, fused, deadline, limit, True, start)[:4]


def _symbolic(layers, lo, hi, fused, deadline, limit, linear=False, start=None, prior=None):
    """(lower, upper, |Lambda| at the input, (M, K) or None, hidden bounds): the hidden
    bounds are (B, H) lower and upper pre-activation bounds of every hidden layer, each
    intersected with ``prior``'s (bounds sound on a box containing each box, or None)."""
    bad = np.zeros(lo.shape[0], dtype=bool)
    offsets = np.cumsum([0] + [layer.n_out for layer in layers[:-1]])
    hidden = (np.empty((lo.shape[0], offsets[-1])), np.empty((lo.shape[0], offsets[-1])))
    c0, r0 = ref.enclose_box(lo, hi)
    x_max = np.maximum(np.abs(lo), np.abs(hi))
    relaxed: list[_Relaxed] = []
    a_lo, a_hi, a_max = lo, hi, x_max
    lam_in = None
    last = len(layers) - 1
    for k, layer in enumerate(layers):
        _check(deadline)  # each layer walks back through all before it: O(depth^2) a bound
        n_out = layer.n_out
        bad |= may_overflow(layer, a_max.max(axis=1, initial=0.0), limit)
        ilo, ihi = _interval_step(layer, a_lo, a_hi, fused)
        if prior is not None and k < last:  # fmax/fmin: a NaN bound is no information
            cols = slice(offsets[k], offsets[k + 1])
            ilo, ihi = np.fmax(ilo, prior[0][:, cols]), np.fmin(ihi, prior[1][:, cols])
        eps, wa = _network_error(layer, a_max)
        fn = None
        if k == last and (k > 0 or linear):
            live = _live_before(relaxed, layer)
            if start is None:
                rows = _unit_rows(layer, live, eps, lo.shape[0])
            else:
                z_max = np.maximum(np.abs(ilo), np.abs(ihi))
                eta = _step_error(layer, eps, wa, z_max)
                spread = 1.0 + a_max.sum(axis=1) + z_max.sum(axis=1)
                tiny = bump((layer.n_in + 2 * n_out + 4) * FLOAT64_TINY * spread, 4)
                rows = _combined_rows(layer, live, eta, tiny, start)
            clo, chi, lam_in, fn = _walk(layers, relaxed, k, rows, c0, r0, fused, linear)
            if start is not None:
                zlo, zhi = clo, chi
            elif k > 0:
                zlo, zhi = np.maximum(ilo, clo), np.minimum(ihi, chi)
            else:  # a network of one layer: the interval step, as without ``linear``
                zlo, zhi = ilo, ihi
                lam_in = np.abs(layer.weight).sum(axis=0) * np.ones_like(lo) * 2.0
        elif k == 0:
            zlo, zhi = ilo, ihi
            lam_in = np.abs(layer.weight).sum(axis=0) * np.ones_like(lo) * 2.0
        else:
            zlo, zhi = _tighten(layers, relaxed, k, ilo, ihi, eps, c0, r0, fused)
        # a bound that is not finite, or a gap hi - lo that overflows (the ReLU slope would
        # be 0): the box is void; NaN bounds never reach a decision
        bad |= ~np.isfinite(zhi - zlo).all(axis=1)
        if k == last:
            zlo, zhi = _void(zlo, zhi, bad)
            lam_in = np.where(bad[:, None], 1.0, lam_in)
            hidden[0][bad], hidden[1][bad] = -np.inf, np.inf  # a void box passes nothing on
            if not linear:
                return zlo, zhi, lam_in, None, hidden
            return zlo, zhi, lam_in, _linear_rows(*fn, zlo.shape[1], zlo, zhi), hidden
        hidden[0][:, offsets[k] : offsets[k + 1]] = zlo
        hidden[1][:, offsets[k] : offsets[k + 1]] = zhi
        rel = _relax(layer, zlo, zhi, fused)
        z_max = np.maximum(np.abs(zlo), np.abs(zhi))
        rel.eta = _step_error(layer, eps, wa, z_max)
        # products that underflow (or flush to zero) lose up to FLOAT64_TINY each, whatever
        # |Lambda| is: an absolute allowance per row, scaled by what they multiply
        spread = 1.0 + a_max.sum(axis=1) + z_max.sum(axis=1)
        rel.tiny = bump((layer.n_in + layer.n_out + 4) * FLOAT64_TINY * spread, 4)
        rel.live = np.flatnonzero(np.any(zhi > 0.0, axis=0)) if layer.relu else np.arange(n_out)
        before = relaxed[-1].live if relaxed else np.arange(layer.n_in)
        rel.weight = np.ascontiguousarray(layer.weight[np.ix_(rel.live, before)])
        rel.compact_arrays = rel.compact()
        relaxed.append(rel)
        a_max = rel.a_max
        if rel.a_lo is not None:  # the image of an activation other than ReLU (§9)
            a_lo, a_hi = rel.a_lo, rel.a_hi
        else:
            a_lo = np.maximum(zlo, 0.0) if layer.relu else zlo
            a_hi = np.maximum(zhi, 0.0) if layer.relu else zhi
    raise AssertionError("unreachable")


def _linear_rows(m, const, n, lower, upper) -> LinearBounds:
    """``_walk``'s (M, K) as lower and upper functions; a row that is not finite (a void
    box among them) falls back to coefficients 0 and the constant bound (sound by itself)."""
    lo_coef, lo_const = m[:, :n], const[:, :n]
    up_coef, up_const = -m[:, n:], -const[:, n:]
    return LinearBounds(
        *_or_constant(lo_coef, lo_const, lower), *_or_constant(up_coef, up_const, upper)
    )


def _or_constant(coef: np.ndarray, const: np.ndarray, bound: np.ndarray):
    """(coef, const), with rows that are not all finite (or whose bound is not) replaced by
    (0, bound)."""
    if _finite_rows(const, bound, coef.reshape(coef.shape[0], -1)).all():
        return coef, const
    ok = np.isfinite(const) & np.isfinite(bound) & np.isfinite(coef).all(axis=2)
    return np.where(ok[:, :, None], coef, 0.0), np.where(ok, const, bound)


@dataclass(frozen=True, eq=False)
class _Layer32:
    """One engine layer prepared for the float32 interval path (docs/soundness.md §4)."""

    weight_t: np.ndarray  # (n_in, n_out) float32, W32.T
    gemm_t: np.ndarray  # |W32|.T, or [|W32|; E32].T stacked for the general form
    bias: np.ndarray  # (n_out,) float32
    const: np.ndarray  # (n_out,) float32 constant radius term, rounded up
    widen: float  # float32 factor covering the radius computation's rounding
    s1: float  # t = s1 r + s2 |c| feeds gemm_t (scale form); None-like 0 for general
    s2: float
    scale_form: bool
    g_centre: float  # general form: (r + g |c|, |c| + r) feed gemm_t
    relu: bool
    peak: float = 0.0  # the overflow guard (EngineLayer.peak)
    peak_bias: float = 0.0


def prepare32(layers: list[EngineLayer]) -> list[_Layer32]:
    """float32 weights and the constants that make float32 interval steps sound."""
    with np.errstate(over="ignore", invalid="ignore"):  # beyond float32: inf, boxes void
        return _prepare32(layers)


def _prepare32(layers: list[EngineLayer]) -> list[_Layer32]:
    u, tiny = FLOAT32_UNIT, FLOAT32_TINY
    out = []
    for layer in layers:
        n = layer.n_in
        w32 = layer.weight.astype(np.float32)
        b32 = layer.bias.astype(np.float32)
        dw = np.abs(layer.weight - w32.astype(np.float64))  # exact (Sterbenz)
        db = np.abs(layer.bias - b32.astype(np.float64))
        aw32 = np.abs(w32).astype(np.float64)
        gc = gamma(n + 1, u)
        const = up32(
            bump(layer.err_b + db + gc * np.abs(b32.astype(np.float64)) + (2 * n + 4) * tiny, 4)
        ).astype(np.float32)
        scale_form = layer.scale is not None and bool(np.all(dw <= u * aw32))
        if scale_form:
            sc = float(bump(layer.scale * (1.0 + u) + u, 3))
            s1 = float(up32(bump(1.0 + sc, 1)))
            s2 = float(up32(bump(sc + gc, 1)))
            gemm_t = np.ascontiguousarray(np.abs(w32).T)
            chain = n + 6
        else:
            s1, s2 = 1.0, 0.0
            e32 = up32(bump(layer.err_w + dw, 1)).astype(np.float32)
            gemm_t = np.ascontiguousarray(np.concatenate([np.abs(w32), e32], axis=1).T)
            chain = 2 * n + 6
        widen = float(up32(np.nextafter(1.0 + 2.0 * gamma(chain, u), np.inf)))
        out.append(
            _Layer32(
                weight_t=np.ascontiguousarray(w32.T),
                gemm_t=gemm_t,
                bias=b32,
                const=const,
                widen=widen,
                s1=s1,
                s2=s2,
                scale_form=scale_form,
                g_centre=float(up32(gc)),
                relu=layer.relu,
                peak=layer.peak,
                peak_bias=layer.peak_bias,
            )
        )
    return out


def interval32(
    layers: list[_Layer32],
    lo: np.ndarray,
    hi: np.ndarray,
    fed32: bool,
    fused: bool = True,
    deadline: float | None = None,
):
    """Sound interval bounds of the last layer with float32 GEMMs (lo, hi float64 boxes).

    ``fed32``: the model is fed float32 inputs, so the box is first enlarged to hold
    every float32 rounding of its points (docs/soundness.md §1).
    """
    with np.errstate(over="ignore", invalid="ignore"):  # overflow voids a box (§7)
        return _interval32(layers, lo, hi, fed32, kernels if fused else ref, deadline)


def _interval32(layers, lo, hi, fed32, k, deadline):
    limit = overflow_limit(np.float32)
    first = layers[0]
    c, t = k.enclose32(lo, hi, first.s1, first.s2, fed32)
    # |a| <= |c| + t: t >= r in the scale form (s1 >= 1), t = [r + g|c|, |c| + r] else
    amax = np.maximum(np.abs(lo), np.abs(hi)).max(axis=1, initial=0.0) * (1.0 + 2.0**-20)
    if not first.scale_form:  # then t is the radius
        g = np.float32(first.g_centre)
        t = np.concatenate([t + g * np.abs(c), np.abs(c) + t], axis=1)
    bad = np.zeros(lo.shape[0], dtype=bool)
    last = len(layers) - 1
    for i, layer in enumerate(layers):
        _check(deadline)
        if amax is not None:
            bad |= may_overflow(layer, amax, limit)
        cz = c @ layer.weight_t
        rz = t @ layer.gemm_t
        bad |= ~_finite_rows(cz, rz)  # before a ReLU could hide an overflowed centre
        if i == last:
            return _void(*k.interval_final32(cz, rz, layer.bias, layer.const, layer.widen), bad)
        nxt = layers[i + 1]
        args = (cz, rz, layer.bias, layer.const, layer.widen)
        if nxt.scale_form:
            c, t = k.interval_hidden32(*args, nxt.s1, nxt.s2, layer.relu)
        else:
            c, t = k.interval_hidden32_pair(*args, nxt.g_centre, layer.relu)
        amax = _max_abs_rows(c, t, nxt, limit, pair=not nxt.scale_form)
    raise AssertionError("unreachable")


@lru_cache(maxsize=1)
def warm_kernels() -> None:
    """Load the numba kernels (the bounders' and measure mode's volume and sibling-merging
    kernels; compiling them if their disk cache is cold) once per process.

    This is the process's start-up, not any property's work: ``verify`` calls it before
    a property's clock starts. Everything per problem (the bounder, its first bound)
    counts against the property's timeout. The tiny float32 networks here take every
    kernel's path: scale-form and general-form hidden steps, the final step, the fused
    ReLU pass (with and without linear functions) and the numpy one's ReLU step on
    unstable neurons, its two-sided step (a leaky ReLU) and tanh's interval image.
    """
    from ivspec.network.network import AffineLayer

    mix = np.array([[1.0, -1.0], [-1.0, 1.0]])
    layers = (
        AffineLayer.dense(mix, np.zeros(2), True, np.float32),
        AffineLayer.dense(mix, np.zeros(2), True, np.float32),
        AffineLayer.dense(np.ones((1, 2)), np.zeros(1), False, np.float32),
    )
    net = Network(layers, b"", "x", "y", (None, 2), (None, 1), np.float32)
    # and a leaky ReLU and a tanh layer: the two-sided backward step of the other
    # activations, and tanh's interval image
    leaky, tanh = Activation("leaky_relu", alpha=0.5), Activation("tanh")
    other = Network(
        (
            AffineLayer.dense(mix, np.zeros(2), leaky, np.float32),
            AffineLayer.dense(mix, np.zeros(2), tanh, np.float32),
            layers[-1],
        ),
        b"",
        "x",
        "y",
        (None, 2),
        (None, 1),
        np.float32,
    )
    for method in METHODS:
        Bounder(net, np.ones((1, 1)), np.zeros(1), method=method).bound(
            np.zeros((2, 2)), np.ones((2, 2))
        )
    # the ReLU network through the numpy symbolic path too (the fused kernel's networks
    # take it past fused.MAX_WIDTH), with and without the linear functions
    engine = engine_layers(net, np.ones((1, 1)), np.zeros(1))
    box = (np.zeros((2, 2)), np.ones((2, 2)))
    symbolic_bounds(engine, *box)
    symbolic_linear(engine, *box)
    with np.errstate(over="ignore", invalid="ignore"):
        fused.symbolic_relu(fused.plan(engine), *box, 1e30, None, False)
    for method in METHODS:
        Bounder(other, np.ones((1, 1)), np.zeros(1), method=method).bound(
            np.zeros((2, 2)), np.ones((2, 2))
        )
    from ivspec.engine.measure import unsplit  # measure mode's last step
    from ivspec.engine.volume import positive_share  # measure mode's crediting kernel

    positive_share(np.ones((1, 2)), np.full(1, -0.5), np.zeros((1, 2)), np.ones((1, 2)))
    box_rows = {name: np.zeros((2, 2)) for name in ("lo", "hi", "sc")}  # the pool's dtypes
    unsplit({**box_rows, "safe": np.zeros(2), "sk": np.zeros(2), "pair": np.zeros(2, np.int64)})


def make_bounder(
    network: Network,
    coeffs: np.ndarray,
    consts: np.ndarray,
    method: str = "symbolic",
    jobs: int = 1,
) -> Bounder:
    """The bounder for ``method`` (``symbolic``, the default, or ``interval``)."""
    return Bounder(network, coeffs, consts, method=method, jobs=jobs)


def or_atoms(case: Case) -> np.ndarray:
    """Indices of the atoms that are disjuncts of the case's formula at its top (a lone atom
    counts as an ``Or`` of one): the atoms one combined margin can prove the formula with."""
    f = flatten(case.formula)
    parts = f.children if isinstance(f, Or) else (f,)
    return np.array(sorted({p.index for p in parts if isinstance(p, AtomRef)}), dtype=np.int64)


def margin_weights(
    bounder_or_network: Bounder | Network,
    case: Case,
    lo,
    hi,
    lower: np.ndarray | None = None,
) -> np.ndarray:
    """(B, m) weights for :meth:`Bounder.bound_margin`, one row per box: >= 0, summing to 1
    (up to rounding), nonzero only on the case's top-level ``Or`` atoms (:func:`or_atoms`).

    The rule (a heuristic: soundness does not depend on it). Without ``lower``, from the
    atom values ``v`` at the box's centre (the network's float64 forward pass): weight
    proportional to ``max(0, v_i)`` where some atom is positive there, else a softmax of
    ``v`` at temperature a quarter of their spread. With ``lower`` (B, m), the atoms' own
    lower bounds on the boxes (``AtomBounds.lower`` of the per-atom test), a softmax of
    those at temperature a sixteenth of their spread. Measured on the Panda net (model B,
    ``theta_0L``, 8,192 random boxes a tenth of the region wide, 64% of them proven by
    some single atom): the margin proves 0.9% of the boxes that no single atom proves
    with ``lower``, 0.02% with the centre rule.

    Why a positive lower bound proves the ``Or``: ``bound_margin`` bounds
    ``g(x) = sum_i w_i a_i(x)`` with ``a_i`` the exact atom values on onnxruntime's outputs
    for the fed input. If ``g(x) >= L > 0`` and every ``a_i(x)`` with ``w_i > 0`` were
    ``<= 0``, then ``g(x) <= 0`` (the weights are >= 0): so some atom of the ``Or`` has
    ``a_i(x) > 0``, which satisfies it whether it is strict (``> 0``) or not (``>= 0``). This
    holds at every point of the box even where the winning atom changes inside it. A lower
    bound of exactly 0 proves nothing for strict atoms: ask for ``L > 0``.
    """
    network = getattr(bounder_or_network, "network", bounder_or_network)
    atoms = or_atoms(case)
    if not atoms.size:
        raise ValueError("the case's formula has no Or of atoms to combine")
    lo = np.atleast_2d(np.asarray(lo, dtype=np.float64))
    hi = np.atleast_2d(np.asarray(hi, dtype=np.float64))
    weights = np.zeros((lo.shape[0], case.coeffs.shape[0]))
    if lower is not None:
        weights[:, atoms] = _softmax(np.asarray(lower, dtype=np.float64)[:, atoms], 16.0)
        return weights
    with np.errstate(over="ignore", invalid="ignore"):
        values = case.atom_values(network.forward((lo + hi) * 0.5)).T[:, atoms]
    values = np.clip(np.nan_to_num(values, nan=0.0), -1e300, 1e300)
    positive = np.maximum(values, 0.0)
    total = positive.sum(axis=1, keepdims=True)
    share = positive / np.where(total > 0.0, total, 1.0)
    weights[:, atoms] = np.where(total > 0.0, share, _softmax(values, 4.0))
    return weights


def _softmax(values: np.ndarray, sharpness: float) -> np.ndarray:
    """Row softmax at temperature ``spread / sharpness`` (uniform where a row is constant);
    NaN counts as 0 and infinities as +-1e300."""
    values = np.clip(np.nan_to_num(values, nan=0.0), -1e300, 1e300)
    top = values.max(axis=1, keepdims=True)
    spread = top - values.min(axis=1, keepdims=True)
    temperature = np.where(spread > 0.0, spread / sharpness, 1.0)
    soft = np.exp((values - top) / temperature)
    return soft / soft.sum(axis=1, keepdims=True)


__all__ = [
    "AtomBounds",
    "Bounder",
    "DeadlinePassed",
    "EngineLayer",
    "FLOAT32_UNIT",
    "LinearBounds",
    "make_bounder",
    "margin_weights",
]
