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
    for k, result in enumerate(results):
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
    }


def write_unsafe_areas(report: Report, path: str | Path) -> None:
    """Write :func:`unsafe_areas_arrays` to ``path`` (compressed ``.npz``)."""
    with open(path, "wb") as handle:
        np.savez_compressed(handle, **unsafe_areas_arrays(report))
