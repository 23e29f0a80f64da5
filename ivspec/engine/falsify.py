"""Counterexample search, and its confirmation on the real model.

Candidates come from anywhere (random points and centres of sub-areas, projected
sign-gradient steps on the atom that decides the formula's margin) and are
screened in float64 with the network's exact weights. A candidate counts only
after it is cast to the model's precision, nudged so that the cast point lies
in its box (strictly so for a problem whose boxes are its inputs as written, a
VNN-LIB file's: only a pin may stand for its nearest value), run through
onnxruntime on the original ONNX bytes, and the case's formula is found false on
what onnxruntime returned, in exact rational arithmetic. The confirmed point is
replayed once more on its own (batch of one), so the outputs reported are what a
user replaying it gets.
"""

from __future__ import annotations

import time
from fractions import Fraction

import numpy as np

from ivspec.engine.bisect import midpoint
from ivspec.engine.result import Counterexample
from ivspec.floats import holds_a_value
from ivspec.network.network import Network
from ivspec.problem import BOOLEAN, MARGIN, MINMAX, AtomRef, Formula, Problem, columns, evaluate

SEARCH_VALUES = 1 << 22
"""The most input coordinates one search screens at once (points times inputs): an image-sized
input gets fewer random points, not gigabytes."""
SCREEN_TOL = 1e-5
"""Candidates whose float64 margin is below ``SCREEN_TOL * (1 + max |atom|)`` go to onnxruntime."""


def to_precision(
    x: np.ndarray, lo: np.ndarray, hi: np.ndarray, dtype: np.dtype, pins_only: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Points (B, n) as float64 arrays of ``dtype`` values admissible for [lo, hi], and which are.

    Rounds to nearest, then moves any coordinate that fell outside its interval one
    step of ``dtype`` back in. Where an interval holds no value of ``dtype`` at all
    (a pinned input such as 0.1 for float32), the coordinate is the nearest value to
    the point, i.e. exactly what onnxruntime is fed for it (see :func:`admissible`);
    with ``pins_only`` that holds for zero-width intervals only, and a wider interval
    without a value of ``dtype`` admits no point.
    """
    dtype = np.dtype(dtype)
    x = np.clip(np.asarray(x, dtype=np.float64), lo, hi)
    with np.errstate(over="ignore"):  # past the dtype's range: inf, then stepped back in
        q = x.astype(dtype)
        fed = x.astype(dtype)
    below = q.astype(np.float64) < lo
    with np.errstate(over="ignore"):  # a step from the largest value: inf, not admissible
        q[below] = np.nextafter(q[below], np.asarray(np.inf, dtype=dtype))
        above = q.astype(np.float64) > hi
        q[above] = np.nextafter(q[above], np.asarray(-np.inf, dtype=dtype))
    gap = _fed_nearest(lo, hi, dtype, pins_only)
    q = np.where(gap, fed, q)
    out = q.astype(np.float64)
    return out, admissible(out, lo, hi, dtype, pins_only)


def _fed_nearest(lo: np.ndarray, hi: np.ndarray, dtype: np.dtype, pins_only: bool) -> np.ndarray:
    """Where an interval holds no value of ``dtype`` and its point is fed as the nearest one."""
    gap = ~holds_a_value(lo, hi, dtype)
    return gap & (lo == hi) if pins_only else gap


def admissible(
    q: np.ndarray, lo: np.ndarray, hi: np.ndarray, dtype: np.dtype, pins_only: bool = False
) -> np.ndarray:
    """(B,) whether model-precision points q (B, n) stand for a point of their box [lo, hi].

    Per input: q lies in [lo, hi]; or the interval holds no value of ``dtype`` (with
    ``pins_only``: and has zero width) and q is the round-to-nearest image of one of its
    ends, so some real point of the box is fed to the model as exactly q.
    """
    dtype = np.dtype(dtype)
    inside = (q >= lo) & (q <= hi)
    if dtype == np.float64:
        return inside.all(axis=1)
    gap = _fed_nearest(lo, hi, dtype, pins_only)
    with np.errstate(over="ignore"):  # an end past the dtype's range is ±inf: never q
        near = (q == lo.astype(dtype).astype(np.float64)) | \
            (q == hi.astype(dtype).astype(np.float64))  # fmt: skip
    return (inside | (gap & near)).all(axis=1)


def in_case(
    q: np.ndarray,
    case_lo: np.ndarray,
    case_hi: np.ndarray,
    dtype: np.dtype,
    pins_only: bool = False,
) -> np.ndarray:
    """(B,) whether each point is admissible for at least one of a case's boxes (k, n)."""
    ok = np.zeros(q.shape[0], dtype=bool)
    for lo, hi in zip(case_lo, case_hi, strict=False):
        ok |= admissible(
            q, np.broadcast_to(lo, q.shape), np.broadcast_to(hi, q.shape), dtype, pins_only
        )
    return ok


def exact_holds(
    formula: Formula, coeffs: np.ndarray, consts: np.ndarray, strict: np.ndarray, y: np.ndarray
) -> bool:
    """The formula on outputs ``y`` (n_out,), every atom evaluated exactly in rationals.

    An output that onnxruntime returned as inf or NaN and that an atom uses makes the
    point no counterexample (True): such a point is never reported as a violation.
    """
    used = np.any(np.asarray(coeffs) != 0, axis=0)
    if not np.all(np.isfinite(np.asarray(y, dtype=np.float64)[used])):
        return True
    ys = [Fraction(float(v)) if u else Fraction(0) for v, u in zip(y, used, strict=True)]

    def atom(ref: AtomRef) -> bool:
        i = ref.index
        terms = (Fraction(float(c)) * v for c, v in zip(coeffs[i], ys, strict=True) if c)
        value = Fraction(float(consts[i])) + sum(terms, Fraction(0))
        return value > 0 if strict[i] else value >= 0

    return bool(evaluate(formula, atom, BOOLEAN))


def _deciding_atoms(values: np.ndarray):
    """Leaf function for :data:`MARGIN`: each atom's (B,) values with its index."""
    return lambda ref: (values[:, ref.index], np.full(values.shape[0], ref.index))


def forward_masks(network: Network, x: np.ndarray) -> tuple[np.ndarray, list]:
    """float64 outputs (B, n_out) and each layer's ReLU pattern (None where it has no
    activation; for the other activations, their derivative at the point). For a network
    with a Softmax head the outputs are its logits: the atoms it may have compare outputs,
    whose order the head keeps.

    Screening only: a value past the float range is inf or NaN, quietly (confirmation runs
    onnxruntime, and NaN margins never pass the screen)."""
    y, masks, _ = forward_peaks(network, x)
    return y, masks


def forward_peaks(network: Network, x: np.ndarray) -> tuple[np.ndarray, list, np.ndarray]:
    """:func:`forward_masks`, and each row's largest pre-activation magnitude over the layers
    (past the model's float range, onnxruntime computes inf there)."""
    a = np.asarray(x, dtype=np.float64)
    masks: list = []
    peak = np.zeros(a.shape[0])
    for layer in network.layers:
        with np.errstate(over="ignore", invalid="ignore"):
            a = a @ layer.weight.T + layer.bias
            peak = np.fmax(peak, np.abs(a).max(axis=1, initial=0.0))
        mask = None
        if layer.relu:
            mask = a > 0
            a = np.where(mask, a, 0.0)
        elif not layer.activation.is_identity:
            with np.errstate(over="ignore", invalid="ignore"):
                mask = layer.activation.derivative(a)
                a = layer.activation(a)
        masks.append(mask)
    return a, masks, peak


def input_gradient(network: Network, masks: list, g_out: np.ndarray) -> np.ndarray:
    """(B, n_in) gradient of ``g_out . y`` (one row per point) through the given ReLU pattern
    (or activation derivatives)."""
    g = g_out
    for layer, mask in zip(reversed(network.layers), reversed(masks), strict=False):
        if mask is not None:
            g = g * mask
        with np.errstate(over="ignore", invalid="ignore"):
            g = g @ layer.weight
    return g


class Falsifier:
    """Searches for counterexamples of one problem and keeps the confirmed ones."""

    def __init__(
        self,
        network: Network,
        problem: Problem,
        rng: np.random.Generator,
        keep: int = 10,
        deadline: float | None = None,
    ) -> None:
        self.network = network
        self.problem = problem
        self.rng = rng
        self.keep = keep
        self.deadline = deadline
        """``time.perf_counter()`` past which the searches stop (the property's budget)."""
        self.top = float(np.finfo(network.dtype).max)
        """The model's largest value: past it onnxruntime computes inf."""
        self.found: list[Counterexample] = []
        self._seen: set[bytes] = set()
        self.onnx_points = 0

    @property
    def full(self) -> bool:
        return len(self.found) >= self.keep

    def _late(self) -> bool:
        return self.deadline is not None and time.perf_counter() >= self.deadline

    # -- screening in float64 --

    def margins(self, case: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
        c = self.problem.cases[case]
        y, masks, peak = forward_peaks(self.network, x)
        values = (c.atom_values(y)).T
        with np.errstate(over="ignore", invalid="ignore"):
            m, atom = evaluate(c.formula, _deciding_atoms(values), MARGIN)
            tol = SCREEN_TOL * (1.0 + np.abs(values).max(axis=1))
            m = m - tol
        # values past the model's float range come back from onnxruntime as inf or NaN,
        # which is never a counterexample: such points are not candidates (margin +inf)
        m[~(peak <= 0.5 * self.top)] = np.inf
        return m, atom, masks

    def descend(
        self,
        case: int,
        x: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        steps: int,
        step: float = 0.25,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Projected sign-gradient descent on the margin; the best point each row met."""
        c = self.problem.cases[case]
        half = 0.5 * hi - 0.5 * lo  # half the width, finite even for boxes near the float limit
        best_x = x.copy()
        best_m = np.full(x.shape[0], np.inf)
        for _ in range(steps + 1):
            if self._late():
                break
            m, atom, masks = self.margins(case, x)
            better = m < best_m
            best_m[better], best_x[better] = m[better], x[better]
            g = input_gradient(self.network, masks, c.coeffs[atom])
            with np.errstate(over="ignore", invalid="ignore"):  # clipped back into the box
                x = np.clip(x - (2.0 * step) * half * np.sign(g), lo, hi)
            step *= 0.6
        return best_x, best_m

    # -- confirmation on onnxruntime --

    def confirm(
        self, case: int, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, limit: int = 32
    ) -> int:
        """Confirm candidates (B, n) of ``case``, each to lie in its box [lo, hi] (B, n).

        Returns the number of new confirmed counterexamples.
        """
        if self.full or x.shape[0] == 0:
            return 0
        c = self.problem.cases[case]
        lo = np.broadcast_to(lo, x.shape)
        hi = np.broadcast_to(hi, x.shape)
        dtype, pins_only = self.network.dtype, self.problem.inputs_as_written
        q, ok = to_precision(x[:limit], lo[:limit], hi[:limit], dtype, pins_only)
        q = q[ok & in_case(q, c.lo, c.hi, dtype, pins_only)]
        if q.shape[0] == 0:
            return 0
        keys = [row.tobytes() for row in q]
        fresh = [i for i, k in enumerate(keys) if k not in self._seen]
        q = q[fresh]
        if q.shape[0] == 0:
            return 0
        self.onnx_points += q.shape[0]
        y = self.network.run_onnx(q)
        values = c.atom_values(y).T
        m = evaluate(c.formula, columns(values), MINMAX)
        near = np.flatnonzero(m <= 1e-7 * (1.0 + np.abs(values).max(axis=1)))
        new = 0
        for i in near[np.argsort(m[near], kind="stable")]:
            if self.full:
                break
            if exact_holds(c.formula, c.coeffs, c.consts, c.strict, y[i]):
                continue
            alone = self.network.run_onnx(q[i : i + 1])[0]
            if exact_holds(c.formula, c.coeffs, c.consts, c.strict, alone):
                continue
            self._seen.add(q[i].tobytes())
            self.found.append(
                Counterexample(
                    input=q[i].copy(),
                    raw_input=self.problem.raw_inputs(q[i]),
                    output=alone.copy(),
                    case=case,
                )
            )
            new += 1
        for i in fresh:
            self._seen.add(keys[i])
        return new

    def screen_and_confirm(
        self, case: int, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, limit: int = 16
    ) -> int:
        """Confirm the candidates whose float64 margin says they may violate, worst first."""
        if self.full or x.shape[0] == 0:
            return 0
        m, _, _ = self.margins(case, x)
        pick = np.flatnonzero(m <= 0)
        pick = pick[np.argsort(m[pick], kind="stable")][:limit]
        lo = np.broadcast_to(lo, x.shape)
        hi = np.broadcast_to(hi, x.shape)
        return self.confirm(case, x[pick], lo[pick], hi[pick], limit)

    # -- searches --

    def search_boxes(
        self, case: int, lo: np.ndarray, hi: np.ndarray, n_random: int, starts: int, steps: int
    ) -> int:
        """Centres and random points of boxes (k, n), then descent from the best ``starts``."""
        if self.full or lo.shape[0] == 0 or self._late():
            return 0
        k, n = lo.shape
        # random points per box, at most SEARCH_VALUES coordinates in all (wide inputs)
        per = max(0, min(max(1, n_random // k), SEARCH_VALUES // max(1, k * n) - 2))
        # sample where the model's inputs can be: a box past the float32 range has its
        # candidates in the part inside it, and the point nearest the origin is one of them
        slo, shi = np.maximum(lo, -self.top), np.minimum(hi, self.top)
        slo, shi = np.where(slo <= shi, slo, lo), np.where(slo <= shi, shi, hi)
        pts = [midpoint(slo, shi), np.clip(np.zeros_like(lo), lo, hi)]
        blo, bhi = [lo, lo], [hi, hi]
        for _ in range(per):
            pts.append(_between(slo, shi, self.rng.random((k, n))))
            blo.append(lo)
            bhi.append(hi)
        x, plo, phi = np.concatenate(pts), np.concatenate(blo), np.concatenate(bhi)
        new = self.screen_and_confirm(case, x, plo, phi)
        if self.full or steps <= 0 or self._late():
            return new
        m, _, _ = self.margins(case, x)
        best = np.argsort(m, kind="stable")[:starts]
        dx, _ = self.descend(case, x[best], plo[best], phi[best], steps)
        return new + self.screen_and_confirm(case, dx, plo[best], phi[best])

    def confirm_false_boxes(self, case: int, lo: np.ndarray, hi: np.ndarray, tries: int = 4) -> int:
        """Boxes proven unsafe throughout: their centres, then random points in them."""
        new = self.confirm(case, midpoint(lo, hi), lo, hi)
        for _ in range(tries):
            if new or self.full:
                break
            new += self.confirm(case, _between(lo, hi, self.rng.random(lo.shape)), lo, hi)
        return new


def _between(lo: np.ndarray, hi: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points ``(1 - t) lo + t hi`` for t in [0, 1): in the box, without forming ``hi - lo``
    (which passes the float range for boxes near it)."""
    return np.clip((1.0 - t) * lo + t * hi, lo, hi)
