"""SIGTERM acts like Ctrl-C: a clean stop that writes every report, and handlers restored."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import jsonschema
import pytest

from ivspec.cli import ExitCode
from tests.cli.conftest import QUICK, REPO

SCHEMA = json.loads((REPO / "docs" / "report.schema.json").read_text())


# --- item 3: SIGTERM acts like Ctrl-C ------------------------------------------------------


def test_sigterm_stops_cleanly_and_writes_every_report(tmp_path):
    """A slow measure run receives SIGTERM once it is checking: every report is written
    with what was decided, and the exit code follows the usual rule."""
    reports = {
        flag: tmp_path / name
        for flag, name in [
            ("--json", "r.json"),
            ("--junit", "r.xml"),
            ("--counterexamples", "c.csv"),
            ("--unsafe-areas", "u.npz"),
            ("--vnncomp", "v.txt"),
        ]
    }
    argv = [
        sys.executable,
        "-m",
        "ivspec",
        "check",
        str(QUICK / "model.onnx"),
        str(QUICK / "props.ivs"),
        "--mode",
        "measure",
        "--timeout",
        "600",
    ]
    for flag, path in reports.items():
        argv += [flag, str(path)]
    env = {**os.environ, "CI": "1"}
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO
    )
    started = time.monotonic()
    seen = ""
    while "checking" not in seen:  # plain progress: "[1/4] name: checking (budget ...)"
        line = proc.stderr.readline()
        assert line, f"ivspec ended before checking: {seen}"
        seen += line
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    err = seen + err
    assert time.monotonic() - started < 120
    assert "stopping on SIGTERM: reporting what was decided so far" in err
    assert "interrupted: the verdicts above are what was decided before SIGTERM" in err
    data = json.loads(reports["--json"].read_text())
    jsonschema.validate(data, SCHEMA)
    reasons = [p["reason"] for p in data["properties"]]
    assert len(reasons) == 4 and reasons[-1] == "interrupted", reasons  # never reached
    violated = any(p["verdict"] == "violated" for p in data["properties"])
    assert proc.returncode == (ExitCode.VIOLATED if violated else ExitCode.UNKNOWN), err
    assert "4 properties:" in out
    for path in reports.values():
        assert path.exists() and path.stat().st_size > 0
    assert len(list(ET.parse(reports["--junit"]).getroot().iter("testcase"))) == 4


def test_sigterm_outside_the_engine_acts_like_ctrl_c(props):
    """Before the engine starts (or in any other command) SIGTERM is a KeyboardInterrupt:
    the usual message and exit 2, not a death by signal."""
    code = (
        "import signal, sys\n"
        "import ivspec.cli.lint as lint\n"
        "from ivspec.cli import main\n"
        "lint.lint_file = lambda *a: signal.raise_signal(signal.SIGTERM)\n"
        f"sys.exit(int(main(['lint', {str(props)!r}])))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=REPO
    )
    assert proc.returncode == ExitCode.UNKNOWN, proc.stderr
    assert "interrupted: nothing decided is reported" in proc.stderr


def test_main_restores_the_sigterm_handler(cli, props):
    before = signal.getsignal(signal.SIGTERM)
    assert cli("lint", props).code == ExitCode.OK
    assert signal.getsignal(signal.SIGTERM) is before


def test_interrupt_handles_sigterm_and_restores_handlers():
    from ivspec.cli.progress import Interrupt

    before = signal.getsignal(signal.SIGTERM)
    err = io.StringIO()
    with Interrupt(err) as interrupt:
        signal.raise_signal(signal.SIGTERM)
        assert interrupt.is_set and interrupt.cause == "SIGTERM"
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGTERM)
    assert signal.getsignal(signal.SIGTERM) is before
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert "stopping on SIGTERM" in err.getvalue()
