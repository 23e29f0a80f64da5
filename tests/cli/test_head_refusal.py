"""``ivspec check`` on a model ending in Softmax: a property on the probabilities stops
the run before any property starts (exit 3, ``file:line:col``, the line, a caret; no
traceback), in .ivs and .vnnlib files alike; decisions are checked."""

from __future__ import annotations

import pytest

from ivspec.cli import ExitCode
from tests.engine.test_head_soundness import _model
from tests.test_api_heads import DECISION, HEADER, PROBABILITY, VNNLIB


@pytest.fixture
def softmax(tmp_path):
    path = tmp_path / "softmax.onnx"
    path.write_bytes(_model("Softmax", 11, low=-12.0).onnx_bytes)  # output 3 never chosen
    return path


def test_a_property_on_the_probabilities_exits_3_at_the_atom(
    cli, snapshot, no_engine, softmax, tmp_path
):
    spec = tmp_path / "props.ivs"
    spec.write_text(HEADER + DECISION + PROBABILITY)
    call = cli("check", softmax, spec)
    assert call.code == ExitCode.BAD_INPUT and "Traceback" not in call.err
    assert f"{spec}:4:43: error[M008]: property 'sure'" in call.err
    assert "  4 | property sure: x0 in [0, 1] => y0 < y1 or y0 >= 0.9\n" in call.err
    assert "    | " + " " * 42 + "^" * 9 + "\n" in call.err
    assert call.out == ""
    snapshot("check_softmax_probability", call)


def test_vnnlib_exits_3_at_the_comparison(cli, no_engine, softmax, tmp_path):
    spec = tmp_path / "unsafe.vnnlib"
    spec.write_text(VNNLIB)
    call = cli("check", softmax, spec)
    assert call.code == ExitCode.BAD_INPUT and "Traceback" not in call.err
    assert f"{spec}:15:26: error[M008]" in call.err
    assert "  15 | (assert (or (>= Y_0 Y_1) (>= Y_0 0.9)))\n" in call.err
    assert "     | " + " " * 25 + "^" * 12 + "\n" in call.err


def test_decisions_are_checked(cli, softmax, tmp_path):
    spec = tmp_path / "props.ivs"
    spec.write_text(HEADER + DECISION)
    call = cli("check", softmax, spec, "--timeout", "30")
    assert call.code == ExitCode.OK, call.err
    assert "never" in call.out and "VERIFIED" in call.out
