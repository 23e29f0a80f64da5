"""A shield built from a real measure run is sound: independent sampling through onnxruntime."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.api import check
from ivspec.network.mlp import random_mlp
from ivspec.problem import Measure
from ivspec.shield import Shield, ShieldedPolicy
from tests.shield.helpers import never_chosen, pinned_region

ACTION = 5  # chosen on about 1% of the plane x0 == 1 by this network: partly proven safe


@pytest.fixture(scope="module")
def setting():
    net = random_mlp([9, 16, 16, 12], seed=3)
    rng = np.random.default_rng(0)
    xs = rng.random((6000, 9)).astype(np.float32)
    xs[:, 0] = 1.0
    lo, hi = pinned_region(0, 1.0)
    return net, never_chosen("theta", lo, hi, ACTION), xs, net.run_onnx(xs)


RUNS = pytest.mark.parametrize(
    "options",
    [dict(mode="measure", timeout=20, max_subareas=4000), dict(uniform=1024)],
    ids=["measure", "uniform"],
)


@RUNS
def test_shield_forbids_every_sampled_choice_of_the_action(setting, options) -> None:
    net, problem, xs, ys = setting
    report = check(net, [problem], **options)
    result = report.properties[0]
    assert 0.0 < result.failure_rate < 1.0
    shield = Shield.from_report(report)
    allowed = shield.allowed(xs)
    chosen = ys.argmax(axis=1) == ACTION
    assert chosen.any()
    assert not (chosen & allowed[:, ACTION]).any()  # soundness: no chosen point slips through
    forbidden = 1.0 - allowed[:, ACTION].mean()
    # the sub-areas are the reported ones: they cover the failure rate, exactly under uniform
    # subdivision; measure mode keeps a partly credited sub-area whole, so it may cover more
    assert forbidden >= result.failure_rate - 0.05
    if "uniform" in options:
        assert abs(forbidden - result.failure_rate) < 0.05
    assert allowed[:, [a for a in range(12) if a != ACTION]].all()
    policy = ShieldedPolicy(net.run_onnx, shield)
    taken = [policy(x) for x in xs[chosen][:20]]
    assert ACTION not in taken and policy.interventions == len(taken)


@RUNS
def test_sub_areas_measure_the_failure_rate_where_a_pinned_box_meets_a_free_one(
    setting, options
) -> None:
    """The plane x0 == 1 beside the band x0 in [0.9, 1]: the plane has no volume (the
    engine weighs it 0), and the shield's check measures the sub-areas as the engine does."""
    net = setting[0]
    plane_lo, plane_hi = pinned_region(0, 1.0)
    band_lo, band_hi = np.zeros(9), np.ones(9)
    band_lo[0] = 0.9
    problem = never_chosen(
        "mixed", np.vstack([plane_lo, band_lo]), np.vstack([plane_hi, band_hi]), ACTION
    )
    report = check(net, [problem], **options)
    result = report.properties[0]
    assert 0.0 < result.failure_rate < 1.0
    measure = Measure.of_problem(problem)
    covered = measure.volumes(result.unsafe_lo, result.unsafe_hi).sum() / measure.total
    assert covered >= result.failure_rate * (1 - 1e-9)  # partly credited sub-areas: whole
    if "uniform" in options:
        assert covered == pytest.approx(result.failure_rate, rel=1e-9)
    assert Shield.from_report(report).property_names == ("mixed",)


def test_shield_from_the_shipped_panda_spec_has_its_regions(setting) -> None:
    from tests.conftest import REPO

    net = setting[0]
    report = check(
        net,
        REPO / "specs" / "panda_workspace.ivs",
        uniform=16,
        properties=["theta_0L", "band_0L", "theta_0R"],
    )
    shield = Shield.from_report(report)
    assert shield.property_names == ("theta_0L", "theta_0R", "band_0L")  # spec order
    assert shield.property_actions == (0, 1, 0)
    edge = shield.region_lo[shield.region_property == 2][0, 0]  # the band's lower face
    assert abs(edge - (1 - 2 / 240)) < 1e-12
    x = np.full(9, 0.5)
    for value, expected in (
        (1.0, [True, False]),
        (edge, [True, False]),
        (np.nextafter(edge, 0.0), [False, False]),
        (0.0, [False, True]),
    ):
        x[0] = value
        np.testing.assert_array_equal(shield.in_region(x)[:2], expected)
        assert not shield.in_region(x)[2:].any()
        # every sub-area left unproven forbids its action; the rest of the mask stays True
        assert shield.allowed(x)[2:].all()
