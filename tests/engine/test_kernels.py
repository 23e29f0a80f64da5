"""The numba kernels agree with their numpy twins (reference.py)."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.engine import bounds, kernels
from ivspec.engine import reference as ref
from ivspec.network import random_mlp


def _rng(seed=0):
    return np.random.default_rng(seed)


def test_enclose32():
    rng = _rng()
    lo = rng.normal(0, 3, (257, 7))
    hi = lo + rng.uniform(0, 1, lo.shape) * (rng.random(lo.shape) < 0.8)
    for fed32 in (False, True):
        c, t = kernels.enclose32(lo, hi, 1.25, 0.5, fed32)
        c_ref, t_ref = ref.enclose32(lo, hi, 1.25, 0.5, fed32)
        assert np.array_equal(c, c_ref)
        np.testing.assert_allclose(t, t_ref, rtol=2**-22, atol=0)
        # the enclosure holds exactly (s1 = 1, s2 = 0 gives the radius itself) ...
        c, r = kernels.enclose32(lo, hi, 1.0, 0.0, fed32)
        c, r = c.astype(np.float64), r.astype(np.float64)
        assert np.all(c - r <= lo) and np.all(c + r >= hi)
    pinned = rng.normal(0, 3, (5, 7)).astype(np.float32).astype(np.float64)
    for fed32 in (False, True):  # a zero-width box at a float32 point stays exact
        c, r = kernels.enclose32(pinned, pinned, 1.0, 0.0, fed32)
        assert np.all(r == 0) and np.array_equal(c.astype(np.float64), pinned)
    # ... and with fed32 it holds every float32 rounding of the box's points
    flo = np.nextafter(lo.astype(np.float32), np.float32(-np.inf)).astype(np.float64)
    fhi = np.nextafter(hi.astype(np.float32), np.float32(np.inf)).astype(np.float64)
    c, r = (a.astype(np.float64) for a in kernels.enclose32(lo, hi, 1.0, 0.0, True))
    assert np.all(c - r <= np.maximum(flo, lo.astype(np.float32)))
    assert np.all(c + r >= np.minimum(fhi, hi.astype(np.float32)))


@pytest.mark.parametrize("relu", [True, False])
def test_interval_hidden32(relu):
    rng = _rng(1)
    cz = rng.normal(0, 1, (300, 33)).astype(np.float32)
    rz = rng.uniform(0, 1, (300, 33)).astype(np.float32)
    bias = rng.normal(0, 1, 33).astype(np.float32)
    const = rng.uniform(0, 1e-5, 33).astype(np.float32)
    want = ref.interval_hidden32(cz, rz, bias, const, 1.0001, 1.5, 0.25, relu)
    got = kernels.interval_hidden32(cz.copy(), rz.copy(), bias, const, 1.0001, 1.5, 0.25, relu)
    for g, w in zip(got, want, strict=False):
        assert g.dtype == np.float32
        np.testing.assert_allclose(g, w, rtol=2**-21, atol=1e-30)


@pytest.mark.parametrize("relu", [True, False])
def test_interval_hidden32_pair(relu):
    rng = _rng(7)
    cz = rng.normal(0, 1, (50, 20)).astype(np.float32)
    rz = rng.uniform(0, 1, (50, 20)).astype(np.float32)
    bias = rng.normal(0, 1, 20).astype(np.float32)
    const = rng.uniform(0, 1e-5, 20).astype(np.float32)
    want = ref.interval_hidden32_pair(cz, rz, bias, const, 1.0001, 1e-6, relu)
    got = kernels.interval_hidden32_pair(cz.copy(), rz.copy(), bias, const, 1.0001, 1e-6, relu)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=2**-21, atol=1e-30)


def test_interval_final32():
    rng = _rng(2)
    cz = rng.normal(0, 1, (100, 12)).astype(np.float32)
    rz = rng.uniform(0, 1, (100, 12)).astype(np.float32)
    bias = rng.normal(0, 1, 12).astype(np.float32)
    const = rng.uniform(0, 1e-5, 12).astype(np.float32)
    got = kernels.interval_final32(cz, rz, bias, const, 1.001)
    want = ref.interval_final32(cz, rz, bias, const, 1.001)
    for g, w in zip(got, want, strict=False):
        np.testing.assert_allclose(g, w, rtol=2**-21)


@pytest.mark.parametrize("n", [1, 6, 51])
def test_relax_rows(n):
    rng = _rng(3)
    m = rng.normal(0, 1, (17, 9, n))
    ls = (rng.random((17, n)) < 0.5).astype(np.float64)
    us = rng.uniform(0, 1, (17, n))
    off = rng.uniform(0, 1, (17, n))
    eta = rng.uniform(0, 1e-6, (17, n))
    bias = rng.normal(0, 1, n)
    got = kernels.relax_rows(m, ls, us, off, eta, bias, 1e-14)
    want = ref.relax_rows(m, ls, us, off, eta, bias, 1e-14)
    assert np.array_equal(got[0], want[0])  # one product each: bitwise equal
    for g, w in zip(got[1:], want[1:], strict=False):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("sizes", [[3, 8, 8, 4], [9, 64, 64, 12], [2, 5, 1]])
def test_whole_bounds_agree_with_the_reference_path(sizes):
    net = random_mlp(sizes, seed=4)
    m = sizes[-1]
    coeffs = _rng(5).integers(-1, 2, (3, m)).astype(np.float64)
    layers = bounds.engine_layers(net, coeffs, np.zeros(3))
    rng = _rng(6)
    lo = rng.uniform(-1, 1, (40, sizes[0]))
    hi = lo + rng.uniform(0, 0.2, lo.shape)
    l32 = bounds.prepare32(layers)
    fast = bounds.interval32(l32, lo, hi, True, fused=True)
    slow = bounds.interval32(l32, lo, hi, True, fused=False)
    for f, s in zip(fast, slow, strict=False):
        np.testing.assert_allclose(f, s, rtol=1e-5, atol=1e-6)
    fast = bounds.symbolic_bounds(layers, lo, hi, fused=True)
    slow = bounds.symbolic_bounds(layers, lo, hi, fused=False)
    for f, s in zip(fast, slow, strict=False):
        np.testing.assert_allclose(f, s, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("margin", [False, True])
def test_linear_bounds_agree_with_the_reference_path(margin):
    net = random_mlp([4, 10, 10, 3], seed=8)
    coeffs = _rng(9).integers(-1, 2, (3, 3)).astype(np.float64)
    layers = bounds.engine_layers(net, coeffs, np.zeros(3))
    rng = _rng(10)
    lo = rng.uniform(-1, 1, (30, 4))
    hi = lo + rng.uniform(0, 0.3, lo.shape)
    start = rng.dirichlet(np.ones(3), 30) if margin else None
    fast = bounds.symbolic_linear(layers, lo, hi, start=start, fused=True)
    slow = bounds.symbolic_linear(layers, lo, hi, start=start, fused=False)
    for f, s in zip(fast[:3], slow[:3], strict=True):
        np.testing.assert_allclose(f, s, rtol=1e-10, atol=1e-10)
    for name in ("lower_coef", "lower_const", "upper_coef", "upper_const"):
        got, want = getattr(fast[3], name), getattr(slow[3], name)
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("two_sided", [False, True])
@pytest.mark.parametrize("n_prev", [1, 9])
def test_shared_step_matches_the_per_row_step(n_prev, two_sided):
    """The one-GEMM step for rows every box shares computes what the per-row step does
    (relax_rows, then the GEMM with the weight), up to rounding: one-sided lines (ReLU) and
    lines with an offset on both sides (the other activations, §9)."""
    rng = _rng(11)
    b, n = 13, 20
    rows = rng.normal(0, 1, (2 * n, n))
    rows[rng.random(rows.shape) < 0.2] = 0.0
    if two_sided:
        slopes = {
            "lower_slope": rng.uniform(-0.2, 1, (b, n)),
            "upper_slope": rng.uniform(-0.2, 1, (b, n)),
        }
        extra = {"lower_offset": rng.normal(0, 1, (b, n))}
        offset = rng.normal(0, 1, (b, n))
    else:
        slopes = {
            "lower_slope": (rng.random((b, n)) < 0.5).astype(np.float64),
            "upper_slope": rng.uniform(0, 1, (b, n)),
        }
        extra = {}
        offset = rng.uniform(0, 1, (b, n))
    rel = bounds._Relaxed(
        lo=None, hi=None, a_max=None, offset=offset, eta=rng.uniform(0, 1e-6, (b, n)),
        **slopes, **extra,
    )  # fmt: skip
    rel.live = np.arange(n)
    rel.compact_arrays = rel.compact()
    rel.weight = rng.normal(0, 1, (n, n_prev))
    bias = rng.normal(0, 1, n)
    m_t, d_kappa, d_abs, d_err = bounds._shared_step(rows, rel, bias, 1e-14)
    arrays = rel.compact_arrays
    lam, *want = ref.relax_rows(
        np.broadcast_to(rows, (b, *rows.shape)), *arrays[:4], bias, 1e-14, *arrays[4:]
    )
    np.testing.assert_allclose(m_t.transpose(0, 2, 1), lam @ rel.weight, rtol=1e-12, atol=1e-12)
    for g, w in zip((d_kappa, d_abs, d_err), want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-13)


def test_relax_relu():
    rng = _rng(12)
    lo = rng.normal(0, 1, (40, 30))
    hi = lo + rng.uniform(0, 2, lo.shape)
    lo[0, :6] = [0.0, -1.0, -1.0, -2.0, np.nan, -1.0]
    hi[0, :6] = [1.0, 0.0, 1.0, 1.0, 1.0, np.nan]
    got = kernels.relax_relu(lo, hi)
    want = ref.relax_relu(lo, hi)
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(g, w)  # the same operations in the same order: bitwise
    ls, us, off = got
    unstable = (lo < 0) & (hi > 0)
    assert np.all(us[unstable] >= hi[unstable] / (hi[unstable] - lo[unstable]))
    assert np.all(off[~unstable] == 0) and np.all(ls[lo >= 0] == 1) and np.all(us[hi <= 0] == 0)


@pytest.mark.parametrize("transposed", [False, True])
def test_input_rows(transposed):
    rng = _rng(13)
    m = rng.normal(0, 1, (11, 7, 5) if transposed else (11, 5, 7))
    c0 = rng.normal(0, 1, (11, 7))
    r0 = rng.uniform(0, 1, (11, 7)) * (rng.random((11, 7)) < 0.8)
    got = kernels.input_rows(m, c0, r0, transposed)
    want = ref.input_rows(m, c0, r0, transposed)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-13, atol=1e-14)
    lin, _, abs_sum = got
    rows = m.transpose(0, 2, 1) if transposed else m
    corners = c0[:, None, :] - r0[:, None, :] * np.sign(rows)  # each row's minimiser
    np.testing.assert_allclose(lin, np.einsum("brn,brn->br", rows, corners), rtol=1e-12)
    np.testing.assert_allclose(abs_sum, np.abs(rows).sum(axis=1), rtol=1e-13)


def test_enclose64_and_outward64():
    rng = _rng(14)
    lo = rng.normal(0, 3, (60, 9))
    hi = lo + rng.uniform(0, 1, lo.shape) * (rng.random(lo.shape) < 0.8)
    lo[0, :3], hi[0, :3] = [1.0, -np.inf, 0.0], [np.inf, np.inf, 0.0]
    with np.errstate(invalid="ignore"):
        got, want = kernels.enclose64(lo, hi, 1.25, 0.5), ref.enclose64(lo, hi, 1.25, 0.5)
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(g, w, equal_nan=True)  # the same operations: bitwise
    c, r = kernels.enclose64(lo[1:], hi[1:], 1.0, 0.0)
    assert np.all(c - r <= lo[1:]) and np.all(c + r >= hi[1:])
    cz, rz = rng.normal(0, 1, (60, 5)), rng.uniform(0, 1, (60, 5))
    bias, const = rng.normal(0, 1, 5), rng.uniform(0, 1e-9, 5)
    got = kernels.outward64(cz, rz, bias, const, 1.0 + 1e-14)
    want = ref.outward64(cz, rz, bias, const, 1.0 + 1e-14)
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(g, w)
