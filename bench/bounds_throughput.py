"""Throughput of the bounds: boxes per second.

Interval: ivspec's sound float32 path against a plain float64 numpy interval (no rounding
care) over the same boxes, in chunks of 65,536; and the whole engine in the paper's uniform
mode (``ivspec.check(..., uniform=N)``), as sub-areas per second of the report's ``time_s``.

Symbolic (the default method, which measure and decide mode use): boxes/s of
``Bounder.bound`` with ``linear`` False and True on the Panda net (model B, ``theta_0L``,
11 atoms) and on ACAS Xu 3_3 (property 2, 4 atoms), boxes a tenth of the region wide at
random places, beside the FLOP ceiling (the backward passes' GEMM FLOPs per box against
this machine's measured single-thread float64 GEMM rate, times the threads) and, with
``--old REF`` (default with ``--write``), the same measurement of the code at git commit
REF, extracted to a scratch folder: child processes for the old and the new code take
turns, so both see the same load of a shared machine.

    .venv/bin/python bench/bounds_throughput.py --write    # 2**20 boxes, 9-64-64-12, jobs=2
    .venv/bin/python bench/bounds_throughput.py --boxes 20000 --repeat 1   # smoke test

The interval network is the paper's size (9 inputs, two hidden layers of 64, 12 outputs),
random; the 12 atoms are y_j - y_0 (j = 1..11) and y_0. The boxes split [0, 1]^9 uniformly.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
# ``--tree PATH``: import ivspec from PATH (an older commit's files) instead of this repo
_TREE = sys.argv[sys.argv.index("--tree") + 1] if "--tree" in sys.argv else None
sys.path.insert(0, str(REPO))
if _TREE:
    sys.path.insert(0, _TREE)
# ivspec first: bench.scaling puts REPO at the front of sys.path again when imported, and a
# child measuring an old tree then measured this one
import ivspec  # noqa: E402

if _TREE and not Path(ivspec.__file__).resolve().is_relative_to(Path(_TREE).resolve()):
    raise SystemExit(f"--tree {_TREE}: ivspec was imported from {ivspec.__file__}")

from bench.results import machine, replace_section  # noqa: E402
from bench.scaling import problem  # noqa: E402
from ivspec.api import check  # noqa: E402
from ivspec.engine.bounds import Bounder  # noqa: E402
from ivspec.network import random_mlp  # noqa: E402

BASELINE_CHUNK = 65_536
OLD_REF = "447079a"
"""The commit before the symbolic bounder's throughput work (issue 20, item 2)."""
SYMBOLIC = (
    ("Panda model B, theta_0L", "examples/panda/model_b.onnx", "specs/panda_workspace.ivs"),
    (
        "ACAS Xu 3_3, property 2",
        "../shared/benchmarks/acasxu/onnx/ACASXU_run2a_3_3_batch_2000.onnx",
        "../shared/benchmarks/acasxu/vnnlib/prop_2.vnnlib",
    ),
)


def uniform_boxes(n: int, n_in: int) -> tuple[np.ndarray, np.ndarray]:
    """At least ``n`` equal boxes splitting [0, 1]^n_in (first ``n`` of a regular grid)."""
    splits = [1] * n_in
    i = 0
    while np.prod(splits) < n:
        splits[i % n_in] *= 2
        i += 1
    grids = np.meshgrid(*[np.arange(s) for s in splits], indexing="ij")
    idx = np.stack([g.reshape(-1)[:n] for g in grids], axis=1).astype(np.float64)
    size = 1.0 / np.asarray(splits, dtype=np.float64)
    return idx * size, (idx + 1.0) * size


def baseline(net, coeffs, consts, lo, hi):
    """Plain float64 interval arithmetic, atoms folded, no rounding accounted for."""
    weights = [layer.weight for layer in net.layers]
    biases = [layer.bias for layer in net.layers]
    weights[-1] = coeffs @ weights[-1]
    biases[-1] = coeffs @ biases[-1] + consts
    lower = np.empty((lo.shape[0], coeffs.shape[0]))
    upper = np.empty_like(lower)
    for s in range(0, lo.shape[0], BASELINE_CHUNK):
        c = (lo[s : s + BASELINE_CHUNK] + hi[s : s + BASELINE_CHUNK]) * 0.5
        r = (hi[s : s + BASELINE_CHUNK] - lo[s : s + BASELINE_CHUNK]) * 0.5
        for k, (w, b) in enumerate(zip(weights, biases, strict=False)):
            cz = c @ w.T + b
            rz = r @ np.abs(w).T
            if k == len(weights) - 1:
                lower[s : s + BASELINE_CHUNK] = cz - rz
                upper[s : s + BASELINE_CHUNK] = cz + rz
            else:
                lz = np.maximum(cz - rz, 0.0)
                uz = np.maximum(cz + rz, 0.0)
                c, r = (lz + uz) * 0.5, (uz - lz) * 0.5
    return lower, upper


def symbolic_problem(onnx: str, spec: str, boxes: int, seed: int = 0):
    """(network, case, lo, hi): the spec's first property, ``boxes`` random boxes a tenth
    of its region wide in every free input."""
    from ivspec.lang import open_problems
    from ivspec.network import load_network

    net = load_network(REPO / onnx)
    case = open_problems(REPO / spec, net.n_inputs, net.n_outputs)[0].cases[0]
    rng = np.random.default_rng(seed)
    span = case.hi[0] - case.lo[0]
    lo = case.lo[0] + rng.random((boxes, span.size)) * span * 0.9
    return net, case, lo, lo + span * 0.1


def symbolic_rates(boxes: int, jobs: int, repeat: int) -> dict:
    """{net: {"jobs=J linear=L": boxes/s}} for this process's ivspec (best of ``repeat``)."""
    out = {}
    for (name, onnx, spec), share in zip(SYMBOLIC, (1, 4), strict=True):
        n = max(1, boxes // share)  # ACAS Xu: a quarter as many (7 layers of backward passes)
        net, case, lo, hi = symbolic_problem(onnx, spec, n)
        rates = {}
        for j in sorted({1, jobs}):
            bounder = Bounder(net, case.coeffs, case.consts, jobs=j)
            for linear in (False, True):
                bounder.bound(lo[:64], hi[:64], linear=linear)  # load the kernels
                best = np.inf
                for _ in range(repeat):
                    t = time.perf_counter()
                    bounder.bound(lo, hi, linear=linear)
                    best = min(best, time.perf_counter() - t)
                rates[f"jobs={j} linear={linear}"] = n / best
            bounder.close()
        out[name] = rates
    return out


def gemm_flops(sizes: list[int], n_atoms: int) -> int:
    """FLOPs per box of the symbolic bound's backward GEMMs, every neuron unstable: a pass
    per hidden layer after the first (2 n rows) and one for the atoms (2 m rows), each
    walking back to the input, ``2 R n_j n_(j-1)`` across layer j (multiply-add = 2)."""
    total = 0
    for k in range(1, len(sizes) - 1):
        rows = 2 * (sizes[k + 1] if k < len(sizes) - 2 else n_atoms)
        total += sum(2 * rows * sizes[j + 1] * sizes[j] for j in range(k))
    return total


def gemm_peak() -> float:
    """Single-thread float64 GEMM FLOP/s of this machine (best of 5, 512 x 512)."""
    from ivspec.engine.blas import single_threaded

    a = np.random.default_rng(0).random((512, 512))
    best = np.inf
    with single_threaded():
        for _ in range(5):
            t = time.perf_counter()
            a @ a
            best = min(best, time.perf_counter() - t)
    return 2 * 512**3 / best


def child_rates(tree: str | None, boxes: int, jobs: int, repeat: int) -> dict:
    """``symbolic_rates`` measured in a child process, of ivspec from ``tree`` (None: this
    repository)."""
    cmd = [sys.executable, __file__, "--symbolic-json", "--symbolic-boxes", str(boxes)]
    cmd += ["--jobs", str(jobs), "--repeat", str(repeat)] + (["--tree", tree] if tree else [])
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def compared_rates(ref: str | None, boxes: int, jobs: int, rounds: int):
    """(new, old) rates, best over ``rounds`` rounds of a child process each, alternating
    this repository's code and the code at git commit ``ref`` (its files extracted to a
    scratch folder), so that both see the same load on a shared machine."""
    runs: dict[str, list[dict]] = {"new": [], "old": []}
    with tempfile.TemporaryDirectory() as tmp:
        if ref:
            archive = subprocess.run(
                ["git", "archive", ref, "ivspec", "grammar"],
                cwd=REPO,
                capture_output=True,
                check=True,
            ).stdout
            subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        for _ in range(rounds):
            runs["new"].append(child_rates(None, boxes, jobs, 2))
            if ref:
                runs["old"].append(child_rates(tmp, boxes, jobs, 2))

    def best(found: list[dict]) -> dict | None:
        if not found:
            return None
        return {net: {k: max(r[net][k] for r in found) for k in found[0][net]} for net in found[0]}

    return best(runs["new"]), best(runs["old"])


def symbolic_section(args) -> str | None:
    """Print the symbolic rates (and the old code's); the RESULTS.md section's text."""
    boxes = min(args.symbolic_boxes, args.boxes // 8)  # a smoke run stays small
    new, old = compared_rates(args.old, boxes, args.jobs, args.repeat)
    peak = gemm_peak()
    rows = []
    for name, onnx, spec in SYMBOLIC:
        net, case, _, _ = symbolic_problem(onnx, spec, 1)
        sizes = [net.n_inputs] + [layer.weight.shape[0] for layer in net.layers]
        flops = gemm_flops(sizes, case.coeffs.shape[0])
        print(f"symbolic, {name} ({'-'.join(map(str, sizes))}, {case.coeffs.shape[0]} atoms):")
        print(f"  GEMM work {flops / 1e3:,.0f} kFLOP/box; ceiling {peak / flops:,.0f} a thread")
        for key, rate in new[name].items():
            ceiling = int(key.split()[0].split("=")[1]) * peak / flops  # times the threads
            before = f"{old[name][key]:,.0f}" if old else "-"
            gain = f"{rate / old[name][key]:.2f}x" if old else "-"
            print(f"  {key}: {rate:,.0f} boxes/s (old {before}, {gain})")
            rows.append(
                f"| {name} | {key.replace(' ', ', ')} | {before} | {rate:,.0f} | {gain} | "
                f"{rate / ceiling:.1%} of {ceiling:,.0f} |"
            )
    if old is None:
        return None
    return "\n".join(
        [
            "## Engine: symbolic bound throughput",
            "",
            f"Machine: {machine()}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
            f"load average {os.getloadavg()[0]:.2f} after the run. Command: `python "
            f"bench/bounds_throughput.py --jobs {args.jobs} --symbolic-boxes "
            f"{args.symbolic_boxes} --old {args.old} --write`. {boxes:,} random boxes (ACAS Xu: "
            f"{boxes // 4:,}) a tenth "
            f"of the property's region wide; old = the code at commit `{args.old}`, measured "
            f"in the same run: {args.repeat} rounds of a child process each, old and new "
            "alternating, best of 2 runs a child, the best round. Ceiling: the backward "
            f"GEMMs' FLOPs per box (every neuron unstable) against {peak / 1e9:.1f} GFLOP/s, "
            "this machine's single-thread float64 GEMM, times the threads; the fused ReLU "
            "pass skips inactive neurons, so it does less than that count. Issue 20's "
            "target: 100,000 boxes/s for the Panda net at jobs=2, linear=True. (Before "
            "1285621 the old code's child imported this tree: those tables compared it "
            "with itself.)",
            "",
            "| network | run | old boxes/s | boxes/s | gain | share of the ceiling |",
            "|---|---|---:|---:|---:|---:|",
            *rows,
        ]
    )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--boxes", type=int, default=2**20)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    parser.add_argument("--sizes", default="9,64,64,12")
    parser.add_argument("--write", action="store_true", help="update bench/RESULTS.md")
    parser.add_argument("--symbolic-boxes", type=int, default=8192)
    parser.add_argument("--old", default=None, help=f"git commit to compare (--write: {OLD_REF})")
    parser.add_argument("--tree", help=argparse.SUPPRESS)
    parser.add_argument("--symbolic-json", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.symbolic_json:  # the child process of child_rates
        print(json.dumps(symbolic_rates(args.symbolic_boxes, args.jobs, args.repeat)))
        return
    if args.write and args.old is None:
        args.old = OLD_REF
    symbolic = symbolic_section(args)
    sizes = [int(s) for s in args.sizes.split(",")]
    net = random_mlp(sizes, seed=0)
    m = sizes[-1]
    coeffs = np.zeros((m, m))
    coeffs[:, 0] = -1.0
    coeffs[np.arange(1, m), np.arange(1, m)] = 1.0
    coeffs[0, 0] = 1.0
    consts = np.zeros(m)
    lo, hi = uniform_boxes(args.boxes, sizes[0])
    bounder = Bounder(net, coeffs, consts, method="interval", jobs=args.jobs)
    bounder.bound(lo[:100], hi[:100])  # compile / load the cached kernels
    ours, base = [], []
    for _ in range(args.repeat):
        t = time.perf_counter()
        result = bounder.bound(lo, hi)
        ours.append(time.perf_counter() - t)
        t = time.perf_counter()
        b_lo, b_hi = baseline(net, coeffs, consts, lo, hi)
        base.append(time.perf_counter() - t)
    n = lo.shape[0]
    ok = bool(np.all(result.lower <= b_lo + 1e-9) and np.all(result.upper >= b_hi - 1e-9))
    gap_ratio = float(np.median((result.upper - result.lower) / (b_hi - b_lo)))
    print(f"network {args.sizes}, {m} atoms, {n} boxes, jobs={args.jobs}, best of {args.repeat}")
    print(f"ivspec interval (sound, float32): {n / min(ours):,.0f} boxes/s")
    print(f"plain float64 numpy baseline:     {n / min(base):,.0f} boxes/s")
    print(
        f"ratio: {min(base) / min(ours):.2f}x; sound bounds contain the baseline's: {ok};"
        f" median width ratio {gap_ratio:.6f}"
    )
    # The whole engine, uniform mode: grid, bounds, Kleene evaluation, bookkeeping.
    spec = problem(sizes[0], sizes[-1])
    check(net, spec, method="interval", uniform=1000, jobs=args.jobs)  # warm up the kernels
    runs = [
        check(net, spec, method="interval", uniform=n, jobs=args.jobs, timeout=600).properties[0]
        for _ in range(args.repeat)
    ]
    best = min(runs, key=lambda r: r.time_s)
    engine_rate = best.subareas / best.time_s
    print(
        f"engine, uniform mode: {best.subareas:,} sub-areas in {best.time_s:.2f}s of time_s = "
        f"{engine_rate:,.0f} sub-areas/s ({engine_rate * min(base) / n:.2f}x the baseline)"
    )
    load = os.getloadavg()
    print(f"load average: {load}")
    if args.write:
        replace_section("bounds-throughput", symbolic)
        replace_section(
            "engine-throughput",
            "\n".join(
                [
                    "## Engine: bound throughput",
                    "",
                    f"Machine: {machine()}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
                    f"load average {load[0]:.2f} after the run. Command: `python "
                    f"bench/bounds_throughput.py --boxes {args.boxes} --jobs {args.jobs} --write`. "
                    f"Network {args.sizes} (random), {m} atoms, {n:,} equal boxes of [0, 1]^9, "
                    f"best of {args.repeat}.",
                    "",
                    "| what | sub-areas/s | against the baseline |",
                    "|---|---:|---:|",
                    f"| plain float64 numpy interval, chunks of {BASELINE_CHUNK:,} (baseline, not "
                    f"sound) | {n / min(base):,.0f} | 1.00x |",
                    "| ivspec interval bounds alone (sound, float32 GEMMs) | "
                    f"{n / min(ours):,.0f} | {min(base) / min(ours):.2f}x |",
                    f"| ivspec engine, `uniform={best.subareas}` (the report's `time_s`) | "
                    f"{engine_rate:,.0f} | {engine_rate * min(base) / n:.2f}x |",
                ]
            ),
        )


if __name__ == "__main__":
    main()
