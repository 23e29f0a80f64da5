"""Decisions of a network that ends in Softmax or LogSoftmax, bounded on its logits
(docs/soundness.md §10).

Both heads keep the order of the logits, so an atom comparing two outputs,
``lam (p_j - p_k)`` with ``lam > 0`` and no constant, has the sign of ``y_j - y_k`` on the
logits ``y`` the layers compute, up to the head's rounding in onnxruntime. The bounder
bounds the differences of pairs of logits and turns them into *sign bounds* of each atom:
numbers ``lower``, ``upper`` such that ``lower > 0`` (``>= 0``) proves the atom ``> 0`` on
onnxruntime's outputs, and ``upper < 0`` (``<= 0``) proves it ``< 0``; they are not bounds
of the atom's value. Every consumer of the bounds decides by their signs only. Any other
atom (``p0 >= 0.9``, a constant, a sum) is refused (M008): the probabilities themselves
are not bounded. Lowering a spec for such a model refuses it at the atom as written
(``head=`` of :func:`ivspec.lang.lower.lower_stated`); :func:`check_problems` (a run,
before any property starts) and the bounder check again, for problems built in code.

Margins (onnxruntime's Softmax is MLAS's: ``t_i = fl(y_i - max)``, ``E_i ~ exp(t_i)``,
``p_i = fl(E_i fl(1 / sum E))``; LogSoftmax ``fl(t_i - L)`` with one ``L = fl(log sum)``):

- ``|t_i - (y_i - max)| <= u |y_i - max| <= u A_i``, ``A_i`` a bound of every
  ``|y_i - y_m|``;
- Softmax: ``|p_i - s_i| <= rho s_i + SOFTMAX_ABS``, ``rho = softmax_error(n)``, ``s`` the
  exact softmax of ``t`` (the assumption, tested in tests/network/test_heads.py). Then ``p_j > p_k``
  wherever ``t_j - t_k >= c = log((1 + rho) / (1 - 2 rho))`` and ``t_j >= -40`` (so
  ``s_j >= e^-40 / n`` and ``rho s_j`` beats the absolute slack);
- LogSoftmax: ``out_j - out_k >= t_j - t_k - u (|t_j - L| + |t_k - L|)`` with
  ``|L| <= log n + 2^-10``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ivspec.engine.activations import down, up
from ivspec.errors import Diagnostic, ModelError
from ivspec.floats import FLOAT32_UNIT
from ivspec.network.network import SOFTMAX_ABS, softmax_error
from ivspec.problem import Problem, head_compares, head_refusal

MAX_OUTPUTS = 256
"""Most outputs of a network with a head (the pairs of outputs are bounded)."""
GUARD = 39.0
"""``y_j - max >= -GUARD`` keeps ``t_j >= -40``: ``p_j`` is far above the absolute slack."""


def margin_constant(n: int) -> float:
    """``c = log((1 + rho) / (1 - 2 rho))`` for ``rho = softmax_error(n)``, rounded up: where
    ``t_j - t_k >= c``, ``(1 - rho) - (1 + rho) e^(t_k - t_j) >= rho``."""
    rho = softmax_error(n)
    c = float(up(np.log1p(rho) - np.log1p(-2.0 * rho)) * (1.0 + 2.0**-20))
    if not (
        (1.0 - rho) - (1.0 + rho) * np.exp(-c) > rho and np.exp(-40.0) / n * rho > 2.0 * SOFTMAX_ABS
    ):
        raise AssertionError("the head's margins do not hold")  # pragma: no cover
    return c


def too_many_outputs(head: str, n: int) -> Diagnostic | None:
    """M008 when a head has more than ``MAX_OUTPUTS`` outputs, else None."""
    if n <= MAX_OUTPUTS:
        return None
    return Diagnostic(
        "M008",
        f"the model ends in {head} over {n} outputs; at most {MAX_OUTPUTS} are "
        "supported (the pairs of logits are bounded)",
    )


def check_problems(head: str | None, n: int, problems: Iterable[Problem]) -> None:
    """``ModelError`` M008, every finding at once, unless a network ending in ``head``
    (None: no head, nothing to check) over ``n`` outputs can decide every atom of
    ``problems``: what a run checks before any property starts. Each refusal points at
    its problem's source, the atom's own place being known only to lowering
    (:func:`ivspec.lang.lower.lower_stated` with ``head``)."""
    if head is None:
        return
    size = too_many_outputs(head, n)
    if size is not None:
        raise ModelError(size)
    found = []
    for problem in problems:
        for case in problem.cases:
            bad = [
                i
                for i in range(case.coeffs.shape[0])
                if head_compares(case.coeffs[i], case.consts[i]) is None
            ]
            if bad:
                i = bad[0]
                found.append(
                    head_refusal(head, case.coeffs[i], case.consts[i], problem.source, problem.name)
                )
                break
    if found:
        raise ModelError(found)


@dataclass(frozen=True, eq=False)
class HeadAtoms:
    """The atoms of a head network as comparisons ``(j, k)`` (the sign of ``y_j - y_k``), and
    the pairs of logits whose differences bound them."""

    head: str
    n: int
    atoms: np.ndarray
    """(m, 2) int: atom i compares outputs ``atoms[i, 0]`` and ``atoms[i, 1]``."""
    pairs: np.ndarray
    """(P, 2) int, ``a < b``: the rows ``y_a - y_b`` the bounder bounds."""

    @classmethod
    def of(cls, head: str, n: int, coeffs: np.ndarray, consts: np.ndarray) -> HeadAtoms:
        """The comparisons of ``coeffs @ p + consts``; ``ModelError`` M008 for any other atom."""
        size = too_many_outputs(head, n)
        if size is not None:
            raise ModelError(size)
        atoms = []
        for i in range(coeffs.shape[0]):
            pair = head_compares(coeffs[i], consts[i])
            if pair is None:
                raise ModelError(head_refusal(head, coeffs[i], consts[i]))
            atoms.append(pair)
        atoms = np.array(atoms, dtype=np.int64).reshape(-1, 2)
        involved = sorted({int(v) for v in atoms.reshape(-1)})
        pairs = sorted({(min(a, i), max(a, i)) for a in involved for i in range(n) if i != a})
        return cls(head, n, atoms, np.array(pairs, dtype=np.int64).reshape(-1, 2))

    def rows(self) -> np.ndarray:
        """(P, n) the pairs as coefficient rows ``e_a - e_b`` (exact)."""
        out = np.zeros((self.pairs.shape[0], self.n))
        out[np.arange(len(out)), self.pairs[:, 0]] = 1.0
        out[np.arange(len(out)), self.pairs[:, 1]] = -1.0
        return out

    def _diff(self, lower: np.ndarray, upper: np.ndarray):
        """(B, n, n) lower and upper bounds of ``y_a - y_b`` (+-inf where not bounded, 0 on
        the diagonal)."""
        b = lower.shape[0]
        lo = np.full((b, self.n, self.n), -np.inf)
        hi = np.full((b, self.n, self.n), np.inf)
        idx = np.arange(self.n)
        lo[:, idx, idx] = hi[:, idx, idx] = 0.0
        a, c = self.pairs[:, 0], self.pairs[:, 1]
        lo[:, a, c], hi[:, a, c] = lower, upper
        lo[:, c, a], hi[:, c, a] = -upper, -lower
        return lo, hi

    def _margins(self, lo, hi):
        """(B, m) ``margin`` between ``y_j - y_k`` and a proof about the outputs, and the
        guards (B, m) for ``j`` and ``k`` (Softmax: ``min_i (y_a - y_i) + GUARD``; they must
        be positive; LogSoftmax needs none: +inf)."""
        j, k = self.atoms[:, 0], self.atoms[:, 1]
        with np.errstate(invalid="ignore", over="ignore"):
            spread = np.maximum(np.abs(lo), np.abs(hi)).max(axis=2)  # (B, n): A_a
            a_j, a_k = spread[:, j], spread[:, k]
            u = FLOAT32_UNIT
            if self.head == "LogSoftmax":
                log_top = float(np.log(self.n)) + 2.0**-10
                margin = up(u * (2.001 * (a_j + a_k) + 2.0 * log_top) + 2.0**-140)
                none = np.full(margin.shape, np.inf)
                return margin, none, none
            margin = up(u * (a_j + a_k) * (1.0 + 2.0**-20) + margin_constant(self.n))
            low = lo.min(axis=2)  # min_i (y_a - y_i), with i = a giving 0
            return margin, down(low[:, j] + GUARD), down(low[:, k] + GUARD)

    def signs(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, m) sign bounds of the atoms from the pairs' (B, P) bounds (module docstring)."""
        lo, hi = self._diff(lower, upper)
        j, k = self.atoms[:, 0], self.atoms[:, 1]
        margin, guard_j, guard_k = self._margins(lo, hi)
        with np.errstate(invalid="ignore"):
            d_lo, d_hi = lo[:, j, k], hi[:, j, k]
            sign_lo = np.minimum(down(d_lo - margin), guard_j)
            sign_hi = np.maximum(up(d_hi + margin), -guard_k)
        bad = ~(np.isfinite(sign_lo) & np.isfinite(sign_hi))
        return np.where(bad, -np.inf, sign_lo), np.where(bad, np.inf, sign_hi)

    def linear(self, lower, upper, fn, sign_lo, sign_hi):
        """Sign functions of the atoms from the pairs' linear functions ``fn``: where the
        guard holds on the whole box, the difference's function moved by the margin (its
        sign at a point proves the atom's there); elsewhere the constant sign bound."""
        from ivspec.engine.bounds import LinearBounds

        lo, hi = self._diff(lower, upper)
        margin, guard_j, guard_k = self._margins(lo, hi)
        index = {(int(a), int(b)): r for r, (a, b) in enumerate(self.pairs)}
        b, m, n_in = lower.shape[0], self.atoms.shape[0], fn.lower_coef.shape[2]
        out = [np.zeros((b, m, n_in)), np.empty((b, m)), np.zeros((b, m, n_in)), np.empty((b, m))]
        for i, (j, k) in enumerate(self.atoms):
            if j < k:  # y_j - y_k is the pair's row itself
                r = index[(int(j), int(k))]
                lc, lk, uc, uk = (
                    fn.lower_coef[:, r],
                    fn.lower_const[:, r],
                    fn.upper_coef[:, r],
                    fn.upper_const[:, r],
                )
            else:  # minus the row (k, j): lower and upper swap
                r = index[(int(k), int(j))]
                lc, lk = -fn.upper_coef[:, r], -fn.upper_const[:, r]
                uc, uk = -fn.lower_coef[:, r], -fn.lower_const[:, r]
            with np.errstate(invalid="ignore"):
                ok_lo = (guard_j[:, i] > 0.0) & np.isfinite(lk) & np.isfinite(margin[:, i])
                ok_hi = (guard_k[:, i] > 0.0) & np.isfinite(uk) & np.isfinite(margin[:, i])
                out[0][:, i] = np.where(ok_lo[:, None], lc, 0.0)
                out[1][:, i] = np.where(ok_lo, down(lk - margin[:, i]), sign_lo[:, i])
                out[2][:, i] = np.where(ok_hi[:, None], uc, 0.0)
                out[3][:, i] = np.where(ok_hi, up(uk + margin[:, i]), sign_hi[:, i])
        return LinearBounds(*out)
