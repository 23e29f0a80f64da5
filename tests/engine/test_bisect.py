"""The worklist, atom status, splitting and the uniform grid (engine/bisect.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from ivspec.engine import bisect as bs
from ivspec.engine.result import Reason
from ivspec.problem import AtomRef, Or

T, U, F = 1, 0, -1


def test_atom_status_strict_and_non_strict_edges():
    lower = np.array([[0.0, 0.0, -1.0, -1.0, 1.0, -2.0]])
    upper = np.array([[0.0, 0.0, 0.0, 0.0, 2.0, -1.0]])
    strict = np.array([True, False, True, False, True, False])
    # strict v>0 on [0,0]: false (upper <= 0); non-strict v>=0 on [0,0]: true (lower >= 0)
    # [-1,0]: strict false; non-strict unknown
    assert bs.atom_status(lower, upper, strict).tolist() == [[F, T, F, U, T, F]]


def test_choose_split_never_picks_pinned_inputs():
    lo = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 2.0, 2.0]])
    hi = np.array([[1.0, 3.0, 0.0], [0.5, 1.0, 0.25], [2.0, 2.0, 2.0]])
    assert bs.choose_split(lo, hi, None, "width").tolist() == [1, 0, -1]
    influence = np.array([[5.0, 1.0, 9.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    # input 2 of row 0 is pinned: its (bogus) influence is ignored; row 1 falls back to width
    assert bs.choose_split(lo, hi, influence, "influence").tolist() == [0, 0, -1]


def test_choose_split_refuses_unsplittable_widths():
    lo = np.array([[1.0, 0.0]])
    hi = np.array([[np.nextafter(1.0, 2.0), 0.0]])
    assert bs.choose_split(lo, hi, None, "width").tolist() == [-1]


def test_split_halves_cover_the_parent():
    lo = np.array([[0.0, -1.0], [2.0, 2.0]])
    hi = np.array([[1.0, 1.0], [4.0, 3.0]])
    clo, chi = bs.split(lo, hi, np.array([1, 0]))
    assert clo.tolist() == [[0.0, -1.0], [0.0, 0.0], [2.0, 2.0], [3.0, 2.0]]
    assert chi.tolist() == [[1.0, 0.0], [1.0, 1.0], [3.0, 3.0], [4.0, 3.0]]


@pytest.mark.parametrize(
    ("widths", "n", "expected"),
    [
        ([1.0] * 9, 1_000_000, 1_000_000),
        ([1.0, 0.0, 1.0, 1.0, 1.0], 1000, 1000),
        ([1.0, 1.0], 49, 49),
        ([1.0, 1.0, 1.0], 7, 4),
        ([0.0, 0.0], 100, 1),
        ([2.0, 1.0], 1, 1),
    ],
)
def test_uniform_grid_sizes(widths, n, expected):
    grid = bs.uniform_grid(np.array(widths), n)
    assert math.prod(grid.tolist()) == expected
    assert all(g == 1 for g, w in zip(grid, widths, strict=False) if w == 0)
    free = [g for g, w in zip(grid, widths, strict=False) if w > 0]
    if free:
        assert max(free) <= 2 * min(free)


def test_uniform_grid_prefers_wide_inputs():
    grid = bs.uniform_grid(np.array([1.0, 5.0, 2.0]), 12)  # k = 2, then 3 for the widest
    assert grid.tolist()[1] == 3 and math.prod(grid.tolist()) == 12


def test_grid_cells_tile_the_box():
    lo, hi = np.array([0.0, -1.0, 0.5]), np.array([1.0, 2.0, 0.5])
    grid = np.array([4, 3, 1])
    clo, chi = bs.grid_cells(lo, hi, grid, 0, 12)
    assert np.all(clo >= lo) and np.all(chi <= hi) and np.all(clo <= chi)
    vol = np.prod(np.where(hi > lo, chi - clo, 1.0), axis=1)
    assert vol.sum() == pytest.approx(3.0)
    centres = 0.5 * (clo + chi)
    assert len({tuple(c) for c in centres.round(9)}) == 12
    # chunks give the same cells as one call
    a = bs.grid_cells(lo, hi, grid, 0, 5)[0]
    b = bs.grid_cells(lo, hi, grid, 5, 12)[0]
    assert np.array_equal(np.concatenate([a, b]), clo)


def test_worklist_is_a_stack_and_grows():
    w = bs.Worklist(2, capacity=2)
    for i in range(5):
        w.push(np.full((1, 2), i), np.full((1, 2), i + 1), np.array([0.5]), np.array([i]))
    box = w.pop(2)
    assert box["lo"][:, 0].tolist() == [3.0, 4.0] and box["depth"].tolist() == [3, 4]
    assert "prior" not in box
    assert len(w) == 3
    assert w.drain()[0][:, 0].tolist() == [0.0, 1.0, 2.0] and len(w) == 0


def test_worklist_keeps_priors_until_its_memory_cap():
    # 2 hidden neurons, 16 bytes each a box: 4 boxes fit in 128 bytes, 8 do not
    w = bs.Worklist(1, capacity=2, n_hidden=2, hidden_bytes=128)
    one = np.ones((1, 1))
    w.push(one, one, np.array([0.5]), np.array([0]), (np.full((1, 2), -1.0), np.ones((1, 2))))
    w.push(one, one, np.array([0.5]), np.array([0]))  # no prior: nothing known
    box = w.pop(2)
    assert box["prior"][0].tolist() == [[-1.0, -1.0], [-np.inf, -np.inf]]
    assert box["prior"][1].tolist() == [[1.0, 1.0], [np.inf, np.inf]]
    for _ in range(5):  # grows to 8 boxes: past the cap, priors are dropped
        w.push(one, one, np.array([0.5]), np.array([0]), (np.zeros((1, 2)), np.zeros((1, 2))))
    assert not w.keeps_hidden and "prior" not in w.pop(1)


# --- the run, with an exact bounder for linear atoms (a test double, not engine bounds) ---


@dataclass
class _Bounds:
    lower: np.ndarray
    upper: np.ndarray
    influence: np.ndarray


class LinearBounder:
    """Exact bounds of atoms ``a_i . x + b_i``; influence |a| * width."""

    def __init__(self, a, b):
        self.a, self.b = np.atleast_2d(a), np.asarray(b, dtype=float)
        self.calls = 0

    def bound(self, lo, hi):
        self.calls += 1
        c, r = 0.5 * (lo + hi), 0.5 * (hi - lo)
        mid = c @ self.a.T + self.b
        rad = r @ np.abs(self.a).T
        return _Bounds(mid - rad, mid + rad, (hi - lo) * np.abs(self.a).sum(axis=0))


class Recorder(bs.Hooks):
    def __init__(self, stop_after=None):
        self.calls, self.stop_after = 0, stop_after

    def keep_going(self, outcome, elapsed):
        self.calls += 1
        return self.stop_after is None or self.calls <= self.stop_after


def _task(bounder, strict=(False,), formula=None, lo=((0.0, 0.0),), hi=((1.0, 1.0),)):
    formula = AtomRef(0) if formula is None else formula
    lo, hi = np.array(lo), np.array(hi)
    return bs.CaseTask(
        0, bounder, formula, np.array(strict), lo, hi, np.full(lo.shape[0], 1.0 / lo.shape[0])
    )


def _run(task, **kw):
    args = dict(
        n_inputs=task.lo.shape[1],
        timeout=30.0,
        max_depth=12,
        max_subareas=10**6,
        batch=64,
        split_rule="influence",
        decide=False,
        hooks=bs.Hooks(),
    )
    args.update(kw)
    return bs.bisect([task], **args)


def test_measure_volumes_of_a_half_plane():
    # x0 - 0.3 >= 0 on [0,1]^2: safe volume 0.7, the rest unsafe but for a sliver at 0.3
    out = _run(_task(LinearBounder([[1.0, 0.0]], [-0.3])))
    assert out.safe + out.unsafe + out.undecided == pytest.approx(1.0)
    assert 0.7 - 2**-12 <= out.safe <= 0.7
    assert 0.3 - 2**-12 <= out.unsafe <= 0.3
    assert out.undecided <= 2**-11 and out.depth_limited >= 1
    lo, hi, proven, _ = out.leaves.arrays(2)
    assert np.all(hi[proven, 0] <= 0.3)  # proven-unsafe sub-areas lie left of the line
    assert np.all(lo[:, 1] == 0.0) and np.all(hi[:, 1] == 1.0)  # only x0 was ever split


def test_verified_region_needs_no_split():
    b = LinearBounder([[1.0, 1.0]], [0.5])
    out = _run(_task(b))
    assert out.safe == 1.0 and out.leaves.count == 0 and out.subareas == 1 and b.calls == 1


def test_pinned_input_is_never_split_and_volume_ignores_it():
    b = LinearBounder([[1.0, 5.0]], [-1.25])
    out = _run(_task(b, lo=((0.0, 0.2),), hi=((1.0, 0.2),)))
    lo, hi, _, _ = out.leaves.arrays(2)
    assert np.all(lo[:, 1] == 0.2) and np.all(hi[:, 1] == 0.2)
    assert 0.75 - 2**-12 <= out.safe <= 0.75


def test_budgets_stop_the_run():
    b = LinearBounder([[1.0, 1.0]], [-1.0 / 3.0])
    out = _run(_task(b), max_subareas=100, batch=16)
    assert out.stop is Reason.BUDGET and out.subareas == 100
    assert out.safe + out.unsafe + out.undecided == pytest.approx(1.0)
    out = _run(_task(b), timeout=1e-9)
    assert out.stop is Reason.TIMEOUT and out.undecided == 1.0
    out = _run(_task(b), hooks=Recorder(stop_after=3))
    assert out.stop is Reason.INTERRUPTED and out.subareas > 0


def test_stack_stays_bounded_depth_first():
    # a diagonal boundary never resolves: many sub-areas, but the stack stays small
    b = LinearBounder([[1.0, 1.0, 1.0]], [-1.0 / 3.0])
    task = _task(b, lo=((0.0, 0.0, 0.0),), hi=((1.0, 1.0, 1.0),))
    out = _run(task, max_depth=40, max_subareas=200_000, batch=256)
    assert out.subareas == 200_000
    assert out.peak_stack <= 256 * 42


def test_results_do_not_depend_on_time_or_repetition():
    b = LinearBounder([[1.0, -2.0], [0.5, 1.0]], [0.1, -0.6])
    f = Or((AtomRef(0), AtomRef(1)))
    one = _run(_task(b, strict=(True, False), formula=f))
    two = _run(_task(b, strict=(True, False), formula=f))
    assert (one.safe, one.unsafe, one.subareas) == (two.safe, two.unsafe, two.subareas)
    assert np.array_equal(one.leaves.arrays(2)[0], two.leaves.arrays(2)[0])


def test_uniform_counts_cells():
    b = LinearBounder([[1.0, 0.0]], [-0.35])
    out = bs.uniform([_task(b)], n=100, timeout=30.0, batch=7, hooks=bs.Hooks())
    # a 10 x 10 grid: x0 cells [0.3, 0.4) touch the line (undecided); 3 columns unsafe
    assert out.subareas == 100
    assert out.safe == pytest.approx(0.6) and out.unsafe == pytest.approx(0.3)
    assert out.undecided == pytest.approx(0.1)
    assert out.leaves.count == 40


def test_uniform_stopped_early_records_what_it_never_reached():
    b = LinearBounder([[1.0, 0.0]], [-0.35])
    out = bs.uniform([_task(b)], n=100, timeout=1e-9, batch=7, hooks=bs.Hooks())
    assert out.stop is Reason.TIMEOUT and out.subareas == 0 and out.undecided == 1.0
    lo, hi, proven, _ = out.leaves.arrays(2)
    assert lo.tolist() == [[0.0, 0.0]] and hi.tolist() == [[1.0, 1.0]] and not proven.any()
    out = bs.uniform([_task(b)], n=100, timeout=30.0, batch=7, hooks=Recorder(stop_after=2))
    assert out.stop is Reason.INTERRUPTED and out.subareas == 14
    # the 86 cells never reached: two slabs (the rest of row 1, rows 2-9), not 86 boxes
    reached_open = 14 - int(round(out.safe * 100))
    assert out.leaves.count == reached_open + 2
    lo, hi, proven, _ = out.leaves.arrays(2)
    rest = np.prod(hi[reached_open:] - lo[reached_open:], axis=1)
    assert rest.sum() == pytest.approx(0.86) and not proven[reached_open:].any()
    assert out.safe + out.unsafe + out.undecided == pytest.approx(1.0)
    assert 0.86 <= out.undecided <= 1.0


@pytest.mark.parametrize("grid", [(4, 3, 1), (2, 5, 3), (1, 7), (6,), (3, 1, 2, 2)])
def test_grid_range_boxes_tile_the_cells_exactly(grid):
    grid = np.array(grid)
    n = grid.size
    lo, hi = np.linspace(-1.0, 0.0, n), np.linspace(0.5, 2.0, n)
    total = int(np.prod(grid))
    for a in range(total + 1):
        for b in range(a, total + 1):
            clo, chi = bs.grid_cells(lo, hi, grid, a, b)
            blo, bhi = bs.grid_range_boxes(lo, hi, grid, a, b)
            assert blo.shape[0] <= 2 * n + 1
            # every cell lies in exactly one slab, and the volumes agree: an exact tiling
            inside = np.all((blo[None] <= clo[:, None]) & (chi[:, None] <= bhi[None]), axis=2)
            assert np.all(inside.sum(axis=1) == 1)
            assert np.prod(bhi - blo, axis=1).sum() == pytest.approx(
                np.prod(chi - clo, axis=1).sum()
            )


def test_uniform_huge_grid_stopped_early_stays_small():
    # 10**11 cells and a timeout: the unreached cells were once one array row each (745 GiB)
    b = LinearBounder([[1.0, 0.0, 0.0]], [-0.35])
    task = _task(b, lo=((0.0, 0.0, 0.0),), hi=((1.0, 1.0, 1.0),))
    out = bs.uniform([task], n=10**11, timeout=1e-9, batch=7, hooks=bs.Hooks())
    assert out.stop is Reason.TIMEOUT and out.undecided == 1.0 and out.leaves.count == 1
    out = bs.uniform([task], n=10**11, timeout=30.0, batch=1000, hooks=Recorder(stop_after=3))
    assert out.stop is Reason.INTERRUPTED and out.subareas == 3000
    assert out.leaves.count <= 3000 + 7
    assert out.safe + out.unsafe + out.undecided == pytest.approx(1.0)
    assert out.undecided >= 1.0 - 3000 / 10**11


def test_uniform_respects_the_leaf_cap(monkeypatch):
    monkeypatch.setattr(bs, "LEAF_CAP", 20)
    b = LinearBounder([[1.0, 1.0]], [-1.0])  # the diagonal: many cells undecided
    out = bs.uniform([_task(b)], n=10_000, timeout=30.0, batch=10, hooks=bs.Hooks())
    assert out.stop is Reason.BUDGET and out.subareas < 10_000
    assert out.leaves.count <= 20 + 10 + 5
    assert out.safe + out.unsafe + out.undecided == pytest.approx(1.0)


def test_per_atom_influence_counts_only_undecided_atoms():
    @dataclass
    class PerAtom:
        lower: np.ndarray
        upper: np.ndarray
        influence: np.ndarray
        atom_influence: np.ndarray

    lower = np.array([[-1.0, 1.0]])  # atom 0 undecided, atom 1 proven true
    upper = np.array([[1.0, 2.0]])
    atoms = bs.atom_status(lower, upper, np.array([True, True]))
    per_atom = np.array([[[0.0, 1.0], [9.0, 0.0]]])  # atom 1 would pull towards input 0
    b = PerAtom(lower, upper, per_atom.sum(axis=1), per_atom)
    infl = bs.split_influence(b, atoms, np.array([True]))
    assert infl.tolist() == [[0.0, 1.0]]
    lo, hi = np.zeros((1, 2)), np.ones((1, 2))
    assert bs.choose_split(lo, hi, infl, "influence").tolist() == [1]
    plain = _Bounds(lower, upper, per_atom.sum(axis=1))
    assert bs.split_influence(plain, atoms, np.array([True])).tolist() == [[9.0, 1.0]]
