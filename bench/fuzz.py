"""A long fuzz run of the command line, with every class of failure kept and shrunk.

    .venv/bin/python bench/fuzz.py                      # 500 examples per strategy
    .venv/bin/python bench/fuzz.py --examples 3000 --only ivs_deep vnnlib_deep
    .venv/bin/python bench/fuzz.py --out /tmp/fuzz_findings --seed 1

Draws from the strategies of tests/fuzz/strategies.py and runs each input through ``ivspec lint``,
``fmt`` and ``check`` in-process (tests/fuzz/harness.py), like tests/fuzz/test_fuzz.py, but does
not stop at a failure: it counts the outcomes per command and exit code, keeps the smallest input
of each class of failure, shrinks it (chunk deletion while the same class still fails) and writes
it to OUT as ``<class><suffix>`` beside ``<class>.txt`` (command, problems, stderr tail). Exit
status 1 when anything failed. ``make fuzz`` runs the pytest form instead.
"""

from __future__ import annotations

import argparse
import collections
import re
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from hypothesis import HealthCheck, Phase, given, seed, settings  # noqa: E402

from tests.fuzz import strategies as S  # noqa: E402
from tests.fuzz.harness import Outcome, build_model, exercise  # noqa: E402


def shrink(data: bytes, still_fails, budget_s: float) -> bytes:
    """Delete chunks (halves, quarters, ... single bytes) while ``still_fails`` holds."""
    deadline = time.monotonic() + budget_s
    parts = 2
    while len(data) > 1 and time.monotonic() < deadline:
        size = max(1, len(data) // parts)
        for start in range(0, len(data), size):
            candidate = data[:start] + data[start + size :]
            if time.monotonic() > deadline:
                return data
            if still_fails(candidate):
                data = candidate
                parts = max(parts - 1, 2)
                break
        else:
            if size == 1:
                break
            parts = min(parts * 2, len(data))
    return data


def _calls(record):
    """A plain one-argument function for @given (which refuses defaults)."""

    def probe(data: bytes) -> None:
        record(data)

    return probe


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--examples", type=int, default=500, help="per strategy")
    parser.add_argument("--only", nargs="*", choices=sorted(S.ALL), help="these strategies")
    parser.add_argument("--out", type=Path, default=Path("/tmp/fuzz_findings"))
    parser.add_argument("--seed", type=int, default=None, help="hypothesis seed (default random)")
    parser.add_argument(
        "--shrink-s", type=float, default=60.0, help="seconds of shrinking per class"
    )
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix="ivspec-fuzz-"))
    model = build_model(scratch / "model.onnx")

    counts: dict[str, collections.Counter] = {}
    worst: dict[str, tuple[bytes, str, Outcome]] = {}  # class -> smallest input, suffix, outcome
    seen: collections.Counter = collections.Counter()
    warned: collections.Counter = collections.Counter()
    slowest: list[tuple[float, str, str, bytes]] = []
    start = time.monotonic()
    for name in args.only or S.ALL:
        strategy, suffix = S.ALL[name]
        counts[name] = collections.Counter()

        def record(data: bytes, name: str = name, suffix: str = suffix) -> None:
            for outcome in exercise(data, suffix, model, scratch):
                counts[name][f"{outcome.command} exit {outcome.code}"] += 1
                slowest.append((outcome.seconds, name, outcome.command, data[:80]))
                for w in outcome.warned:
                    warned[f"{outcome.command}: {w}"] += 1
                if outcome.problems:
                    sig = outcome.signature
                    seen[sig] += 1
                    if sig not in worst or len(data) < len(worst[sig][0]):
                        worst[sig] = (data, suffix, outcome)

        probe = settings(
            max_examples=args.examples,
            deadline=None,
            database=None,
            phases=[Phase.generate],
            suppress_health_check=list(HealthCheck),
        )(given(strategy)(_calls(record)))
        if args.seed is not None:
            probe = seed(args.seed)(probe)
        began = time.monotonic()
        probe()
        slowest[:] = sorted(set(slowest), reverse=True)[:10]  # an example may run twice
        print(
            f"{name}: {args.examples} examples in {time.monotonic() - began:.0f}s: "
            + ", ".join(f"{k}: {v}" for k, v in sorted(counts[name].items())),
            flush=True,
        )

    print(f"\n{len(worst)} classes of failure ({sum(seen.values())} failing inputs)")
    for sig, (data, suffix, outcome) in sorted(worst.items()):

        def still_fails(candidate: bytes, sig=sig, suffix=suffix, command=outcome.command) -> bool:
            last = exercise(candidate, suffix, model, scratch, commands=(command,))[-1]
            return bool(last.problems) and last.signature == sig

        budget = 0 if sig.endswith(("-slow", "-memory")) else args.shrink_s
        small = shrink(data, still_fails, budget)
        final = exercise(small, suffix, model, scratch, commands=(outcome.command,))[-1]
        if final.signature != sig:  # flaky (time or memory): keep the original
            small, final = data, outcome
        stem = re.sub(r"[^\w.-]", "_", sig)
        (args.out / f"{stem}{suffix}").write_bytes(small)
        tail = "\n".join(final.err.strip().splitlines()[-10:])
        path = args.out / f"{stem}{suffix}"
        (args.out / f"{stem}.txt").write_text(
            f"class: {sig}\nseen: {seen[sig]} inputs\ncommand: ivspec {' '.join(final.argv)}\n"
            f"problems: {'; '.join(final.problems)}\nseconds: {final.seconds:.2f}\n"
            f"input: {path} ({len(small)} bytes, from {len(data)})\n{small[:400]!r}\n"
            f"--- stderr tail\n{tail}\n",
            encoding="utf-8",
        )
        print(f"  {sig}: {seen[sig]} inputs; smallest {len(small)} bytes -> {path}")
        print(f"      {small[:160]!r}")
    if warned:
        print("\nPython warnings raised in ivspec (not failures):")
        for text, n in warned.most_common(15):
            print(f"  {n:6d}  {text}")
    print("\nslowest calls:")
    for seconds, name, command, head in slowest:
        print(f"  {seconds:6.2f}s  {name:20s} {command:5s}  {head!r}")
    print(f"\ntotal {time.monotonic() - start:.0f}s; findings in {args.out}")
    return 1 if worst else 0


if __name__ == "__main__":
    sys.exit(main())
