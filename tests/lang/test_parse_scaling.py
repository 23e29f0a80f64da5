"""Parsing and checking stay linear in the file's size, in work and in memory.

Work is counted in Python calls (cProfile), which is deterministic, not in seconds;
bench/parse_scaling.py times 1, 10 and 100 MB."""

from __future__ import annotations

import cProfile
import pstats
import subprocess
import sys
import tracemalloc
from pathlib import Path

from ivspec.errors import SpecError
from ivspec.lang import parse_spec

H = "inputs x[2] in [0, 1]\noutputs y[2]\n"
LINE = 'property p{i} "doc {i}": x0 in [0, 0.5] and x1 <= 0.3 => y0 > y1 + 0.5  # c\n'
BROKEN = "property p{i}: x0 in [0, 0.5] => y0 >\n"  # each statement ends early


def _calls(text: str) -> int:
    profile = cProfile.Profile()
    profile.enable()
    try:
        parse_spec(text)
    except SpecError:
        pass
    profile.disable()
    return pstats.Stats(profile).total_calls


def _ratio(line: str, n: int, times: int = 4) -> float:
    small = _calls(H + "".join(line.format(i=i) for i in range(n)))
    large = _calls(H + "".join(line.format(i=i) for i in range(n * times)))
    return large / small


def test_work_grows_linearly_with_the_number_of_properties():
    assert _ratio(LINE, 100) < 4.4


def test_work_grows_linearly_with_the_number_of_syntax_errors():
    # a file that is wrong everywhere is not parsed again after each error
    assert _ratio(BROKEN, 50) < 4.4


def _peak(text: str) -> int:
    tracemalloc.start()
    try:
        parse_spec(text)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _doc_spec(pieces: int) -> str:
    return H + 'property p "' + "ab\\n{{x" * pieces + '": x0 in [0, 1] => y0 > y1\n'


def test_a_long_docstring_parses_in_linear_memory():
    small, large = _peak(_doc_spec(50_000)), _peak(_doc_spec(200_000))  # 0.35 and 1.4 MB
    assert large / small < 4.6
    assert large < 100 * len(_doc_spec(200_000))
    assert parse_spec(_doc_spec(3)).properties[0].doc == "ab\n{x" * 3


def test_a_plain_docstring_costs_no_memory_per_character():
    text = H + 'property p "' + "a" * 2_000_000 + '": x0 in [0, 1] => y0 > y1\n'
    assert _peak(text) < 10 * len(text)  # a few copies, no regex stack per character


def test_the_benchmark_runs_at_a_tiny_size():
    bench = Path(__file__).resolve().parents[2] / "bench" / "parse_scaling.py"
    out = subprocess.run(
        [sys.executable, str(bench), "--sizes", "0.004,0.008", "--stress", "0.004"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    rows = [line.split() for line in out.splitlines()]
    assert [r[0] for r in rows] == ["properties", "properties", "docstring", "sum"]
    assert all("s/MB" in line and "peak RSS" in line for line in out.splitlines())
