"""Bisection: a worklist of sub-areas, bounded in batches and split until decided.

Each sub-area (a box, in network units) is classified by three-valued (Kleene)
evaluation of its case's formula on the atom bounds: TRUE (proven safe), FALSE
(proven unsafe throughout) or UNKNOWN (split again). The worklist is a stack
(depth-first): a batch is popped from the top, bounded in one call, and the
children of its undecided boxes are pushed back on top, so the stack never holds
more than about ``batch * max_depth`` boxes however many are made.

Volume weights: every root box of the problem (all cases together) gets the
weight ``vol_b / sum(vol)``, where ``vol_b`` is the product of its widths over
the inputs free (of positive width) in some box of the problem, so a box pinned
where another is free weighs 0; overlapping boxes count with multiplicity. A
split halves a box's weight (splits are at the midpoint of a
non-pinned input), so a sub-area at depth d of root b weighs ``w_b * 2**-d``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ivspec.engine.result import Reason
from ivspec.problem import KLEENE, MINMAX, Formula, columns, evaluate

TRUE, UNKNOWN, FALSE = np.int8(1), np.int8(0), np.int8(-1)


class DeadlinePassed(Exception):
    """A bounder's call ran past its deadline (``Bounder.deadline``): none of the boxes it
    was given is bounded. The run records them undecided and stops (TIMEOUT)."""


LEAF_CAP = 2_000_000
"""Most not-proven-safe sub-areas one property records; past it the run stops (BUDGET)."""

DEFAULT_BATCH = {"symbolic": 4096, "interval": 65536}
"""Sub-areas per bounding call when ``CheckOptions.batch`` is None."""
HIDDEN_BYTES = 2**28
"""Most memory a run's worklists (one per case, an equal share each) spend on their boxes'
inherited hidden-layer bounds; past it, boxes pushed carry none (their bounder starts from
scratch: as sound, a little looser)."""


# --- three-valued logic ------------------------------------------------------------------


def atom_status(lower: np.ndarray, upper: np.ndarray, strict: np.ndarray) -> np.ndarray:
    """(B, m) int8 Kleene value of every atom: TRUE, FALSE or UNKNOWN on each box.

    Strict ``v > 0``: TRUE when lower > 0, FALSE when upper <= 0.
    Non-strict ``v >= 0``: TRUE when lower >= 0, FALSE when upper < 0.
    """
    strict = np.asarray(strict, dtype=bool)[None, :]
    true = np.where(strict, lower > 0, lower >= 0)
    false = np.where(strict, upper <= 0, upper < 0)
    out = np.zeros(lower.shape, dtype=np.int8)
    out[true] = TRUE
    out[false & ~true] = FALSE
    return out


# --- splitting ---------------------------------------------------------------------------


def choose_split(
    lo: np.ndarray, hi: np.ndarray, influence: np.ndarray | None, rule: str
) -> np.ndarray:
    """(B,) input to bisect in each box; -1 where no input can be split.

    ``width``: the widest input (the paper). ``influence``: the largest share of the
    bound gap; where every share is 0 it falls back to the widest. Zero-width inputs,
    and inputs whose midpoint would not differ from an end, are never chosen.
    """
    width = _width(lo, hi)
    mid = midpoint(lo, hi)
    splittable = (width > 0) & (mid > lo) & (mid < hi)
    width_score = np.where(splittable, width, -1.0)
    if rule == "influence" and influence is not None:
        score = np.where(splittable, influence, -1.0)
        flat = score.max(axis=1) <= 0
        score[flat] = width_score[flat]
    else:
        score = width_score
    dims = score.argmax(axis=1)
    dims[~splittable.any(axis=1)] = -1
    return dims


def split_influence(bounds, atoms: np.ndarray, rows: np.ndarray) -> np.ndarray | None:
    """Influence of each input on the boxes ``rows`` (mask), for the split choice.

    A bounder may report per-atom shares (``atom_influence``, (B, m, n_in)); then only
    the atoms still undecided on a box count. Otherwise its per-box ``influence``.
    """
    per_atom = getattr(bounds, "atom_influence", None)
    if per_atom is not None:
        open_atoms = (atoms[rows] == UNKNOWN)[:, :, None]
        return (per_atom[rows] * open_atoms).sum(axis=1)
    influence = getattr(bounds, "influence", None)
    return None if influence is None else influence[rows]


def _width(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``hi - lo``, or where that passes the float range, the largest float (it ranks)."""
    with np.errstate(over="ignore"):
        width = hi - lo
    return np.where(np.isfinite(width), width, np.finfo(np.float64).max)


def midpoint(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``lo + (hi - lo) / 2``; where ``hi - lo`` passes the float range, ``lo/2 + hi/2``."""
    with np.errstate(over="ignore", invalid="ignore"):
        mid = lo + 0.5 * (hi - lo)
    bad = ~np.isfinite(mid)
    if np.any(bad):
        mid = np.where(bad, 0.5 * lo + 0.5 * hi, mid)
    return mid


def split(lo: np.ndarray, hi: np.ndarray, dims: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Children of boxes bisected at the midpoint of ``dims``: (2B, n) corners, pairs adjacent."""
    rows = np.arange(lo.shape[0])
    mid = midpoint(lo[rows, dims], hi[rows, dims])
    clo = np.repeat(lo, 2, axis=0)
    chi = np.repeat(hi, 2, axis=0)
    chi[0::2][rows, dims] = mid
    clo[1::2][rows, dims] = mid
    return clo, chi


# --- uniform subdivision -------------------------------------------------------------------


def uniform_grid(widths: np.ndarray, n: int) -> np.ndarray:
    """Cells per input for an N-cell grid over the non-pinned inputs (pinned ones get 1).

    The paper splits every dimension alike. With d free inputs this takes
    k = floor(N ** (1/d)) cells in each, then gives k+1 to the widest inputs, one at
    a time, while the product stays <= N. If N factors exactly into d parts that
    are no more uneven than that (max/min <= (k+1)/k), the exact factorisation is
    used instead, so the product is N whenever a balanced grid with N cells exists.
    """
    widths = np.asarray(widths, dtype=np.float64)
    free = np.flatnonzero(widths > 0)
    grid = np.ones(widths.shape[0], dtype=np.int64)
    d = free.size
    if d == 0 or n <= 1:
        return grid
    k = max(1, int(math.floor(n ** (1.0 / d))))
    while (k + 1) ** d <= n:
        k += 1
    while k > 1 and k**d > n:
        k -= 1
    order = free[np.argsort(-widths[free], kind="stable")]
    near = dict.fromkeys(order.tolist(), k)
    product = k**d
    for i in order:
        if product // k * (k + 1) <= n:
            near[i] = k + 1
            product = product // k * (k + 1)
    exact = _balanced_factors(n, d)
    if exact is not None and max(exact) <= 2 * min(exact) and math.prod(exact) > product:
        for i, f in zip(order, sorted(exact, reverse=True), strict=False):
            grid[i] = f
    else:
        for i, f in near.items():
            grid[i] = f
    return grid


def _balanced_factors(n: int, d: int) -> list[int] | None:
    """N as a product of d factors, largest primes first onto the smallest factor."""
    primes, m, p = [], n, 2
    while p * p <= m:
        while m % p == 0:
            primes.append(p)
            m //= p
        p += 1
    if m > 1:
        primes.append(m)
    factors = [1] * d
    for q in sorted(primes, reverse=True):
        factors[int(np.argmin(factors))] *= q
    return factors


def _edge(lo: np.ndarray, hi: np.ndarray, grid: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Grid edge ``k`` of ``grid`` cells on ``[lo, hi]``: ``lo + k (hi - lo) / grid``; where
    that passes the float range, the same point as a convex combination of the ends."""
    with np.errstate(over="ignore", invalid="ignore"):
        edge = lo + k * ((hi - lo) / grid)
    bad = ~np.isfinite(edge)
    if np.any(bad):
        f = k / grid
        edge = np.where(bad, np.clip(lo * (1.0 - f) + hi * f, lo, hi), edge)
    return edge


def grid_cells(
    lo: np.ndarray, hi: np.ndarray, grid: np.ndarray, start: int, stop: int
) -> tuple[np.ndarray, np.ndarray]:
    """Cells ``start..stop-1`` (mixed-radix order, last input fastest) of a grid on one box."""
    idx = np.arange(start, stop, dtype=np.int64)
    n = lo.shape[0]
    coords = np.empty((idx.size, n), dtype=np.int64)
    for j in range(n - 1, -1, -1):
        coords[:, j] = idx % grid[j]
        idx = idx // grid[j]
    clo = _edge(lo, hi, grid, coords)
    chi = np.where(coords + 1 == grid, hi, _edge(lo, hi, grid, coords + 1))
    return clo, chi


def grid_range_boxes(
    lo: np.ndarray, hi: np.ndarray, grid: np.ndarray, start: int, stop: int
) -> tuple[np.ndarray, np.ndarray]:
    """Boxes that tile cells ``start..stop-1`` of :func:`grid_cells` exactly: at most
    ``2 * n + 1`` slabs, whatever the number of cells, with the same cell edges.

    Used to record the cells a stopped uniform run never reached without materialising
    each one (a 10**11-cell grid would need terabytes).
    """
    full_grid = np.asarray(grid, dtype=np.int64)
    active = np.flatnonzero(full_grid > 1)  # inputs of one cell play no part in the order
    grid = [int(g) for g in full_grid[active]]
    n = len(grid)
    strides = [math.prod(grid[j + 1 :]) for j in range(n)]
    ranges: list[list[tuple[int, int]]] = []

    def cover(prefix: list[int], j: int, a: int, b: int) -> None:
        # cells [a, b) of the sub-grid on inputs j.., with inputs <j fixed to ``prefix``
        if a >= b:
            return
        s = strides[j]
        if a % s == 0 and b % s == 0:
            ranges.append(
                [(c, c + 1) for c in prefix] + [(a // s, b // s)] + [(0, g) for g in grid[j + 1 :]]
            )
            return
        ja, jb = a // s, (b - 1) // s
        if ja == jb:
            cover([*prefix, ja], j + 1, a - ja * s, b - ja * s)
            return
        head = ja if a % s else None
        if head is not None:
            cover([*prefix, ja], j + 1, a - ja * s, s)
        full_lo = ja + 1 if head is not None else ja
        full_hi = jb if b % s else jb + 1
        cover(prefix, j, full_lo * s, full_hi * s)
        if b % s:
            cover([*prefix, jb], j + 1, 0, b - jb * s)

    if n == 0:  # a single cell
        ranges = [[]] if start < stop else []
    else:
        cover([], 0, start, stop)
    c0 = np.zeros((len(ranges), lo.shape[0]), dtype=np.int64)
    c1 = np.ones((len(ranges), lo.shape[0]), dtype=np.int64)
    for k, box in enumerate(ranges):
        for j, (a, b) in zip(active, box, strict=True):
            c0[k, j], c1[k, j] = a, b
    blo = _edge(lo, hi, full_grid, c0)
    bhi = np.where(c1 == full_grid, hi, _edge(lo, hi, full_grid, c1))
    return blo, bhi


# --- the worklist --------------------------------------------------------------------------


class Worklist:
    """A stack of boxes with their weight, depth and, while they fit in ``hidden_bytes``,
    the hidden-layer bounds of their parent (``AtomBounds.hidden``), in growable arrays."""

    def __init__(
        self, n_inputs: int, capacity: int = 1024, n_hidden: int = 0, hidden_bytes: int = 0
    ) -> None:
        self.columns = {
            "lo": np.empty((capacity, n_inputs)),
            "hi": np.empty((capacity, n_inputs)),
            "weight": np.empty(capacity),
            "depth": np.empty(capacity, dtype=np.int64),
        }
        self.n_hidden = n_hidden
        self.hidden_bytes = hidden_bytes
        if n_hidden and 16 * n_hidden * capacity <= hidden_bytes:
            self.columns["plo"] = np.empty((capacity, n_hidden))
            self.columns["phi"] = np.empty((capacity, n_hidden))
        self.size = 0

    def __len__(self) -> int:
        return self.size

    @property
    def keeps_hidden(self) -> bool:
        return "plo" in self.columns

    def push(
        self,
        lo: np.ndarray,
        hi: np.ndarray,
        weight: np.ndarray,
        depth: np.ndarray,
        prior: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Boxes on top; ``prior`` (k, n_hidden) bounds sound on each (-inf/+inf: none)."""
        k = lo.shape[0]
        cap = self.columns["lo"].shape[0]
        if self.size + k > cap:
            cap = max(2 * cap, self.size + k)
            if self.keeps_hidden and 16 * self.n_hidden * cap > self.hidden_bytes:
                del self.columns["plo"], self.columns["phi"]  # past the memory cap: forget
            for name, old in self.columns.items():
                new = np.empty((cap, *old.shape[1:]), dtype=old.dtype)
                new[: self.size] = old[: self.size]
                self.columns[name] = new
        s = slice(self.size, self.size + k)
        c = self.columns
        c["lo"][s], c["hi"][s], c["weight"][s], c["depth"][s] = lo, hi, weight, depth
        if self.keeps_hidden:
            c["plo"][s], c["phi"][s] = prior if prior is not None else (-np.inf, np.inf)
        self.size += k

    def pop(self, k: int) -> dict[str, np.ndarray]:
        """The top ``k`` boxes (copies), removed from the stack: "lo", "hi", "weight",
        "depth" and, when kept, "prior" (a pair)."""
        k = min(k, self.size)
        s = slice(self.size - k, self.size)
        out = {name: col[s].copy() for name, col in self.columns.items()}
        if self.keeps_hidden:
            out["prior"] = (out.pop("plo"), out.pop("phi"))
        self.size -= k
        return out

    def drain(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        box = self.pop(self.size)
        return box["lo"], box["hi"], box["weight"]


# --- the run -------------------------------------------------------------------------------


@dataclass
class CaseTask:
    """One case of a problem as the bisection sees it."""

    index: int
    bounder: object
    """Has ``bound(lo, hi) -> AtomBounds`` for this case's atoms."""
    formula: Formula
    strict: np.ndarray
    lo: np.ndarray
    """(k, n) root boxes."""
    hi: np.ndarray
    weight: np.ndarray
    """(k,) volume weight of each root box (all cases' weights add up to 1)."""


@dataclass
class Leaves:
    """Sub-areas not proven safe, collected in chunks; an undecided one may carry its best
    safe halfspace (measure mode's partial credit, :meth:`halfspaces`)."""

    lo: list = field(default_factory=list)
    hi: list = field(default_factory=list)
    proven: list = field(default_factory=list)
    case: list = field(default_factory=list)
    safe: list = field(default_factory=list)
    """Per chunk: None (no halfspace) or (coef (k, n), const (k,)), const -inf for none."""
    count: int = 0

    def add(
        self,
        lo: np.ndarray,
        hi: np.ndarray,
        proven: bool,
        case: int,
        safe_coef: np.ndarray | None = None,
        safe_const: np.ndarray | None = None,
    ) -> None:
        """Record boxes ``[lo, hi]``; ``safe_coef . x + safe_const > 0`` (rows with a finite
        ``safe_const``) is where the property is proven to hold inside each."""
        if lo.shape[0]:
            self.lo.append(lo)
            self.hi.append(hi)
            self.proven.append(np.full(lo.shape[0], proven))
            self.case.append(np.full(lo.shape[0], case, dtype=np.int64))
            has = safe_const is not None and bool(np.any(safe_const > -np.inf))
            if has and proven:
                raise ValueError("a sub-area proven unsafe has no safe halfspace")
            self.safe.append((np.asarray(safe_coef), np.asarray(safe_const)) if has else None)
            self.count += lo.shape[0]

    def arrays(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if not self.lo:
            return np.empty((0, n)), np.empty((0, n)), np.empty(0, bool), np.empty(0, np.int64)
        return (
            np.concatenate(self.lo),
            np.concatenate(self.hi),
            np.concatenate(self.proven),
            np.concatenate(self.case),
        )

    def halfspaces(self, n: int) -> tuple[np.ndarray, np.ndarray] | None:
        """(coef (k, n), const (k,)) in the rows of :meth:`arrays`, coefficients 0 and
        constant -inf where a leaf has none; None when no leaf has one."""
        if all(chunk is None for chunk in self.safe):
            return None
        coef, const = [], []
        for lo, chunk in zip(self.lo, self.safe, strict=True):
            if chunk is None:
                chunk = np.zeros((lo.shape[0], n)), np.full(lo.shape[0], -np.inf)
            coef.append(chunk[0])
            const.append(chunk[1])
        return np.concatenate(coef), np.concatenate(const)


@dataclass
class Outcome:
    """What a bisection (or uniform) run decided."""

    safe: float = 0.0
    unsafe: float = 0.0
    undecided: float = 0.0
    subareas: int = 0
    stop: Reason | None = None
    """Why exploration stopped before the worklist was empty (None: it ran out)."""
    depth_limited: int = 0
    """Undecided sub-areas left because they could not be split further."""
    false_boxes: int = 0
    leaves: Leaves = field(default_factory=Leaves)
    found: bool = False
    """A counterexample was confirmed during the run."""
    peak_stack: int = 0
    """Most boxes the worklists held at once (memory is about ``peak_stack * 2n * 8`` bytes)."""


class Hooks:
    """What the run calls back: falsification and progress. The default does nothing."""

    def on_batch(
        self,
        task: CaseTask,
        lo: np.ndarray,
        hi: np.ndarray,
        status: np.ndarray,
        upper: np.ndarray,
        batch_no: int,
    ) -> bool:
        """After a batch is classified; True when a counterexample was confirmed."""
        return False

    def keep_going(self, outcome: Outcome, elapsed: float) -> bool:
        """Progress report; False stops the run (INTERRUPTED)."""
        return True


def bisect(
    tasks: list[CaseTask],
    *,
    n_inputs: int,
    timeout: float,
    max_depth: int,
    max_subareas: int,
    batch: int,
    split_rule: str,
    decide: bool,
    hooks: Hooks,
    start: float | None = None,
) -> Outcome:
    """Bisect every case's boxes until decided or a budget runs out.

    Cases take turns, one batch each, in a fixed order, so the work done (and thus
    the result, for a given seed) does not depend on timing or on threads; only
    where a time budget cuts the run does the amount of work vary.
    """
    start = time.perf_counter() if start is None else start
    out = Outcome()
    stacks = []
    for task in tasks:
        # it grows as needed; wide inputs start small (a 150,528-input box is 1.2 MB)
        stack = Worklist(
            n_inputs,
            capacity=min(max(1024, 4 * batch), max(16, 2**22 // max(1, n_inputs))),
            n_hidden=getattr(task.bounder, "n_hidden", 0),
            hidden_bytes=HIDDEN_BYTES // len(tasks),
        )
        # reversed, so the first root box is on top and is processed first
        stack.push(
            task.lo[::-1],
            task.hi[::-1],
            task.weight[::-1],
            np.zeros(task.lo.shape[0], dtype=np.int64),
        )
        stacks.append(stack)
    batch_no = 0
    turn = 0
    bounded_s = 0.0
    try:
        while any(len(s) for s in stacks):
            elapsed = time.perf_counter() - start
            if elapsed >= timeout:
                out.stop = Reason.TIMEOUT
                break
            if out.subareas >= max_subareas or out.leaves.count >= LEAF_CAP:
                out.stop = Reason.BUDGET
                break
            if not hooks.keep_going(out, elapsed):
                out.stop = Reason.INTERRUPTED
                break
            while not len(stacks[turn % len(stacks)]):
                turn += 1
            task, stack = tasks[turn % len(tasks)], stacks[turn % len(stacks)]
            turn += 1
            size = min(batch, max_subareas - out.subareas)
            if bounded_s > 0:  # near the deadline, a batch no longer than the time left
                size = max(1, min(size, int((timeout - elapsed) * out.subareas / bounded_s)))
            box = stack.pop(size)
            lo, hi, weight, depth = box["lo"], box["hi"], box["weight"], box["depth"]
            t_bound = time.perf_counter()
            try:
                prior = box.get("prior")  # only a bounder that reports hidden bounds gets one
                bounds = (
                    task.bounder.bound(lo, hi, prior=prior) if prior else task.bounder.bound(lo, hi)
                )
            except DeadlinePassed:
                out.undecided += float(weight.sum())
                out.leaves.add(lo, hi, False, task.index)
                out.stop = Reason.TIMEOUT
                break
            bounded_s += time.perf_counter() - t_bound
            out.subareas += lo.shape[0]
            atoms = atom_status(bounds.lower, bounds.upper, task.strict)
            status = evaluate(task.formula, columns(atoms), KLEENE)
            safe, unsafe = status == TRUE, status == FALSE
            out.safe += float(weight[safe].sum())
            out.unsafe += float(weight[unsafe].sum())
            out.false_boxes += int(unsafe.sum())
            out.leaves.add(lo[unsafe], hi[unsafe], True, task.index)
            open_ = status == UNKNOWN
            dims = np.full(lo.shape[0], -1)
            if open_.any():
                influence = split_influence(bounds, atoms, open_)
                rule = split_rule if influence is not None else "width"
                dims[open_] = choose_split(lo[open_], hi[open_], influence, rule)
            stuck = open_ & ((depth >= max_depth) | (dims < 0))
            out.depth_limited += int(stuck.sum())
            out.undecided += float(weight[stuck].sum())
            out.leaves.add(lo[stuck], hi[stuck], False, task.index)
            go = open_ & ~stuck
            if go.any():
                clo, chi = split(lo[go], hi[go], dims[go])
                hidden = bounds.hidden if stack.keeps_hidden else None
                # push in reverse so the first child of the first box is on top
                stack.push(
                    clo[::-1],
                    chi[::-1],
                    np.repeat(weight[go] * 0.5, 2)[::-1],
                    np.repeat(depth[go] + 1, 2)[::-1],
                    hidden and tuple(np.repeat(h[go], 2, axis=0)[::-1] for h in hidden),
                )
            upper = evaluate(task.formula, columns(bounds.upper), MINMAX)
            if hooks.on_batch(task, lo, hi, status, upper, batch_no):
                out.found = True
                if decide:
                    out.stop = None
                    break
            batch_no += 1
            out.peak_stack = max(out.peak_stack, sum(len(s) for s in stacks))
    except KeyboardInterrupt:
        out.stop = Reason.INTERRUPTED
    for task, stack in zip(tasks, stacks, strict=False):
        lo, hi, weight = stack.drain()
        out.undecided += float(weight.sum())
        out.leaves.add(lo, hi, False, task.index)
    return out


def uniform(
    tasks: list[CaseTask],
    *,
    n: int,
    timeout: float,
    batch: int,
    hooks: Hooks,
    start: float | None = None,
) -> Outcome:
    """Split each root box into an equal grid and bound every cell once (no refinement).

    A root box of weight w gets ``max(1, round(n * w))`` cells (all of ``n`` when the
    problem has one box); every cell of it weighs w / cells, so the failure rate is the
    volume-weighted fraction of cells not proven safe (the plain fraction for one box).
    ``max_depth`` and ``max_subareas`` do not apply; the timeout and ``LEAF_CAP`` (the run
    stops, BUDGET, once that many sub-areas are not proven safe) do. Cells a stopped run
    never reached are recorded as undecided sub-areas: a few slabs that tile them exactly
    (:func:`grid_range_boxes`), not one box per cell.
    """
    start = time.perf_counter() if start is None else start
    out = Outcome()
    batch_no = 0
    for task in tasks:
        for b in range(task.lo.shape[0]):
            lo0, hi0 = task.lo[b], task.hi[b]
            grid = uniform_grid(_width(lo0, hi0), max(1, int(round(n * task.weight[b]))))
            total = int(np.prod(grid))
            wb = float(task.weight[b])  # a cell weighs wb / total
            first = 0
            while out.stop is None and first < total:
                elapsed = time.perf_counter() - start
                if elapsed >= timeout:
                    out.stop = Reason.TIMEOUT
                    break
                if out.leaves.count >= LEAF_CAP:
                    out.stop = Reason.BUDGET
                    break
                if not hooks.keep_going(out, elapsed):
                    out.stop = Reason.INTERRUPTED
                    break
                try:
                    lo, hi = grid_cells(lo0, hi0, grid, first, min(total, first + batch))
                    bounds = task.bounder.bound(lo, hi)
                except KeyboardInterrupt:
                    out.stop = Reason.INTERRUPTED
                    break
                except DeadlinePassed:  # the cells from ``first`` on are recorded below
                    out.stop = Reason.TIMEOUT
                    break
                first += lo.shape[0]
                out.subareas += lo.shape[0]
                atoms = atom_status(bounds.lower, bounds.upper, task.strict)
                status = evaluate(task.formula, columns(atoms), KLEENE)
                safe, unsafe, open_ = status == TRUE, status == FALSE, status == UNKNOWN
                out.safe += wb * (int(safe.sum()) / total)
                out.unsafe += wb * (int(unsafe.sum()) / total)
                out.undecided += wb * (int(open_.sum()) / total)
                out.false_boxes += int(unsafe.sum())
                out.depth_limited += int(open_.sum())
                out.leaves.add(lo[unsafe], hi[unsafe], True, task.index)
                out.leaves.add(lo[open_], hi[open_], False, task.index)
                upper = evaluate(task.formula, columns(bounds.upper), MINMAX)
                if hooks.on_batch(task, lo, hi, status, upper, batch_no):
                    out.found = True
                batch_no += 1
            if first < total:  # stopped: the cells never reached are undecided, as slabs
                rest_lo, rest_hi = grid_range_boxes(lo0, hi0, grid, first, total)
                out.leaves.add(rest_lo, rest_hi, False, task.index)
                out.undecided += wb * ((total - first) / total)
    return out
