"""The sub-areas not proven safe (``--unsafe-areas``), as a ``.npz`` for shields and plots.

Arrays (K sub-areas over all properties, P properties, n inputs)::

    lo, hi          (K, n) float64   corners, network units
    raw_lo, raw_hi  (K, n) float64   the same corners in the spec's raw units
    proven          (K,) bool        True: unsafe throughout; False: undecided
    case            (K,) int64       the problem case the sub-area belongs to
    property        (K,) int64       index into property_names
    property_names  (P,) str
    verdicts        (P,) str         verified / violated / unknown
    input_names     (n,) str         the first property's element names
    input_scale, input_offset (P, n) network = scale * raw + offset, per property
    actions         (P,) int64       the action each property forbids, -1 for none
    failure_rate    (P,) float64
    region_lo, region_hi (r, n)      every case's region boxes, network units
    region_property (r,) int64       the property each region box belongs to
    n_outputs       () int64         the number of outputs (actions)

This is the file ``ivspec.shield.Shield.from_unsafe_areas`` reads.

Load with ``numpy.load(path)`` (no pickle needed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ivspec.engine.result import Report


def unsafe_areas_arrays(report: Report) -> dict[str, np.ndarray]:
    results = report.properties
    n = results[0].problem.n_inputs if results else 0
    los, his, proven, cases, index = [], [], [], [], []
    raw_los, raw_his = [], []
    region_los, region_his, region_index = [], [], []
    for k, result in enumerate(results):
        for problem_case in result.problem.cases:
            region_los.append(problem_case.lo)
            region_his.append(problem_case.hi)
            region_index.append(np.full(len(problem_case.lo), k, dtype=np.int64))
        lo = np.asarray(result.unsafe_lo, dtype=np.float64).reshape(-1, n)
        hi = np.asarray(result.unsafe_hi, dtype=np.float64).reshape(-1, n)
        raw_a, raw_b = result.problem.raw_inputs(lo), result.problem.raw_inputs(hi)
        los.append(lo)
        his.append(hi)
        raw_los.append(np.minimum(raw_a, raw_b))
        raw_his.append(np.maximum(raw_a, raw_b))
        proven.append(np.asarray(result.unsafe_proven, dtype=bool).reshape(-1))
        cases.append(np.asarray(result.unsafe_case, dtype=np.int64).reshape(-1))
        index.append(np.full(len(lo), k, dtype=np.int64))

    def cat(parts: list[np.ndarray], shape: tuple[int, ...], dtype) -> np.ndarray:
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(shape, dtype)

    return {
        "lo": cat(los, (0, n), np.float64),
        "hi": cat(his, (0, n), np.float64),
        "raw_lo": cat(raw_los, (0, n), np.float64),
        "raw_hi": cat(raw_his, (0, n), np.float64),
        "proven": cat(proven, (0,), bool),
        "case": cat(cases, (0,), np.int64),
        "property": cat(index, (0,), np.int64),
        "property_names": np.array([r.name for r in results], dtype=str),
        "verdicts": np.array([r.verdict.value for r in results], dtype=str),
        "input_names": np.array(results[0].problem.input_names if results else [], dtype=str),
        "input_scale": np.array([r.problem.input_scale for r in results]).reshape(-1, n),
        "input_offset": np.array([r.problem.input_offset for r in results]).reshape(-1, n),
        "actions": np.array(
            [-1 if r.problem.action is None else r.problem.action for r in results], np.int64
        ),
        "failure_rate": np.array([r.failure_rate for r in results], dtype=np.float64),
        "region_lo": cat(region_los, (0, n), np.float64),
        "region_hi": cat(region_his, (0, n), np.float64),
        "region_property": cat(region_index, (0,), np.int64),
        "n_outputs": np.array(results[0].problem.n_outputs if results else 0, dtype=np.int64),
    }


def write_unsafe_areas(report: Report, path: str | Path) -> None:
    """Write :func:`unsafe_areas_arrays` to ``path`` (compressed ``.npz``)."""
    with open(path, "wb") as handle:
        np.savez_compressed(handle, **unsafe_areas_arrays(report))
