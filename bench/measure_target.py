"""Issue 20's target: measure mode on the paper's 12 properties, models A and B.

    .venv/bin/python bench/measure_target.py --write      # runs both models (about 13 min)
    .venv/bin/python bench/measure_target.py --reports a.json b.json --write

Runs ``ivspec check MODEL specs/panda_workspace.ivs --mode measure --timeout 30 --jobs 2
--estimate 200000 -p 'theta_*' --json PATH`` for each model (or reads such reports), and
records per model the mean volume not proven safe (the target: at most 50% for B), the
mean sampled estimate, and whether every estimate's interval meets its property's
bracket [proven unsafe, not proven safe] (anything else is a bug).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.results import machine, replace_section  # noqa: E402

MODELS = {"A": "examples/panda/model_a.onnx", "B": "examples/panda/model_b.onnx"}
ARGS = ["--mode", "measure", "--jobs", "2", "--estimate", "200000"]


def run(model: str, out: Path, timeout: float, properties: str) -> None:
    cmd = [sys.executable, "-m", "ivspec", "check", model, "specs/panda_workspace.ivs"]
    cmd += [*ARGS, "--timeout", str(timeout), "-p", properties, "--json", str(out), "--quiet"]
    subprocess.run(cmd, cwd=REPO, check=False)  # exit 1 (violated) is expected


def summary(report: dict) -> dict:
    props = report["properties"]
    inside = all(
        p["estimate"]["low"] <= 1.0 - p["volume"]["safe"]
        and p["volume"]["unsafe"] <= p["estimate"]["high"]
        for p in props
    )
    n = len(props)
    return {
        "properties": n,
        "not_safe": sum(1.0 - p["volume"]["safe"] for p in props) / n,
        "estimate": sum(p["estimate"]["rate"] for p in props) / n,
        "inside": inside,
        "subareas": sum(p["subareas"] for p in props),
        "per_property": {p["name"]: 1.0 - p["volume"]["safe"] for p in props},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reports", nargs=2, metavar=("A_JSON", "B_JSON"), help="read these")
    ap.add_argument("--write", action="store_true", help="update bench/RESULTS.md")
    ap.add_argument("--note", default="", help="a sentence recorded with the results")
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds per property")
    ap.add_argument("--properties", default="theta_*", help="glob of the properties")
    args = ap.parse_args(argv)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, model) in enumerate(MODELS.items()):
            path = Path(args.reports[i]) if args.reports else Path(tmp) / f"{name}.json"
            if not args.reports:
                run(model, path, args.timeout, args.properties)
            results[name] = summary(json.loads(path.read_text()))
    for name, r in results.items():
        print(
            f"model {name}: mean not proven safe {r['not_safe']:.1%}, mean estimate "
            f"{r['estimate']:.3%}, estimates inside brackets: {r['inside']}, "
            f"{r['subareas']:,} sub-areas"
        )
    if args.write:
        names = list(next(iter(results.values()))["per_property"])
        lines = [
            "## Engine: measure mode on the paper's 12 properties (issue 20's target)",
            "",
            f"Machine: {machine()}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. "
            f"Command per model: `ivspec check MODEL specs/panda_workspace.ivs "
            f"{' '.join(ARGS)} --timeout {args.timeout:g} -p '{args.properties}' --json PATH`, "
            "summarised by "
            "`python bench/measure_target.py`. Not proven safe = the bracket's upper end "
            "(proven unsafe is 0 everywhere); the target is at most 50% for model B. " + args.note,
            "",
            "| model | mean not proven safe | mean estimate | estimates inside brackets | "
            "sub-areas |",
            "|---|---:|---:|---|---:|",
        ]
        for name, r in results.items():
            lines.append(
                f"| {name} | {r['not_safe']:.1%} | {r['estimate']:.3%} | "
                f"{'all' if r['inside'] else '**NOT ALL**'} | {r['subareas']:,} |"
            )
        lines += [
            "",
            "| property | " + " | ".join(results) + " |",
            "|---|" + "---:|" * len(results),
        ]
        for prop in names:
            cells = " | ".join(f"{r['per_property'][prop]:.1%}" for r in results.values())
            lines.append(f"| `{prop}` | {cells} |")
        lines.append("")
        replace_section("measure-target", "\n".join(lines))
    return 0 if all(r["inside"] for r in results.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
