"""Per-instance verdict and time on the shared VNN-COMP benchmarks, for each bounding method.

    .venv/bin/python bench/engine_benchmarks.py                 # everything, both methods
    .venv/bin/python bench/engine_benchmarks.py --family rl --method symbolic
    .venv/bin/python bench/engine_benchmarks.py --write         # also update bench/RESULTS.md

A ``.vnnlib`` file describes the unsafe region: ``sat`` must come back VIOLATED,
``unsat`` VERIFIED. "wrong" is the opposite verdict (never acceptable); UNKNOWN
within the budget is "unsolved". Times are the engine's ``time_s`` (no start-up,
no numba compilation) and the wall time of the whole ``check`` call.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import resource
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.results import machine, replace_section  # noqa: E402
from ivspec.api import check  # noqa: E402
from ivspec.engine.result import Verdict  # noqa: E402

SHARED = REPO.parent / "shared" / "benchmarks"
BUDGET = {"acasxu": 60.0, "rl": 5.0}
"""Target seconds per instance (issue 4)."""
STORE = REPO / "bench" / "engine_results.json"


@dataclass
class Row:
    family: str
    name: str
    expected: str
    verdict: str
    reason: str
    time_s: float
    wall_s: float
    subareas: int

    @property
    def outcome(self) -> str:
        want = "violated" if self.expected == "sat" else "verified"
        if self.verdict == want:
            return "ok" if self.time_s <= BUDGET[self.family] else "slow"
        return "unsolved" if self.verdict == "unknown" else "WRONG"


def instances(family: str) -> list[tuple[str, Path, Path, str]]:
    folder = SHARED / family
    out = []
    with open(folder / "ground_truth.csv", newline="") as fh:
        for rec in csv.DictReader(fh):
            onnx, vnnlib = folder / rec["onnx"], folder / rec["vnnlib"]
            name = (
                rec.get("net")
                and f"{rec['net']} prop {rec['prop']}"
                or (f"{Path(rec['onnx']).stem}/{Path(rec['vnnlib']).stem}")
            )
            out.append((name, onnx, vnnlib, rec["expected"]))
    return out


def run(
    family: str, method: str, jobs: int, timeout: float | None, only: str | None, log
) -> list[Row]:
    from ivspec.network import load_network

    rows = []
    nets = {}
    budget = timeout or BUDGET[family]
    for name, onnx, vnnlib, expected in instances(family):
        if only and not re.search(only, name):
            continue
        net = nets.get(onnx) or nets.setdefault(onnx, load_network(onnx))
        t0 = time.perf_counter()
        report = check(net, vnnlib, method=method, timeout=budget, jobs=jobs)
        wall = time.perf_counter() - t0
        # a .vnnlib file is one property; several would be joined by the worst verdict
        res = report.properties
        verdict = (
            "violated"
            if any(r.verdict is Verdict.VIOLATED for r in res)
            else "verified"
            if all(r.verdict is Verdict.VERIFIED for r in res)
            else "unknown"
        )
        reason = ",".join(sorted({r.reason.value for r in res if r.reason is not None}))
        row = Row(
            family,
            name,
            expected,
            verdict,
            reason,
            sum(r.time_s for r in res),
            wall,
            sum(r.subareas for r in res),
        )
        rows.append(row)
        log(
            f"{family:7s} {method:9s} {name:45s} {expected:6s} {verdict:9s} {reason:12s} "
            f"{row.time_s:7.2f}s {row.subareas:10d}  {row.outcome}"
        )
    return rows


def table(rows: list[Row], method: str) -> list[str]:
    lines = [
        f"#### method `{method}`",
        "",
        "| family | instance | expected | verdict | time (s) | sub-areas | outcome |",
        "|---|---|---|---|---:|---:|---|",
    ]
    for r in rows:
        verdict = r.verdict + (f" ({r.reason})" if r.reason else "")
        lines.append(
            f"| {r.family} | {r.name} | {r.expected} | {verdict} | {r.time_s:.2f} | "
            f"{r.subareas} | {r.outcome} |"
        )
    lines.append("")
    return lines


def totals(rows: list[Row], method: str) -> list[str]:
    lines = []
    for family in sorted({r.family for r in rows}):
        sub = [r for r in rows if r.family == family]
        count = {k: sum(r.outcome == k for r in sub) for k in ("ok", "slow", "unsolved", "WRONG")}
        lines.append(
            f"| {method} | {family} | {len(sub)} | {count['ok']} | {count['slow']} | "
            f"{count['unsolved']} | {count['WRONG']} | {sum(r.time_s for r in sub):.1f} | "
            f"{max(r.time_s for r in sub):.2f} |"
        )
    return lines


def write(all_rows: dict[str, list[Row]], jobs: int, command: str, peak_mb: float) -> None:
    """Merge these rows into bench/engine_results.json (by method and family), then
    rewrite the engine section of bench/RESULTS.md from everything recorded there."""
    store = json.loads(STORE.read_text()) if STORE.exists() else {}
    for method, rows in all_rows.items():
        for family in sorted({r.family for r in rows}):
            store[f"{method}/{family}"] = {
                "machine": machine(),
                "command": command,
                "jobs": jobs,
                "peak_rss_mb": round(peak_mb),
                "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                "rows": [asdict(r) for r in rows if r.family == family],
            }
    STORE.write_text(json.dumps(store, indent=1) + "\n")
    head = [
        "## Engine: shared benchmarks (VNN-COMP ACAS Xu and RL)",
        "",
        "Budgets per instance: ACAS Xu 60 s, RL 5 s (time = the report's engine `time_s`). "
        "The machine was shared with other engineers' jobs while measured (load average "
        "4 to 8 on 2 cores), so times are pessimistic and noisy. A run with `--timeout` "
        "(see Runs) used that budget instead: the interval method (the paper's) on ACAS Xu "
        "ran with 10 s, since its unsat instances do not finish in 60 s either. "
        "`interval` is the baseline; `symbolic` is the default.",
        "",
        "| method | family | instances | ok (in budget) | slow | unsolved | WRONG | "
        "total time (s) | max time (s) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    body, runs = [], []
    by_method: dict[str, list[Row]] = {}
    for key in sorted(store):
        method = key.split("/")[0]
        entry = store[key]
        rows = [Row(**r) for r in entry["rows"]]
        by_method.setdefault(method, []).extend(rows)
        head += totals(rows, method)
        runs.append(
            f"- `{key}`: {entry['date']}, {entry['machine']}, jobs={entry['jobs']}, "
            f"peak RSS {entry['peak_rss_mb']} MB, `{entry['command']}`"
        )
    head += ["", "Runs:", *runs, ""]
    for method, rows in by_method.items():
        body += table(rows, method)
    replace_section("engine-benchmarks", "\n".join(head + body))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", choices=["acasxu", "rl"], action="append")
    ap.add_argument("--method", choices=["symbolic", "interval"], action="append")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--timeout", type=float, help="override the per-family budget")
    ap.add_argument("--only", help="regex on instance names")
    ap.add_argument("--write", action="store_true", help="update bench/RESULTS.md")
    ap.add_argument(
        "--rewrite",
        action="store_true",
        help="only regenerate bench/RESULTS.md from bench/engine_results.json",
    )
    args = ap.parse_args(argv)
    if args.rewrite:
        write({}, args.jobs, "", 0.0)
        return 0
    families = args.family or ["acasxu", "rl"]
    methods = args.method or ["symbolic", "interval"]
    all_rows: dict[str, list[Row]] = {}
    for method in methods:
        for family in families:
            all_rows.setdefault(method, []).extend(
                run(
                    family,
                    method,
                    args.jobs,
                    args.timeout,
                    args.only,
                    lambda s: print(s, flush=True),
                )
            )
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    for method, rows in all_rows.items():
        for line in totals(rows, method):
            print(line)
    print(f"peak RSS {peak_mb:.0f} MB")
    if args.write:
        write(
            all_rows,
            args.jobs,
            "python bench/engine_benchmarks.py "
            + " ".join(argv if argv is not None else sys.argv[1:]),
            peak_mb,
        )
    wrong = sum(r.outcome == "WRONG" for rows in all_rows.values() for r in rows)
    return 1 if wrong else 0


if __name__ == "__main__":
    raise SystemExit(main())
