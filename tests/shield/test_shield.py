"""Shield semantics: masks, union across properties, substitution, building and loading."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.engine.verify import box_weights
from ivspec.errors import IvspecError
from ivspec.report.areas import UnsafeAreas, write_unsafe_areas
from ivspec.shield import Kind, Shield
from tests.shield.helpers import (
    N_IN,
    N_OUT,
    never_chosen,
    pinned_region,
    quadrants,
    report,
    result,
)


def point(**coords: float) -> np.ndarray:
    x = np.full(N_IN, 0.3)
    for name, value in coords.items():
        x[int(name[1:])] = value
    return x


@pytest.fixture(scope="module")
def panda_like():
    """Three properties: x0 == 1 forbids 0, the band x0 in [0.9, 1] forbids 0 too, and
    x0 == 0 forbids 1; plus one without an action. Each region is split in 4 quadrants
    (x1, x2 halves) and some quadrants are left unproven."""
    lo, hi = pinned_region(0, 1.0)
    qlo, qhi = quadrants(lo, hi)
    limit = result(never_chosen("theta0L", lo, hi, 0), qlo[:1], qhi[:1], 0.25, [True])
    blo, bhi = np.zeros(N_IN), np.ones(N_IN)
    blo[0] = 0.9
    b_qlo, b_qhi = quadrants(blo, bhi)
    band = result(never_chosen("band0L", blo, bhi, 0), b_qlo[3:], b_qhi[3:], 0.25)
    lo1, hi1 = pinned_region(0, 0.0)
    q1lo, q1hi = quadrants(lo1, hi1)
    right = result(never_chosen("theta0R", lo1, hi1, 1), q1lo[1:3], q1hi[1:3], 0.5)
    other = result(
        never_chosen("no_action", np.zeros(N_IN), np.ones(N_IN), None),
        np.zeros((1, N_IN)),
        np.ones((1, N_IN)),
        1.0,
    )
    rep = report(limit, other, band, right)
    return rep, Shield.from_report(rep)


def test_from_report_keeps_only_properties_with_an_action(panda_like) -> None:
    _, shield = panda_like
    assert shield.property_names == ("theta0L", "band0L", "theta0R")
    assert shield.property_actions == (0, 0, 1)
    assert shield.n_actions == N_OUT and shield.n_inputs == N_IN
    assert shield.unsafe_lo.shape == (4, N_IN)
    np.testing.assert_array_equal(shield.unsafe_proven, [True, False, False, False])


def test_allowed_unions_the_properties_forbidding_an_action(panda_like) -> None:
    _, shield = panda_like
    everything = np.ones(N_OUT, bool)
    no0 = everything.copy()
    no0[0] = False
    no1 = everything.copy()
    no1[1] = False
    # x0 == 1, quadrant 00 (x1, x2 < 0.5): theta0L's unsafe sub-area
    np.testing.assert_array_equal(shield.allowed(point(x0=1.0, x1=0.2, x2=0.2)), no0)
    # x0 == 1, quadrant 11: band0L's unsafe sub-area (theta0L proved it safe)
    np.testing.assert_array_equal(shield.allowed(point(x0=1.0, x1=0.7, x2=0.7)), no0)
    # inside the band only, quadrant 11
    np.testing.assert_array_equal(shield.allowed(point(x0=0.95, x1=0.7, x2=0.7)), no0)
    # x0 == 1, quadrant 01: proven safe by both
    np.testing.assert_array_equal(shield.allowed(point(x0=1.0, x1=0.2, x2=0.7)), everything)
    # x0 == 0: theta0R's quadrants 01 and 10; the shared edge x1 = x2 = 0.5 is in both
    np.testing.assert_array_equal(shield.allowed(point(x0=0.0, x1=0.7, x2=0.2)), no1)
    np.testing.assert_array_equal(shield.allowed(point(x0=0.0, x1=0.5, x2=0.5)), no1)
    np.testing.assert_array_equal(shield.allowed(point(x0=0.0, x1=0.7, x2=0.7)), everything)
    # just off the pinned plane: outside theta0R's region
    np.testing.assert_array_equal(shield.allowed(point(x0=1e-9, x1=0.7, x2=0.2)), everything)
    # the face x0 = 0.9 of the band belongs to it (closed boxes)
    np.testing.assert_array_equal(shield.allowed(point(x0=0.9, x1=0.5, x2=0.5)), no0)


def test_allowed_batch_matches_single_calls(panda_like) -> None:
    _, shield = panda_like
    rng = np.random.default_rng(0)
    xs = rng.random((200, N_IN))
    xs[:, 0] = rng.choice([0.0, 0.9, 0.95, 1.0, 0.5], 200)
    xs[:50, 1:3] = 0.5
    batch = shield.allowed(xs)
    assert batch.shape == (200, N_OUT)
    for x, row in zip(xs, batch, strict=True):
        np.testing.assert_array_equal(shield.allowed(x), row)
    assert not batch[:, 0].all() and not batch[:, 1].all() and batch[:, 2:].all()


def test_action_keeps_an_allowed_argmax_with_ties_to_the_lowest_index(panda_like) -> None:
    _, shield = panda_like
    q = np.zeros(N_OUT)
    q[[3, 5]] = 2.0
    d = shield.decide(point(x0=1.0, x1=0.2, x2=0.2), q)
    assert (d.action, d.kind) == (3, Kind.KEPT) and not d.intervened
    q = np.zeros(N_OUT)  # all tie: argmax is 0, forbidden here; substitute: 1 (lowest left)
    d = shield.decide(point(x0=1.0, x1=0.2, x2=0.2), q)
    assert (d.action, d.proposed, d.kind) == (1, 0, Kind.SUBSTITUTED)


def test_substitute_is_best_by_q_among_actions_whose_region_excludes_obs(panda_like) -> None:
    rep, _ = panda_like
    # a property forbidding action 2 on all of x0 == 1, proven safe everywhere (no sub-area)
    lo, hi = pinned_region(0, 1.0)
    proven_safe = result(
        never_chosen("theta1L", lo, hi, 2), np.zeros((0, N_IN)), np.zeros((0, N_IN)), 0.0
    )
    shield = Shield.from_report(report(*rep.properties, proven_safe))
    x = point(x0=1.0, x1=0.2, x2=0.2)
    assert shield.allowed(x)[2]  # the verifier proved the policy never picks 2 here ...
    np.testing.assert_array_equal(shield.in_region(x)[:3], [True, False, True])
    q = np.arange(N_OUT, dtype=float)[::-1].copy()  # 0 best, then 1, 2, ...
    q[2] = 100.0
    q[0] = 200.0
    # ... but 2's region contains x, so the substitute skips it: 1 is next best
    assert shield.action(x, q) == 1
    q[1] = -5.0
    assert shield.action(x, q) == 3


def test_fallback_when_every_region_contains_obs_and_unshielded_when_all_forbidden() -> None:
    lo, hi = np.zeros(N_IN), np.ones(N_IN)
    qlo, qhi = quadrants(lo, hi)
    results = [
        result(never_chosen(f"p{k}", lo, hi, k), qlo[:2], qhi[:2], 0.5) for k in range(N_OUT - 1)
    ]  # actions 0..10 forbidden on x1 < 0.5
    last = result(never_chosen("p11", lo, hi, 11), qlo[:1], qhi[:1], 0.25)  # 11: x1,x2 < .5
    shield = Shield.from_report(report(*results, last))
    q = np.linspace(1, 0, N_OUT)
    d = shield.decide(point(x1=0.2, x2=0.7), q)  # every region holds x; only 11 allowed
    assert (d.action, d.kind) == (11, Kind.FALLBACK) and d.breaks_spec
    d = shield.decide(point(x1=0.2, x2=0.2), q)  # everything forbidden: keep the argmax
    assert (d.action, d.kind) == (0, Kind.UNSHIELDED) and d.breaks_spec
    d = shield.decide(point(x1=0.7, x2=0.2), q)
    assert (d.action, d.kind) == (0, Kind.KEPT)


def test_actions_batch_matches_action(panda_like) -> None:
    _, shield = panda_like
    rng = np.random.default_rng(1)
    xs = rng.random((300, N_IN))
    xs[:, 0] = rng.choice([0.0, 1.0, 0.95], 300)
    qs = rng.normal(size=(300, N_OUT))
    qs[::3, 0] += 5
    qs[1::3, 1] += 5
    got = shield.actions(xs, qs)
    singles = [shield.decide(x, q) for x, q in zip(xs, qs, strict=True)]
    np.testing.assert_array_equal(got, [d.action for d in singles])
    assert (got != qs.argmax(axis=1)).any()
    batch = shield.decide_batch(xs, qs)
    np.testing.assert_array_equal(batch.proposed, qs.argmax(axis=1))
    np.testing.assert_array_equal(batch.intervened, [d.intervened for d in singles])
    assert batch.intervened.sum() == (got != qs.argmax(axis=1)).sum() > 0
    assert not batch.breaks_spec.any()


def test_input_validation(panda_like) -> None:
    _, shield = panda_like
    with pytest.raises(ValueError, match="q_values"):
        shield.action(point(), np.zeros(N_OUT - 1))
    with pytest.raises(ValueError, match="q_values"):
        shield.action(point(), np.full(N_OUT, np.nan))
    with pytest.raises(ValueError, match="NaN"):
        shield.allowed(np.full(N_IN, np.nan))
    with pytest.raises(ValueError, match="shape"):
        shield.allowed(np.zeros(N_IN + 1))


def test_coverage_check_rejects_a_report_missing_sub_areas() -> None:
    lo, hi = pinned_region(0, 1.0)
    qlo, qhi = quadrants(lo, hi)
    short = result(never_chosen("theta0L", lo, hi, 0), qlo[:1], qhi[:1], 0.75)
    with pytest.raises(ValueError, match="cover 0.25"):
        Shield.from_report(report(short))
    assert Shield.from_report(report(short), check_coverage=False).unsafe_lo.shape[0] == 1


def test_coverage_weighs_a_box_pinned_beside_a_free_one_as_the_engine_does() -> None:
    """A region of a box pinned in x0 and a box free in x0: the pinned box has no volume
    (engine weight 0), so the free box's sub-areas alone make up the failure rate."""
    pinned_lo, pinned_hi = pinned_region(0, 1.0)
    free_lo, free_hi = np.zeros(N_IN), np.ones(N_IN)
    free_hi[0] = 0.5
    problem = never_chosen(
        "mixed", np.vstack([pinned_lo, free_lo]), np.vstack([pinned_hi, free_hi]), 0
    )
    assert [w.tolist() for w in box_weights(problem)] == [[0.0, 1.0]]
    qlo, qhi = quadrants(free_lo, free_hi)
    shield = Shield.from_report(report(result(problem, qlo[:2], qhi[:2], 0.5)))
    assert shield.unsafe_lo.shape[0] == 2
    with pytest.raises(ValueError, match="cover 0.25"):
        Shield.from_report(report(result(problem, qlo[:1], qhi[:1], 0.5)))


def test_a_report_without_actions_is_a_user_error() -> None:
    other = result(
        never_chosen("no_action", np.zeros(N_IN), np.ones(N_IN), None),
        np.zeros((0, N_IN)),
        np.zeros((0, N_IN)),
        0.0,
    )
    with pytest.raises(IvspecError) as err:
        Shield.from_report(report(other))
    assert err.value.diagnostics[0].code == "E803"


def _same_answers(a: Shield, b: Shield) -> None:
    rng = np.random.default_rng(5)
    xs = rng.random((300, N_IN))
    xs[:, 0] = rng.choice([0.0, 0.9, 1.0, 0.5], 300)
    xs[::2, 1:3] = rng.choice([0.0, 0.5, 1.0], (150, 2))
    np.testing.assert_array_equal(a.allowed(xs), b.allowed(xs))
    np.testing.assert_array_equal(a.in_region(xs), b.in_region(xs))
    assert a.property_names == b.property_names
    assert a.property_actions == b.property_actions


def test_npz_round_trip_of_a_saved_shield(panda_like, tmp_path) -> None:
    _, shield = panda_like
    shield.save(tmp_path / "areas.npz")
    loaded = Shield.from_unsafe_areas(tmp_path / "areas.npz")
    _same_answers(shield, loaded)
    np.testing.assert_array_equal(loaded.unsafe_proven, shield.unsafe_proven)


def test_npz_written_like_the_cli(panda_like, tmp_path) -> None:
    rep, shield = panda_like
    path = tmp_path / "cli.npz"
    write_unsafe_areas(rep, path)
    _same_answers(shield, Shield.from_unsafe_areas(path))


def test_npz_without_shield_keys_or_unreadable_is_a_user_error(panda_like, tmp_path) -> None:
    rep, _ = panda_like
    path = tmp_path / "plain.npz"
    plain = UnsafeAreas.from_report(rep).arrays()
    del plain["region_lo"]
    np.savez_compressed(path, **plain)
    with pytest.raises(IvspecError) as err:
        Shield.from_unsafe_areas(path)
    assert err.value.diagnostics[0].code == "E802"
    assert "region_lo" in err.value.diagnostics[0].message
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    with pytest.raises(IvspecError) as err:
        Shield.from_unsafe_areas(junk)
    assert err.value.diagnostics[0].code == "E801"
    with pytest.raises(IvspecError) as err:
        Shield.from_unsafe_areas(tmp_path / "missing.npz")
    assert err.value.diagnostics[0].code == "E801"
    bad = UnsafeAreas.from_report(rep).arrays()
    bad["property"] = bad["property"] + 10
    np.savez(tmp_path / "bad.npz", **bad)
    with pytest.raises(IvspecError) as err:
        Shield.from_unsafe_areas(tmp_path / "bad.npz")
    assert err.value.diagnostics[0].code == "E802"


def test_from_arrays_rejects_boxes_of_the_wrong_width() -> None:
    good = dict(
        n_actions=N_OUT,
        property_names=["p"],
        property_actions=[0],
        unsafe_lo=np.zeros((8, N_IN)),
        unsafe_hi=np.ones((8, N_IN)),
        unsafe_property=np.zeros(8),
        region_lo=np.zeros((1, N_IN)),
        region_hi=np.ones((1, N_IN)),
        region_property=[0],
    )
    assert Shield.from_arrays(**good).unsafe_lo.shape == (8, N_IN)
    with pytest.raises(ValueError, match="unsafe_lo must be"):
        Shield.from_arrays(**{**good, "unsafe_lo": np.zeros((9, N_IN - 1))})
    with pytest.raises(ValueError, match="without a region box"):
        Shield.from_arrays(
            **{
                **good,
                "region_property": [],
                "region_lo": np.zeros((0, N_IN)),
                "region_hi": np.zeros((0, N_IN)),
            }
        )
    with pytest.raises(ValueError, match="actions must lie"):
        Shield.from_arrays(**{**good, "property_actions": [N_OUT]})
