"""The VNN-COMP result file (``--vnncomp``), so ivspec is scored as the competitors are.

VNN-COMP checks one property per instance; for several, the file answers for their
conjunction: ``sat`` (with the first VIOLATED property's first counterexample, in network
units, outputs as onnxruntime returned them) if any is violated, ``unsat`` if all are
verified, else ``timeout`` if some undecided property ran out of time, else ``unknown``.
Tolerance (``--max-violation-rate``) does not apply: the file states the verdict.
"""

from __future__ import annotations

from ivspec.engine.result import Reason, Report, Verdict


def vnncomp_result(report: Report) -> str:
    results = report.properties
    for result in results:
        if result.verdict is Verdict.VIOLATED and result.counterexamples:
            cex = result.counterexamples[0]
            pairs = [f"(X_{i} {float(v)!r})" for i, v in enumerate(cex.input.reshape(-1))]
            pairs += [f"(Y_{j} {float(v)!r})" for j, v in enumerate(cex.output.reshape(-1))]
            return "sat\n(" + "\n ".join(pairs) + ")\n"
    if results and all(r.verdict is Verdict.VERIFIED for r in results):
        return "unsat\n"
    if any(r.verdict is Verdict.UNKNOWN and r.reason is Reason.TIMEOUT for r in results):
        return "timeout\n"
    return "unknown\n"
