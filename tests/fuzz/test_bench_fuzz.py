"""bench/fuzz.py: its shrinker, and a smoke run at a tiny size."""

from __future__ import annotations

import runpy
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
BENCH = runpy.run_path(str(REPO / "bench" / "fuzz.py"))


def test_shrink_keeps_only_what_the_failure_needs():
    shrink = BENCH["shrink"]
    assert shrink(b"aaaa(((X)))bbbb", lambda d: b"X" in d, 10) == b"X"
    assert shrink(b"((((((((", lambda d: d.count(b"(") >= 3, 10) == b"((("
    assert shrink(b"abc", lambda d: False, 10) == b"abc"


def test_smoke_run_writes_a_summary(tmp_path, capsys):
    code = BENCH["main"](
        [
            "--examples",
            "3",
            "--only",
            "ivs_valid",
            "vnnlib_valid",
            "--seed",
            "0",
            "--out",
            str(tmp_path),
            "--shrink-s",
            "5",
        ]
    )
    out = capsys.readouterr().out
    assert code in (0, 1)
    assert "ivs_valid: 3 examples" in out and "vnnlib_valid: 3 examples" in out
    assert "classes of failure" in out and "slowest calls:" in out
    assert (code == 1) == any(tmp_path.glob("*.txt"))
