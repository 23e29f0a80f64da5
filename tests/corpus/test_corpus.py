"""Acceptance corpus for the ``.ivs`` language, written from docs/language.md.

``valid/*.ivs`` must lint clean (warnings allowed in ``*warning*`` files, which must
print one) and survive ``ivspec fmt`` (lints clean, fixed point, same AST, comments
kept). ``invalid/*.ivs`` hold one mistake each; their first line is
``# expect: LINE [CODE]``: lint exits 3, and its errors are on LINE, without a traceback.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import ivspec
from ivspec.cli import ExitCode, main

HERE = Path(__file__).resolve().parent
VALID = sorted((HERE / "valid").glob("*.ivs"))
INVALID = sorted((HERE / "invalid").glob("*.ivs"))
EXPECT = re.compile(r"#\s*expect:\s*(\d+)(?:\s+([EW]\d{3}))?\s*$")


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return int(code), out, err


def _expectation(path: Path) -> tuple[int, str | None]:
    first = path.read_text(encoding="utf-8").splitlines()[0]
    match = EXPECT.match(first)
    assert match, f"{path.name}: the first line must be '# expect: LINE [CODE]'"
    return int(match.group(1)), match.group(2)


def _error_lines(err: str, path: Path) -> list[int]:
    """The line of every ``error[...]`` diagnostic rendered for ``path``."""
    pattern = re.compile(rf"^{re.escape(str(path))}:(\d+):\d+: error\[", re.MULTILINE)
    return [int(line) for line in pattern.findall(err)]


def _comments(text: str) -> list[str]:
    """The text of every ``#`` comment (a ``#`` inside a docstring is not one)."""
    found = []
    for line in text.splitlines():
        in_doc = escaped = False
        for i, char in enumerate(line):
            if in_doc:
                escaped, in_doc = (not escaped and char == "\\"), (escaped or char != '"')
            elif char == '"':
                in_doc = True
            elif char == "#":
                if line[i + 1 :].strip():
                    found.append(line[i + 1 :].strip())
                break
    return found


def test_corpus_sizes():
    assert 25 <= len(VALID) <= 40
    assert 30 <= len(INVALID) <= 50


def test_comment_finder():
    assert _comments('property p "a # b \\" # c": x0 # real one\n# own line\n') == [
        "real one",
        "own line",
    ]
    assert len(_comments((HERE / "valid" / "v17_comments_everywhere.ivs").read_text())) > 20


@pytest.mark.parametrize("path", VALID, ids=lambda p: p.stem)
def test_valid_lints_clean(path: Path, capsys):
    code, out, err = _run(capsys, "lint", str(path))
    assert "Traceback" not in err
    assert code == ExitCode.OK, err
    assert not re.search(r"\berror\b", err), err
    assert out == ""
    if "warning" in path.stem:
        assert re.search(rf"^{re.escape(str(path))}:\d+:\d+: warning\[", err, re.M), err
    else:
        assert err == "", "a clean file prints nothing"


@pytest.mark.parametrize("path", VALID, ids=lambda p: p.stem)
def test_valid_parse_spec(path: Path):
    spec = ivspec.open_spec(path)
    assert spec is not None
    text = path.read_text(encoding="utf-8")
    assert ivspec.parse_spec(text) is not None  # spec text, not a path


@pytest.mark.parametrize("path", VALID, ids=lambda p: p.stem)
def test_valid_fmt_round_trip(path: Path, capsys, tmp_path: Path):
    from ivspec.lang.parser import parse_ast

    code, formatted, err = _run(capsys, "fmt", str(path))
    assert code == ExitCode.OK, err
    assert "Traceback" not in err
    once = tmp_path / path.name
    once.write_text(formatted, encoding="utf-8")

    code, out, err = _run(capsys, "lint", str(once))
    assert code == ExitCode.OK, f"fmt output does not lint:\n{err}\n{formatted}"
    assert not re.search(r"\berror\b", err), err

    code, twice, err = _run(capsys, "fmt", str(once))
    assert code == ExitCode.OK, err
    assert twice == formatted, "fmt is not a fixed point"
    code, _, err = _run(capsys, "fmt", "--check", str(once))
    assert code == ExitCode.OK, err

    source = path.read_text(encoding="utf-8")
    assert parse_ast(formatted, "x.ivs") == parse_ast(source, "x.ivs"), "parse(fmt(s)) != parse(s)"
    kept = formatted
    for comment in _comments(source):
        assert comment in kept, f"fmt lost the comment {comment!r}"


@pytest.mark.parametrize("path", INVALID, ids=lambda p: p.stem)
def test_invalid_fails_on_its_line(path: Path, capsys):
    line, _ = _expectation(path)
    assert line >= 1
    code, out, err = _run(capsys, "lint", str(path))
    assert "Traceback" not in err and "internal error" not in err, err
    assert code == ExitCode.BAD_INPUT, err
    assert f"{path}:{line}:" in err, err
    lines = _error_lines(err, path)
    assert lines, err
    assert lines[0] == line, f"first error on line {lines[0]}, expected {line}:\n{err}"


@pytest.mark.parametrize("path", INVALID, ids=lambda p: p.stem)
def test_invalid_code(path: Path, capsys):
    line, code = _expectation(path)
    if code is None:
        pytest.skip("no code given")
    _, _, err = _run(capsys, "lint", str(path))
    assert re.search(rf"^{re.escape(str(path))}:{line}:\d+: error\[{code}\]", err, re.M), err


@pytest.mark.parametrize("path", INVALID, ids=lambda p: p.stem)
def test_invalid_parse_spec_raises_spec_error(path: Path):
    line, _ = _expectation(path)
    with pytest.raises(ivspec.SpecError) as info:
        ivspec.open_spec(path)
    assert any(d.span is not None and d.span.line == line for d in info.value.diagnostics)


BARE_LIST = [p for p in INVALID if _expectation(p)[1] == "E304" or "bare_list" in p.stem]


@pytest.mark.parametrize("path", BARE_LIST, ids=lambda p: p.stem)
def test_bare_list_help_names_any_and_all(path: Path, capsys):
    """A bare list elsewhere is an error whose help says any(...) or all(...)."""
    _, _, err = _run(capsys, "lint", str(path))
    help_lines = [ln for ln in err.splitlines() if ln.strip().startswith("help:")]
    assert any("any(" in ln and "all(" in ln for ln in help_lines), err


def test_missing_file_is_a_spec_error(tmp_path: Path, capsys):
    missing = tmp_path / "nowhere.ivs"
    with pytest.raises(ivspec.SpecError):
        ivspec.open_spec(missing)
    code, _, err = _run(capsys, "lint", str(missing))
    assert code == ExitCode.BAD_INPUT
    assert "Traceback" not in err and str(missing) in err


def test_missing_file_named_by_str(tmp_path: Path):
    with pytest.raises(ivspec.SpecError):
        ivspec.open_spec(str(tmp_path / "nowhere.ivs"))


def test_not_utf8_is_a_spec_error(tmp_path: Path, capsys):
    bad = tmp_path / "latin1.ivs"
    bad.write_bytes(b"inputs x[2] in [0, 1]\noutputs y[2]\n# caf\xe9\n"
                    b"property p: x0 <= 0.5 => y0 < y1\n")  # fmt: skip
    with pytest.raises(ivspec.SpecError):
        ivspec.open_spec(bad)
    with pytest.raises(ivspec.SpecError):
        ivspec.open_spec(str(bad))
    code, _, err = _run(capsys, "lint", str(bad))
    assert code == ExitCode.BAD_INPUT
    assert "Traceback" not in err
    assert f"{bad}:3:" in err, err


def test_lint_reports_every_file(capsys):
    """Several files at once: exit 3 when any is invalid, and each bad file is named."""
    bad = INVALID[:2]
    code, _, err = _run(capsys, "lint", str(VALID[0]), *map(str, bad))
    assert code == ExitCode.BAD_INPUT
    for path in bad:
        assert f"{path}:{_expectation(path)[0]}:" in err, err


@pytest.mark.parametrize("path", VALID, ids=lambda p: p.stem)
def test_valid_with_windows_line_endings(path: Path, capsys, tmp_path: Path):
    """Newlines are whitespace: a file saved with CRLF (and a BOM) is just as valid."""
    crlf = tmp_path / path.name
    crlf.write_bytes(b"\xef\xbb\xbf" + path.read_bytes().replace(b"\n", b"\r\n"))
    code, _, err = _run(capsys, "lint", str(crlf))
    assert code == ExitCode.OK, err
    assert not re.search(r"\berror\b", err), err


@pytest.mark.parametrize("path", INVALID, ids=lambda p: p.stem)
def test_invalid_with_windows_line_endings(path: Path, capsys, tmp_path: Path):
    line, _ = _expectation(path)
    crlf = tmp_path / path.name
    crlf.write_bytes(path.read_bytes().replace(b"\n", b"\r\n"))
    code, _, err = _run(capsys, "lint", str(crlf))
    assert code == ExitCode.BAD_INPUT and "Traceback" not in err, err
    lines = _error_lines(err, crlf)
    assert lines and lines[0] == line, err


def test_all_valid_files_at_once(capsys):
    code, out, err = _run(capsys, "lint", *map(str, VALID))
    assert code == ExitCode.OK, err
    assert out == ""


def test_every_diagnostic_is_reported(tmp_path: Path, capsys):
    """Issue 2: every diagnostic of a file is reported, not only the first."""
    spec = tmp_path / "two.ivs"
    spec.write_text(
        "inputs x[2] in [0, 1]\n"
        "outputs y[3]\n"
        "\n"
        "property a: x0 <= 0.5 => y0 < w1\n"
        "property b: x1 in [1, 0] => y1 < y2\n"
        "property c: z1 <= 0.5 => y2 < y0\n",
        encoding="utf-8",
    )
    code, _, err = _run(capsys, "lint", str(spec))
    assert code == ExitCode.BAD_INPUT
    assert {4, 5, 6} <= set(_error_lines(err, spec)), err


SYNTAX = [p for p in INVALID if _expectation(p)[1] == "E104"]


@pytest.mark.parametrize("path", SYNTAX, ids=lambda p: p.stem)
def test_syntax_error_says_what_was_expected(path: Path, capsys):
    """Issue 2: a syntax error's help says what was expected, in words."""
    _, _, err = _run(capsys, "lint", str(path))
    assert re.search(r"^\s*help: .*expected", err, re.M), err


def test_misspelt_name_gets_did_you_mean(tmp_path: Path, capsys):
    spec = tmp_path / "typo.ivs"
    spec.write_text(
        "inputs speed in [0, 10], angle in [-1, 1]\n"
        "outputs left, right\n"
        "property p:\n"
        "    speeed <= 5 => left < right\n",
        encoding="utf-8",
    )
    code, _, err = _run(capsys, "lint", str(spec))
    assert code == ExitCode.BAD_INPUT
    assert f"{spec}:4:" in err
    assert re.search(r"did you mean .*speed", err), err


def test_huge_group_size_is_not_a_traceback(tmp_path: Path, capsys):
    """A size no network has is bad input at worst (exit 3), never an internal error."""
    spec = tmp_path / "huge.ivs"
    spec.write_text(
        "inputs x[99999999999] in [0, 1]\noutputs y[2]\nproperty p: x0 <= 0.5 => y0 < y1\n",
        encoding="utf-8",
    )
    code, _, err = _run(capsys, "lint", str(spec))
    assert "Traceback" not in err, err
    assert code in (ExitCode.OK, ExitCode.BAD_INPUT), err


@pytest.mark.parametrize("name", ["i13_empty_interval_let", "i46_division_by_zero"])
def test_bad_let_is_not_called_self_referential(name: str, capsys):
    """A `let` whose value is wrong (empty interval, 1/0) refers to nothing: no cycle to report."""
    path = HERE / "invalid" / f"{name}.ivs"
    _, _, err = _run(capsys, "lint", str(path))
    assert "in terms of itself" not in err, err
