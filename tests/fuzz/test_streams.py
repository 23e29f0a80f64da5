"""A closed output stream (``ivspec ... 2>&1 | head -1``) never turns into a verdict's exit code.

Found by hand beside the fuzzer: these run the console script in a subprocess, whose stdout
and/or stderr is a pipe whose reader has gone. ivspec may report the true outcome or bad input
(3, "output closed"), never another verdict: exit 1 says VIOLATED.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.fuzz.harness import build_model

SPECS = {
    "bad": "inputs x[3] in [0, 1]\noutputs y[2]\nproperty p: x0 <= 1/0 => y0 < y1\n",
    "verified": "inputs x[3] in [0, 1]\noutputs y[2]\nproperty q: x0 <= 0.5 => y0 > -1e6\n",
    "violated": "inputs x[3] in [0, 1]\noutputs y[2]\nproperty r: x0 <= 0.5 => y0 > 1e6\n",
}
TRUE_CODE = {"bad": 3, "verified": 0, "violated": 1}
IVSPEC = [sys.executable, "-c", "from ivspec.cli import console_main; console_main()"]


def _run(argv: list[str], closed: str) -> int:
    r, w = os.pipe()
    os.close(r)  # the reader is gone: every write raises BrokenPipeError
    try:
        streams = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
        for name in ("stdout", "stderr") if closed == "both" else (closed,):
            streams[name] = w
        return subprocess.run(IVSPEC + argv, timeout=120, **streams).returncode
    finally:
        os.close(w)


@pytest.mark.parametrize(
    ("command", "spec", "closed"),
    [
        ("lint", "bad", "stderr"),
        ("lint", "bad", "both"),
        ("check", "verified", "stderr"),
        ("check", "violated", "stdout"),
        ("check", "verified", "both"),
    ],
)
def test_closed_stream_gives_the_outcome_or_bad_input(tmp_path: Path, command, spec, closed):
    path = tmp_path / "props.ivs"
    path.write_text(SPECS[spec], encoding="utf-8")
    argv = [command, str(path)]
    if command == "check":
        argv = ["check", str(build_model(tmp_path / "model.onnx")), str(path), "--timeout", "5"]
    code = _run(argv, closed)
    assert code in {TRUE_CODE[spec], 3}, f"ivspec {command} ({spec}, {closed} closed) exited {code}"
