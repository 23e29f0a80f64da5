"""Safe halfspaces of partly credited sub-areas: the run-time test against exact rationals
and its numpy twin, the index and the shield against onnxruntime, the file's columns."""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import numpy as np
import pytest

import ivspec
from ivspec.errors import IvspecError
from ivspec.network.mlp import random_mlp
from ivspec.report.areas import UnsafeAreas
from ivspec.shield import BoxIndex, Shield, reference
from ivspec.shield import kernels as K
from tests.shield.helpers import bisect_leaves

U = 2.0**-53
UNIFORM = 40_000

SPEC = ivspec.parse_spec(
    """
    inputs x[2] in [0, 1]
    outputs y[3]
    property never_0: x in [0, 1] => argmax != y0
    property never_1_left: x0 in [0, 0.5] and x1 in [0, 1] => argmax != y1
    """
)
"""Two properties whose regions overlap, on a 2-input net choosing all three actions."""


def _exact(coef, const, x) -> tuple[Fraction, Fraction]:
    """The exact value of ``coef . x + const`` and the sum of its terms' magnitudes."""
    terms = [Fraction(float(c)) * Fraction(float(v)) for c, v in zip(coef, x, strict=True)]
    value = Fraction(float(const)) + sum(terms, Fraction(0))
    return value, sum((abs(t) for t in terms), Fraction(0))


def _near_zero_halfspaces(rng, d: int, m: int, x: np.ndarray):
    """``m`` halfspaces whose value at ``x`` is zero up to a few roundings, at every scale."""
    scale = 10.0 ** rng.uniform(-200, 200, (m, 1))
    coef = rng.normal(size=(m, d)) * scale * 10.0 ** rng.uniform(-8, 8, (m, d))
    coef[rng.random((m, d)) < 0.1] = 0.0
    dot = np.array([sum(float(c) * float(v) for c, v in zip(row, x, strict=True)) for row in coef])
    nudge = np.abs(dot) * rng.choice([0.0, 1e-17, -1e-17, 1e-15, -1e-15, 1e-9, -1e-9, 1e-3], m)
    return coef, -dot + nudge


@pytest.mark.parametrize("d", [1, 2, 5, 9])
def test_the_run_time_test_proves_only_what_exact_arithmetic_confirms(d: int) -> None:
    """Where the kernel proves a halfspace, its exact value at x less one float64 rounding
    of every x_j is positive; its numpy twin and its plain Python form agree with it; and
    it proves every halfspace positive by more than 1e-12 of its magnitudes."""
    rng = np.random.default_rng(d)
    plain = getattr(K._proven_safe, "py_func", K._proven_safe)
    proven_any = refused_any = 0
    for trial in range(60):
        x = rng.normal(size=d) * 10.0 ** rng.uniform(-5, 5, d)
        if trial % 2:
            x = x.astype(np.float32).astype(np.float64)
        coef, const = _near_zero_halfspaces(rng, d, 40, x)
        twin = reference.proven_safe(coef, const, x)
        for i in range(coef.shape[0]):
            row = np.append(coef[i], const[i])
            got = K._proven_safe(row, x)
            assert got == twin[i] == plain(row, x)
            value, magnitude = _exact(coef[i], const[i], x)
            if got:
                assert value - Fraction(U) * magnitude > 0
                proven_any += 1
            if value > Fraction(1e-12) * (magnitude + abs(Fraction(float(const[i])))):
                assert got
            if value <= 0:
                assert not got
                refused_any += 1
    assert proven_any > 100 and refused_any > 100


def test_the_run_time_test_refuses_what_it_cannot_bound() -> None:
    x = np.array([3.0, -2.0])
    cases = {
        "no halfspace": ([0.0, 0.0], -np.inf, False),
        "a constant": ([0.0, 0.0], 1e-300, True),
        "exactly zero": ([1.0, 1.0], -1.0, False),
        "overflow": ([1e308, 1e308], 1.0, False),
        "an overflowing constant": ([0.0, 0.0], np.inf, False),
        "underflow": ([1e-320, 0.0], 0.0, False),
    }
    for name, (coef, const, want) in cases.items():
        row = np.array([*coef, const])
        assert K._proven_safe(row, x) == want, name
        assert reference.proven_safe(row[None, :2], row[None, 2], x)[0] == want, name


def _index_with_halfspaces(rng, n: int, d: int):
    lo, hi = bisect_leaves(n, d, rng)
    labels = rng.integers(0, 3, n)
    centre = 0.5 * lo + 0.5 * hi
    coef = rng.normal(size=(n, d))
    const = -np.einsum("nd,nd->n", coef, centre)  # through the centre: cuts every box
    const[rng.random(n) < 0.3] = -np.inf
    coef[const == -np.inf] = 0.0
    return lo, hi, labels, coef, const


def _points(rng, lo, hi, count):
    pick = rng.integers(0, lo.shape[0], count)
    xs = lo[pick] + (hi[pick] - lo[pick]) * rng.random((count, lo.shape[1]))
    xs[: count // 4] = lo[pick[: count // 4]]  # corners, on faces shared with neighbours
    return xs


@pytest.mark.parametrize("seed", [0, 1])
def test_the_index_with_halfspaces_agrees_with_its_twin(seed: int) -> None:
    rng = np.random.default_rng(seed)
    lo, hi, labels, coef, const = _index_with_halfspaces(rng, 300, 3)
    index = BoxIndex.build(lo, hi, labels, 3, safe_coef=coef, safe_const=const, leaf_size=4)
    xs = _points(rng, lo, hi, 2000)
    want = reference.hits(lo, hi, labels, 3, xs, coef, const)
    np.testing.assert_array_equal(index.hits(xs), want)
    np.testing.assert_array_equal(
        index.hits(xs, credit=False), reference.hits(lo, hi, labels, 3, xs)
    )
    assert (index.hits(xs) != index.hits(xs, credit=False)).any()
    for x, row in zip(xs[:100], want[:100], strict=True):
        np.testing.assert_array_equal(index.hits(x), row)
        np.testing.assert_array_equal(index.hits_linear(x), row)
    np.testing.assert_array_equal(index.safe_const, const)
    np.testing.assert_array_equal(index.safe_coef, coef)
    mark = getattr(K._mark_one, "py_func", K._mark_one)  # the plain function
    for x, row in zip(xs[:40], want[:40], strict=True):
        out = np.empty(3, dtype=bool)
        mark(index._nodes, index._boxes, index._halfspaces, x, out, True, True)
        np.testing.assert_array_equal(out, row)


def test_the_index_refuses_bad_halfspaces() -> None:
    lo, hi, labels = np.zeros((2, 2)), np.ones((2, 2)), np.zeros(2)
    good = {"safe_coef": np.zeros((2, 2)), "safe_const": np.full(2, -np.inf)}
    BoxIndex.build(lo, hi, labels, 1, **good)
    for bad in (
        {"safe_coef": np.zeros((2, 3))},
        {"safe_const": np.zeros(3)},
        {"safe_coef": np.array([[np.nan, 0.0], [0.0, 0.0]])},
        {"safe_const": np.array([np.inf, 0.0])},
        {"safe_const": np.array([np.nan, 0.0])},
    ):
        with pytest.raises(ValueError, match="safe_c"):
            BoxIndex.build(lo, hi, labels, 1, **{**good, **bad})
    with pytest.raises(ValueError, match="together"):
        BoxIndex.build(lo, hi, labels, 1, safe_coef=good["safe_coef"])


# ---------------------------------------------------------------- a measure run's shield


@pytest.fixture(scope="module")
def run():
    """A measure run cut short at 100 sub-areas per property, so that many of its undecided
    sub-areas are partly credited; dense float32 samples of the square (first UNIFORM) and
    of its sub-areas' corners, and the actions onnxruntime picks there."""
    net = random_mlp([2, 16, 16, 3], seed=37)
    report = ivspec.check(net, SPEC, mode="measure", max_subareas=100, estimate=0)
    rng = np.random.default_rng(0)
    xs = rng.random((UNIFORM, 2)).astype(np.float32)
    lo = np.concatenate([p.unsafe_lo for p in report.properties])
    hi = np.concatenate([p.unsafe_hi for p in report.properties])
    pick = rng.integers(0, lo.shape[0], 4000)
    corners = np.where(rng.random((4000, 2)) < 0.5, lo[pick], hi[pick]).astype(np.float32)
    xs = np.vstack([xs, corners])  # sub-area corners and faces, where boxes meet
    return net, report, xs, net.run_onnx(xs).argmax(axis=1)


def _without_halfspaces(report):
    plain = [
        dataclasses.replace(p, unsafe_safe_coef=None, unsafe_safe_const=None)
        for p in report.properties
    ]
    return dataclasses.replace(report, properties=tuple(plain))


def test_a_measure_run_hands_its_halfspaces_to_the_shield(run) -> None:
    _, report, _, _ = run
    for result in report.properties:
        assert 0 < result.failure_rate < 1
        has = np.isfinite(result.unsafe_safe_const)
        assert has.sum() >= 20 and not (has & result.unsafe_proven).any()
    shield = Shield.from_report(report)
    areas = UnsafeAreas.from_report(report)
    np.testing.assert_array_equal(shield.unsafe_safe_const, areas.safe_const)
    np.testing.assert_array_equal(shield.unsafe_safe_coef, areas.safe_coef)


@pytest.mark.parametrize("widen", [None, 2])
def test_the_shield_never_lets_a_sampled_violating_state_through(run, widen) -> None:
    """At every sampled state where onnxruntime picks a property's forbidden action inside
    its region, the shield forbids it; and it allows strictly more states than the shield
    of the same run without halfspaces, and never fewer."""
    _, report, xs, chosen = run
    shield = Shield.from_report(report, widen_ulps=widen)
    boxes = Shield.from_report(_without_halfspaces(report), widen_ulps=widen)
    allowed, allowed_boxes = shield.allowed(xs), boxes.allowed(xs)
    for result in report.properties:
        k = result.problem.action
        inside = np.zeros(xs.shape[0], dtype=bool)
        for case in result.problem.cases:
            inside |= np.all((xs >= case.lo[:, None]) & (xs <= case.hi[:, None]), axis=2).any(0)
        violating = inside & (chosen == k)
        assert violating.sum() > 1000
        assert not (violating & allowed[:, k]).any()  # soundness
        assert not (allowed_boxes[:, k] & ~allowed[:, k]).any()
        uniform = inside[:UNIFORM]
        gained = (allowed[:UNIFORM, k] & ~allowed_boxes[:UNIFORM, k])[uniform].mean()
        assert gained > 0.02, f"{result.name}: halfspaces allow only {gained:.4f} more"
    for x, row in zip(xs[:200], allowed[:200], strict=True):
        np.testing.assert_array_equal(shield.allowed(x), row)


@pytest.mark.parametrize("widen", [None, 2])
def test_per_property_trees_use_the_halfspaces_as_the_shared_tree(run, monkeypatch, widen):
    import ivspec.shield.monitor as monitor

    _, report, xs, _ = run
    shared = Shield.from_report(report, widen_ulps=widen)
    assert shared._by_property is None
    monkeypatch.setattr(monitor, "DEGRADED_DUPLICATION", 0.0)
    split = Shield.from_report(report, widen_ulps=widen)
    assert split._by_property is not None
    # no shared tree beside them, and no copies of the sub-areas (a report's can be GBs)
    trees = [t for t in split._by_property[0] if t is not None]
    assert split._unsafe.stats["boxes"] == 0
    assert all(np.shares_memory(t.lo, split.unsafe_lo) for t in trees)
    assert split.index_stats["boxes"] == split.unsafe_lo.shape[0] == shared.index_stats["boxes"]
    shell = xs[:2000].copy()
    shell[:, 0] = np.float32(0.5) + np.float32(2**-24)  # just beyond never_1_left's face
    for points in (xs, shell):
        np.testing.assert_array_equal(split.allowed(points), shared.allowed(points))
    # sub-areas not in property order: the per-property trees take masks, same answers
    a = split.areas()
    order = np.random.default_rng(3).permutation(a.lo.shape[0])
    shuffled = Shield.from_arrays(
        n_actions=split.n_actions, property_names=split.property_names,
        property_actions=split.property_actions, unsafe_lo=a.lo[order], unsafe_hi=a.hi[order],
        unsafe_property=a.property[order], unsafe_proven=a.proven[order],
        region_lo=a.region_lo, region_hi=a.region_hi, region_property=a.region_property,
        widen_ulps=widen, unsafe_safe_coef=a.safe_coef[order],
        unsafe_safe_const=a.safe_const[order],
    )  # fmt: skip
    assert shuffled._by_property is not None
    np.testing.assert_array_equal(shuffled.allowed(xs), shared.allowed(xs))


def test_a_halfspace_does_not_count_outside_its_sub_area() -> None:
    """In the float32 shell around a region, an observation is judged at its projection
    onto the region with the box alone: its halfspace is proven on the sub-area only."""
    shield = Shield.from_arrays(
        n_actions=2,
        property_names=["p"],
        property_actions=[0],
        unsafe_lo=[[0.0, 0.0]],
        unsafe_hi=[[1.0, 0.5]],
        unsafe_property=[0],
        region_lo=[[0.0, 0.0]],
        region_hi=[[1.0, 1.0]],
        region_property=[0],
        unsafe_safe_coef=[[1.0, 0.0]],
        unsafe_safe_const=[-0.25],
        widen_ulps=2,
    )
    below = np.float64(np.nextafter(np.float32(0), np.float32(-1)))
    assert shield.allowed(np.array([0.75, 0.25]))[0]  # in the box, in its halfspace
    assert not shield.allowed(np.array([0.1, 0.25]))[0]  # in the box, not in it
    assert not shield.allowed(np.array([0.25, 0.25]))[0]  # on the halfspace's edge
    assert not shield.allowed(np.array([0.75, below]))[0]  # in the shell: the box counts
    assert shield.allowed(np.array([0.75, 0.75]))[0]  # proven safe


# ---------------------------------------------------------------- the file's columns


def test_the_npz_round_trip_with_and_without_halfspaces(run, tmp_path) -> None:
    _, report, xs, _ = run
    areas = UnsafeAreas.from_report(report)
    assert {"safe_coef", "safe_const"} <= set(areas.arrays())
    assert np.isneginf(areas.safe_const).any() and np.isfinite(areas.safe_const).any()
    areas.save(tmp_path / "with.npz")
    loaded = UnsafeAreas.load(tmp_path / "with.npz")
    for key, value in areas.arrays().items():
        np.testing.assert_array_equal(loaded.arrays()[key], value)
    old = UnsafeAreas.from_report(_without_halfspaces(report))
    assert old.safe_coef is None and "safe_const" not in old.arrays()
    old.save(tmp_path / "without.npz")
    with np.load(tmp_path / "without.npz") as data:
        assert "safe_coef" not in data.files
    assert UnsafeAreas.load(tmp_path / "without.npz").safe_const is None
    shield = Shield.from_report(report)
    shield.save(tmp_path / "shield.npz")
    again = Shield.from_unsafe_areas(tmp_path / "shield.npz")
    np.testing.assert_array_equal(again.allowed(xs), shield.allowed(xs))
    plain = Shield.from_unsafe_areas(tmp_path / "without.npz")
    assert plain.unsafe_safe_coef is None
    np.testing.assert_array_equal(
        plain.allowed(xs), Shield.from_report(_without_halfspaces(report)).allowed(xs)
    )


def test_bad_halfspace_columns_are_e802(run, tmp_path) -> None:
    _, report, _, _ = run
    good = UnsafeAreas.from_report(report).arrays()
    with_one = int(np.flatnonzero(np.isfinite(good["safe_const"]))[0])
    without_one = int(np.flatnonzero(np.isneginf(good["safe_const"]))[0])

    def changed(key, row, value):
        column = good[key].copy()
        column[row] = value
        return {key: column}

    proven = good["proven"].copy()
    proven[with_one] = True
    bad = {
        "a NaN coefficient": (changed("safe_coef", with_one, np.nan), "safe_coef must hold"),
        "an infinite coefficient": (changed("safe_coef", with_one, np.inf), "safe_coef must"),
        "a constant of +inf": (changed("safe_const", with_one, np.inf), "safe_const must"),
        "a NaN constant": (changed("safe_const", with_one, np.nan), "safe_const must"),
        "coefficients without a halfspace": (
            changed("safe_coef", without_one, 1.0),
            "needs safe_coef 0",
        ),
        "a halfspace on a proven unsafe sub-area": ({"proven": proven}, "proven unsafe"),
        "the wrong width": ({"safe_coef": good["safe_coef"][:, :1]}, "safe_coef must be"),
        "the wrong length": ({"safe_const": good["safe_const"][:-1]}, "safe_const must be"),
        "coefficients alone": ({"safe_const": None}, "come together"),
    }
    for name, (change, message) in bad.items():
        columns = {k: v for k, v in {**good, **change}.items() if v is not None}
        with pytest.raises(ValueError, match=message):
            UnsafeAreas.from_arrays(columns)
        path = tmp_path / "bad.npz"
        np.savez(path, **columns)
        for load in (UnsafeAreas.load, Shield.from_unsafe_areas):
            with pytest.raises(IvspecError) as err:
                load(path)
            assert err.value.diagnostics[0].code == "E802", name
            assert message.split()[0] in err.value.diagnostics[0].message, name


def test_from_arrays_checks_the_halfspaces() -> None:
    args = dict(
        n_actions=1,
        property_names=["p"],
        property_actions=[0],
        unsafe_lo=np.zeros((2, 2)),
        unsafe_hi=np.ones((2, 2)),
        unsafe_property=[0, 0],
        region_lo=np.zeros((1, 2)),
        region_hi=np.ones((1, 2)),
        region_property=[0],
        unsafe_proven=[True, False],
    )
    Shield.from_arrays(
        **args, unsafe_safe_coef=np.ones((2, 2)) * [[0], [1]], unsafe_safe_const=[-np.inf, 0]
    )
    with pytest.raises(ValueError, match="proven unsafe"):
        Shield.from_arrays(**args, unsafe_safe_coef=np.zeros((2, 2)), unsafe_safe_const=[0, 0])
    with pytest.raises(ValueError, match="together"):
        Shield.from_arrays(**args, unsafe_safe_coef=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="must be"):
        Shield.from_arrays(**args, unsafe_safe_coef=np.zeros((3, 2)), unsafe_safe_const=[0, 0, 0])
