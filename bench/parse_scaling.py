"""Parsing and checking time and peak memory against the size of a spec.

    python bench/parse_scaling.py [--sizes 1,10,100] [--write]

Each size (in MB) is a file of ordinary properties (a docstring, a two-atom
precondition, a comparison of outputs, a comment), parsed and checked by
``ivspec.lang.parse_spec`` in a fresh process, so each row's peak RSS is its
own. Two more rows stress one construct each: one long docstring, and one sum
of many terms. The baseline is the smallest size of the same kind: a linear
parser keeps ``s/MB`` flat, so the ratio column stays near 1.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.results import machine, replace_section  # noqa: E402

HEAD = "inputs x[2] in [0, 1]\noutputs y[2]\n"
LINE = 'property p{i} "doc {i}": x0 in [0, 0.5] and x1 <= 0.3 => y0 > y1 + 0.5  # c\n'


def spec_text(kind: str, megabytes: float) -> str:
    size = int(megabytes * 1_000_000)
    if kind == "properties":
        n = max(1, (size - len(HEAD)) // len(LINE.format(i=10**5)))
        return HEAD + "".join(LINE.format(i=i) for i in range(n))
    if kind == "docstring":
        return HEAD + 'property p "' + "a" * size + '": x0 in [0, 1] => y0 > y1\n'
    if kind == "sum":
        terms = max(2, size // 5)
        return HEAD + "property p: x0 in [0, 1] => " + \
            " + ".join(f"y{i % 2}" for i in range(terms)) + " > 0\n"  # fmt: skip
    raise ValueError(kind)


def child(kind: str, megabytes: float) -> None:
    """Run in a fresh process: build the text, parse and check it, print one JSON row."""
    from ivspec.lang import parse_spec
    from ivspec.lang.parser import _parser

    _parser()  # built once per process; not the file's cost
    text = spec_text(kind, megabytes)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    spec = parse_spec(text)
    seconds = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"kind": kind, "mb": len(text) / 1e6, "seconds": seconds,
                      "properties": len(spec.properties), "peak_mb": peak / 1024,
                      "text_rss_mb": before / 1024}))  # fmt: skip


def measure(kind: str, megabytes: float) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", kind, str(megabytes)],
                         capture_output=True, text=True, cwd=REPO)  # fmt: skip
    if out.returncode != 0:
        raise SystemExit(f"{kind} at {megabytes} MB failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1,10,100", help="MB of properties (default 1,10,100)")
    parser.add_argument("--stress", default="1,4", help="MB for the docstring and sum rows")
    parser.add_argument("--write", action="store_true", help="record in bench/RESULTS.md")
    parser.add_argument("--child", nargs=2, metavar=("KIND", "MB"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        child(args.child[0], float(args.child[1]))
        return 0
    plan = [("properties", float(s)) for s in args.sizes.split(",")]
    plan += [(k, float(s)) for k in ("docstring", "sum") for s in args.stress.split(",")]
    rows, base = [], {}
    for kind, mb in plan:
        row = measure(kind, mb)
        per_mb = row["seconds"] / row["mb"]
        base.setdefault(kind, per_mb)
        row["ratio"] = per_mb / base[kind]
        rows.append(row)
        print(
            f"{kind:10s} {row['mb']:8.2f} MB  {row['properties']:>9,} properties  "
            f"{row['seconds']:8.1f} s  {per_mb:6.2f} s/MB (x{row['ratio']:.2f})  "
            f"peak RSS {row['peak_mb']:,.0f} MB",
            flush=True,
        )
    if args.write:
        lines = [
            "## Language: parse and check time against spec size", "",
            f"`python bench/parse_scaling.py --sizes {args.sizes} --stress {args.stress} "
            f"--write` on {machine()}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. "
            "`parse_spec` (parse and check) in a fresh process per row; peak RSS includes the "
            "text itself and the interpreter. The ratio is s/MB against the smallest row of "
            "the same kind: near 1 is linear.", "",
            "| kind | MB | properties | seconds | s/MB | ratio | peak RSS (MB) |",
            "|---|---:|---:|---:|---:|---:|---:|",
        ]  # fmt: skip
        for r in rows:
            lines.append(f"| {r['kind']} | {r['mb']:.2f} | {r['properties']:,} | "
                         f"{r['seconds']:.1f} | {r['seconds'] / r['mb']:.2f} | "
                         f"{r['ratio']:.2f} | {r['peak_mb']:,.0f} |")  # fmt: skip
        replace_section("parse-scaling", "\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
