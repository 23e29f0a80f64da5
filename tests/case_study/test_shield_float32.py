"""The shield's float32 widening and the vectorised batch correction."""

from __future__ import annotations

import numpy as np
import pytest

import ivspec
from ivspec.floats import widen_float32
from ivspec.network.mlp import random_mlp
from ivspec.shield import Kind, Shield

SPEC = "specs/panda_workspace.ivs"


def test_widen_float32_contains_the_boxes_and_float32_rounding() -> None:
    rng = np.random.default_rng(0)
    lo = rng.random((200, 9))
    hi = lo + rng.random((200, 9)) * 0.1
    lo[0, 0], hi[0, 0] = 0.0, 2 / 240
    for ulps in (0, 1, 3):
        wlo, whi = widen_float32(lo, hi, ulps)
        assert np.all(wlo <= lo) and np.all(whi >= hi)
        assert np.all(wlo.astype(np.float32) == wlo) and np.all(whi.astype(np.float32) == whi)
        # every float32 rounding of a point of the box lies in the widened box
        for x in (lo, hi, (lo + hi) / 2):
            f = x.astype(np.float32).astype(np.float64)
            assert np.all((wlo <= f) & (f <= whi))
    assert np.float64(np.float32(2 / 240)) > 2 / 240  # the gap the widening closes
    wlo, whi = widen_float32(lo, hi, 0)
    assert whi[0, 0] == np.float64(np.float32(2 / 240))
    wlo, whi = widen_float32(lo, hi, 2)
    step = np.nextafter(np.nextafter(np.float32(2 / 240), np.float32(1)), np.float32(1))
    assert whi[0, 0] == np.float64(step) and wlo[0, 0] < 0
    exact = np.array([[0.5]])
    assert widen_float32(exact, exact, 0)[0][0, 0] == 0.5  # float32 corners stay put


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    net = random_mlp([9, 16, 16, 12], seed=3)
    return ivspec.check(net, SPEC, properties=["band_0R"], uniform=64, method="interval")


def test_widened_shield_forbids_just_outside_the_band(report) -> None:
    result = report.properties[0]
    assert result.problem.action == 1 and result.failure_rate > 0
    exact = Shield.from_report(report)
    wide = Shield.from_report(report, widen_ulps=2)
    # a joint a hair below -118 degrees: float32 puts the observation just above 2/240
    joint = np.float32((-118.0 - 1e-9 + 120.0) / 240.0)
    face = result.problem.cases[0].hi[0, 0]  # the band's upper face, about 2/240
    assert np.float64(joint) > face
    lo, hi = result.unsafe_lo, result.unsafe_hi
    on_face = np.flatnonzero(hi[:, 0] == face)
    assert on_face.size
    x = ((lo[on_face[0]] + hi[on_face[0]]) / 2).astype(np.float32)
    x[0] = joint
    assert exact.allowed(x)[1] and not exact.in_region(x)[1]
    assert not wide.allowed(x)[1] and wide.in_region(x)[1]
    q = np.zeros(12)
    q[1] = 1.0
    assert exact.action(x, q) == 1
    assert wide.decide(x, q).kind is Kind.SUBSTITUTED and wide.action(x, q) != 1
    with pytest.raises(ValueError, match="widen_ulps"):
        Shield.from_report(report, widen_ulps=-1)


def test_widening_survives_save_and_load(report, tmp_path) -> None:
    wide = Shield.from_report(report, widen_ulps=1)
    np.testing.assert_array_equal(wide.unsafe_hi, report.properties[0].unsafe_hi)  # as given
    wide.save(tmp_path / "s.npz")
    loaded = Shield.from_unsafe_areas(tmp_path / "s.npz")
    assert loaded.widen_ulps == 1
    exact = Shield.from_unsafe_areas(tmp_path / "s.npz", widen_ulps=None)
    assert exact.widen_ulps == 1  # None means: as the file says
    rng = np.random.default_rng(2)
    xs = rng.random((500, 9)).astype(np.float32)
    xs[:, 0] = np.float32(report.properties[0].problem.cases[0].hi[0, 0]) + np.float32(1e-9)
    np.testing.assert_array_equal(loaded.allowed(xs), wide.allowed(xs))
    assert not wide.allowed(xs)[:, 1].all()


def test_decide_batch_matches_decide_on_many_forbidden_rows(report) -> None:
    shield = Shield.from_report(report, widen_ulps=2)
    rng = np.random.default_rng(5)
    xs = rng.random((400, 9)).astype(np.float32)
    xs[:300, 0] = rng.random(300) * (2 / 240)
    qs = rng.normal(size=(400, 12))
    qs[::2, 1] += 4
    batch = shield.decide_batch(xs, qs)
    singles = [shield.decide(x, q) for x, q in zip(xs, qs, strict=True)]
    np.testing.assert_array_equal(batch.actions, [d.action for d in singles])
    np.testing.assert_array_equal(batch.kinds, [d.kind.value for d in singles])
    assert (batch.kinds == Kind.SUBSTITUTED.value).sum() > 50


@pytest.mark.parametrize("widen", [None, 2])
def test_per_property_trees_give_the_same_answers(monkeypatch, widen) -> None:
    import ivspec.shield.monitor as monitor

    net = random_mlp([9, 16, 16, 12], seed=4)
    rep = ivspec.check(
        net, SPEC, properties=["theta_1*", "band_1*", "band_2L"], mode="measure", timeout=0.3
    )
    shared = Shield.from_report(rep, widen_ulps=widen)
    assert shared._by_property is None
    monkeypatch.setattr(monitor, "DEGRADED_DUPLICATION", 0.0)
    split = Shield.from_report(rep, widen_ulps=widen)
    assert split._by_property is not None
    rng = np.random.default_rng(7)
    xs = rng.random((3000, 9))
    xs[:1000, 1] = rng.choice(
        [0.0, 1.0, 1 / 240, 1 - 1 / 240, np.float32(2 / 240), np.float32(1 - 2 / 240), 2 / 240],
        1000,
    )
    xs[1000:1500, 2] = np.float32(1 - 2 / 240)
    lo = np.concatenate([p.unsafe_lo for p in rep.properties])
    xs[1500:2000] = lo[rng.integers(0, lo.shape[0], 500)]  # on sub-area corners
    xs = xs.astype(np.float32)
    np.testing.assert_array_equal(split.allowed(xs), shared.allowed(xs))
    for x in xs[:50]:
        np.testing.assert_array_equal(split.allowed(x), shared.allowed(x))
    q = rng.normal(size=(3000, 12))
    np.testing.assert_array_equal(
        split.decide_batch(xs, q).actions, shared.decide_batch(xs, q).actions
    )
    assert not shared.allowed(xs).all()
