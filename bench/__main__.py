"""Run every benchmark in turn: ``python -m bench`` (``--smoke`` for tiny sizes).

Each benchmark is a script of its own with its own options; this only runs them
in sequence with the flags that record results (or the smoke flags), and stops at
the first that fails.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

# (script, arguments of the recorded run, arguments of a smoke run; {tmp}: a scratch folder)
BENCHMARKS = (
    ("bounds_throughput.py", [], ["--boxes", "20000", "--repeat", "1"]),
    ("engine_benchmarks.py", ["--write"], ["--family", "rl", "--only", "cartpole_case_safe_5"]),
    (
        "scaling.py",
        ["--write"],
        ["--subareas", "200", "--interval-subareas", "2000", "--png", "{tmp}/scaling.png"],
    ),
    ("parse_scaling.py", ["--write"], ["--sizes", "0.01,0.02", "--stress", "0.01"]),
    ("env_throughput.py", [], ["--quick"]),
    ("controller.py", [], ["--episodes", "20"]),
    (
        "measure_curve.py",
        ["--write"],
        [
            "--models",
            "examples/panda/model_b.onnx",
            "--properties",
            "theta_0L",
            "--checkpoints",
            "0.5,1",
        ],
    ),
    ("measure_target.py", ["--write"], ["--timeout", "1", "--properties", "theta_0L"]),
    ("decide_speedup.py", ["--write"], ["--only", "1_9 prop 1"]),
    (
        "ort_activation_error.py",
        ["--write"],
        ["--ops", "Tanh", "--chunks", "1", "--float64-samples", "1000"],
    ),
    (
        "activation_throughput.py",
        ["--write"],
        ["--boxes", "4096", "--symbolic-boxes", "256", "--repeat", "1"],
    ),
    ("shield_latency.py", [], ["--small", "--out", "{tmp}/shield.md"]),
    ("train_throughput.py", [], ["--small", "--out", "{tmp}/train.md"]),
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__)
    parser.add_argument("--smoke", action="store_true", help="tiny sizes, results not kept")
    parser.add_argument("names", nargs="*", help="only these scripts (e.g. shield_latency)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        for script, full, smoke in BENCHMARKS:
            if args.names and Path(script).stem not in args.names:
                continue
            extra = [a.format(tmp=tmp) for a in (smoke if args.smoke else full)]
            command = [sys.executable, str(HERE / script), *extra]
            print("$", " ".join(command[1:]), flush=True)
            if subprocess.run(command, cwd=HERE.parent).returncode != 0:
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
