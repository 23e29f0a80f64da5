"""A report path ``-`` is standard output: the report alone there, the table on stderr."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ivspec.cli import ExitCode


def test_json_to_stdout_moves_the_table_to_stderr(cli, model, props, tmp_path):
    call = cli("check", model, props, "--json", "-")
    assert call.code == ExitCode.VIOLATED, call.err
    data = json.loads(call.out)  # stdout holds the report alone
    assert [p["name"] for p in data["properties"]][0] == "far_left_pushes_right"
    assert "4 properties: 3 verified, 1 violated" in call.err
    assert not Path("-").exists()


def test_junit_to_stdout(cli, model, props):
    call = cli("check", model, props, "-p", "far_left_*", "--quiet", "--junit", "-")
    assert call.code == ExitCode.OK, call.err
    assert call.out.startswith("<?xml") and "far_left_pushes_right" in call.out
    assert "1 properties" in call.err or "1 property" in call.err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--json", "-", "--junit", "-"], "only one report can go to stdout"),
        (["--unsafe-areas", "-"], "binary .npz"),
    ],
)
def test_stdout_misuse_exits_3(cli, no_engine, model, props, argv, message):
    call = cli("check", model, props, *argv)
    assert call.code == ExitCode.BAD_INPUT and "E906" in call.err and message in call.err
