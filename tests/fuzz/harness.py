"""Run one fuzz input through the command line in-process, and judge what came back.

Shared by tests/fuzz/test_fuzz.py and bench/fuzz.py. A call is fine when it exits 0-3, prints no
traceback and no "internal error", ends within TIME_BOUND_S and grows the process's peak memory
by at most MEMORY_BOUND_MB; ``check`` writes every report, and its JSON and JUnit XML must
parse. A failure has a *signature* (command, exception type, the frame that
raised it, or "slow" / "memory" / "exit N"), which names its class.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import resource
import signal
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from ivspec.cli import main
from tests.fuzz.strategies import N_IN, N_OUT
from tests.network.graphs import model_bytes, node

TIME_BOUND_S = 20.0  # one command on one input
MEMORY_BOUND_MB = 500.0  # growth of the process's peak resident memory during one command
# A watchdog interrupts a call past these, so that a runaway can neither hang the run nor take
# the machine's memory: it looks every WATCH_S at the time and the resident memory.
HARD_STOP_S = 30.0
HARD_STOP_MB = 2 * MEMORY_BOUND_MB
WATCH_S = 0.25
CODES = frozenset({0, 1, 2, 3})


class HardStop(BaseException):
    """Raised by the alarm in a call that runs past HARD_STOP_S (a ``BaseException``, so that the
    CLI's own ``except Exception`` does not turn it into an exit code)."""


@dataclass
class Outcome:
    command: str
    argv: list[str]
    code: int | None
    out: str
    err: str
    seconds: float
    memory_mb: float
    problems: list[str] = field(default_factory=list)
    warned: list[str] = field(default_factory=list)  # Python warnings raised (not failures)

    @property
    def signature(self) -> str:
        return signature(self)


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB on Linux


_PAGE_MB = resource.getpagesize() / 2**20


def _resident_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * _PAGE_MB


def _watchdog(start: float, base_mb: float):
    def check(signum, frame):
        grown = _resident_mb() - base_mb
        if time.perf_counter() - start > HARD_STOP_S:
            why = f"time: still running after {HARD_STOP_S:.0f}s"
        elif grown > HARD_STOP_MB:
            why = f"memory: resident memory grew {grown:.0f} MB"
        else:
            return
        signal.setitimer(signal.ITIMER_REAL, 0)  # once: the stop must not fire in the cleanup
        raise HardStop(why)

    return check


def run_cli(argv: list[str]) -> Outcome:
    """``ivspec.cli.main(argv)`` with stdout and stderr captured, timed and memory-measured."""
    out, err = io.StringIO(), io.StringIO()
    before = _peak_mb()
    start = time.perf_counter()
    previous = signal.signal(signal.SIGALRM, _watchdog(start, _resident_mb()))
    signal.setitimer(signal.ITIMER_REAL, WATCH_S, WATCH_S)
    code: int | None = None
    caught: list = []
    try:
        with (
            contextlib.redirect_stdout(out),
            contextlib.redirect_stderr(err),
            warnings.catch_warnings(record=True) as caught,
        ):
            warnings.simplefilter("always")
            code = int(main(argv))
    except HardStop as exc:
        err.write(f"\n[fuzz] hard stop: {exc}\n")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    outcome = Outcome(
        argv[0],
        argv,
        code,
        out.getvalue(),
        err.getvalue(),
        time.perf_counter() - start,
        _peak_mb() - before,
    )
    outcome.problems = judge(outcome)
    outcome.warned = sorted(
        {f"{w.category.__name__}: {w.message} ({Path(w.filename).name}:{w.lineno})" for w in caught}
    )
    return outcome


def judge(outcome: Outcome) -> list[str]:
    """What is wrong with one call's outcome (empty when it is fine)."""
    found = []
    if outcome.code is None:
        found.append("interrupted by the watchdog")
    elif outcome.code not in CODES:
        found.append(f"exit {outcome.code}")
    for marker in ("Traceback", "internal error"):
        if marker in outcome.err or marker in outcome.out:
            found.append(f"{marker!r} in the output")
    if outcome.seconds > TIME_BOUND_S:
        found.append(f"took {outcome.seconds:.1f}s (bound {TIME_BOUND_S:.0f}s)")
    if outcome.memory_mb > MEMORY_BOUND_MB:
        found.append(f"peak memory grew {outcome.memory_mb:.0f} MB (bound {MEMORY_BOUND_MB:.0f})")
    return found


_FRAME = re.compile(r'File "([^"]+)", line (\d+), in (\S+)')
_EXC = re.compile(r"^([A-Za-z_][\w.]*(?:Error|Exception|Warning|Exit|Interrupt|Stop)\w*)\b", re.M)


def signature(outcome: Outcome) -> str:
    """The class of a failure: ``lint-RecursionError-parser.py:parse`` and the like."""
    if not outcome.problems:
        return ""
    text = outcome.err + outcome.out
    if "Traceback" in text:
        frames = [f for f in _FRAME.findall(text) if "/ivspec/" in f[0] or "site-packages" in f[0]]
        where = f"{Path(frames[-1][0]).name}:{frames[-1][2]}" if frames else "unknown"
        excs = _EXC.findall(text.split("Traceback")[-1])
        return f"{outcome.command}-{excs[-1] if excs else 'exception'}-{where}"
    if any("report is malformed" in p for p in outcome.problems):
        return f"{outcome.command}-malformed-report"
    if "hard stop: memory" in text or outcome.memory_mb > MEMORY_BOUND_MB:
        return f"{outcome.command}-memory"
    if "hard stop" in text or outcome.seconds > TIME_BOUND_S:
        return f"{outcome.command}-slow"
    return f"{outcome.command}-exit{outcome.code}"


COMMANDS = ("lint", "fmt", "check")


REPORTS = {
    "json": "report.json",
    "junit": "report.xml",
    "counterexamples": "cex.csv",
    "vnncomp": "vnncomp.txt",
}


def argv_for(command: str, path: Path, model: Path) -> list[str]:
    if command == "check":  # with every report, so that the writers see the input too
        reports = [
            a for kind, name in REPORTS.items() for a in (f"--{kind}", str(path.parent / name))
        ]
        return ["check", str(model), str(path), "--timeout", "2", *reports]
    return [command, str(path)]


def check_reports(outcome: Outcome, folder: Path) -> None:
    """A check that ran (exit 0-2) wrote a JSON report that parses and JUnit XML that parses."""
    if outcome.command != "check" or outcome.code not in (0, 1, 2):
        return
    try:
        json.loads((folder / REPORTS["json"]).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        outcome.problems.append(f"the JSON report is malformed: {exc}")
    try:
        ElementTree.parse(folder / REPORTS["junit"])
    except (OSError, ElementTree.ParseError) as exc:
        outcome.problems.append(f"the JUnit report is malformed: {exc}")


def exercise(
    data: bytes, suffix: str, model: Path, folder: Path, commands=COMMANDS
) -> list[Outcome]:
    """Write ``data`` to a file and run each command on it; stops at the first failing one."""
    path = folder / f"input{suffix}"
    path.write_bytes(data)
    outcomes = []
    for command in commands:
        for name in REPORTS.values():
            (folder / name).unlink(missing_ok=True)
        outcome = run_cli(argv_for(command, path, model))
        check_reports(outcome, folder)
        outcomes.append(outcome)
        if outcome.problems:
            break
    return outcomes


def build_model(path: Path) -> Path:
    """A 3-8-2 ReLU network (seeded), written to ``path``."""
    rng = np.random.default_rng(18)
    inits = {
        "W1": rng.normal(size=(N_IN, 8)),
        "b1": rng.normal(size=8) * 0.1,
        "W2": rng.normal(size=(8, N_OUT)),
        "b2": rng.normal(size=N_OUT) * 0.1,
    }
    nodes = [
        node("MatMul", ["x", "W1"], ["h"]),
        node("Add", ["h", "b1"], ["h1"]),
        node("Relu", ["h1"], ["r"]),
        node("MatMul", ["r", "W2"], ["o"]),
        node("Add", ["o", "b2"], ["y"]),
    ]
    path.write_bytes(model_bytes(nodes, inits, [1, N_IN], [1, N_OUT]))
    return path


def report(outcome: Outcome, data: bytes) -> str:
    tail = "\n".join(outcome.err.strip().splitlines()[-8:])
    return (
        f"ivspec {' '.join(outcome.argv)}: {'; '.join(outcome.problems)}\n"
        f"input ({len(data)} bytes): {data[:300]!r}\n--- stderr tail\n{tail}"
    )
