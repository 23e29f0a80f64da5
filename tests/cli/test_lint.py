"""``ivspec lint`` reads a ``.vnnlib`` file as VNN-LIB, as every other command does."""

from __future__ import annotations

from ivspec.cli import ExitCode
from tests.conftest import require_shared


def test_lint_accepts_vnnlib(cli, props):
    folder = require_shared("benchmarks", "rl")
    vnnlib = sorted((folder / "vnnlib").glob("*.vnnlib"))[0]
    call = cli("lint", vnnlib, props)
    assert call.code == ExitCode.OK, call.err
    assert "E103" not in call.err


def test_lint_reports_vnnlib_errors_as_vnnlib(cli, tmp_path):
    bad = tmp_path / "bad.vnnlib"
    bad.write_text("(declare-const X_0 Real)\n(declare-const Y_0 Real)\n(assert (<= X_0 1.0)\n")
    call = cli("lint", bad)
    assert call.code == ExitCode.BAD_INPUT
    assert "bad.vnnlib:3:" in call.err and "V0" in call.err and "E103" not in call.err
