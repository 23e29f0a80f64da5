"""Measure mode's bracket against the time budget: the old loop (bisection) against the new.

    .venv/bin/python bench/measure_curve.py                       # paper's 12, A and B
    .venv/bin/python bench/measure_curve.py --properties 'theta_0*' --checkpoints 5,15,30
    .venv/bin/python bench/measure_curve.py --write               # also update RESULTS.md

For each model and each property of the spec that the glob selects, both loops run once
for the longest budget, in the same process, one after the other: ``bisect`` (depth-first
bisection, the loop measure mode used before issue 20) and ``measure`` (best-first with
partial credit, measure mode now). Both loops are anytime, so one run records the volume
not proven safe (1 - proven safe) at every checkpoint. No counterexample search runs:
the curve is the bracket's upper end, which only the bounds move. The default (12
properties, 2 models, 2 loops, 120 s) takes about 96 minutes; ``--workers 2 --jobs 1``
runs the two loops of each property side by side, one process and one core each, in half
that.
"""

from __future__ import annotations

import argparse
import fnmatch
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.results import machine, replace_section  # noqa: E402
from ivspec.engine import bisect as bs  # noqa: E402
from ivspec.engine.measure import measure  # noqa: E402
from ivspec.engine.options import CheckOptions  # noqa: E402
from ivspec.engine.verify import MAX_BATCH_VALUES, make_tasks  # noqa: E402
from ivspec.lang import open_problems  # noqa: E402
from ivspec.network import load_network  # noqa: E402

MODELS = ("examples/panda/model_a.onnx", "examples/panda/model_b.onnx")
SPEC = "specs/panda_workspace.ivs"
LOOPS = ("bisect", "measure")


class Recorder(bs.Hooks):
    """Notes 1 - proven safe each time the run passes a checkpoint (seconds)."""

    def __init__(self, checkpoints: list[float]) -> None:
        self.checkpoints = checkpoints
        self.values: list[float] = []

    def keep_going(self, outcome: bs.Outcome, elapsed: float) -> bool:
        while (
            len(self.values) < len(self.checkpoints)
            and elapsed >= self.checkpoints[len(self.values)]
        ):
            self.values.append(1.0 - outcome.safe)
        return True

    def finish(self, outcome: bs.Outcome) -> list[float]:
        """The values at every checkpoint; a run that ended early keeps its final bracket."""
        return self.values + [1.0 - outcome.safe] * (len(self.checkpoints) - len(self.values))


def curve(problem, network, loop: str, checkpoints: list[float], jobs: int) -> list[float]:
    """Volume not proven safe at each checkpoint, for one property and one loop."""
    options = CheckOptions(mode="measure", jobs=jobs, timeout=checkpoints[-1])
    tasks = make_tasks(problem, network, options)
    batch = max(1, min(bs.DEFAULT_BATCH[options.method], MAX_BATCH_VALUES // problem.n_inputs))
    hooks = Recorder(checkpoints)
    refine = dict(
        n_inputs=problem.n_inputs,
        timeout=checkpoints[-1],
        max_depth=options.max_depth,
        max_subareas=options.max_subareas,
        batch=batch,
        split_rule=options.split,
        hooks=hooks,
        start=time.perf_counter(),
    )
    if loop == "bisect":
        out = bs.bisect(tasks, decide=False, **refine)
    else:
        out = measure(tasks, **refine)
    for task in tasks:
        task.bounder.close()
    return hooks.finish(out)


def _problems(model: str, spec: str, pattern: str):
    network = load_network(str(REPO / model))
    problems = [
        p
        for p in open_problems(REPO / spec, network.n_inputs, network.n_outputs)
        if fnmatch.fnmatchcase(p.name, pattern)
    ]
    return network, problems


def _one(job: tuple) -> list[float]:
    """A worker process's curve: (model, spec, glob, property index, loop, checkpoints,
    jobs)."""
    model, spec, pattern, index, loop, checkpoints, jobs = job
    network, problems = _problems(model, spec, pattern)
    return curve(problems[index], network, loop, checkpoints, jobs)


def run(args: argparse.Namespace) -> dict[tuple[str, str], np.ndarray]:
    """(model, loop) -> (properties, checkpoints) volumes not proven safe. With ``workers``
    above 1, that many curves run at once, each in a process of its own, the two loops of a
    property side by side."""
    jobs = []
    for model in args.models:
        _, problems = _problems(model, args.spec, args.properties)
        for index, problem in enumerate(problems):
            for loop in LOOPS:
                jobs.append((model, args.spec, args.properties, index, loop, problem.name))
    rows: dict[tuple[str, str], list] = {(m, loop): [] for m in args.models for loop in LOOPS}

    def record(job, values):
        model, _, _, _, loop, name = job
        rows[(model, loop)].append(values)
        shown = "  ".join(f"{100 * v:5.1f}%" for v in values)
        print(f"{Path(model).stem:8} {loop:8} {name:10} {shown}", flush=True)

    work = [(*job[:5], args.checkpoints, args.jobs) for job in jobs]
    if args.workers > 1:
        with mp.get_context("spawn").Pool(args.workers) as pool:
            for job, values in zip(jobs, pool.imap(_one, work), strict=True):
                record(job, values)
    else:
        for job, one in zip(jobs, work, strict=True):
            record(job, _one(one))
    return {key: np.array(values) for key, values in rows.items()}


def section(args: argparse.Namespace, table: dict, seconds: float) -> str:
    heads = " | ".join(f"{c:g} s" for c in args.checkpoints)
    models = "" if list(args.models) == list(MODELS) else " --models " + " ".join(args.models)
    workers = f" --workers {args.workers}" if args.workers > 1 else ""
    order = (
        f"side by side ({args.workers} processes at once, {args.jobs} bounder thread(s) each)"
        if args.workers > 1
        else "one after the other"
    )
    lines = [
        "## Engine: measure mode's bracket against the budget",
        "",
        f"Machine: {machine()}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
        f"{seconds:,.0f} s in all. Command: `python bench/measure_curve.py{models} --properties "
        f"'{args.properties}' --checkpoints {','.join(f'{c:g}' for c in args.checkpoints)} "
        f"--jobs {args.jobs}{workers} --write`. Mean over the selected properties of "
        f"`{args.spec}` of the volume not proven safe, at each budget, for the old loop "
        "(`bisect`, depth-first) and the new (`measure`, best-first with partial credit), "
        f"both in this run, {order}; no counterexample search.",
        "",
        f"| model | loop | properties | {heads} |",
        "|---|---|---:|" + "---:|" * len(args.checkpoints),
    ]
    for (model, loop), rows in table.items():
        means = " | ".join(f"{100 * v:.1f}%" for v in rows.mean(axis=0))
        lines.append(f"| {Path(model).stem} | `{loop}` | {rows.shape[0]} | {means} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=list(MODELS))
    ap.add_argument("--spec", default=SPEC)
    ap.add_argument("--properties", default="theta_*", help="glob on property names")
    ap.add_argument(
        "--checkpoints",
        type=lambda text: sorted(float(t) for t in text.split(",")),
        default=[5.0, 15.0, 30.0, 60.0, 120.0],
        help="budgets in seconds, comma-separated (the longest is each run's timeout)",
    )
    ap.add_argument("--jobs", type=int, default=2, help="bounder threads per curve")
    ap.add_argument(
        "--workers", type=int, default=1, help="curves at once, each in its own process"
    )
    ap.add_argument("--write", action="store_true", help="update bench/RESULTS.md")
    args = ap.parse_args(argv)
    start = time.perf_counter()
    table = run(args)
    text = section(args, table, time.perf_counter() - start)
    print(text)
    if args.write:
        replace_section("measure-curve", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
