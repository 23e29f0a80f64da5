"""ivspec.cli.main's last line of defence: I/O failures are the user's, never a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from ivspec.cli import ExitCode, main

REPO = Path(__file__).resolve().parents[1]
PROPS = REPO / "examples" / "quickstart" / "props.ivs"


def test_a_full_disk_is_reported_not_raised():
    with open("/dev/full", "w") as full:
        result = subprocess.run(
            [sys.executable, "-m", "ivspec", "fmt", str(PROPS)],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            cwd=REPO,
        )
    assert result.returncode == ExitCode.BAD_INPUT
    assert "Traceback" not in result.stderr
    assert result.stderr.startswith("error: ")


def test_a_closed_pipe_stops_quietly(monkeypatch, capsys):
    def closed(*_args, **_kwargs):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr("ivspec.cli.fmt.run", closed)
    assert main(["fmt", str(PROPS)]) == ExitCode.BAD_INPUT
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "output closed" in err
