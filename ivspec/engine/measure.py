"""Measure mode's loop: best-first refinement with partial credit, in one function.

:func:`measure` owns its worklist (:class:`Pool`, one per case) and, batch after batch,
in this order: pops the boxes of highest priority (undecided volume times what refining
them is expected to decide, :func:`expected_gain`), bounds them (with linear
functions of the input when the bounder gives them), classifies them with the case's
formula (Kleene), credits the proven part of each undecided box, hands the batch to the
falsifier, and splits the undecided boxes on the input of largest influence (the bound
gap's share plus the relaxations' looseness's, :func:`split_scores`).

Partial credit. A box carries its weight (volume share) and two sound lower bounds of the
volume inside it known safe and known unsafe; its undecided volume is the rest, and
``safe + unsafe + undecided = 1`` holds at every moment. On a box the formula leaves
undecided, an atom i is *eligible* for safe credit when "atom i holds on a set" implies
"the formula holds there", given what the Kleene statuses of the box already prove:

- a formula that is the atom itself;
- under ``Or``: any eligible atom of any child;
- under ``And``: an eligible atom of a child whose siblings are all proven TRUE on the box.

The set where atom i's lower linear function is positive is inside the set where the atom
holds (strict or not), so its volume (:func:`~ivspec.engine.volume.positive_share`, a sound
lower bound) is credited safe, for the best eligible atom. Unsafe credit is the dual: the
set where an atom's upper function is negative makes it false, eligible atoms being the
formula itself, any of an ``And``'s children, and a child of an ``Or`` whose siblings are
all proven FALSE. A combined margin (a weighted sum of atoms) is not credited yet.

A child inherits the share of its parent's best halfspace that falls inside it and keeps
the larger of that and its own; the two children's shares are sound lower bounds computed
apart (other inputs dropped, their own rounding), so together they may credit slightly less
than the parent did: the bracket almost always narrows, but is not guaranteed to. A partly
credited box is never "proven safe": it stays an undecided sub-area in the result (whole),
recorded with its best safe halfspace, so the shield forbids the action there only where
that halfspace does not prove the state safe (docs/shield.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numba
import numpy as np

from ivspec.engine import bisect as bs
from ivspec.engine.result import Reason
from ivspec.engine.volume import positive_share
from ivspec.problem import KLEENE, MINMAX, AtomRef, Formula, Or, columns, evaluate

CREDIT_SLACK = 1.0 - 2.0**-40
"""Credited volume is ``weight * share * CREDIT_SLACK``: the product's rounding cannot push
it past the exact share."""
GAIN_RATE = 16.0
"""Priority is undecided volume times ``exp(GAIN_RATE * r)`` (:func:`expected_gain`): on
the Panda net at 40,000 sub-areas, rates 4 / 16 / 64 proved 5 / 12 / 9% of ``theta_0L``
safe and 16 / 23 / 19% of ``theta_4L``; undecided volume alone (rate 0) 2 / 7% in 10 s runs
of 37,000-49,000 sub-areas, and today's depth-first bisection 1.1 / 8.4% at 40,000.
(2026-12-19, one core of a busy 2-core machine.)"""


class Pool:
    """One case's undecided boxes with their weight, credit, best halfspaces and depth.

    A worklist of rows: ``lo``, ``hi`` (the box), ``weight``, ``safe`` and ``unsafe``
    (volume known safe and unsafe inside it, weight units), ``gain`` (what refining it is
    expected to decide, per unit of its undecided volume), ``depth``, and its best safe
    and unsafe halfspaces ``sc . x + sk > 0`` and ``uc . x + uk > 0`` (zeros: none), and
    ``pair``: the split that made it (two siblings share it; -1 for a root box).
    Reading a field gives its live rows (a view, good until the next push or pop). The
    rows live in arrays whose capacity doubles, so a push writes only the new rows and a
    pop moves only as many rows as it removes (the last ones, into the holes); each row's
    priority is computed once, when it is pushed, and the highest one is kept at hand.
    """

    FIELDS = (
        "lo", "hi", "weight", "safe", "unsafe", "gain", "depth", "sc", "sk", "uc", "uk", "pair",
    )  # fmt: skip
    WIDE = ("lo", "hi", "sc", "uc")
    """The fields with one column per input."""

    def __init__(self, n_inputs: int) -> None:
        self._rows = {
            name: np.empty(
                (0, n_inputs) if name in self.WIDE else 0,
                dtype=np.int64 if name in ("depth", "pair") else np.float64,
            )
            for name in self.FIELDS
        }
        self._priority = np.empty(0)
        self._size = 0
        self._top = -1.0

    def __getattr__(self, name: str) -> np.ndarray:
        rows = self.__dict__.get("_rows")
        if rows is None or name not in rows:
            raise AttributeError(name)
        return rows[name][: self._size]

    def __len__(self) -> int:
        return self._size

    @property
    def open(self) -> np.ndarray:
        return np.maximum(self.weight - self.safe - self.unsafe, 0.0)

    @property
    def priority(self) -> np.ndarray:
        """Undecided volume times gain, per live row."""
        return self._priority[: self._size]

    def top(self) -> float:
        """The highest priority (-1 when empty)."""
        return self._top if self._size else -1.0

    def push(self, **arrays: np.ndarray) -> None:
        m = arrays["weight"].shape[0]
        if m == 0:
            return
        start, end = self._size, self._size + m
        if end > self._priority.shape[0]:
            self._grow(max(end, 2 * self._priority.shape[0]))
        for name in self.FIELDS:
            self._rows[name][start:end] = arrays[name]
        new = np.maximum(arrays["weight"] - arrays["safe"] - arrays["unsafe"], 0.0)
        new *= arrays["gain"]
        new[np.isnan(new)] = -np.inf  # last, and still comparable
        self._priority[start:end] = new
        self._top = max(self._top if start else -1.0, float(new.max()))
        self._size = end

    def _grow(self, capacity: int) -> None:
        for name, old in self._rows.items():
            grown = np.empty((capacity, *old.shape[1:]), dtype=old.dtype)
            grown[: self._size] = old[: self._size]
            self._rows[name] = grown
        grown = np.empty(capacity)
        grown[: self._size] = self._priority[: self._size]
        self._priority = grown

    def pop(self, k: int) -> dict[str, np.ndarray]:
        """The ``k`` boxes of highest priority (equal priorities: a fixed choice), removed:
        the rows left at the end fill the holes."""
        size = self._size
        k = max(0, min(k, size))
        rest = size - k
        prio = self._priority[:size]
        if 0 < k < size:  # every row above the k-th best value, then the first rows at it
            values = np.partition(prio, rest)
            kth = values[rest]
            above = np.flatnonzero(prio > kth)
            at = np.flatnonzero(prio == kth)[: k - above.size]
            pick = np.sort(np.concatenate([above, at]))
            self._top = float(values[:rest].max())  # the values left are the rest smallest
        else:
            pick = np.arange(rest, size)
        out = {name: rows[pick] for name, rows in self._rows.items()}
        holes = pick[pick < rest]
        stays = np.ones(k, dtype=bool)
        stays[pick[pick >= rest] - rest] = False
        movers = rest + np.flatnonzero(stays)  # as many as the holes
        for rows in (*self._rows.values(), self._priority):
            rows[holes] = rows[movers]
        self._size = rest
        return out


@dataclass
class Bracket:
    """Running volumes: proven safe, proven unsafe, the rest undecided."""

    safe: float = 0.0
    unsafe: float = 0.0


def eligible(f: Formula, atoms: np.ndarray, want: np.int8) -> np.ndarray:
    """(B, m) bool: atom i is eligible on box b when its holding (``want`` TRUE) or failing
    (``want`` FALSE) on a set makes the formula hold (fail) there, given the Kleene
    statuses ``atoms`` (B, m) of the box (module docstring)."""
    if isinstance(f, AtomRef):
        out = np.zeros(atoms.shape, dtype=bool)
        out[:, f.index] = True
        return out
    kids = [eligible(c, atoms, want) for c in f.children]
    if isinstance(f, Or) == (want == bs.TRUE):  # Or for safe, And for unsafe: any child
        return np.logical_or.reduce(kids)
    status = [evaluate(c, columns(atoms), KLEENE) == want for c in f.children]
    out = np.zeros(atoms.shape, dtype=bool)
    for i, kid in enumerate(kids):
        others = np.logical_and.reduce([s for j, s in enumerate(status) if j != i] or [True])
        out |= kid & np.asarray(others)[:, None]
    return out


def best_halfspace(coef, const, ok, lo, hi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every box, the eligible atom whose halfspace ``coef . x + const > 0`` covers the
    most of it: (share, coef, const). ``coef`` (B, m, n), ``const`` (B, m), ``ok`` (B, m).

    Candidates are ranked by the halfspace's value at the box centre over its spread, and
    the two best measured (on the Panda net, measuring all 11 atoms instead credited the
    same to 4 digits)."""
    centre = 0.5 * lo + 0.5 * hi
    spread = np.einsum("bmn,bn->bm", np.abs(coef), hi - lo) + 1e-300
    score = np.where(ok, (np.einsum("bmn,bn->bm", coef, centre) + const) / spread, -np.inf)
    rows = np.arange(lo.shape[0])
    share = np.zeros(lo.shape[0])
    best_c = np.zeros(lo.shape)
    best_k = np.zeros(lo.shape[0])
    order = np.argsort(-score, axis=1, kind="stable")
    for rank in range(min(2, coef.shape[1])):
        pick = order[:, rank]
        valid = np.flatnonzero(np.isfinite(score[rows, pick]))  # boxes with a candidate
        c, k = coef[rows, pick], const[rows, pick]
        s = np.zeros(lo.shape[0])
        if valid.size:
            s[valid] = positive_share(c[valid], k[valid], lo[valid], hi[valid])
        better = s > share
        share = np.where(better, s, share)
        best_c[better], best_k[better] = c[better], k[better]
    return share, best_c, best_k


def measure(
    tasks: list[bs.CaseTask],
    *,
    n_inputs: int,
    timeout: float,
    max_depth: int,
    max_subareas: int,
    batch: int,
    split_rule: str,
    hooks: bs.Hooks,
    start: float | None = None,
) -> bs.Outcome:
    """Refine every case's boxes best-first (undecided volume times :func:`expected_gain`),
    crediting partly decided boxes, until the pools are empty or a budget (timeout,
    sub-areas, leaves, ``hooks`` saying stop, Ctrl-C) ends the run; the bracket reached is
    the outcome's volumes."""
    start = time.perf_counter() if start is None else start
    out = bs.Outcome()
    bracket = Bracket()
    pools = []
    for task in tasks:
        pool = Pool(n_inputs)
        k = task.lo.shape[0]
        zeros = np.zeros((k, n_inputs))
        pool.push(
            lo=task.lo, hi=task.hi, weight=task.weight, safe=np.zeros(k), unsafe=np.zeros(k),
            gain=np.ones(k), depth=np.zeros(k, dtype=np.int64),
            sc=zeros, sk=np.zeros(k), uc=zeros, uk=np.zeros(k), pair=np.full(k, -1),
        )  # fmt: skip
        pools.append(pool)
    total = float(sum(t.weight.sum() for t in tasks))
    batch_no = 0
    splits = 0  # the pair ids given so far
    inflight = None
    try:
        while any(len(p) for p in pools):
            out.safe, out.unsafe = bracket.safe, bracket.unsafe
            out.undecided = max(0.0, total - bracket.safe - bracket.unsafe)
            elapsed = time.perf_counter() - start
            if elapsed >= timeout:
                out.stop = Reason.TIMEOUT
                break
            if out.subareas >= max_subareas or out.leaves.count >= bs.LEAF_CAP:
                out.stop = Reason.BUDGET
                break
            if not hooks.keep_going(out, elapsed):
                out.stop = Reason.INTERRUPTED
                break

            # 1. pop: the case whose best box has the most undecided volume, its top boxes
            c = max((i for i, p in enumerate(pools) if len(p)), key=lambda i: pools[i].top())
            task, pool = tasks[c], pools[c]
            inflight = box = pool.pop(min(batch, max_subareas - out.subareas))
            lo, hi, weight = box["lo"], box["hi"], box["weight"]
            box = {name: a.copy() for name, a in box.items()}
            before = float(box["safe"].sum()), float(box["unsafe"].sum())

            # 2. bound
            try:
                # the whole-network interval pass never tightens a bound here (Bounder.bound)
                bounds = task.bounder.bound(lo, hi, linear=True, whole_interval=False)
            except bs.DeadlinePassed:
                out.stop = Reason.TIMEOUT
                break
            out.subareas += lo.shape[0]

            # 3. classify
            atoms = bs.atom_status(bounds.lower, bounds.upper, task.strict)
            status = evaluate(task.formula, columns(atoms), KLEENE)
            safe, unsafe, open_ = status == bs.TRUE, status == bs.FALSE, status == bs.UNKNOWN
            box["safe"][safe], box["unsafe"][safe] = weight[safe], 0.0
            box["safe"][unsafe], box["unsafe"][unsafe] = 0.0, weight[unsafe]

            # 4. credit the proven part of each undecided box
            rows = np.flatnonzero(open_)
            if rows.size and bounds.linear is not None:
                credit(box, rows, task.formula, atoms[rows], bounds.linear)

            box["gain"] = expected_gain(task.formula, bounds)

            # 5. falsify
            upper = evaluate(task.formula, columns(bounds.upper), MINMAX)
            if hooks.on_batch(task, lo, hi, status, upper, batch_no):
                out.found = True
            batch_no += 1

            # 6. split the undecided boxes with volume left to gain; the rest are leaves
            dims = np.full(lo.shape[0], -1)
            if open_.any():
                influence = split_scores(task.bounder, bounds, atoms, open_, lo, hi)
                rule = split_rule if influence is not None else "width"
                dims[open_] = bs.choose_split(lo[open_], hi[open_], influence, rule)
            spent = weight - box["safe"] - box["unsafe"] <= 0
            stuck = open_ & ((box["depth"] >= max_depth) | (dims < 0) | spent)
            go = np.flatnonzero(open_ & ~stuck)
            kids = children({n: a[go] for n, a in box.items()}, dims[go], splits)
            splits += go.size
            kept = ~open_ | stuck  # boxes that end here, with their credit
            after = (
                float(box["safe"][kept].sum() + kids["safe"].sum()),
                float(box["unsafe"][kept].sum() + kids["unsafe"].sum()),
            )

            # 7. commit the batch: the bracket, the leaves, the children
            bracket.safe, bracket.unsafe = (
                bracket.safe + after[0] - before[0],
                bracket.unsafe + after[1] - before[1],
            )
            out.false_boxes += int(unsafe.sum())
            out.depth_limited += int((stuck & ~spent).sum())
            out.leaves.add(lo[unsafe], hi[unsafe], True, task.index)
            credited = recorded_halfspaces(box["safe"][stuck], box["sc"][stuck], box["sk"][stuck])
            out.leaves.add(lo[stuck], hi[stuck], False, task.index, *credited)
            pool.push(**kids)
            inflight = None
            out.peak_stack = max(out.peak_stack, sum(len(p) for p in pools))
    except KeyboardInterrupt:
        out.stop = Reason.INTERRUPTED
    for t, pool in zip(tasks, pools, strict=True):  # the boxes left: undecided leaves
        rows = {name: getattr(pool, name) for name in ("lo", "hi", "safe", "sc", "sk", "pair")}
        if inflight is not None and t is task:  # a batch cut short: its boxes stay whole
            rows = {name: np.concatenate([rows[name], inflight[name]]) for name in rows}
        rows = unsplit(rows)
        credited = recorded_halfspaces(rows["safe"], rows["sc"], rows["sk"])
        out.leaves.add(rows["lo"], rows["hi"], False, t.index, *credited)
    out.safe, out.unsafe = bracket.safe, bracket.unsafe
    out.undecided = max(0.0, total - bracket.safe - bracket.unsafe)
    return out


def unsplit(rows: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Undecided boxes never bounded, with each pair of siblings both among them replaced by
    their parent (in the first sibling's row): the same union, fewer rows. Unbounded
    children carry their parent's halfspace (``sc``, ``sk``), proven on the whole parent;
    the parent records it where either child had credit from it (``safe`` > 0). A run's
    pool holds up to a million rows and this runs after its deadline: one compiled pass
    (numpy's row gathers took a second)."""
    pair = rows["pair"]
    if not np.any(pair >= 0):
        return rows
    out = dict(rows)
    for name in ("pair", "lo", "hi", "safe"):  # the columns it writes
        out[name] = np.ascontiguousarray(rows[name]).copy()
    keep = _merge_siblings(out["pair"], out["lo"], out["hi"], out["safe"])
    return {name: column[keep] for name, column in out.items()}


@numba.njit(cache=True, nogil=True)
def _merge_siblings(pair, lo, hi, safe):  # pragma: no cover - compiled
    """In place: the second row of each pair id into the first (corners' min and max, credit
    summed, id -1); the returned mask drops it."""
    keep = np.ones(pair.size, dtype=np.bool_)
    first = np.full(pair.max() + 1, -1, dtype=np.int64)
    for i in range(pair.size):
        p = pair[i]
        if p < 0:
            continue
        j = first[p]
        if j < 0:
            first[p] = i
            continue
        for d in range(lo.shape[1]):
            if lo[i, d] < lo[j, d]:
                lo[j, d] = lo[i, d]
            if hi[i, d] > hi[j, d]:
                hi[j, d] = hi[i, d]
        safe[j] += safe[i]
        pair[j] = -1
        keep[i] = False
    return keep


def recorded_halfspaces(safe, coef, const) -> tuple[np.ndarray, np.ndarray]:
    """What an undecided leaf records of its credit (``Leaves.add``): its best safe halfspace
    ``coef . x + const > 0`` where its safe credit is positive, else coefficients 0 and
    constant -inf (none)."""
    has = safe > 0
    return np.where(has[:, None], coef, 0.0), np.where(has, const, -np.inf)


def split_scores(bounder, bounds, atoms, rows, lo, hi) -> np.ndarray | None:
    """Each input's influence on the boxes ``rows`` (mask): its share of the bound gap
    (``bisect.split_influence``) plus its share of the ReLU relaxations' looseness
    (``Bounder.relaxation_influence``), each normalised to sum to 1 on a box. The gap
    alone ranks the inputs by how steep the linear bounds are along them, which partial
    credit does not mind (a halfspace credits a steep function as well as a flat one);
    the looseness is what a split's fresh bounds remove: on the Panda net at 80,000
    sub-areas the sum proved 23 / 47 / 10% of ``theta_0L`` / ``theta_4L`` / ``theta_2R``
    safe, the gap alone 18 / 37 / 8% (2026-12-20; with the looseness weighted by each
    neuron's reach on the atoms, 23.5 / 47.7 / 11.1%)."""
    gap = bs.split_influence(bounds, atoms, rows)
    hidden = getattr(bounds, "hidden", None)
    relaxation = getattr(bounder, "relaxation_influence", None)
    if gap is None or hidden is None or relaxation is None:
        return gap
    loose = relaxation(lo[rows], hi[rows], (hidden[0][rows], hidden[1][rows]))
    if loose is None:
        return gap
    return _normalised(gap) + _normalised(loose)


def _normalised(score: np.ndarray) -> np.ndarray:
    total = score.sum(axis=1, keepdims=True)
    return np.where(total > 0, score / np.where(total > 0, total, 1.0), 0.0)


def expected_gain(formula: Formula, bounds) -> np.ndarray:
    """(B,) in (0, 1]: how near each box is to being decided, ``exp(GAIN_RATE * r)`` with
    ``r <= 0`` the formula's margin read on the atoms' ``lower / (upper - lower)`` (0 when
    proven)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        gap = bounds.upper - bounds.lower
        ratio = np.where(gap > 0, bounds.lower / gap, 0.0)
    ratio = np.clip(np.nan_to_num(ratio, nan=-50.0), -50.0, 0.0)
    return np.exp(GAIN_RATE * evaluate(formula, columns(ratio), MINMAX))


def credit(box, rows, formula, atoms, linear) -> None:
    """Raise the safe and unsafe credit of boxes ``rows`` of ``box`` (in place) to the best
    eligible atom's halfspace, and record that halfspace (module docstring)."""
    lo, hi, weight = box["lo"][rows], box["hi"][rows], box["weight"][rows]
    sides = (
        ("safe", "sc", "sk", bs.TRUE, linear.lower_coef[rows], linear.lower_const[rows]),
        ("unsafe", "uc", "uk", bs.FALSE, -linear.upper_coef[rows], -linear.upper_const[rows]),
    )
    for known, coef, const, want, a, b in sides:
        share, cc, ck = best_halfspace(a, b, eligible(formula, atoms, want), lo, hi)
        value = weight * share * CREDIT_SLACK
        better = rows[value > box[known][rows]]
        pick = value > box[known][rows]
        box[known][better] = value[pick]
        box[coef][better], box[const][better] = cc[pick], ck[pick]


def children(box: dict[str, np.ndarray], dims: np.ndarray, first_pair: int = 0):
    """Both halves of every box, each with half the weight and the share of its parent's
    best halfspaces that falls inside it (at most its parent's credit, all of it when the
    halves' shares add up); the halves of box i share the pair id ``first_pair + i``."""
    clo, chi = bs.split(box["lo"], box["hi"], dims)
    kids = {name: np.repeat(box[name], 2, axis=0) for name in box}
    kids["lo"], kids["hi"] = clo, chi
    kids["pair"] = np.repeat(first_pair + np.arange(clo.shape[0] // 2), 2)
    kids["weight"] = kids["weight"] * 0.5
    kids["depth"] = kids["depth"] + 1
    for known, coef, const in (("safe", "sc", "sk"), ("unsafe", "uc", "uk")):
        has = np.flatnonzero(kids[known] > 0)
        share = np.zeros(clo.shape[0])
        if has.size:
            share[has] = positive_share(kids[coef][has], kids[const][has], clo[has], chi[has])
        kids[known] = np.minimum(kids["weight"] * share * CREDIT_SLACK, kids[known])
    return kids
