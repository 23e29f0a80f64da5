"""Bad paths and values fail fast (exit 3, a clear message), before the engine runs."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

from ivspec.cli import ExitCode, argtypes
from ivspec.cli.common import MAX_UNIFORM
from ivspec.network.mlp import mlp_onnx_bytes

# --- --uniform has a ceiling --------------------------------------------------------------


def test_uniform_above_the_maximum_exits_3(cli, no_engine, model, props):
    call = cli("check", model, props, "--uniform", "100000000000", "--timeout", "2")
    assert call.code == ExitCode.BAD_INPUT and "Traceback" not in call.err
    assert f"argument --uniform: expected a number in [1, {MAX_UNIFORM:,}]" in call.err


# --- plot checks -o and --at before the run -----------------------------------------------


PLOT = ["--property", "centred_stays", "--dims", "pos,vel", "--timeout", "1"]


@pytest.mark.parametrize(
    "name, message",
    [
        ("out.xyz", "cannot tell the image type of"),
        ("out", "no suffix"),
    ],
)
def test_plot_unsupported_suffix_exits_3_before_the_run(
    cli, no_engine, model, props, tmp_path, name, message
):
    pytest.importorskip("matplotlib")
    call = cli("plot", model, props, *PLOT, "-o", tmp_path / name)
    assert call.code == ExitCode.BAD_INPUT, call.err
    assert "E907" in call.err and message in call.err and ".png" in call.err
    assert list(tmp_path.iterdir()) == []


def test_plot_to_a_folder_or_missing_folder_exits_3(cli, no_engine, model, props, tmp_path):
    pytest.importorskip("matplotlib")
    folder = tmp_path / "maps"
    folder.mkdir()
    call = cli("plot", model, props, *PLOT, "-o", folder)
    assert call.code == ExitCode.BAD_INPUT and "E906" in call.err and "folder" in call.err
    assert not (tmp_path / "maps.png").exists()
    call = cli("plot", model, props, *PLOT, "-o", tmp_path / "nope" / "m.png")
    assert call.code == ExitCode.BAD_INPUT and "E906" in call.err


@pytest.fixture
def model3(tmp_path) -> tuple[Path, Path]:
    """A 3-input model and a spec whose region has c in [-1, 1] (raw units [0, 10])."""
    rng = np.random.default_rng(0)
    weights = [rng.normal(size=(6, 3)), rng.normal(size=(3, 6))]
    biases = [rng.normal(size=6), rng.normal(size=3)]
    onnx = tmp_path / "m3.onnx"
    onnx.write_bytes(mlp_onnx_bytes(weights, biases))
    spec = tmp_path / "p3.ivs"
    spec.write_text(
        "inputs a in [0, 1], b in [0, 1], c in [0, 10] -> [-1, 1]\n"
        "outputs left, stay, right\n"
        "property p: c in [0, 5] => argmax != left\n"
    )
    return onnx, spec


@pytest.mark.parametrize(
    "value, message",
    [
        ("nan", "not a finite number"),
        ("inf", "not a finite number"),
        ("7", "outside property 'p'"),
        ("-0.5", "outside property 'p'"),
    ],
)
def test_plot_at_outside_the_region_exits_3(cli, no_engine, model3, tmp_path, value, message):
    pytest.importorskip("matplotlib")
    onnx, spec = model3
    call = cli(
        "plot",
        onnx,
        spec,
        "--property",
        "p",
        "--dims",
        "a,b",
        "--at",
        f"c={value}",
        "-o",
        tmp_path / "m.png",
    )
    assert call.code == ExitCode.BAD_INPUT, call.err
    assert "E907" in call.err and message in call.err
    if "outside" in message:
        assert "c ranges over [0, 5]" in call.err


def test_plot_at_inside_the_region_draws(cli, model3, tmp_path):
    pytest.importorskip("matplotlib")
    onnx, spec = model3
    call = cli(
        "plot",
        onnx,
        spec,
        "--property",
        "p",
        "--dims",
        "a,b",
        "--at",
        "c=5",
        "-o",
        tmp_path / "m.svg",
        "--timeout",
        "1",
        "--max-depth",
        "4",
    )
    assert call.code == ExitCode.OK, call.err
    assert (tmp_path / "m.svg").read_text().lstrip().startswith("<?xml")


# --- a folder as the model ----------------------------------------------------------------


@pytest.mark.parametrize("command", ["check", "info"])
def test_folder_as_model_is_m001(cli, no_engine, props, tmp_path, command):
    argv = [command, tmp_path] + ([props] if command == "check" else [])
    call = cli(*argv)
    assert call.code == ExitCode.BAD_INPUT
    assert "error[M001]: cannot read model" in call.err and "it is a folder" in call.err
    assert "E901" not in call.err


# --- report paths checked before the run --------------------------------------------------


@pytest.mark.parametrize(
    "flag", ["--json", "--junit", "--counterexamples", "--unsafe-areas", "--vnncomp"]
)
def test_report_in_a_missing_folder_fails_before_the_run(
    cli, no_engine, model, props, tmp_path, flag
):
    call = cli("check", model, props, flag, tmp_path / "no" / "r.out")
    assert call.code == ExitCode.BAD_INPUT
    assert "error[E906]: cannot write" in call.err and "no folder" in call.err


def test_report_path_that_is_a_folder_fails_before_the_run(cli, no_engine, model, props, tmp_path):
    call = cli("check", model, props, "--json", tmp_path)
    assert call.code == ExitCode.BAD_INPUT and "E906" in call.err and "folder" in call.err


@pytest.mark.skipif(
    sys.platform == "win32" or os.geteuid() == 0, reason="needs POSIX permissions, not root"
)
def test_report_in_a_read_only_folder_fails_before_the_run(cli, no_engine, model, props, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        call = cli("check", model, props, "--vnncomp", locked / "r.txt")
    finally:
        locked.chmod(0o700)
    assert call.code == ExitCode.BAD_INPUT and "E906" in call.err
    assert "permission denied" in call.err


def test_report_in_an_unwritable_folder_fails_before_the_run_as_any_user(
    cli, no_engine, model, props, tmp_path, monkeypatch
):
    """The same check where the OS would let root write anyway: the folder is reported
    unwritable by ``os.access``, as a read-only mount or a locked folder would be."""
    import ivspec.cli.common as common

    locked = tmp_path / "locked"
    locked.mkdir()
    real = os.access
    monkeypatch.setattr(common.os, "access", lambda p, mode: Path(p) != locked and real(p, mode))
    call = cli("check", model, props, "--vnncomp", locked / "r.txt")
    assert call.code == ExitCode.BAD_INPUT and "E906" in call.err
    assert "permission denied" in call.err and not (locked / "r.txt").exists()


# --- shared argument types; --seed >= 0 ---------------------------------------------------


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--seed", "-5"], "argument --seed: expected a number >= 0, got -5"),
        (["--seed", "x"], "argument --seed: expected a whole number, got 'x'"),
        (["--timeout", "nan"], "argument --timeout: expected a positive time in seconds"),
        (["--max-depth", "-1"], "argument --max-depth: expected a number >= 0"),
    ],
)
def test_bad_numbers_exit_3(cli, no_engine, model, props, argv, message):
    call = cli("check", model, props, *argv)
    assert call.code == ExitCode.BAD_INPUT and message in call.err
    assert "Traceback" not in call.err


def test_plot_seed_is_checked_too(cli, no_engine, model, props, tmp_path):
    call = cli("plot", model, props, *PLOT, "-o", tmp_path / "m.png", "--seed", "-5")
    assert call.code == ExitCode.BAD_INPUT and "--seed" in call.err


def test_argtypes_are_general():
    import argparse

    assert argtypes.positive_int("3") == 3 and argtypes.non_negative_int("0") == 0
    assert argtypes.positive_float("0.5") == 0.5 and argtypes.fraction("1") == 1.0
    assert argtypes.integer(2, 9)("9") == 9 and argtypes.real(-1.0, 1.0)("-1") == -1.0
    for parse, text in [
        (argtypes.positive_int, "0"),
        (argtypes.non_negative_int, "-1"),
        (argtypes.positive_float, "0"),
        (argtypes.positive_float, "inf"),
        (argtypes.fraction, "1.5"),
        (argtypes.fraction, "nan"),
        (argtypes.integer(2, 9), "10"),
        (argtypes.integer(2, 9), "1.5"),
    ]:
        with pytest.raises(argparse.ArgumentTypeError):
            parse(text)
