"""positive_share: never above the exact share, close to it where nothing is dropped.

Exact shares are computed here in rational arithmetic, in the box's own coordinates (no
reflection, no dropping, no scaling): by clipping the rectangle with the half-plane in 2
dimensions, by the vertex formula over all signs in 3-4.
"""

from __future__ import annotations

import math
from fractions import Fraction
from itertools import product

import numpy as np
import pytest

from ivspec.engine.volume import positive_share, positive_share_reference


def exact_share_vertex(a, b, lo, hi) -> Fraction:
    """vol{x in box : a.x + b > 0} / vol(box) exactly, every a_i nonzero:
    vol{a.x <= beta} = sum over vertices v of (-1)^(#upper ends) (beta - a.v)_+^n / (n! prod a)."""
    a, lo, hi = [list(map(Fraction, v)) for v in (a, lo, hi)]
    n, beta = len(a), -Fraction(b)
    below = Fraction(0)
    for ends in product((0, 1), repeat=n):
        v = [hi[i] if e else lo[i] for i, e in enumerate(ends)]
        x = beta - sum(ai * vi for ai, vi in zip(a, v, strict=True))
        below += (-1) ** sum(ends) * max(x, Fraction(0)) ** n
    below /= math.factorial(n) * math.prod(a)
    return 1 - below / math.prod(h - low for h, low in zip(hi, lo, strict=True))


def exact_share_polygon(a, b, lo, hi) -> Fraction:
    """2-d: the rectangle clipped by a.x + b >= 0 (Sutherland-Hodgman), shoelace area."""
    a0, a1, b = Fraction(a[0]), Fraction(a[1]), Fraction(b)
    x0, y0, x1, y1 = Fraction(lo[0]), Fraction(lo[1]), Fraction(hi[0]), Fraction(hi[1])
    poly = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    g = [a0 * x + a1 * y + b for x, y in poly]
    clipped = []
    for i in range(4):
        p, q, gp, gq = poly[i], poly[(i + 1) % 4], g[i], g[(i + 1) % 4]
        if gp >= 0:
            clipped.append(p)
        if (gp >= 0) != (gq >= 0):
            t = gp / (gp - gq)
            clipped.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
    area = sum(
        p[0] * q[1] - q[0] * p[1] for p, q in zip(clipped, clipped[1:] + clipped[:1], strict=True)
    )
    return abs(area) / 2 / ((x1 - x0) * (y1 - y0))


def _instance(rng, n):
    lo = rng.uniform(-2, 1, n)
    hi = lo + rng.uniform(0.01, 2, n)
    a = rng.normal(size=n) * 10.0 ** rng.uniform(-2, 2, n)
    centre = (lo + hi) / 2
    b = -a @ centre + rng.normal() * np.abs(a) @ (hi - lo) * 0.4
    return a, float(b), lo, hi


def test_one_dimension_exact():
    share = positive_share(
        np.array([[2.0], [-1.0]]), np.array([-1.0, 0.25]), [[0], [0]], [[1], [1]]
    )
    # 2x - 1 > 0 on [0, 1]: 1/2; -x + 1/4 > 0: 1/4 (both exactly representable)
    assert 0.5 - 1e-12 <= share[0] <= 0.5 and 0.25 - 1e-12 <= share[1] <= 0.25


def test_two_dimensions_against_polygon_clipping():
    rng = np.random.default_rng(1)
    for _ in range(300):
        a, b, lo, hi = _instance(rng, 2)
        exact = exact_share_polygon(a, b, lo, hi)
        got = positive_share(a[None], np.array([b]), lo[None], hi[None])[0]
        assert Fraction(got) <= exact
        assert got >= float(exact) - 2e-3  # dropping a tiny input costs at most ~2^-10


SHARES = pytest.mark.parametrize(
    "share", [positive_share, positive_share_reference], ids=["kernel", "twin"]
)


@SHARES
@pytest.mark.parametrize("n", [3, 4])
def test_three_and_four_dimensions_against_exact_rationals(n, share):
    rng = np.random.default_rng(n)
    worst = 0.0
    for _ in range(400):
        a, b, lo, hi = _instance(rng, n)
        exact = exact_share_vertex(a, b, lo, hi)
        got = share(a[None], np.array([b]), lo[None], hi[None])[0]
        assert Fraction(got) <= exact
        worst = max(worst, float(exact) - got)
    assert worst < n * 2e-3


@SHARES
def test_never_above_exact_on_thousands_of_hard_instances(share):
    """Near-degenerate cuts: tiny coefficients beside large ones, cuts at a corner."""
    rng = np.random.default_rng(7)
    for _ in range(3000):
        n = int(rng.integers(1, 5))
        a, b, lo, hi = _instance(rng, n)
        a = a * np.where(rng.random(n) < 0.3, 1e-9, 1.0)
        if rng.random() < 0.3:  # the cut through a vertex, or just beside one
            corner = np.where(a >= 0, lo, hi)
            b = float(-a @ corner) * (1 + rng.choice([0.0, 1e-15, -1e-15]))
        got = share(a[None], np.array([b]), lo[None], hi[None])[0]
        assert 0.0 <= got <= 1.0
        assert Fraction(got) <= exact_share_vertex(a, b, lo, hi)


def test_eight_dimensions_against_monte_carlo():
    rng = np.random.default_rng(8)
    n, points = 8, 200_000
    for _ in range(10):
        a, b, lo, hi = _instance(rng, n)
        got = positive_share(a[None], np.array([b]), lo[None], hi[None])[0]
        x = lo + rng.random((points, n)) * (hi - lo)
        mc = float(np.mean(x @ a + b > 0))
        sigma = math.sqrt(max(mc * (1 - mc), 1.0 / points) / points)
        assert got <= mc + 5 * sigma  # 5 sigma: a false alarm once in ~3 million
        assert got >= mc - 5 * sigma - 8 * 2e-3


def test_degenerate_cases():
    lo, hi = np.zeros((1, 3)), np.ones((1, 3))
    every = positive_share(np.array([[1.0, 1.0, 1.0]]), np.array([0.5]), lo, hi)
    none = positive_share(np.array([[1.0, 1.0, 1.0]]), np.array([-3.0]), lo, hi)
    zero = positive_share(np.zeros((1, 3)), np.array([0.0]), lo, hi)
    positive = positive_share(np.zeros((1, 3)), np.array([1.0]), lo, hi)
    assert every[0] == 1.0 and none[0] == 0.0 and zero[0] == 0.0 and positive[0] == 1.0
    # an input pinned in the box enters the constant at its value: x0 + x1 - 1.5 > 0 with
    # x1 pinned at 1 is x0 > 0.5 on [0, 1]; the pinned input's width plays no part
    pinned = positive_share(
        np.array([[1.0, 1.0]]), np.array([-1.5]), np.array([[0.0, 1.0]]), np.array([[1.0, 1.0]])
    )
    assert 0.5 - 1e-9 <= pinned[0] <= 0.5
    # a tiny coefficient is dropped at its worst end: x0 + 1e-12 x1 > 0.5
    tiny = positive_share(np.array([[1.0, 1e-12]]), np.array([-0.5]), np.zeros((1, 2)), [[1, 1]])
    assert 0.5 - 1e-9 <= tiny[0] <= 0.5
    # past MAX_DIMS inputs the smallest are dropped: 14 inputs, sum > 5.5, is at least
    # the 12 kept summing past it, exactly 1 - (Irwin-Hall_12 <= 5.5)
    n = 14
    a, lo, hi = np.ones((1, n)), np.zeros((1, n)), np.ones((1, n))
    got = positive_share(a, np.array([-5.5]), lo, hi)[0]
    kept = exact_share_vertex([1.0] * 12, -5.5, [0.0] * 12, [1.0] * 12)
    assert float(kept) - 1e-6 <= got <= kept


def _hard_batch(rng, n, size):
    """Boxes as the measuring loop makes them, with the hard cases mixed in: a pinned
    input, tiny coefficients (near the dropping threshold and far below it), and cuts
    through the least corner (s near 0) or the greatest one (s near C), or just beside."""
    a, b, lo, hi = (
        np.array(v) for v in zip(*(_instance(rng, n) for _ in range(size)), strict=True)
    )
    tiny = rng.random((size, n)) < 0.2
    a = np.where(tiny, a * rng.choice([1e-3, 1e-6, 1e-12], (size, n)), a)
    pinned = (rng.random(size) < 0.3) & (n > 1)
    hi[pinned, 0] = lo[pinned, 0]
    least = np.einsum("bn,bn->b", a, np.where(a >= 0, lo, hi))
    most = np.einsum("bn,bn->b", a, np.where(a >= 0, hi, lo))
    cut = rng.integers(0, 3, size)  # 0: anywhere, 1: at the least corner, 2: the greatest
    nudge = rng.choice([0.0, 1e-15, -1e-15, 1e-9, -1e-9], size)
    b = np.where(cut == 1, -least * (1 + nudge), b)
    b = np.where(cut == 2, -most * (1 + nudge), b)
    return a, b, lo, hi


def exact_share(a, b, lo, hi) -> Fraction:
    """:func:`exact_share_vertex` over the inputs with a coefficient and a width, the others
    entering the constant at their value (the share where the function is constant is 0
    or 1)."""
    free = [i for i in range(len(a)) if a[i] != 0 and hi[i] > lo[i]]
    b = Fraction(b) + sum(Fraction(a[i]) * Fraction(lo[i]) for i in range(len(a)) if i not in free)
    if not free:
        return Fraction(int(b > 0))
    return exact_share_vertex([a[i] for i in free], b, [lo[i] for i in free], [hi[i] for i in free])


@pytest.mark.parametrize("n", range(1, 9))
def test_kernel_agrees_with_its_numpy_twin(n):
    """The numba kernel is never above the exact share (rationals) and differs from the
    twin by far less than either's distance to it (their rounding against their error
    bounds), on one batch per dimension holding every hard case together."""
    rng = np.random.default_rng(100 + n)
    size = 1000 if n <= 4 else 60 * 2 ** (8 - n)
    a, b, lo, hi = _hard_batch(rng, n, size)
    kernel = positive_share(a, b, lo, hi)
    twin = positive_share_reference(a, b, lo, hi)
    assert np.all((0.0 <= kernel) & (kernel <= 1.0))
    for row in range(size):
        exact = exact_share(a[row], b[row], lo[row], hi[row])
        assert Fraction(kernel[row]) <= exact
        slack = float(exact - Fraction(min(kernel[row], twin[row])))
        assert abs(kernel[row] - twin[row]) <= 1e-13 + 0.1 * slack


def test_kernel_on_degenerate_rows():
    """Rows the kernel must not trip on: not finite, all zero, one input, more inputs than
    the closed form keeps; each as the twin says."""
    n = 14
    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, n))
    a[0, 3], a[1] = np.inf, 0.0
    a[2, 1:] = 0.0
    lo, hi = np.zeros((6, n)), np.ones((6, n))
    b = np.array([0.1, 0.5, -0.2, np.nan, 1e308, -0.3])
    kernel = positive_share(a, b, lo, hi)
    twin = positive_share_reference(a, b, lo, hi)
    assert kernel[0] == 0.0 and kernel[1] == 1.0 and kernel[3] == 0.0
    assert np.abs(kernel - twin).max() <= 1e-9
    assert positive_share(
        np.empty((0, 3)), np.empty(0), np.empty((0, 3)), np.empty((0, 3))
    ).shape == (0,)
