"""JUnit XML (``--junit``): one test case per property, so CI systems list properties as tests.

VERIFIED passes; VIOLATED is a ``<failure>`` carrying the counterexamples; UNKNOWN is an
``<error>`` (the property could not be decided: not a pass, not a proven failure), which
matches the run's exit code 2 failing the job. A tolerated property passes, with its
verdict and failure rate in ``<system-out>``, where every test case also carries its
details (and the sampled failure-rate estimate, labelled as one, when there is one).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping

from ivspec.engine.result import PropertyResult, Report, Verdict
from ivspec.report.common import (
    estimate_interval,
    estimate_points,
    number,
    percent,
    raw_point,
    verdict_word,
)


def _details(result: PropertyResult) -> str:
    lines = [
        f"verdict: {verdict_word(result)}" + (" (tolerated)" if result.tolerated else ""),
        f"volume: safe {percent(result.volume.safe)}, unsafe {percent(result.volume.unsafe)}, "
        f"undecided {percent(result.volume.undecided)}",
        f"failure rate: {percent(result.failure_rate)}",
        f"sub-areas: {result.subareas}",
    ]
    if result.estimate is not None:
        e = result.estimate
        lines.append(
            f"failure rate ESTIMATE (sampled, not proven): {estimate_interval(e)}, "
            f"{e.confidence:.0%} {e.method} interval, {estimate_points(e)}"
        )
    for k, cex in enumerate(result.counterexamples):
        names = result.problem.output_names
        out = ", ".join(f"{n}={number(v)}" for n, v in zip(names, cex.output, strict=True))
        lines.append(f"counterexample {k + 1}: {raw_point(result.problem, cex)} -> {out}")
    return "\n".join(lines)


def junit_xml(
    report: Report, *, suite: str = "ivspec", classnames: Mapping[str, str] | None = None
) -> str:
    """The report as a JUnit XML document (``testsuites`` > ``testsuite`` > ``testcase``).

    ``classnames`` maps a property name to its test class (e.g. its spec file); default ``suite``.
    """
    classnames = classnames or {}
    results = report.properties
    failures = sum(1 for r in results if r.verdict is Verdict.VIOLATED and not r.tolerated)
    errors = sum(1 for r in results if r.verdict is Verdict.UNKNOWN and not r.tolerated)
    total_time = f"{sum(r.time_s for r in results):.6f}"
    counts = {
        "tests": str(len(results)),
        "failures": str(failures),
        "errors": str(errors),
        "skipped": "0",
        "time": total_time,
    }
    root = ET.Element("testsuites", {"name": suite, **counts})
    node = ET.SubElement(root, "testsuite", {"name": suite, **counts})
    props = ET.SubElement(node, "properties")
    ET.SubElement(props, "property", {"name": "model_sha256", "value": report.model_sha256})
    if report.model_path:
        ET.SubElement(props, "property", {"name": "model", "value": report.model_path})
    for result in results:
        case = ET.SubElement(
            node,
            "testcase",
            {
                "classname": classnames.get(result.name, suite),
                "name": result.name,
                "time": f"{result.time_s:.6f}",
            },
        )
        details = _details(result)
        if result.tolerated:
            pass
        elif result.verdict is Verdict.VIOLATED:
            first = (
                raw_point(result.problem, result.counterexamples[0])
                if (result.counterexamples)
                else "no counterexample recorded"
            )
            failure = ET.SubElement(
                case, "failure", {"type": "violated", "message": f"VIOLATED at {first}"}
            )
            failure.text = details
        elif result.verdict is Verdict.UNKNOWN:
            reason = result.reason.value if result.reason is not None else "undecided"
            error = ET.SubElement(
                case, "error", {"type": "unknown", "message": f"UNKNOWN ({reason})"}
            )
            error.text = details
        ET.SubElement(case, "system-out").text = details
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, "unicode") + "\n"
