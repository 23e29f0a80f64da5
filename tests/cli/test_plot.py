"""``ivspec plot`` and the verdict-map slice it draws."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.cli import ExitCode
from ivspec.engine.result import Verdict
from ivspec.report.plot import slice_of
from tests.cli import reports


def test_slice_keeps_only_what_meets_it():
    net = reports.network()
    report = reports.mixed_report(net)
    bad = report.properties[1]
    whole = slice_of(bad, (0, 1), {})
    assert len(whole.lo) == 3 and whole.at == {}
    prob = reports.problem("p3", [-1, -1], [1, 1], [-1, 1, 0])
    prob3 = reports.Problem(
        name="p3",
        cases=(
            reports.Case(
                np.array([[-1, -1, 0.0]]),
                np.array([[1, 1, 1.0]]),
                prob.cases[0].coeffs,
                prob.cases[0].consts,
                prob.cases[0].strict,
                prob.cases[0].formula,
            ),
        ),
        input_names=("pos", "vel", "z"),
        output_names=reports.OUTPUTS,
        input_scale=np.ones(3),
        input_offset=np.zeros(3),
        output_scale=np.ones(3),
        output_offset=np.zeros(3),
    )
    lo = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5]])
    hi = np.array([[1.0, 1.0, 0.5], [1.0, 1.0, 1.0]])
    result = reports.result(prob3, Verdict.UNKNOWN, boxes=(lo, hi, np.array([True, False])))
    at_low = slice_of(result, (0, 1), {2: 0.25})
    assert at_low.proven.tolist() == [True]
    assert slice_of(result, (0, 1), {2: 0.75}).proven.tolist() == [False]
    # default: the region's centre, on the shared face both boxes meet
    assert slice_of(result, (0, 1), {}).at == {2: 0.5}
    assert len(slice_of(result, (0, 1), {}).lo) == 2


def test_plot_writes_a_png(cli, model, props, tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "map.png"
    call = cli(
        "plot",
        model,
        props,
        "--property",
        "centred_stays",
        "--dims",
        "pos,vel",
        "-o",
        out,
        "--timeout",
        "1",
        "--max-depth",
        "10",
    )
    assert call.code == ExitCode.OK, call.err
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert call.out.startswith(f"{out}: centred_stays VIOLATED; slice shows ")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--dims", "pos"], "--dims needs two inputs"),
        (["--dims", "pos,speed"], "no input named 'speed'"),
        (["--dims", "pos,vel", "--at", "pos=1"], "a plotted input"),
        (["--dims", "pos,vel", "--property", "far_*"], "matches 2 properties"),
    ],
)
def test_plot_bad_arguments_exit_3(cli, model, props, tmp_path, argv, message):
    base = ["plot", model, props, "-o", tmp_path / "m.png"]
    if "--property" not in argv:
        base += ["--property", "centred_stays"]
    call = cli(*base, *argv)
    assert call.code == ExitCode.BAD_INPUT
    assert message in call.err


def test_plot_without_matplotlib_says_so(cli, monkeypatch, model, props, tmp_path):
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # makes `import matplotlib` fail
    call = cli(
        "plot",
        model,
        props,
        "--property",
        "centred_stays",
        "--dims",
        "pos,vel",
        "-o",
        tmp_path / "m.png",
        "--timeout",
        "1",
        "--max-depth",
        "4",
    )
    assert call.code == ExitCode.BAD_INPUT
    assert "plotting needs matplotlib" in call.err and "ivspec[plot]" in call.err
    assert not (tmp_path / "m.png").exists()
