"""``ivspec export SPEC --vnnlib OUTDIR``: one file per property that imports back equal."""

from __future__ import annotations

from ivspec.cli import ExitCode, main
from ivspec.lang.vnnlib import parse_vnnlib
from tests.conftest import require_shared

IVS = """inputs x[3] in [0, 1]
outputs y[4]

property top "y0 is not the largest at the corner": x0 in [1, 1] => y0 < [y1..y3]
property split: x1 in [0, 0.5] or x2 in [0.5, 1] => y2 >= 0.5 and argmax != y1
"""


def test_export_ivs_round_trips(tmp_path, capsys):
    from ivspec.lang import open_problems

    spec = tmp_path / "p.ivs"
    spec.write_text(IVS)
    out = tmp_path / "out"
    assert main(["export", str(spec), "--vnnlib", str(out)]) == ExitCode.OK
    stdout, stderr = capsys.readouterr()
    assert stdout.splitlines() == [str(out / "top.vnnlib"), str(out / "split.vnnlib")]
    assert stderr == f"2 properties written to {out}\n"
    for problem in open_problems(spec):
        path = out / f"{problem.name}.vnnlib"
        back = parse_vnnlib(path.read_text(), str(path), 3, 4)[0]
        assert problem.equivalent(back)


def test_export_vnnlib_to_vnnlib(tmp_path, capsys):
    src = require_shared("benchmarks", "acasxu", "vnnlib", "prop_3.vnnlib")
    assert main(["export", str(src), "--vnnlib", str(tmp_path)]) == ExitCode.OK
    capsys.readouterr()
    original = parse_vnnlib(src.read_text(), str(src), 5, 5)[0]
    again = parse_vnnlib((tmp_path / "prop_3.vnnlib").read_text(), "prop_3.vnnlib", 5, 5)[0]
    assert original.equivalent(again)


def test_export_malformed_spec_exits_3(tmp_path, capsys):
    bad = tmp_path / "bad.vnnlib"
    bad.write_text("(declare-const X_0 Real)\n(assert (<= X_0 1)\n")
    assert main(["export", str(bad), "--vnnlib", str(tmp_path / "o")]) == ExitCode.BAD_INPUT
    assert f"{bad}:2:1: error[V001]: unclosed '('" in capsys.readouterr().err


def test_export_needs_the_flag(tmp_path, capsys):
    assert main(["export", str(tmp_path / "p.ivs")]) == ExitCode.BAD_INPUT
    assert "--vnnlib" in capsys.readouterr().err
