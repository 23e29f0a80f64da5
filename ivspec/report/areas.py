"""The sub-areas not proven safe (``--unsafe-areas``): one type from a report to a shield.

:class:`UnsafeAreas` holds them as columns: K sub-areas over all properties, P properties,
r region boxes, n inputs. It is built from a :class:`Report` (:meth:`UnsafeAreas.from_report`)
or from a shield (``Shield.areas``), saved as a compressed ``.npz`` (no pickle: load it with
``numpy.load`` too), loaded and validated (:meth:`UnsafeAreas.load`), and read by
``ivspec.shield.Shield.from_unsafe_areas``. Its fields are the file's keys.

A sub-area measure mode credited in part may carry its best safe halfspace (``safe_coef``,
``safe_const``): inside it, the points where ``safe_coef . x + safe_const > 0`` are proven
safe, and a shield forbids the action only in the rest (docs/shield.md).
"""

from __future__ import annotations

import zipfile
import zlib
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ivspec.engine.result import Report
from ivspec.errors import Diagnostic, IvspecError


def _column(
    dtype: type,
    shape: str,
    *,
    required: bool = False,
    fill: Callable[[dict[str, int]], np.ndarray] | None = None,
    index_of: str | None = None,
    minus_inf: bool = False,
) -> Any:
    """A column of ``dtype`` whose shape is named by the letters K, P, r, n ("": a scalar);
    ``fill(dims)`` makes it when absent, ``index_of`` names the length its values index,
    ``minus_inf`` lets a float column hold -inf beside finite numbers."""
    metadata = {
        "dtype": dtype,
        "shape": tuple(shape.split()),
        "fill": fill,
        "index_of": index_of,
        "minus_inf": minus_inf,
    }
    return field(metadata=metadata) if required else field(default=None, metadata=metadata)


def _no_proven(dims: dict[str, int]) -> np.ndarray:
    return np.zeros(dims["K"], dtype=bool)


def _numbered_names(dims: dict[str, int]) -> np.ndarray:
    return np.array([f"property_{i}" for i in range(dims["P"])], dtype=str)


@dataclass(frozen=True, eq=False, kw_only=True)
class UnsafeAreas:
    """The sub-areas a run did not prove safe, with the regions they lie in (network units).

    Construction casts every column to its dtype and checks its shape and indices
    (ValueError). Columns marked optional may be None (and are then not written);
    ``proven`` and ``property_names`` are filled in when absent.
    """

    lo: np.ndarray = _column(np.float64, "K n", required=True)
    """(K, n) float64 lower corners of the sub-areas."""
    hi: np.ndarray = _column(np.float64, "K n", required=True)
    """(K, n) float64 upper corners."""
    raw_lo: np.ndarray | None = _column(np.float64, "K n")
    """(K, n) float64 the same corners in the spec's raw units (optional)."""
    raw_hi: np.ndarray | None = _column(np.float64, "K n")
    proven: np.ndarray = _column(np.bool_, "K", fill=_no_proven)
    """(K,) bool: proven unsafe throughout (True) or undecided (False; all False when absent)."""
    case: np.ndarray | None = _column(np.int64, "K")
    """(K,) int64 the problem case each sub-area belongs to (optional)."""
    safe_coef: np.ndarray | None = _column(np.float64, "K n")
    """(K, n) float64, with ``safe_const``: inside sub-area k, every real point x (network
    units) with ``safe_coef[k] . x + safe_const[k] > 0`` is proven safe for its property
    (optional, both or neither; see :func:`check_halfspaces`)."""
    safe_const: np.ndarray | None = _column(np.float64, "K", minus_inf=True)
    """(K,) float64 finite, or -inf (with ``safe_coef[k]`` all 0) for no halfspace."""
    property: np.ndarray = _column(np.int64, "K", required=True, index_of="P")
    """(K,) int64 index into the P properties of each sub-area."""
    property_names: np.ndarray = _column(np.str_, "P", fill=_numbered_names)
    """(P,) str (``property_<i>`` when absent)."""
    verdicts: np.ndarray | None = _column(np.str_, "P")
    """(P,) str verified / violated / unknown (optional)."""
    input_names: np.ndarray | None = _column(np.str_, "n")
    """(n,) str the first property's element names (optional)."""
    input_scale: np.ndarray | None = _column(np.float64, "P n")
    """(P, n) float64: network = scale * raw + offset, per property (optional)."""
    input_offset: np.ndarray | None = _column(np.float64, "P n")
    actions: np.ndarray = _column(np.int64, "P", required=True)
    """(P,) int64 the action each property forbids, -1 for none."""
    failure_rate: np.ndarray | None = _column(np.float64, "P")
    """(P,) float64 each property's failure rate (optional)."""
    region_lo: np.ndarray = _column(np.float64, "r n", required=True)
    """(r, n) float64 every case's region boxes, all properties."""
    region_hi: np.ndarray = _column(np.float64, "r n", required=True)
    region_property: np.ndarray = _column(np.int64, "r", required=True, index_of="P")
    """(r,) int64 index into the P properties of each region box."""
    n_outputs: int | None = _column(np.int64, "")
    """The number of outputs, i.e. of actions (optional)."""
    widen_ulps: int | None = _column(np.int64, "")
    """A shield's float32 widening of its regions (``Shield.save`` writes it; optional)."""

    def __post_init__(self) -> None:
        region = np.asarray(self.region_lo)
        if region.ndim != 2:
            raise ValueError(f"region_lo must be (r, n), got {region.shape}")
        dims = {
            "K": np.size(self.property),
            "P": np.size(self.actions),
            "r": np.size(self.region_property),
            "n": region.shape[1],
        }
        for column in fields(self):
            value, fill = getattr(self, column.name), column.metadata["fill"]
            if value is None and fill is not None:
                value = fill(dims)
            if value is None:
                continue
            value = _cast(column, value, dims)
            object.__setattr__(self, column.name, value)
            bound = dims.get(column.metadata["index_of"])
            if bound is not None and value.size and (value.min() < 0 or value.max() >= bound):
                raise ValueError(f"{column.name} indices must lie in range({bound})")
        for lo, hi in (("lo", "hi"), ("region_lo", "region_hi")):
            if np.any(getattr(self, lo) > getattr(self, hi)):
                raise ValueError(f"every box needs {lo} <= {hi}")
        if (self.safe_coef is None) != (self.safe_const is None):
            raise ValueError("safe_coef and safe_const come together")
        if self.safe_coef is not None:
            check_halfspaces(self.safe_coef, self.safe_const, self.proven, dims["n"])

    # ------------------------------------------------------------ building

    @classmethod
    def from_report(cls, report: Report, *, raw: bool = True) -> UnsafeAreas:
        """Every property's sub-areas not proven safe and region boxes, in report order;
        ``raw``: with their corners in the spec's raw units too (a shield needs none)."""
        results = report.properties
        first = results[0].problem if results else None
        n = first.n_inputs if first else 0
        for r in results:
            if (r.problem.n_inputs, r.problem.n_outputs) != (n, first.n_outputs):
                raise ValueError(f"property {r.name!r} has other sizes than the first")
        los, his, raw_los, raw_his, proven, cases, index = [], [], [], [], [], [], []
        coefs, consts = [], []
        credited = any(r.unsafe_safe_coef is not None for r in results)
        region_los, region_his, region_index = [], [], []
        for k, result in enumerate(results):
            problem = result.problem
            lo = np.asarray(result.unsafe_lo, dtype=np.float64).reshape(-1, n)
            hi = np.asarray(result.unsafe_hi, dtype=np.float64).reshape(-1, n)
            los.append(lo)
            his.append(hi)
            if raw:
                raw_a, raw_b = problem.raw_inputs(lo), problem.raw_inputs(hi)
                raw_los.append(np.minimum(raw_a, raw_b))
                raw_his.append(np.maximum(raw_a, raw_b))
            proven.append(np.asarray(result.unsafe_proven, dtype=bool).reshape(-1))
            cases.append(np.asarray(result.unsafe_case, dtype=np.int64).reshape(-1))
            index.append(np.full(len(lo), k, dtype=np.int64))
            if credited:
                coef, const = _halfspaces_of(result, n)
                coefs.append(coef)
                consts.append(const)
            for problem_case in problem.cases:
                region_los.append(problem_case.lo)
                region_his.append(problem_case.hi)
                region_index.append(np.full(len(problem_case.lo), k, dtype=np.int64))

        def cat(parts: list[np.ndarray], width: int | None = None) -> np.ndarray:
            return np.concatenate(parts) if parts else np.zeros(0 if width is None else (0, width))

        return cls(
            lo=cat(los, n),
            hi=cat(his, n),
            raw_lo=cat(raw_los, n) if raw else None,
            raw_hi=cat(raw_his, n) if raw else None,
            proven=cat(proven),
            case=cat(cases),
            safe_coef=cat(coefs, n) if credited else None,
            safe_const=cat(consts) if credited else None,
            property=cat(index),
            property_names=np.array([r.name for r in results], dtype=str),
            verdicts=np.array([r.verdict.value for r in results], dtype=str),
            input_names=np.array(first.input_names if first else [], dtype=str),
            input_scale=np.array([r.problem.input_scale for r in results]),
            input_offset=np.array([r.problem.input_offset for r in results]),
            actions=np.array(
                [-1 if r.problem.action is None else r.problem.action for r in results],
                dtype=np.int64,
            ),
            failure_rate=np.array([r.failure_rate for r in results], dtype=np.float64),
            region_lo=cat(region_los, n),
            region_hi=cat(region_his, n),
            region_property=cat(region_index),
            n_outputs=first.n_outputs if first else 0,
        )

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, Any]) -> UnsafeAreas:
        """From columns by name (a loaded ``.npz``); other keys are ignored. KeyError names
        the missing required columns; ValueError, inconsistent ones."""
        columns = [c for c in fields(cls) if c.name in arrays]
        missing = [name for name in _required_names() if name not in arrays]
        if missing:
            raise KeyError(missing)
        return cls(**{c.name: arrays[c.name] for c in columns})

    @classmethod
    def load(cls, path: str | Path) -> UnsafeAreas:
        """Read a ``.npz`` written by :meth:`save` (IvspecError E801, E802 when it cannot)."""
        where = str(path)
        try:
            data = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
            raise IvspecError(
                Diagnostic(
                    "E801",
                    f"cannot read unsafe areas {where!r}: {err}",
                    help="write them with `ivspec check --unsafe-areas PATH` (a .npz file)",
                )
            ) from err
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise IvspecError(Diagnostic("E801", f"{where!r} is a .npy array, not a .npz"))
        try:  # a member holding objects, or a damaged one, fails only when read
            with data:
                arrays = {key: data[key] for key in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as err:
            raise IvspecError(
                Diagnostic("E801", f"cannot read unsafe areas {where!r}: {err}")
            ) from err
        try:
            return cls.from_arrays(arrays)
        except KeyError as err:
            raise IvspecError(
                Diagnostic(
                    "E802",
                    f"{where!r} lacks the keys {err.args[0]}",
                    help=f"unsafe areas need the keys {_required_names()} (docs/shield.md)",
                )
            ) from err
        except ValueError as err:
            raise IvspecError(Diagnostic("E802", f"{where!r}: {err}")) from err

    # ------------------------------------------------------------ writing

    def arrays(self) -> dict[str, np.ndarray]:
        """The columns that are set, by name, as numpy arrays."""
        return {
            c.name: np.asarray(getattr(self, c.name), dtype=c.metadata["dtype"])
            for c in fields(self)
            if getattr(self, c.name) is not None
        }

    def save(self, path: str | Path) -> None:
        """Write :meth:`arrays` to ``path`` (compressed ``.npz``)."""
        with open(path, "wb") as handle:
            np.savez_compressed(handle, **self.arrays())


def write_unsafe_areas(report: Report, path: str | Path) -> None:
    """Write the report's :class:`UnsafeAreas` to ``path`` (compressed ``.npz``)."""
    UnsafeAreas.from_report(report).save(path)


def check_halfspaces(coef: Any, const: Any, proven: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Safe halfspaces as (K, n) and (K,) float64, for K sub-areas flagged ``proven``
    (unsafe); ValueError unless: the coefficients are finite, each constant is finite or
    -inf, a constant -inf (no halfspace) has coefficients 0, and no sub-area proven unsafe
    has one."""
    proven = np.asarray(proven, dtype=bool).reshape(-1)
    coef = np.asarray(coef, dtype=np.float64)
    const = np.asarray(const, dtype=np.float64)
    k = proven.size
    if coef.size == 0 and k == 0:
        coef = coef.reshape(0, n)
    if coef.shape != (k, n) or const.shape != (k,):
        raise ValueError(
            f"safe_coef and safe_const must be ({k}, {n}) and ({k},), "
            f"got {coef.shape} and {const.shape}"
        )
    if not np.all(np.isfinite(coef)):
        raise ValueError("safe_coef must hold finite numbers")
    none = const == -np.inf
    if not np.all(np.isfinite(const) | none):
        raise ValueError("safe_const must hold finite numbers or -inf (no halfspace)")
    if np.any((coef != 0).any(axis=1) & none):  # no copy of the rows
        raise ValueError("a sub-area without a halfspace (safe_const -inf) needs safe_coef 0")
    if np.any(proven & ~none):
        raise ValueError("a sub-area proven unsafe cannot have a safe halfspace")
    return coef, const


def _halfspaces_of(result: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A result's safe halfspaces, one per sub-area (none: coefficients 0, constant -inf)."""
    k = len(result.unsafe_lo)
    if result.unsafe_safe_coef is None or result.unsafe_safe_const is None:
        return np.zeros((k, n)), np.full(k, -np.inf)
    coef = np.asarray(result.unsafe_safe_coef, dtype=np.float64).reshape(-1, n)
    const = np.asarray(result.unsafe_safe_const, dtype=np.float64).reshape(-1)
    if coef.shape[0] != k or const.shape[0] != k:
        raise ValueError(f"property {result.name!r} needs one safe halfspace per sub-area")
    return coef, const


def _required_names() -> list[str]:
    return [c.name for c in fields(UnsafeAreas) if c.default is MISSING]


def _cast(column: Any, value: Any, dims: dict[str, int]) -> Any:
    """``value`` as the column's dtype and shape (an empty array of any shape fits an empty
    column); ValueError otherwise."""
    dtype, letters = column.metadata["dtype"], column.metadata["shape"]
    given = np.asarray(value)
    array = given.astype(dtype)
    if np.issubdtype(dtype, np.integer) and given.size and not np.array_equal(array, given):
        raise ValueError(f"{column.name} must hold whole numbers")
    if np.issubdtype(dtype, np.floating):
        allowed = np.isfinite(array)
        if column.metadata["minus_inf"]:
            allowed |= array == -np.inf
        if not np.all(allowed):
            extra = " or -inf" if column.metadata["minus_inf"] else ""
            raise ValueError(f"{column.name} must hold finite numbers{extra}")
    if not letters:
        if array.size != 1:
            raise ValueError(f"{column.name} must be a single number, got shape {array.shape}")
        return int(array.reshape(()))
    shape = tuple(dims[letter] for letter in letters)
    if array.size == 0 and 0 in shape:
        return np.zeros(shape, dtype=array.dtype)
    if len(shape) == 1:
        array = array.reshape(-1)
    if array.shape != shape:
        named = ", ".join(letters)
        raise ValueError(f"{column.name} must be ({named}) = {shape}, got {array.shape}")
    return array
