"""The k-d tree over boxes (index.py, kernels.py) against its numpy twins (reference.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ivspec.shield import kernels as K
from ivspec.shield import reference
from ivspec.shield.index import BoxIndex
from tests.shield.helpers import bisect_leaves

D = 9


def grid_boxes(rng: np.random.Generator, n: int, steps: int = 4, flat: float = 0.2):
    """Boxes with corners on a 1/steps grid (shared faces), some dims of zero width."""
    a = rng.integers(0, steps + 1, (n, D))
    b = rng.integers(0, steps + 1, (n, D))
    lo, hi = np.minimum(a, b) / steps, np.maximum(a, b) / steps
    zero = rng.random((n, D)) < flat
    hi[zero] = lo[zero]
    return lo, hi


def probe_points(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, steps: int = 4):
    """Grid points (faces, corners), exact box corners, mixes of them, and random points."""
    grid = rng.integers(0, steps + 1, (300, D)) / steps
    corners = np.vstack([lo, hi])[rng.integers(0, 2 * lo.shape[0], 200)]
    mixed = np.where(rng.random((200, D)) < 0.5, grid[:200], rng.random((200, D)))
    return np.vstack([grid, corners, mixed, rng.random((200, D)), -grid[:20], 1 + grid[:20]])


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("leaf_size", [1, 8])
def test_grid_boxes_agree_with_linear_scan(seed: int, leaf_size: int) -> None:
    rng = np.random.default_rng(seed)
    lo, hi = grid_boxes(rng, 300)
    labels = rng.integers(0, 12, lo.shape[0])
    index = BoxIndex.build(lo, hi, labels, 12, leaf_size=leaf_size)
    xs = probe_points(rng, lo, hi)
    expected = reference.hits(lo, hi, labels, 12, xs)
    assert expected.any() and not expected.all()
    np.testing.assert_array_equal(index.hits(xs), expected)
    for x, want in zip(xs[::7], expected[::7], strict=True):
        np.testing.assert_array_equal(index.hits(x), want)
        np.testing.assert_array_equal(index.hits_linear(x), want)


@pytest.mark.parametrize("seed", range(3))
def test_bisection_leaves_agree_and_cover_the_cube(seed: int) -> None:
    rng = np.random.default_rng(seed)
    lo, hi = bisect_leaves(3000, D, rng)
    labels = rng.integers(0, 12, lo.shape[0])
    index = BoxIndex.build(lo, hi, labels, 12)
    # points on faces of the partition: coordinates snapped to a dyadic grid
    xs = np.vstack(
        [rng.random((300, D)), np.round(rng.random((300, D)) * 8) / 8, lo[:200], hi[:200]]
    )
    got = index.hits(xs)
    np.testing.assert_array_equal(got, reference.hits(lo, hi, labels, 12, xs))
    assert got.any(axis=1).all()  # a partition of the closed cube: every point is in a box
    stats = index.stats
    assert stats["stored"] < 2 * stats["boxes"]  # straddling duplicates stay few


def test_points_on_a_shared_face_belong_to_both_boxes() -> None:
    lo = np.zeros((2, D))
    hi = np.ones((2, D))
    hi[0, 0] = lo[1, 0] = 0.5  # two halves of the cube, sharing the face x0 = 0.5
    index = BoxIndex.build(lo, hi, np.array([0, 1]), 2, leaf_size=1)
    assert index.stats["leaves"] == 2
    face = np.full(D, 0.25)
    face[0] = 0.5
    np.testing.assert_array_equal(index.hits(face), [True, True])
    face[0] = np.nextafter(0.5, 1.0)
    np.testing.assert_array_equal(index.hits(face), [False, True])
    corner = np.zeros(D)
    corner[0] = 1.0
    np.testing.assert_array_equal(index.hits(corner), [False, True])
    np.testing.assert_array_equal(index.hits(np.full(D, 1 + 1e-12)), [False, False])


def test_zero_width_boxes_are_found_only_on_their_plane() -> None:
    rng = np.random.default_rng(7)
    lo, hi = bisect_leaves(200, D, rng)
    lo[:, 3] = hi[:, 3] = 1.0  # a slab pinned at x3 = 1, like `x3 in [1, 1]`
    index = BoxIndex.build(lo, hi, np.zeros(200, np.int64), 1)
    x = rng.random((100, D))
    assert not index.hits(x).any()
    x[:, 3] = 1.0
    assert index.hits(x).all()


def test_heavy_overlap_is_capped_and_still_exact() -> None:
    rng = np.random.default_rng(3)
    lo = rng.random((400, D)) * 0.5
    hi = lo + 0.5
    labels = rng.integers(0, 5, 400)
    index = BoxIndex.build(lo, hi, labels, 5, leaf_size=2, max_duplication=2.0)
    assert index.stats["stored"] <= 2 * 400 + 1024
    xs = rng.random((400, D))
    np.testing.assert_array_equal(index.hits(xs), reference.hits(lo, hi, labels, 5, xs))


def test_empty_index_hits_nothing() -> None:
    index = BoxIndex.build(np.zeros((0, D)), np.zeros((0, D)), np.zeros(0), 12)
    assert not index.hits(np.zeros(D)).any()
    assert index.hits(np.zeros((3, D))).shape == (3, 12)


def test_pure_python_kernels_match_the_compiled_ones() -> None:
    rng = np.random.default_rng(11)
    lo, hi = grid_boxes(rng, 60)
    labels = rng.integers(0, 4, 60)
    build = getattr(K._build, "py_func", K._build)  # the plain function (also without JIT)
    node_i, splits, items = build(lo, hi, 2, K.MAX_DEPTH, 10_000)
    args = (
        np.column_stack([node_i, splits]),
        np.column_stack([lo[items], hi[items], labels[items], np.full(items.size, -1)]).astype(
            np.float64
        ),
        np.zeros((0, D + 1)),
    )
    xs = probe_points(rng, lo, hi)[::5]
    expected = reference.hits(lo, hi, labels, 4, xs)
    for x, want in zip(xs, expected, strict=True):
        out_py, out_jit = np.empty(4, bool), np.empty(4, bool)
        getattr(K._mark_one, "py_func", K._mark_one)(*args, x, out_py, True, True)
        K._mark_one(*args, x, out_jit, True, True)
        np.testing.assert_array_equal(out_py, want)
        np.testing.assert_array_equal(out_jit, want)


coord = st.integers(0, 4).map(lambda i: i / 4)


@st.composite
def box_sets(draw):
    n = draw(st.integers(0, 40))
    a = np.array(
        draw(st.lists(st.lists(coord, min_size=D, max_size=D), min_size=n, max_size=n))
    ).reshape(n, D)
    b = np.array(
        draw(st.lists(st.lists(coord, min_size=D, max_size=D), min_size=n, max_size=n))
    ).reshape(n, D)
    labels = np.array(draw(st.lists(st.integers(0, 2), min_size=n, max_size=n)), dtype=np.int64)
    points = np.array(
        draw(st.lists(st.lists(coord, min_size=D, max_size=D), min_size=1, max_size=20))
    )
    return np.minimum(a, b), np.maximum(a, b), labels, points


@settings(max_examples=60, deadline=None)
@given(box_sets(), st.integers(1, 4))
def test_hypothesis_grid_sets(data, leaf_size: int) -> None:
    lo, hi, labels, points = data
    index = BoxIndex.build(lo, hi, labels, 3, leaf_size=leaf_size)
    np.testing.assert_array_equal(index.hits(points), reference.hits(lo, hi, labels, 3, points))


def test_bad_input_raises() -> None:
    lo, hi = np.zeros((2, D)), np.ones((2, D))
    with pytest.raises(ValueError, match="lo <= hi"):
        BoxIndex.build(hi, lo * 0 - 1, np.zeros(2), 1)
    with pytest.raises(ValueError, match="labels"):
        BoxIndex.build(lo, hi, np.array([0, 3]), 2)
    with pytest.raises(ValueError, match="one label per box"):
        BoxIndex.build(lo, hi, np.zeros(3), 2)
    index = BoxIndex.build(lo, hi, np.zeros(2), 1)
    with pytest.raises(ValueError, match="NaN"):
        index.hits(np.full(D, np.nan))
    with pytest.raises(ValueError, match="NaN"):
        index.hits(np.vstack([np.zeros(D), np.full(D, np.nan)]))
    with pytest.raises(ValueError, match="shape"):
        index.hits(np.zeros(D - 1))


@pytest.mark.parametrize("seed", range(3))
def test_select_is_the_order_statistic(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for k in (1, 2, 3, 10, 255, 513):
        values = rng.integers(0, 6, k).astype(np.float64)  # many ties
        for target in {0, k // 2, k - 1}:
            buf = values.copy()
            assert K._select(buf, k, target) == reference.select(values, k, target)
            np.testing.assert_array_equal(np.sort(buf), np.sort(values))  # a permutation
