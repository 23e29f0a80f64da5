"""A runtime shield built from the sub-areas a measure run did not prove safe.

A property of the form "action k is not chosen in region R_k" (``Problem.action``)
that the verifier has measured splits R_k into sub-areas proven safe, where the
policy provably never picks k, and the rest (``PropertyResult.unsafe_lo/hi``).
The shield forbids k exactly on that rest, and when the policy's choice is
forbidden it substitutes the best action (by Q value) whose own region R_a does
not contain the observation, so a substitute is never a move the spec forbids.

Observations are network inputs (the units of the problem's boxes). Containment
is the closed test ``lo <= obs <= hi`` in float64; see ``docs/shield.md``.
"""

from __future__ import annotations

import enum
import functools
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ivspec.engine.result import PropertyResult, Report
from ivspec.errors import Diagnostic, IvspecError
from ivspec.floats import widen_float32
from ivspec.shield_kernels import BoxIndex

DEGRADED_DUPLICATION = 2.0
"""Stored boxes per box above which the shared tree gives way to one tree per property."""

COVERAGE_TOLERANCE = 1e-6
"""Relative slack when checking that a result lists every sub-area not proven safe."""

AREA_KEYS_REQUIRED = ("lo", "hi", "property", "actions", "region_lo", "region_hi",
                      "region_property")
"""Keys ``from_unsafe_areas`` needs in the ``.npz``."""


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
    """One index per property, used instead of ``_unsafe`` when that one is degraded."""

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
    ) -> Shield:
        """A shield from plain arrays (ValueError when they are inconsistent).

        ``widen_ulps``: None tests containment in the boxes exactly as given (float64).
        An integer n >= 0 widens every region box R to float32 corners (lower corners
        rounded down, upper ones up: the box the verifier bounds, docs/soundness.md §1)
        and then n float32 steps further outward, W = ``widen_float32(R, n)``. An
        observation in W but not in R counts as inside R_a (``in_region``), and its
        action a is forbidden when its projection onto R (``clip``) lies in a sub-area
        not proven safe (``allowed``): a float32 observation that rounding put just
        outside a region is judged, conservatively, as at the region's face. The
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
        proven = (np.zeros(u_prop.size, dtype=bool) if unsafe_proven is None
                  else np.asarray(unsafe_proven, dtype=bool).reshape(-1))
        for what, idx in (("unsafe", u_prop), ("region", r_prop)):
            if idx.size and (idx.min() < 0 or idx.max() >= len(names)):
                raise ValueError(f"{what} property indices must lie in range({len(names)})")
        if proven.shape != u_prop.shape:
            raise ValueError("one proven flag per unsafe sub-area")
        missing = sorted(set(range(len(names))) - set(r_prop.tolist()))
        if missing:
            raise ValueError(f"properties without a region box: {[names[i] for i in missing]}")
        act = np.asarray(actions, dtype=np.int64)
        unsafe = BoxIndex.build(u_lo, u_hi, act[u_prop], n_actions)
        shell = None
        w_lo, w_hi = r_lo, r_hi
        if widen_ulps is None:
            regions = BoxIndex.build(r_lo, r_hi, act[r_prop], n_actions)
        else:
            w_lo, w_hi = widen_float32(r_lo, r_hi, int(widen_ulps))
            regions = BoxIndex.build(w_lo, w_hi, act[r_prop], n_actions)
            shell = (w_lo, w_hi, np.array(r_lo, dtype=np.float64),
                     np.array(r_hi, dtype=np.float64), act[r_prop])
        by_property = None
        stats = unsafe.stats
        if len(names) > 1 and stats["stored"] > DEGRADED_DUPLICATION * max(stats["boxes"], 1):
            # sub-areas of different properties overlap so much that the shared tree keeps
            # large leaves: one tree per property (whose sub-areas partition its region)
            trees = [BoxIndex.build(u_lo[u_prop == i], u_hi[u_prop == i],
                                    np.full(int((u_prop == i).sum()), act[i]), n_actions)
                     if np.any(u_prop == i) else None for i in range(len(names))]
            by_property = (trees, np.array(w_lo, dtype=np.float64),
                           np.array(w_hi, dtype=np.float64), np.array(r_lo, dtype=np.float64),
                           np.array(r_hi, dtype=np.float64), r_prop, act[r_prop])
        return cls(n_in, int(n_actions), names, actions, unsafe.lo, unsafe.hi, u_prop,
                   proven, np.array(r_lo, dtype=np.float64), np.array(r_hi, dtype=np.float64),
                   r_prop, unsafe, regions,
                   None if widen_ulps is None else int(widen_ulps), shell, by_property)

    @classmethod
    def from_report(cls, report: Report, *, check_coverage: bool = True,
                    widen_ulps: int | None = None) -> Shield:
        """Shield every property of a measure run's report that forbids an action.

        ``check_coverage``: raise ValueError when a result's sub-areas cover less volume
        than its failure rate (a run that did not list all it left unproven).
        ``widen_ulps``: see :meth:`from_arrays` (the check runs on the boxes as reported).
        """
        shielded = [r for r in report.properties if r.problem.action is not None]
        if not shielded:
            raise IvspecError(_no_action_diagnostic())
        n_in = shielded[0].problem.n_inputs
        n_out = shielded[0].problem.n_outputs
        u_lo, u_hi, u_prop, proven, r_lo, r_hi, r_prop = [], [], [], [], [], [], []
        for i, result in enumerate(shielded):
            problem = result.problem
            if problem.n_inputs != n_in or problem.n_outputs != n_out:
                raise ValueError(f"property {result.name!r} has other sizes than the first")
            lo = _boxes(result.unsafe_lo, n_in, f"{result.name}: unsafe_lo")
            hi = _boxes(result.unsafe_hi, n_in, f"{result.name}: unsafe_hi")
            if check_coverage:
                _check_coverage(result, lo, hi)
            u_lo.append(lo)
            u_hi.append(hi)
            u_prop.append(np.full(lo.shape[0], i, dtype=np.int64))
            proven.append(np.asarray(result.unsafe_proven, dtype=bool).reshape(-1))
            for case in problem.cases:
                r_lo.append(case.lo)
                r_hi.append(case.hi)
                r_prop.append(np.full(case.lo.shape[0], i, dtype=np.int64))
        return cls.from_arrays(
            n_actions=n_out,
            property_names=[r.name for r in shielded],
            property_actions=[int(r.problem.action) for r in shielded],
            unsafe_lo=np.concatenate(u_lo), unsafe_hi=np.concatenate(u_hi),
            unsafe_property=np.concatenate(u_prop), unsafe_proven=np.concatenate(proven),
            region_lo=np.concatenate(r_lo), region_hi=np.concatenate(r_hi),
            region_property=np.concatenate(r_prop), widen_ulps=widen_ulps,
        )

    @classmethod
    def from_unsafe_areas(cls, path: str | Path, *, n_actions: int | None = None,
                          widen_ulps: int | None = None) -> Shield:
        """Load an ``--unsafe-areas`` ``.npz`` (see ``docs/shield.md`` for its keys).

        ``n_actions`` is needed only when the file has no ``n_outputs``;
        ``widen_ulps``: see :meth:`from_arrays`.
        """
        path = Path(path)
        try:
            data = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
            raise IvspecError(Diagnostic(
                "E801", f"cannot read unsafe areas {str(path)!r}: {err}",
                help="write them with `ivspec check --unsafe-areas PATH` (a .npz file)")) from err
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise IvspecError(Diagnostic("E801", f"{str(path)!r} is a .npy array, not a .npz"))
        with data:
            arrays = {key: data[key] for key in data.files}
        return cls._from_area_arrays(arrays, str(path), n_actions, widen_ulps)

    @classmethod
    def _from_area_arrays(cls, a: dict[str, np.ndarray], where: str,
                          n_actions: int | None, widen_ulps: int | None = None) -> Shield:
        missing = [key for key in AREA_KEYS_REQUIRED if key not in a]
        if missing:
            raise IvspecError(Diagnostic(
                "E802", f"{where!r} lacks the shield's keys {missing}",
                help="the file needs per-property `actions` and the region boxes "
                     "`region_lo`, `region_hi`, `region_property` (docs/shield.md)"))
        try:
            actions = np.asarray(a["actions"]).astype(np.int64).reshape(-1)
            n_props = actions.size
            names = (a["property_names"].astype(str).reshape(-1).tolist()
                     if "property_names" in a else [f"property_{i}" for i in range(n_props)])
            if len(names) != n_props:
                raise ValueError("property_names and actions differ in length")
            if "n_outputs" in a:
                n_act = int(np.asarray(a["n_outputs"]).reshape(()))
            elif n_actions is not None:
                n_act = int(n_actions)
            else:
                raise ValueError("no n_outputs in the file: pass n_actions")
            keep = np.flatnonzero(actions >= 0)
            if keep.size == 0:
                raise IvspecError(_no_action_diagnostic(where))
            renumber = np.full(n_props, -1, dtype=np.int64)
            renumber[keep] = np.arange(keep.size)
            u_prop = np.asarray(a["property"]).astype(np.int64).reshape(-1)
            r_prop = np.asarray(a["region_property"]).astype(np.int64).reshape(-1)
            for what, idx in (("property", u_prop), ("region_property", r_prop)):
                if idx.size and (idx.min() < 0 or idx.max() >= n_props):
                    raise ValueError(f"{what} indices must lie in range({n_props})")
            u_rows = renumber[u_prop] >= 0
            r_rows = renumber[r_prop] >= 0
            n_in = np.asarray(a["region_lo"]).shape[-1]
            lo = _boxes(a["lo"], n_in, "lo")
            hi = _boxes(a["hi"], n_in, "hi")
            proven = (np.asarray(a["proven"], dtype=bool).reshape(-1) if "proven" in a
                      else np.zeros(u_prop.size, dtype=bool))
            if not (lo.shape[0] == hi.shape[0] == u_prop.size == proven.size):
                raise ValueError("lo, hi, proven and property need one row per sub-area")
            r_lo = _boxes(a["region_lo"], n_in, "region_lo")
            r_hi = _boxes(a["region_hi"], n_in, "region_hi")
            if not (r_lo.shape[0] == r_hi.shape[0] == r_prop.size):
                raise ValueError("region_lo, region_hi and region_property differ in rows")
            return cls.from_arrays(
                n_actions=n_act,
                property_names=[names[i] for i in keep],
                property_actions=actions[keep].tolist(),
                unsafe_lo=lo[u_rows], unsafe_hi=hi[u_rows],
                unsafe_property=renumber[u_prop[u_rows]], unsafe_proven=proven[u_rows],
                region_lo=r_lo[r_rows], region_hi=r_hi[r_rows],
                region_property=renumber[r_prop[r_rows]],
                widen_ulps=(int(np.asarray(a["widen_ulps"]).reshape(()))
                            if widen_ulps is None and "widen_ulps" in a else widen_ulps),
            )
        except ValueError as err:
            raise IvspecError(Diagnostic("E802", f"{where!r}: {err}")) from err

    def arrays(self) -> dict[str, np.ndarray]:
        """The shield as ``--unsafe-areas`` arrays (the keys :meth:`from_unsafe_areas` reads)."""
        return {
            "lo": self.unsafe_lo, "hi": self.unsafe_hi, "proven": self.unsafe_proven,
            "property": self.unsafe_property,
            "property_names": np.array(self.property_names, dtype=str),
            "actions": np.array(self.property_actions, dtype=np.int64),
            "region_lo": self.region_lo, "region_hi": self.region_hi,
            "region_property": self.region_property,
            "n_outputs": np.array(self.n_actions, dtype=np.int64),
            **({} if self.widen_ulps is None
               else {"widen_ulps": np.array(self.widen_ulps, dtype=np.int64)}),
        }

    def save(self, path: str | Path) -> None:
        """Write :meth:`arrays` to ``path`` (compressed ``.npz``)."""
        with open(path, "wb") as handle:
            np.savez_compressed(handle, **self.arrays())

    # ------------------------------------------------------------ queries

    @property
    def index_stats(self) -> dict[str, int]:
        """Size of the spatial index over the unsafe sub-areas."""
        return self._unsafe.stats

    def allowed(self, obs: np.ndarray) -> np.ndarray:
        """(n_actions,) bool for one observation, (B, n_actions) for a batch.

        False for k where obs lies in a sub-area, not proven safe, of a property forbidding k.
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
        property p is looked up, projected onto r, in p's tree only."""
        trees, w_lo, w_hi, lo, hi, r_prop, action = self._by_property
        inside = np.all((x[:, None, :] >= w_lo) & (x[:, None, :] <= w_hi), axis=2)
        for r in np.flatnonzero(inside.any(axis=0)):
            tree = trees[r_prop[r]]
            if tree is None:
                continue
            rows = np.flatnonzero(inside[:, r])
            points = np.ascontiguousarray(np.clip(x[rows], lo[r], hi[r]))
            free = tree._run(points, np.empty((rows.size, self.n_actions), dtype=bool), False)
            allowed[rows, action[r]] &= free[:, action[r]]

    def _judge_shell(self, x: np.ndarray, allowed: np.ndarray) -> None:
        """Forbid a where x lies in a widened region box of a but outside the box itself,
        and x's projection onto the box lies in a sub-area not proven safe."""
        w_lo, w_hi, lo, hi, action = self._shell
        in_wide = np.all((x[:, None, :] >= w_lo) & (x[:, None, :] <= w_hi), axis=2)
        in_box = np.all((x[:, None, :] >= lo) & (x[:, None, :] <= hi), axis=2)
        rows, boxes = np.nonzero(in_wide & ~in_box)
        if rows.size == 0:
            return
        projected = np.clip(x[rows], lo[boxes], hi[boxes])
        there = self._unsafe._run(projected, np.empty((rows.size, self.n_actions), dtype=bool),
                                  False)
        forbidden = ~there[np.arange(rows.size), action[boxes]]
        allowed[rows[forbidden], action[boxes][forbidden]] = False

    def in_region(self, obs: np.ndarray) -> np.ndarray:
        """(n_actions,) or (B, n_actions) bool: True for a where obs lies in a region R_a."""
        return self._regions.hits(obs)

    def correct(self, obs: np.ndarray, proposed: int,
                q_values: np.ndarray | None = None) -> Decision:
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
        q = (np.zeros(self.n_actions) if q_values is None else self._q(q_values))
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


# ---------------------------------------------------------------- policies


class ShieldedPolicy:
    """``policy(obs) -> action``: a Q-function's greedy choice, corrected by a shield.

    ``dtype`` is the precision the network sees; the observation is cast to it once and
    that same value goes to the Q-function and to the shield.
    """

    def __init__(self, q_function: Callable[[np.ndarray], Any], shield: Shield, *,
                 dtype: type = np.float32) -> None:
        self.q_function = q_function
        self.shield = shield
        self.dtype = dtype
        self.reset_counts()

    def reset_counts(self) -> None:
        self.steps = 0
        """Calls so far."""
        self.interventions = 0
        """Calls where the shield changed the action (or could not make it safe)."""
        self.breaches = 0
        """Calls whose action the spec forbids at the observation (FALLBACK, UNSHIELDED)."""
        self.last: Decision | None = None

    def __call__(self, obs: np.ndarray) -> int:
        x = np.asarray(obs, dtype=self.dtype)
        decision = self.shield.decide(x, np.asarray(self.q_function(x)))
        self.steps += 1
        self.interventions += decision.intervened
        self.breaches += decision.breaks_spec
        self.last = decision
        return decision.action


@functools.cache
def _wrapper_class() -> type:
    import gymnasium as gym

    class ShieldWrapper(gym.Wrapper):
        """Corrects the actions passed to ``step`` with a shield, and counts interventions.

        ``q_function`` ranks substitutes (without it: the lowest-index candidate);
        ``to_input`` maps the env's observation to the network input (default: as is);
        ``dtype`` is the network's input precision. ``info["shield"]`` holds the proposed
        action, the one taken and the ``Kind`` of the decision.
        """

        def __init__(self, env: Any, shield: Shield, q_function: Callable | None = None, *,
                     to_input: Callable | None = None, dtype: type = np.float32) -> None:
            super().__init__(env)
            self.shield = shield
            self.q_function = q_function
            self.to_input = to_input
            self.dtype = dtype
            self.steps = 0
            self.interventions = 0
            self.breaches = 0
            self._x: np.ndarray | None = None

        def _input(self, obs: Any) -> np.ndarray:
            x = obs if self.to_input is None else self.to_input(obs)
            return np.asarray(x, dtype=self.dtype)

        def reset(self, **kwargs: Any):
            obs, info = self.env.reset(**kwargs)
            self._x = self._input(obs)
            return obs, info

        def step(self, action: Any):
            if self._x is None:
                raise RuntimeError("call reset() before step()")
            q = None if self.q_function is None else np.asarray(self.q_function(self._x))
            decision = self.shield.correct(self._x, int(action), q)
            obs, reward, terminated, truncated, info = self.env.step(decision.action)
            self._x = self._input(obs)
            self.steps += 1
            self.interventions += decision.intervened
            self.breaches += decision.breaks_spec
            info = dict(info)
            info["shield"] = {"proposed": decision.proposed, "action": decision.action,
                              "kind": decision.kind.value}
            return obs, reward, terminated, truncated, info

    return ShieldWrapper


def __getattr__(name: str) -> Any:
    # ShieldWrapper subclasses gymnasium.Wrapper: built on first use, so that importing
    # this module does not import gymnasium (an optional dependency).
    if name == "ShieldWrapper":
        return _wrapper_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# ---------------------------------------------------------------- helpers


def _no_action_diagnostic(where: str | None = None) -> Diagnostic:
    source = f" in {where!r}" if where else ""
    return Diagnostic(
        "E803", f"no property{source} forbids an action: there is nothing to shield",
        help="a shield needs properties like `x0 in [1, 1] => argmax != y0`")


def _boxes(values: Any, n_in: int, what: str) -> np.ndarray:
    """``values`` as (k, n_in) float64; an empty array of any shape is (0, n_in)."""
    boxes = np.asarray(values, dtype=np.float64)
    if boxes.size == 0:
        return np.zeros((0, n_in))
    if boxes.ndim != 2 or boxes.shape[1] != n_in:
        raise ValueError(f"{what} must be (k, {n_in}), got {boxes.shape}")
    return boxes


def _volume(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    width = hi - lo
    return np.prod(np.where(width > 0, width, 1.0), axis=1)


def _check_coverage(result: PropertyResult, lo: np.ndarray, hi: np.ndarray) -> None:
    """The sub-areas must cover the failure rate, weighted as the engine weighs volume."""
    total = sum(float(_volume(c.lo, c.hi).sum()) for c in result.problem.cases)
    covered = float(_volume(lo, hi).sum()) / total if total > 0 else 0.0
    if covered < result.failure_rate * (1 - COVERAGE_TOLERANCE) - 1e-12:
        raise ValueError(
            f"property {result.name!r}: its sub-areas not proven safe cover {covered:.6g} of "
            f"the region, but its failure rate is {result.failure_rate:.6g}; a shield needs a "
            "measure run that lists every sub-area it left unproven")


def bisect_leaves(n: int, d: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` boxes partitioning [0, 1]^d, made by bisecting random leaves on random inputs:
    sub-areas shaped like a bisection run's, for tests and benchmarks of the index."""
    lo, hi = np.zeros((1, d)), np.ones((1, d))
    while lo.shape[0] < n:
        m = lo.shape[0]
        k = min(m, n - m)
        pick = rng.choice(m, k, replace=False)
        dim = rng.integers(0, d, k)
        mid = 0.5 * (lo[pick, dim] + hi[pick, dim])
        new_lo, new_hi = lo[pick].copy(), hi[pick].copy()
        hi[pick, dim] = mid
        new_lo[np.arange(k), dim] = mid
        lo, hi = np.vstack([lo, new_lo]), np.vstack([hi, new_hi])
    return lo, hi
