"""Specs the command-line tests write: a two-input model's properties, and feeding stdin."""

from __future__ import annotations

import io
import sys
from pathlib import Path

HEADER = "inputs pos in [-2, 2] -> [-1, 1], vel in [-1, 1]\noutputs left, stay, right\n"
VERIFIED = (
    HEADER + "\nproperty p:\n    pos in [-2, -1.6] and vel in [-0.3, 0.3] => argmax == right\n"
)
VIOLATED = HEADER + "\nproperty p:\n    pos in [-0.5, 0.5] => argmax == stay\n"


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def feed_stdin(monkeypatch, data: bytes) -> None:
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data), encoding="utf-8"))
