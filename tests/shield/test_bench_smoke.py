"""A tiny run of bench/shield_latency.py: it runs, checks its answers and writes its table."""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import REPO


def test_bench_small_run_writes_its_table(tmp_path) -> None:
    out = tmp_path / "results.md"
    proc = subprocess.run(
        [
            sys.executable,
            str(REPO / "bench" / "shield_latency.py"),
            "--small",
            "--queries",
            "60",
            "--repeats",
            "1",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stderr
    table = out.read_text(encoding="utf-8")
    rows = [line for line in table.splitlines() if line.startswith("| 1")]
    assert [row.split("|")[1].strip() for row in rows] == ["100", "1,000"]
    assert "Machine:" in table and "Load average" in table
