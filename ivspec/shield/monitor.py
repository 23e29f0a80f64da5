"""A runtime shield built from the sub-areas a measure run did not prove safe.

A property of the form "action k is not chosen in region R_k" (``Problem.action``)
that the verifier has measured splits R_k into sub-areas proven safe, where the
policy provably never picks k, and the rest (``PropertyResult.unsafe_lo/hi``).
The shield forbids k exactly on that rest — less, inside a sub-area measure mode
credited in part, the points its safe halfspace proves safe (``unsafe_safe_coef``,
``unsafe_safe_const``) — and when the policy's choice is forbidden it substitutes the
best action (by Q value) whose own region R_a does not contain the observation, so a
substitute is never a move the spec forbids.

Observations are network inputs (the units of the problem's boxes). Containment
is the closed test ``lo <= obs <= hi`` in float64, a halfspace the float64 sum less a
bound on its rounding error; see ``docs/shield.md``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ivspec.engine.result import Report
from ivspec.errors import Diagnostic, IvspecError
from ivspec.floats import widen_float32
from ivspec.problem import Measure
from ivspec.report.areas import UnsafeAreas, check_halfspaces
from ivspec.shield.index import BoxIndex

DEGRADED_DUPLICATION = 2.0
"""Stored boxes per box above which the shared tree gives way to one tree per property."""

COVERAGE_TOLERANCE = 1e-6
"""Relative slack when checking that a result lists every sub-area not proven safe."""


class Kind(enum.Enum):
    """How the shield treated one proposed action."""

    KEPT = "kept"
    """The proposed action is allowed at the observation."""
    SUBSTITUTED = "substituted"
    """Replaced by the best action whose region R_a does not contain the observation."""
    FALLBACK = "fallback"
    """Every action's region contains the observation: the best action ``allowed`` permits
    (the verifier proved the policy never picks it here, but the spec still forbids it)."""
    UNSHIELDED = "unshielded"
    """Every action is forbidden at the observation: the proposed action is kept."""


@dataclass(frozen=True, slots=True)
class Decision:
    action: int
    """The action to take."""
    proposed: int
    """The action the policy (or the caller) proposed."""
    kind: Kind

    @property
    def intervened(self) -> bool:
        """True when the shield changed the action, or could not make it safe."""
        return self.kind is not Kind.KEPT

    @property
    def breaks_spec(self) -> bool:
        """True when the action taken lies in a region where the spec forbids it."""
        return self.kind in (Kind.FALLBACK, Kind.UNSHIELDED)


@dataclass(frozen=True, eq=False)
class BatchDecision:
    actions: np.ndarray
    """(B,) int64 actions to take."""
    proposed: np.ndarray
    """(B,) int64 the policy's argmax per row."""
    kinds: np.ndarray
    """(B,) str: the ``Kind`` value of each row's decision."""

    @property
    def intervened(self) -> np.ndarray:
        """(B,) bool: rows the shield changed, or could not make safe."""
        return self.kinds != Kind.KEPT.value

    @property
    def breaks_spec(self) -> np.ndarray:
        """(B,) bool: rows whose action the spec forbids at their observation."""
        return (self.kinds == Kind.FALLBACK.value) | (self.kinds == Kind.UNSHIELDED.value)


@dataclass(frozen=True, eq=False)
class Shield:
    """Forbids action k on the sub-areas of R_k not proven safe, for every shielded property."""

    n_inputs: int
    n_actions: int
    property_names: tuple[str, ...]
    """The shielded properties (those with an action), in report order."""
    property_actions: tuple[int, ...]
    """The action each shielded property forbids in its region."""
    unsafe_lo: np.ndarray
    """(k, n_inputs) float64 corners of the sub-areas not proven safe, network units."""
    unsafe_hi: np.ndarray
    unsafe_property: np.ndarray
    """(k,) int64 index into ``property_names`` of each sub-area."""
    unsafe_proven: np.ndarray
    """(k,) bool: proven unsafe throughout (True) or undecided (False)."""
    region_lo: np.ndarray
    """(r, n_inputs) float64 boxes of the properties' whole regions R_k."""
    region_hi: np.ndarray
    region_property: np.ndarray
    """(r,) int64 index into ``property_names`` of each region box."""
    _unsafe: BoxIndex
    _regions: BoxIndex
    """Over the region boxes, widened when ``widen_ulps`` is set."""
    widen_ulps: int | None = None
    """None: observations are judged exactly. n >= 0: see :meth:`from_arrays`."""
    _shell: tuple[np.ndarray, ...] | None = None
    """(wide_lo, wide_hi, lo, hi, action) of the region boxes, when ``widen_ulps`` is set."""
    _by_property: tuple | None = None
    """One index per property, used instead of a shared one (``_unsafe`` then holds no
    boxes) where that one would have degraded."""
    unsafe_safe_coef: np.ndarray | None = None
    """(k, n_inputs) float64, with ``unsafe_safe_const`` (k,): inside sub-area i, action
    k stays allowed at the observations x that ``unsafe_safe_coef[i] . x +
    unsafe_safe_const[i] > 0`` is proven at (constant -inf: none); None when no sub-area
    has a halfspace."""
    unsafe_safe_const: np.ndarray | None = None

    # ------------------------------------------------------------ building

    @classmethod
    def from_arrays(
        cls,
        *,
        n_actions: int,
        property_names: tuple[str, ...] | list[str],
        property_actions: tuple[int, ...] | list[int],
        unsafe_lo: np.ndarray,
        unsafe_hi: np.ndarray,
        unsafe_property: np.ndarray,
        region_lo: np.ndarray,
        region_hi: np.ndarray,
        region_property: np.ndarray,
        unsafe_proven: np.ndarray | None = None,
        widen_ulps: int | None = None,
        unsafe_safe_coef: np.ndarray | None = None,
        unsafe_safe_const: np.ndarray | None = None,
    ) -> Shield:
        """A shield from plain arrays (ValueError when they are inconsistent).

        ``unsafe_safe_coef`` (k, n), ``unsafe_safe_const`` (k,): each sub-area's safe
        halfspace (``UnsafeAreas.safe_coef``; constant -inf: none, never on a proven
        unsafe one). Inside sub-area i, its action stays allowed at an observation x
        where the float64 value of ``c . x + k`` less a bound on its rounding error is
        positive (``kernels._proven_safe``).

        ``widen_ulps``: None tests containment in the boxes exactly as given (float64).
        An integer n >= 0 widens every region box R to float32 corners (lower corners
        rounded down, upper ones up: the box the verifier bounds, docs/soundness.md §1)
        and then n float32 steps further outward, W = ``widen_float32(R, n)``. An
        observation in W but not in R counts as inside R_a (``in_region``), and its
        action a is forbidden when its projection onto R (``clip``) lies in a sub-area
        not proven safe (``allowed``): a float32 observation that rounding put just
        outside a region is judged, conservatively, as at the region's face, where no
        halfspace is used (it is proven on the sub-area only, and x is outside it). The
        shield's arrays keep the boxes as given.
        """
        names = tuple(str(n) for n in property_names)
        actions = tuple(int(a) for a in property_actions)
        if len(names) != len(actions):
            raise ValueError("one action per shielded property")
        if any(a < 0 or a >= n_actions for a in actions):
            raise ValueError(f"actions must lie in range({n_actions}), got {actions}")
        if widen_ulps is not None and int(widen_ulps) < 0:
            raise ValueError(f"widen_ulps must be None or at least 0, got {widen_ulps}")
        r_lo = np.asarray(region_lo, dtype=np.float64)
        if r_lo.ndim != 2:
            raise ValueError(f"region boxes must be (r, n_inputs), got {r_lo.shape}")
        n_in = r_lo.shape[1]
        u_lo = _boxes(unsafe_lo, n_in, "unsafe_lo")
        u_hi = _boxes(unsafe_hi, n_in, "unsafe_hi")
        r_hi = _boxes(region_hi, n_in, "region_hi")
        u_prop = np.asarray(unsafe_property, dtype=np.int64).reshape(-1)
        r_prop = np.asarray(region_property, dtype=np.int64).reshape(-1)
        proven = (
            np.zeros(u_prop.size, dtype=bool)
            if unsafe_proven is None
            else np.asarray(unsafe_proven, dtype=bool).reshape(-1)
        )
        for what, idx in (("unsafe", u_prop), ("region", r_prop)):
            if idx.size and (idx.min() < 0 or idx.max() >= len(names)):
                raise ValueError(f"{what} property indices must lie in range({len(names)})")
        if proven.shape != u_prop.shape:
            raise ValueError("one proven flag per unsafe sub-area")
        credited = unsafe_safe_coef is not None or unsafe_safe_const is not None
        if credited:
            if unsafe_safe_coef is None or unsafe_safe_const is None:
                raise ValueError("unsafe_safe_coef and unsafe_safe_const come together")
            s_coef, s_const = check_halfspaces(unsafe_safe_coef, unsafe_safe_const, proven, n_in)
            halfspaces = {"safe_coef": s_coef, "safe_const": s_const}
        else:
            s_coef = s_const = None
            halfspaces = {}
        missing = sorted(set(range(len(names))) - set(r_prop.tolist()))
        if missing:
            raise ValueError(f"properties without a region box: {[names[i] for i in missing]}")
        act = np.asarray(actions, dtype=np.int64)
        # a shared tree, unless sub-areas of different properties overlap so much that it
        # would keep large leaves and store boxes many times over: then one tree per
        # property (whose sub-areas partition its region), and no shared one
        limit = int(DEGRADED_DUPLICATION * max(u_lo.shape[0], 1)) if len(names) > 1 else None
        unsafe = BoxIndex.build(u_lo, u_hi, act[u_prop], n_actions, max_stored=limit, **halfspaces)
        shell = None
        w_lo, w_hi = r_lo, r_hi
        if widen_ulps is None:
            regions = BoxIndex.build(r_lo, r_hi, act[r_prop], n_actions)
        else:
            w_lo, w_hi = widen_float32(r_lo, r_hi, int(widen_ulps))
            regions = BoxIndex.build(w_lo, w_hi, act[r_prop], n_actions)
            shell = (
                w_lo,
                w_hi,
                np.array(r_lo, dtype=np.float64),
                np.array(r_hi, dtype=np.float64),
                act[r_prop],
            )
        by_property = None
        if unsafe is None:
            trees = []
            for i, rows in enumerate(_rows_by_property(u_prop, len(names))):
                lo_i = u_lo[rows]
                trees.append(
                    BoxIndex.build(
                        lo_i,
                        u_hi[rows],
                        np.full(lo_i.shape[0], act[i]),
                        n_actions,
                        **{key: value[rows] for key, value in halfspaces.items()},
                    )
                    if lo_i.shape[0]
                    else None
                )
            by_property = (
                trees,
                np.array(w_lo, dtype=np.float64),
                np.array(w_hi, dtype=np.float64),
                np.array(r_lo, dtype=np.float64),
                np.array(r_hi, dtype=np.float64),
                r_prop,
                act[r_prop],
            )
            unsafe = BoxIndex.build(u_lo[:0], u_hi[:0], act[u_prop[:0]], n_actions)  # points()
        return cls(
            n_in,
            int(n_actions),
            names,
            actions,
            np.ascontiguousarray(u_lo),
            np.ascontiguousarray(u_hi),
            u_prop,
            proven,
            np.array(r_lo, dtype=np.float64),
            np.array(r_hi, dtype=np.float64),
            r_prop,
            unsafe,
            regions,
            None if widen_ulps is None else int(widen_ulps),
            shell,
            by_property,
            s_coef,
            s_const,
        )

    @classmethod
    def from_report(
        cls, report: Report, *, check_coverage: bool = True, widen_ulps: int | None = None
    ) -> Shield:
        """Shield every property of a measure run's report that forbids an action.

        ``check_coverage``: raise ValueError when a result's sub-areas cover less volume
        than its failure rate (a run that did not list all it left unproven).
        ``widen_ulps``: see :meth:`from_arrays` (the check runs on the boxes as reported).
        """
        areas = UnsafeAreas.from_report(report, raw=False)
        return cls.from_areas(areas, check_coverage=check_coverage, widen_ulps=widen_ulps)

    @classmethod
    def from_areas(
        cls, areas: UnsafeAreas, *, check_coverage: bool = True, widen_ulps: int | None = None
    ) -> Shield:
        """:meth:`from_report` from the report's ``UnsafeAreas.from_report(report)``: the
        shield keeps the areas' arrays (no copies), so a caller that drops the report
        first never holds the sub-areas twice."""
        if check_coverage:
            _check_coverage(areas)
        return cls._from_areas(areas, widen_ulps=widen_ulps)

    @classmethod
    def from_unsafe_areas(
        cls, path: str | Path, *, n_actions: int | None = None, widen_ulps: int | None = None
    ) -> Shield:
        """Load an ``--unsafe-areas`` ``.npz`` (see ``docs/shield.md`` for its keys).

        ``n_actions`` is needed only when the file has no ``n_outputs``;
        ``widen_ulps``: see :meth:`from_arrays` (None: the file's, if it has one).
        """
        areas = UnsafeAreas.load(path)
        try:
            return cls._from_areas(
                areas, n_actions=n_actions, widen_ulps=widen_ulps, where=str(path)
            )
        except ValueError as err:
            raise IvspecError(Diagnostic("E802", f"{str(path)!r}: {err}")) from err

    @classmethod
    def _from_areas(
        cls,
        areas: UnsafeAreas,
        *,
        n_actions: int | None = None,
        widen_ulps: int | None = None,
        where: str | None = None,
    ) -> Shield:
        """The properties of ``areas`` that forbid an action, renumbered in their order."""
        keep = np.flatnonzero(areas.actions >= 0)
        if keep.size == 0:
            raise IvspecError(_no_action_diagnostic(where))
        if areas.n_outputs is not None:
            n_actions = areas.n_outputs
        elif n_actions is None:
            raise ValueError("no n_outputs in the file: pass n_actions")
        renumber = np.full(areas.actions.size, -1, dtype=np.int64)
        renumber[keep] = np.arange(keep.size)
        u_rows = renumber[areas.property] >= 0
        r_rows = renumber[areas.region_property] >= 0
        if u_rows.all():  # every sub-area kept: no copies (a report's can take gigabytes)
            u_rows = slice(None)
        return cls.from_arrays(
            n_actions=n_actions,
            property_names=areas.property_names[keep].tolist(),
            property_actions=areas.actions[keep].tolist(),
            unsafe_lo=areas.lo[u_rows],
            unsafe_hi=areas.hi[u_rows],
            unsafe_property=renumber[areas.property[u_rows]],
            unsafe_proven=areas.proven[u_rows],
            region_lo=areas.region_lo[r_rows],
            region_hi=areas.region_hi[r_rows],
            region_property=renumber[areas.region_property[r_rows]],
            widen_ulps=areas.widen_ulps if widen_ulps is None else widen_ulps,
            unsafe_safe_coef=None if areas.safe_coef is None else areas.safe_coef[u_rows],
            unsafe_safe_const=None if areas.safe_const is None else areas.safe_const[u_rows],
        )

    def areas(self) -> UnsafeAreas:
        """The shield as unsafe areas (what :meth:`from_unsafe_areas` reads back)."""
        return UnsafeAreas(
            lo=self.unsafe_lo,
            hi=self.unsafe_hi,
            proven=self.unsafe_proven,
            safe_coef=self.unsafe_safe_coef,
            safe_const=self.unsafe_safe_const,
            property=self.unsafe_property,
            property_names=np.array(self.property_names),
            actions=np.array(self.property_actions, dtype=np.int64),
            region_lo=self.region_lo,
            region_hi=self.region_hi,
            region_property=self.region_property,
            n_outputs=self.n_actions,
            widen_ulps=self.widen_ulps,
        )

    def save(self, path: str | Path) -> None:
        """Write :meth:`areas` to ``path`` (compressed ``.npz``)."""
        self.areas().save(path)

    # ------------------------------------------------------------ queries

    @property
    def index_stats(self) -> dict[str, int]:
        """Size of the spatial index over the unsafe sub-areas (the per-property trees
        together, when there are those)."""
        if self._by_property is None:
            return self._unsafe.stats
        trees = [tree.stats for tree in self._by_property[0] if tree is not None]
        return {key: sum(t[key] for t in trees) for key in self._unsafe.stats}

    def allowed(self, obs: np.ndarray) -> np.ndarray:
        """(n_actions,) bool for one observation, (B, n_actions) for a batch.

        False for k where obs lies in a sub-area, not proven safe, of a property forbidding k,
        unless that sub-area's halfspace proves obs safe.
        """
        x = self._unsafe.points(obs)
        shape = (self.n_actions,) if x.ndim == 1 else (x.shape[0], self.n_actions)
        if self._by_property is not None:
            allowed = np.ones(shape, dtype=bool)
            self._allowed_by_property(np.atleast_2d(x), allowed.reshape(-1, self.n_actions))
            return allowed
        allowed = self._unsafe._run(x, np.empty(shape, dtype=bool), False)
        if self._shell is not None:
            self._judge_shell(np.atleast_2d(x), allowed.reshape(-1, self.n_actions))
        return allowed

    def _allowed_by_property(self, x: np.ndarray, allowed: np.ndarray) -> None:
        """``allowed`` with one tree per property: a point in (the widened) region box r of
        property p is looked up, projected onto r, in p's tree only (halfspaces count for
        a point inside r, as in the shared tree, not for one in its shell)."""
        trees, w_lo, w_hi, lo, hi, r_prop, action = self._by_property
        inside = np.all((x[:, None, :] >= w_lo) & (x[:, None, :] <= w_hi), axis=2)
        for r in np.flatnonzero(inside.any(axis=0)):
            tree = trees[r_prop[r]]
            if tree is None:
                continue
            rows = np.flatnonzero(inside[:, r])
            in_box = np.all((x[rows] >= lo[r]) & (x[rows] <= hi[r]), axis=1)
            for credit in (True, False):
                part = rows[in_box == credit]
                if part.size == 0:
                    continue
                points = np.ascontiguousarray(np.clip(x[part], lo[r], hi[r]))
                free = np.empty((part.size, self.n_actions), dtype=bool)
                tree._run(points, free, False, credit)
                allowed[part, action[r]] &= free[:, action[r]]

    def _judge_shell(self, x: np.ndarray, allowed: np.ndarray) -> None:
        """Forbid a where x lies in a widened region box of a but outside the box itself,
        and x's projection onto the box lies in a sub-area not proven safe (its halfspace,
        proven on the sub-area only, does not count for x outside it)."""
        w_lo, w_hi, lo, hi, action = self._shell
        in_wide = np.all((x[:, None, :] >= w_lo) & (x[:, None, :] <= w_hi), axis=2)
        in_box = np.all((x[:, None, :] >= lo) & (x[:, None, :] <= hi), axis=2)
        rows, boxes = np.nonzero(in_wide & ~in_box)
        if rows.size == 0:
            return
        projected = np.clip(x[rows], lo[boxes], hi[boxes])
        there = self._unsafe._run(
            projected, np.empty((rows.size, self.n_actions), dtype=bool), False, credit=False
        )
        forbidden = ~there[np.arange(rows.size), action[boxes]]
        allowed[rows[forbidden], action[boxes][forbidden]] = False

    def in_region(self, obs: np.ndarray) -> np.ndarray:
        """(n_actions,) or (B, n_actions) bool: True for a where obs lies in a region R_a."""
        return self._regions.hits(obs)

    def correct(
        self, obs: np.ndarray, proposed: int, q_values: np.ndarray | None = None
    ) -> Decision:
        """Keep ``proposed`` where allowed; otherwise substitute by the rules of ``Kind``.

        Substitutes are ranked by ``q_values`` (ties to the lowest index); without Q
        values the lowest-index candidate wins.
        """
        x = self._unsafe.points(obs)
        if x.ndim != 1:
            raise ValueError("correct() takes one observation")
        proposed = int(proposed)
        if not 0 <= proposed < self.n_actions:
            raise ValueError(f"action {proposed} is not in range({self.n_actions})")
        allowed = self.allowed(x)
        if allowed[proposed]:
            return Decision(proposed, proposed, Kind.KEPT)
        q = np.zeros(self.n_actions) if q_values is None else self._q(q_values)
        outside = self._regions._run(x, np.empty(self.n_actions, dtype=bool), False)
        outside[proposed] = False  # forbidden here, whatever the region boxes say
        for candidates, kind in ((outside, Kind.SUBSTITUTED), (allowed, Kind.FALLBACK)):
            pool = np.flatnonzero(candidates)
            if pool.size:
                return Decision(int(pool[np.argmax(q[pool])]), proposed, kind)
        return Decision(proposed, proposed, Kind.UNSHIELDED)

    def decide(self, obs: np.ndarray, q_values: np.ndarray) -> Decision:
        """The policy's argmax (ties to the lowest index), corrected by :meth:`correct`."""
        q = self._q(q_values)
        return self.correct(obs, int(np.argmax(q)), q)

    def action(self, obs: np.ndarray, q_values: np.ndarray) -> int:
        """The action to take at ``obs`` given the policy's ``q_values``."""
        return self.decide(obs, q_values).action

    def actions(self, obs: np.ndarray, q_values: np.ndarray) -> np.ndarray:
        """(B,) int64: :meth:`action` for each row of ``obs`` (B, n) and ``q_values`` (B, A)."""
        return self.decide_batch(obs, q_values).actions

    def decide_batch(self, obs: np.ndarray, q_values: np.ndarray) -> BatchDecision:
        """:meth:`decide` for each row of ``obs`` (B, n) and ``q_values`` (B, A), e.g. for a
        vector env."""
        q = np.asarray(q_values, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.n_actions or not np.all(np.isfinite(q)):
            raise ValueError(f"q_values must be finite of shape (B, {self.n_actions})")
        x = self._unsafe.points(obs)
        if x.ndim != 2 or x.shape[0] != q.shape[0]:
            raise ValueError("obs must be (B, n_inputs) with one row per row of q_values")
        proposed = np.argmax(q, axis=1).astype(np.int64)
        chosen = proposed.copy()
        kinds = np.full(proposed.size, Kind.KEPT.value, dtype=object)
        allowed = self.allowed(x)
        rows = np.flatnonzero(~allowed[np.arange(x.shape[0]), proposed])
        if rows.size:
            # correct() on every forbidden row at once: the same rules, vectorised
            outside = ~self.in_region(x[rows])
            outside[np.arange(rows.size), proposed[rows]] = False
            fixed = proposed[rows].copy()
            fixed_kinds = np.full(rows.size, Kind.UNSHIELDED.value, dtype=object)
            pending = np.ones(rows.size, dtype=bool)
            for pool, kind in ((outside, Kind.SUBSTITUTED), (allowed[rows], Kind.FALLBACK)):
                take = pending & pool.any(axis=1)
                if take.any():
                    masked = np.where(pool[take], q[rows[take]], -np.inf)
                    fixed[take] = np.argmax(masked, axis=1)
                    fixed_kinds[take] = kind.value
                    pending &= ~take
            chosen[rows] = fixed
            kinds[rows] = fixed_kinds
        return BatchDecision(chosen, proposed, kinds.astype(str))

    def _q(self, q_values: np.ndarray) -> np.ndarray:
        q = np.asarray(q_values, dtype=np.float64).reshape(-1)
        if q.shape != (self.n_actions,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q_values must be {self.n_actions} finite numbers")
        return q


# ---------------------------------------------------------------- helpers


def _rows_by_property(index: np.ndarray, n: int) -> list[slice | np.ndarray]:
    """For each i < n the rows where ``index == i``: slices (views, no copies) when
    ``index`` is sorted, as a report's sub-areas are (property after property), else masks."""
    if index.size < 2 or bool(np.all(index[1:] >= index[:-1])):
        ends = np.searchsorted(index, np.arange(n + 1))
        return [slice(int(ends[i]), int(ends[i + 1])) for i in range(n)]
    return [index == i for i in range(n)]


def _no_action_diagnostic(where: str | None = None) -> Diagnostic:
    source = f" in {where!r}" if where else ""
    return Diagnostic(
        "E803",
        f"no property{source} forbids an action: there is nothing to shield",
        help="a shield needs properties like `x0 in [1, 1] => argmax != y0`",
    )


def _boxes(values: Any, n_in: int, what: str) -> np.ndarray:
    """``values`` as (k, n_in) float64; an empty array of any shape is (0, n_in)."""
    boxes = np.asarray(values, dtype=np.float64)
    if boxes.size == 0:
        return np.zeros((0, n_in))
    if boxes.ndim != 2 or boxes.shape[1] != n_in:
        raise ValueError(f"{what} must be (k, {n_in}), got {boxes.shape}")
    return boxes


def _check_coverage(areas: UnsafeAreas) -> None:
    """Each property forbidding an action must list sub-areas that cover its failure rate,
    in the volume the engine weighs sub-areas by (:class:`~ivspec.problem.Measure`).

    On the boxes, also where they carry safe halfspaces: what the shield forbids in a box
    is at most the box, and the engine's failure rate counts a partly credited box as the
    box less a lower bound of its halfspace's share, so the boxes still cover it while
    the forbidden volume (box less the exact share) may be below it.

    A region without a usable volume (the engine then weighs its boxes equally, not by
    volume) can only be told short when it lists no sub-area at all.
    """
    for i in np.flatnonzero(areas.actions >= 0):
        name, rate = str(areas.property_names[i]), float(areas.failure_rate[i])
        region = areas.region_property == i
        measure = Measure.of_region([(areas.region_lo[region], areas.region_hi[region])])
        rows = areas.property == i
        if measure.usable:
            covered = float(measure.volumes(areas.lo[rows], areas.hi[rows]).sum())
            covered /= measure.total
        else:
            covered = float(rows.any())
        if covered < rate * (1 - COVERAGE_TOLERANCE) - 1e-12:
            raise ValueError(
                f"property {name!r}: its sub-areas not proven safe cover {covered:.6g} of "
                f"the region, but its failure rate is {rate:.6g}; a shield needs a measure "
                "run that lists every sub-area it left unproven"
            )
