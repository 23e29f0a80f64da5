"""``ivspec lint`` and ``ivspec fmt`` through ivspec.cli.main."""

from __future__ import annotations

from ivspec.cli import ExitCode, main

CLEAN = "inputs x[2] in [0, 1]\noutputs y[2]\n\nproperty p:\n    x0 in [0, 1] => y0 > y1\n"


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_lint_clean_prints_nothing(tmp_path, capsys):
    path = write(tmp_path, "a.ivs", CLEAN)
    assert main(["lint", str(path)]) == ExitCode.OK
    assert capsys.readouterr() == ("", "")


def test_lint_warnings_exit_zero(tmp_path, capsys):
    path = write(tmp_path, "w.ivs", CLEAN.replace("[0, 1] =>", "[0, 2] =>"))
    assert main(["lint", str(path)]) == ExitCode.OK
    err = capsys.readouterr().err
    assert err.startswith(f"{path}:5:5: warning[W301]: the bound on x0 reaches outside")


def test_lint_errors_exit_three_with_every_diagnostic(tmp_path, capsys):
    good = write(tmp_path, "good.ivs", CLEAN)
    bad = write(tmp_path, "bad.ivs", CLEAN + "property q: x0 in [1, 0] => y5 > y1\n")
    assert main(["lint", str(good), str(bad), str(tmp_path / "missing.ivs")]) == 3
    out, err = capsys.readouterr()
    assert out == ""
    assert f"{bad}:6:19: error[E301]: the interval [1, 0] is empty" in err
    assert f"{bad}:6:29: error[E203]: unknown output 'y5' (outputs are y0..y1)" in err
    assert "  6 | property q: x0 in [1, 0] => y5 > y1" in err
    assert f"error[E101]: no such file: {tmp_path / 'missing.ivs'}" in err
    assert "Traceback" not in err


def test_fmt_prints_canonical_text_and_keeps_comments(tmp_path, capsys):
    messy = "# head\ninputs x[2] in [0,1]   # xs\noutputs y[2]\nproperty p: x0 ∈ [0,1] ⇒ y0>y1\n"
    path = write(tmp_path, "m.ivs", messy)
    assert main(["fmt", str(path)]) == ExitCode.OK
    out = capsys.readouterr().out
    assert out == (
        "# head\ninputs x[2] in [0, 1]  # xs\noutputs y[2]\n\n"
        "property p:\n    x0 in [0, 1] => y0 > y1\n"
    )
    assert main(["fmt", "--check", str(path)]) == ExitCode.VIOLATED
    assert "not in canonical form" in capsys.readouterr().err
    canonical = write(tmp_path, "c.ivs", out)
    assert main(["fmt", "--check", str(canonical)]) == ExitCode.OK
    assert capsys.readouterr() == ("", "")


def test_fmt_of_a_bad_file_exits_three(tmp_path, capsys):
    path = write(tmp_path, "b.ivs", "inputs x[2\n")
    assert main(["fmt", str(path)]) == ExitCode.BAD_INPUT
    assert f"{path}:1:11: error[E105]: unexpected end of file" in capsys.readouterr().err


def test_bad_flags_exit_three(capsys):
    assert main(["lint"]) == ExitCode.BAD_INPUT
    assert "error:" in capsys.readouterr().err
