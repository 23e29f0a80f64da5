"""Every confirmed counterexample as CSV (``--counterexamples``).

Columns: ``property``, ``case``, then the raw-unit input under each element's spec name
(``raw:<name>``, or ``raw_input_<i>`` when properties name their inputs differently), then the
network-unit input ``input_<i>`` and the onnxruntime output ``output_<j>``. Values are written
with ``repr``, so they round-trip exactly.
"""

from __future__ import annotations

import csv
import io

from ivspec.engine.result import Report
from ivspec.report.common import floats


def counterexamples_csv(report: Report) -> str:
    results = report.properties
    with_cex = [r for r in results if r.counterexamples] or list(results)
    if not with_cex:
        return "property,case\n"
    n_in = with_cex[0].problem.n_inputs
    n_out = with_cex[0].problem.n_outputs
    names = {r.problem.input_names for r in with_cex}
    if len(names) == 1:
        raw_cols = [f"raw:{name}" for name in next(iter(names))]
    else:
        raw_cols = [f"raw_input_{i}" for i in range(n_in)]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(
        [
            "property",
            "case",
            *raw_cols,
            *[f"input_{i}" for i in range(n_in)],
            *[f"output_{j}" for j in range(n_out)],
        ]
    )
    for result in results:
        for cex in result.counterexamples:
            values = floats(cex.raw_input) + floats(cex.input) + floats(cex.output)
            writer.writerow([result.name, int(cex.case), *(repr(v) for v in values)])
    return buffer.getvalue()
