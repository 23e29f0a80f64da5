"""The table a person reads on a terminal, and the one-line forms used in CI logs."""

from __future__ import annotations

from collections.abc import Sequence

from ivspec.engine.estimate import CONFIDENCE
from ivspec.engine.result import PropertyResult, Report, Verdict
from ivspec.report.common import (
    estimate_interval,
    estimate_points,
    percent,
    raw_point,
    verdict_word,
)

_COLOURS = {Verdict.VERIFIED: "32", Verdict.VIOLATED: "31", Verdict.UNKNOWN: "33"}
_HEADER = (
    "property",
    "verdict",
    "safe",
    "unsafe",
    "undecided",
    "fail rate",
    "sub-areas",
    "time",
    "first counterexample (raw units)",
)
_RIGHT = {2, 3, 4, 5, 6, 7}
"""Columns aligned right (the numbers)."""
_ESTIMATE_HEADER = f"sampled estimate ({100 * CONFIDENCE:g}%)"
"""The column shown after the failure rate when some property has a sampled estimate."""
_ESTIMATE_AT = _HEADER.index("fail rate") + 1


def seconds(value: float) -> str:
    value = float(value)
    if value < 10:
        return f"{value:.2f}s"
    if value < 600:
        return f"{value:.1f}s"
    return f"{value / 60:.1f}min"


def _verdict_cell(result: PropertyResult) -> str:
    word = verdict_word(result)
    return f"{word} tolerated" if result.tolerated else word


def _row(result: PropertyResult) -> tuple[str, ...]:
    first = raw_point(result.problem, result.counterexamples[0]) if result.counterexamples else ""
    return (
        result.name,
        _verdict_cell(result),
        percent(result.volume.safe),
        percent(result.volume.unsafe),
        percent(result.volume.undecided),
        percent(result.failure_rate),
        f"{result.subareas:,}",
        seconds(result.time_s),
        first,
    )


def _estimate_cell(result: PropertyResult) -> str:
    e = result.estimate
    if e is None:
        return ""
    return estimate_interval(e) + (f" n={e.n:,}" if e.cut_short else "")


def table(report: Report, *, colour: bool = False) -> str:
    """One row per property: verdict, volumes, failure rate, sub-areas, time, first counterexample.

    When some property has a sampled estimate, a column after the failure rate shows it
    (rate [interval]; ``n=`` the points drawn when the budget cut it short). ``colour``
    adds ANSI colours to the verdicts (for terminals only).
    """
    header, rows, right = _HEADER, [_row(r) for r in report.properties], _RIGHT
    if any(r.estimate is not None for r in report.properties):
        at = _ESTIMATE_AT
        header = (*header[:at], _ESTIMATE_HEADER, *header[at:])
        rows = [
            (*cells[:at], _estimate_cell(r), *cells[at:])
            for cells, r in zip(rows, report.properties, strict=True)
        ]
        right = {c if c < at else c + 1 for c in right}
    widths = [max(len(cells[c]) for cells in [header, *rows]) for c in range(len(header))]

    def line(cells: Sequence[str], results: PropertyResult | None = None) -> str:
        out = []
        for c, cell in enumerate(cells):
            text = cell.rjust(widths[c]) if c in right else cell.ljust(widths[c])
            if c == 1 and colour and results is not None:
                text = f"\x1b[{_COLOURS[results.verdict]}m{text}\x1b[0m"
            out.append(text)
        return "  ".join(out).rstrip()

    lines = [line(header), line(["-" * w for w in widths])]
    lines += [line(cells, result) for cells, result in zip(rows, report.properties, strict=True)]
    return "\n".join(lines)


def property_line(
    result: PropertyResult, index: int | None = None, total: int | None = None
) -> str:
    """One plain line per property for logs: ``[2/4] name: VERIFIED, safe 100%, ...``."""
    head = f"[{index + 1}/{total}] " if index is not None and total is not None else ""
    text = (
        f"{head}{result.name}: {_verdict_cell(result)}, safe {percent(result.volume.safe)}, "
        f"unsafe {percent(result.volume.unsafe)}, undecided {percent(result.volume.undecided)}, "
        f"failure rate {percent(result.failure_rate)}, {result.subareas:,} "
        f"sub-area{'' if result.subareas == 1 else 's'}, "
        f"{seconds(result.time_s)}"
    )
    if result.estimate is not None:
        e = result.estimate
        share = f"{100 * e.confidence:g}%"
        text += f"; sampled estimate {estimate_interval(e)} ({share}, {estimate_points(e)})"
    if result.counterexamples:
        text += f"; counterexample {raw_point(result.problem, result.counterexamples[0])}"
    return text


def summary_line(report: Report, not_run: int = 0) -> str:
    """``4 properties: 3 verified, 1 violated, 0 unknown (1 tolerated); model loaded in 0.41s``.

    The load time is shown when the report knows it. ``not_run``: how many of the
    (UNKNOWN) properties an interrupted run never reached."""
    counts = {v: 0 for v in Verdict}
    for result in report.properties:
        counts[result.verdict] += 1
    total = len(report.properties)
    noun = "property" if total == 1 else "properties"
    text = (
        f"{total} {noun}: {counts[Verdict.VERIFIED]} verified, "
        f"{counts[Verdict.VIOLATED]} violated, {counts[Verdict.UNKNOWN]} unknown"
    )
    tolerated = sum(1 for r in report.properties if r.tolerated)
    extras = []
    if tolerated:
        extras.append(f"{tolerated} tolerated")
    if not_run:
        extras.append(f"{not_run} not run")
    if extras:
        text += f" ({', '.join(extras)})"
    if report.load_seconds is not None:
        text += f"; model loaded in {seconds(report.load_seconds)}"
    return text
