"""A parent's hidden-layer bounds as a child's ``prior``, and the split's looseness scores."""

from __future__ import annotations

import numpy as np

from ivspec.engine.bounds import Bounder
from tests.engine import test_bounds as tb


def test_a_prior_tighter_than_the_childs_own_bounds_is_used():
    # a box's own hidden bounds, fed back as its prior, give the same bounds again; a prior
    # cut to the middle half of each neuron's range (not sound: only to see it is read)
    # makes every hidden bound at least that tight
    net, coeffs, consts, rng = tb._random_case(3, np.float32)
    lo, hi = tb._boxes(rng, net.n_inputs, 16, np.float32)
    bounder = Bounder(net, coeffs, consts)
    own = bounder.bound(lo, hi)
    again = bounder.bound(lo, hi, prior=own.hidden)
    assert np.array_equal(again.hidden[0], own.hidden[0])
    assert np.array_equal(again.lower, own.lower) and np.array_equal(again.upper, own.upper)
    mid, half = (own.hidden[0] + own.hidden[1]) / 2, (own.hidden[1] - own.hidden[0]) / 4
    cut = bounder.bound(lo, hi, prior=(mid - half, mid + half))
    assert np.all(cut.hidden[0] >= mid - half) and np.all(cut.hidden[1] <= mid + half)
    assert np.any(cut.hidden[0] > own.hidden[0])


def test_relaxation_influence_equals_the_reach_arrays():
    # the bounder's row-vector form against the definition: for every box, each neuron's
    # reach on each input as an explicit (neurons, inputs) matrix, layer after layer, its
    # triangle's height weighted by its reach on the atoms
    net, coeffs, consts, rng = tb._random_case(5, np.float64)
    lo, hi = tb._boxes(rng, net.n_inputs, 40, np.float64)
    bounder = Bounder(net, coeffs, consts)
    res = bounder.bound(lo, hi)
    score = bounder.relaxation_influence(lo, hi, res.hidden)
    expected = np.zeros_like(score)
    for b in range(lo.shape[0]):
        reach, start = np.diag(hi[b] - lo[b]), 0
        for k, layer in enumerate(bounder.layers[:-1]):
            stop = start + layer.n_out
            low, up = res.hidden[0][b, start:stop], res.hidden[1][b, start:stop]
            reach = np.abs(layer.weight) @ reach  # (n_k, n_in)
            height = np.where((low < 0) & (up > 0), up * -low / (up - low), 0.0)
            after = np.abs(bounder.layers[-1].weight).sum(axis=0)  # the atoms' reach on it
            for later in reversed(bounder.layers[k + 1 : -1]):
                after = after @ np.abs(later.weight)
            height = height * after
            total = reach.sum(axis=1)
            weight = np.where(total > 0, height / np.where(total > 0, total, 1.0), 0.0)
            expected[b] += weight @ reach
            reach = reach * (up > 0)[:, None]
            start = stop
    assert score.shape == (40, net.n_inputs) and np.any(expected > 0)
    # one positive factor on every layer's weights is immaterial: each box's shares are used
    shares, want = (a / np.maximum(a.sum(axis=1, keepdims=True), 1e-300) for a in (score, expected))
    assert np.allclose(shares, want, rtol=1e-12, atol=1e-15)
