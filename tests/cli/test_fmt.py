"""fmt formats .ivs only, and the README's first example is canonical and lints clean."""

from __future__ import annotations

import json
import re

import pytest

from ivspec.cli import ExitCode
from tests.cli.conftest import REPO
from tests.cli.written import write

SCHEMA = json.loads((REPO / "docs" / "report.schema.json").read_text())


# --- item 6: fmt formats .ivs only ---------------------------------------------------------


@pytest.mark.parametrize("name", ["x.vnnlib", "X.VNNLIB"])
def test_fmt_refuses_vnnlib_clearly(cli, tmp_path, name):
    spec = write(tmp_path / name, "; a comment\n(declare-const X_0 Real)\n")
    for argv in (["fmt", spec], ["fmt", "--check", spec]):
        call = cli(*argv)
        assert call.code == ExitCode.BAD_INPUT
        assert "error[E902]: fmt formats .ivs files only" in call.err
        assert "unexpected character" not in call.err


# --- item 8: the README's first example is canonical ---------------------------------------


def readme_example() -> str:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("## A first example", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```ivs\n(.*?)```", section, re.S)
    assert len(blocks) == 1
    return blocks[0]


def test_readme_first_example_is_canonical_and_clean(cli, tmp_path):
    spec = write(tmp_path / "props.ivs", readme_example())
    call = cli("fmt", "--check", spec)
    assert call.code == ExitCode.OK, call.err
    call = cli("lint", spec)
    assert (call.code, call.err) == (ExitCode.OK, "")
