"""Shared helpers for the language tests."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from ivspec.errors import SpecError
from ivspec.lang import parse_spec

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / "docs" / "language.md"

_FENCE = re.compile(r"^```ivs([^\n]*)\n(.*?)^```", re.S | re.M)


def doc_examples() -> list[tuple[str, dict[str, str], str]]:
    """(id, attributes, text) of every ```ivs block of docs/language.md."""
    text = DOCS.read_text(encoding="utf-8")
    out = []
    for m in _FENCE.finditer(text):
        line = text[: m.start()].count("\n") + 1
        attrs = dict(kv.split("=", 1) for kv in m.group(1).split())
        out.append((f"language.md:{line}", attrs, m.group(2)))
    return out


def spec_errors(text: str) -> SpecError:
    with pytest.raises(SpecError) as info:
        parse_spec(text)
    return info.value
