"""The versioned JSON report (``--json``); its schema is docs/report.schema.json."""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np

from ivspec.engine.result import Estimate, PropertyResult, Report, Verdict
from ivspec.report.common import floats
from ivspec.report.sources import SourceFile

REPORT_VERSION = 2
"""Bumped on any change that is not a pure addition of fields (2: every property has an
``estimate``, the sampled failure-rate estimate or null)."""


def _plain(value):
    """Options and other metadata as JSON values (numpy scalars and tuples included)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


def _estimate(estimate: Estimate | None) -> dict | None:
    if estimate is None:
        return None
    return {
        "kind": "sampled",
        "n": int(estimate.n),
        "requested": int(estimate.requested),
        "failures": int(estimate.failures),
        "rate": float(estimate.rate),
        "low": float(estimate.low),
        "high": float(estimate.high),
        "confidence": float(estimate.confidence),
        "method": estimate.method,
    }


def _property(result: PropertyResult, spec: str | None) -> dict:
    problem = result.problem
    return {
        "name": result.name,
        "doc": problem.doc,
        "spec": spec,
        "verdict": result.verdict.value,
        "reason": result.reason.value if result.reason is not None else None,
        "tolerated": bool(result.tolerated),
        "passed": bool(result.passed),
        "time_s": float(result.time_s),
        "subareas": int(result.subareas),
        "volume": {
            "safe": float(result.volume.safe),
            "unsafe": float(result.volume.unsafe),
            "undecided": float(result.volume.undecided),
        },
        "failure_rate": float(result.failure_rate),
        "unsafe_subareas": result.unsafe_subareas,
        "estimate": _estimate(result.estimate),
        "input_names": list(problem.input_names),
        "output_names": list(problem.output_names),
        "counterexamples": [
            {
                "case": int(cex.case),
                "input": floats(cex.input),
                "output": floats(cex.output),
                "raw_input": floats(cex.raw_input),
            }
            for cex in result.counterexamples
        ],
    }


def report_dict(
    report: Report,
    *,
    model: SourceFile | None = None,
    specs: Sequence[SourceFile] | None = None,
    not_run: Sequence[str] = (),
) -> dict:
    """The report as plain JSON values.

    ``model`` and ``specs`` name the files read (default: the report's own paths, unhashed
    spec); a property's ``spec`` is the path of the spec file that lists its name.
    ``not_run`` names the properties an interrupted run never reached.
    """
    from ivspec import __version__

    if model is None:
        model = SourceFile(report.model_path or "", report.model_sha256)
    if specs is None:
        specs = [SourceFile(report.spec_path, "")] if report.spec_path else []
    spec_of: dict[str, str] = {}
    for spec in specs:
        for name in spec.properties:
            spec_of.setdefault(name, spec.path)
    only = specs[0].path if len(specs) == 1 else None
    counts = {v.value: 0 for v in Verdict}
    for result in report.properties:
        counts[result.verdict.value] += 1
    extra = {} if report.load_seconds is None else {"load_seconds": float(report.load_seconds)}
    return {
        "report_version": REPORT_VERSION,
        "ivspec_version": __version__,
        "model": {"path": model.path, "sha256": model.sha256},
        **extra,
        "specs": [{"path": s.path, "sha256": s.sha256} for s in specs],
        "options": _plain(dict(report.options)),
        "summary": {
            **counts,
            "tolerated": sum(1 for r in report.properties if r.tolerated),
            "passed": all(r.passed for r in report.properties) and not not_run,
            "not_run": list(not_run),
        },
        "properties": [_property(r, spec_of.get(r.name, only)) for r in report.properties],
    }


def report_json(report: Report, **kwargs) -> str:
    """:func:`report_dict` as indented JSON text (floats round-trip exactly)."""
    return json.dumps(report_dict(report, **kwargs), indent=2, allow_nan=False) + "\n"
