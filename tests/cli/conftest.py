"""Fixtures for the CLI tests: the quickstart example and a runner that snapshots a call."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

from ivspec.cli import main

REPO = Path(__file__).resolve().parents[2]
QUICK = REPO / "examples" / "quickstart"
SNAPSHOTS = Path(__file__).with_name("snapshots")


@dataclass
class Call:
    argv: list[str]
    code: int
    out: str
    err: str

    def snapshot(self) -> str:
        """argv, exit code, stdout and stderr, with volatile values normalised."""
        return (
            f"$ ivspec {' '.join(normalise(a) for a in self.argv)}\n"
            f"exit: {self.code}\n--- stdout\n{normalise(self.out)}--- stderr\n"
            f"{normalise(self.err)}"
        )


def normalise(text: str) -> str:
    """Paths, times and the engine-dependent numbers of undecided or violated runs."""
    text = text.replace(str(REPO) + os.sep, "")
    text = re.sub(r"/\S*?pytest-\d+/\S*?/", "<tmp>/", text)
    text = re.sub(r"\d+(\.\d+)?(s|min)\b", "<t>", text)
    text = re.sub(r"=-?\d[\d.e+-]*", "=<v>", text)
    lines = []
    for line in text.splitlines(keepends=True):
        if "VIOLATED" in line or "UNKNOWN" in line or "sub-areas" in line and "decided" in line:
            line = re.sub(r"[<>]?\d+(\.\d+)?%", "<p>", line)
            line = re.sub(r"\b\d[\d,]*( sub-areas|  |$)", r"<n>\1", line)
        if set(line.strip()) == {"-", " "}:
            line = "---\n"  # the table's rule: its widths follow the values
        if " | " not in line:  # table columns, not a diagnostic's caret
            line = re.sub(r"(?<=\S) {2,}", "  ", line)
        lines.append(line)
    return "".join(lines)


@pytest.fixture
def cli(capsys, monkeypatch):
    monkeypatch.delenv("CI", raising=False)

    def run(*argv: str) -> Call:
        capsys.readouterr()
        code = int(main([str(a) for a in argv]))
        captured = capsys.readouterr()
        return Call([str(a) for a in argv], code, captured.out, captured.err)

    return run


@pytest.fixture
def snapshot():
    """Compare with tests/cli/snapshots/NAME.txt; IVSPEC_UPDATE_SNAPSHOTS=1 rewrites them."""

    def check(name: str, call: Call) -> None:
        path = SNAPSHOTS / f"{name}.txt"
        text = call.snapshot()
        if os.environ.get("IVSPEC_UPDATE_SNAPSHOTS") or not path.exists():
            if os.environ.get("CI") and not path.exists():
                pytest.fail(f"snapshot {path.name} is missing")
            SNAPSHOTS.mkdir(exist_ok=True)
            path.write_text(text)
        assert text == path.read_text(), f"output differs from {path}"

    return check


@pytest.fixture
def model() -> Path:
    return QUICK / "model.onnx"


@pytest.fixture
def props() -> Path:
    return QUICK / "props.ivs"


@pytest.fixture
def no_engine(monkeypatch):
    """Any engine run fails the test: the error must come before it."""

    def boom(*args, **kwargs):
        raise AssertionError("the engine ran")

    monkeypatch.setattr("ivspec.api.verify", boom)  # every command's engine run is api's
