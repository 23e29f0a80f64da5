"""Decide mode, old code against new, in one run: the 36 ACAS Xu instances of
``bench/engine_benchmarks.py`` (symbolic method), instance by instance.

Each instance is checked in child processes, with the ivspec of git commit REF (extracted
to a scratch folder) and with this tree, taking turns so both see the same load of a shared
machine (``--rounds R``: R turns each, the best time kept); the time is the report's engine
``time_s``. The verdicts must agree with the ground truth (a wrong one fails the run).

    .venv/bin/python bench/decide_speedup.py --write            # REF = OLD_REF
    .venv/bin/python bench/decide_speedup.py --jobs 2 --rounds 2 --write
    .venv/bin/python bench/decide_speedup.py --only '3_3 prop 2'  # one instance
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.bounds_throughput import OLD_REF  # noqa: E402
from bench.engine_benchmarks import BUDGET, instances  # noqa: E402
from bench.results import machine, replace_section  # noqa: E402

CHILD = """
import json, sys
from ivspec.api import check
report = check(
    sys.argv[1], sys.argv[2], method="symbolic", timeout=float(sys.argv[3]), jobs=int(sys.argv[4])
)
res = report.properties
print(json.dumps({
    "time_s": sum(r.time_s for r in res),
    "verdicts": [r.verdict.value for r in res],
    "subareas": sum(r.subareas for r in res),
}))
"""


def verdict(verdicts: list[str]) -> str:
    if "violated" in verdicts:
        return "violated"
    return "verified" if all(v == "verified" for v in verdicts) else "unknown"


def child(tree: Path, onnx: Path, vnnlib: Path, budget: float, jobs: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(onnx), str(vnnlib), str(budget), str(jobs)],
        env=env,
        cwd=tree,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def extract(ref: str, dest: Path) -> None:
    archive = subprocess.run(
        ["git", "archive", ref, "ivspec", "grammar"], cwd=REPO, capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default=OLD_REF, help="git commit of the old code")
    ap.add_argument("--only", help="regex on instance names")
    ap.add_argument("--jobs", type=int, default=1, help="bounder threads (both codes)")
    ap.add_argument(
        "--rounds", type=int, default=1, help="old and new this many times each, the best kept"
    )
    ap.add_argument("--write", action="store_true", help="update bench/RESULTS.md")
    args = ap.parse_args(argv)
    budget = BUDGET["acasxu"]
    rows, wrong = [], 0
    with tempfile.TemporaryDirectory() as tmp:
        old_tree = Path(tmp)
        extract(args.old, old_tree)
        for name, onnx, vnnlib, expected in instances("acasxu"):
            if args.only and not re.search(args.only, name):
                continue
            runs: dict[str, list[dict]] = {"old": [], "new": []}
            for _ in range(args.rounds):  # taking turns
                runs["old"].append(child(old_tree, onnx, vnnlib, budget, args.jobs))
                runs["new"].append(child(REPO, onnx, vnnlib, budget, args.jobs))
            old, new = (min(runs[k], key=lambda r: r["time_s"]) for k in ("old", "new"))
            want = "violated" if expected == "sat" else "verified"
            for run in (old, new):
                run["verdict"] = verdict(run["verdicts"])
                wrong += run["verdict"] not in (want, "unknown")
            rows.append((name, expected, old, new))
            print(
                f"{name:14s} {expected:6s} old {old['verdict']:9s} {old['time_s']:7.2f}s  "
                f"new {new['verdict']:9s} {new['time_s']:7.2f}s",
                flush=True,
            )
    old_total = sum(r[2]["time_s"] for r in rows)
    new_total = sum(r[3]["time_s"] for r in rows)
    ratio = new_total / old_total if old_total else float("nan")
    print(f"total old {old_total:.1f}s new {new_total:.1f}s ratio {ratio:.2f}, wrong {wrong}")
    if args.write:
        lines = [
            "## Engine: decide mode, old against new (ACAS Xu)",
            "",
            f"`python bench/decide_speedup.py --jobs {args.jobs} --rounds {args.rounds} "
            f"--write`: the {len(rows)} ACAS Xu instances of "
            "`bench/engine_benchmarks.py`, symbolic method, 60 s budget, each checked with the "
            f"code at `{args.old}` (before issue 20's throughput work) and with this tree, "
            f"taking turns in child processes, {args.jobs} bounder thread(s), the best of "
            f"{args.rounds} run(s) each. Time = the report's engine `time_s`. "
            f"Machine: {machine()}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
            "",
            "| total old (s) | total new (s) | new / old | slowest old | slowest new | wrong |",
            "|---:|---:|---:|---|---|---:|",
            f"| {old_total:.1f} | {new_total:.1f} | {ratio:.2f} | "
            f"{max(rows, key=lambda r: r[2]['time_s'])[0]} "
            f"({max(r[2]['time_s'] for r in rows):.2f} s) | "
            f"{max(rows, key=lambda r: r[3]['time_s'])[0]} "
            f"({max(r[3]['time_s'] for r in rows):.2f} s) | {wrong} |",
            "",
            "| instance | expected | old verdict | old (s) | new verdict | new (s) |",
            "|---|---|---|---:|---|---:|",
        ]
        for name, expected, old, new in rows:
            lines.append(
                f"| {name} | {expected} | {old['verdict']} | {old['time_s']:.2f} | "
                f"{new['verdict']} | {new['time_s']:.2f} |"
            )
        lines.append("")
        replace_section("decide-speedup", "\n".join(lines))
    return 1 if wrong else 0


if __name__ == "__main__":
    raise SystemExit(main())
