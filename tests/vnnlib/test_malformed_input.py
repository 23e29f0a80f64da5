"""Any text given as VNN-LIB ends in a result or a clean V-error: nesting,
width, numbers, odd characters, and random s-expressions through ``ivspec lint``."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ivspec.cli import main
from ivspec.errors import SpecError
from ivspec.lang.vnnlib import MAX_DEPTH, MAX_NUMBER_CHARS, parse_vnnlib

DECL = "(declare-const X_0 Real)\n(declare-const Y_0 Real)\n(declare-const Y_1 Real)\n"
BOX = "(assert (>= X_0 0))\n(assert (<= X_0 1))\n"


def error(text: str):
    with pytest.raises(SpecError) as info:
        parse_vnnlib(text, "f.vnnlib")
    (diag,) = info.value.diagnostics
    return diag


def nested(op: str, depth: int, leaf: str) -> str:
    return f"({op} " * depth + leaf + ")" * depth


@pytest.mark.parametrize(
    "body",
    [
        f"(assert {nested('and', 5000, '(<= Y_0 0)')})",
        f"(assert {nested('or', 5000, '(<= Y_0 0)')})",
        f"(assert {nested('not', 5000, '(<= Y_0 0)')})",
        f"(assert (<= {nested('+', 5000, 'Y_0')} 0))",
        f"(assert (and (<= X_0 1) {nested('or', 3000, '(>= X_0 0)')}))",
        "(" * 100_000,
    ],
)
def test_deep_nesting_is_a_clean_error_at_the_parenthesis(body):
    diag = error(DECL + BOX + body)
    assert diag.code == "V010" and f"deeper than {MAX_DEPTH}" in diag.message
    depth, col = 0, None
    for i, ch in enumerate(body):
        depth += {"(": 1, ")": -1}.get(ch, 0)
        if depth > MAX_DEPTH:
            col = i + 1  # the first parenthesis past the limit
            break
    assert (diag.span.line, diag.span.column) == (6, col)


def test_nesting_up_to_the_limit_works():
    # (assert ...) and the comparison take two levels; and/or alternate below them
    depth = MAX_DEPTH - 2
    body = "".join(f"({'and' if k % 2 else 'or'} (<= Y_1 {k}) " for k in range(depth))
    text = DECL + BOX + f"(assert {body}(<= Y_0 0)" + ")" * depth + ")"
    (problem,) = parse_vnnlib(text, "f.vnnlib")
    assert problem.cases[0].consts.shape[0] == depth + 1
    with pytest.raises(SpecError, match="deeper than"):
        parse_vnnlib(DECL + BOX + f"(assert (not {body}(<= Y_0 0)" + ")" * depth + "))", "f.vnnlib")


def test_wide_sums_and_disjunctions_are_fast():
    start = time.perf_counter()
    n = 10_000
    text = DECL + BOX + "(assert (<= (+ " + " ".join(["(* 0.5 Y_0)", "Y_1"] * n) + ") 1))"
    (case,) = parse_vnnlib(text, "f.vnnlib")[0].cases
    assert case.coeffs.tolist() == [[n / 2, float(n)]]  # safe: sum - 1 > 0
    clauses = " ".join(f"(and (>= X_0 {i}) (<= X_0 {i + 0.5}) (<= Y_0 Y_1))" for i in range(500))
    (case,) = parse_vnnlib(DECL + f"(assert (or {clauses}))", "f.vnnlib")[0].cases
    assert case.lo.shape == (500, 1)
    inputs = "".join(f"(declare-const X_{i} Real)" for i in range(3000))
    bounds = "".join(f"(assert (>= X_{i} -1))(assert (<= X_{i} 1))" for i in range(3000))
    (problem,) = parse_vnnlib(
        inputs + "(declare-const Y_0 Real)" + bounds + "(assert (<= Y_0 0))", "f.vnnlib"
    )
    assert problem.n_inputs == 3000
    assert time.perf_counter() - start < 20  # about 1 s here; quadratic work would not pass


@pytest.mark.parametrize(
    "number,words",
    [
        ("1e999", "out of range (above the largest float64)"),
        ("-1.5E+400", "out of range (above the largest float64)"),
        ("2e-999", "out of range (below the smallest nonzero float64)"),
        ("1e-99999999999", "out of range (below the smallest nonzero float64)"),
        ("7e1000000000000", "out of range (above the largest float64)"),
        ("9" * 400, "out of range (above the largest float64)"),
        ("1" * (MAX_NUMBER_CHARS + 1), f"(at most {MAX_NUMBER_CHARS})"),
        ("nan", "'nan' is not a finite number"),
        ("-Infinity", "'-Infinity' is not a finite number"),
        ("+inf", "'+inf' is not a finite number"),
        ("1.2.3", "malformed number '1.2.3'"),
        ("0x10", "malformed number '0x10'"),
        ("1_000", "malformed number '1_000'"),
    ],
)
def test_numbers_out_of_range_or_malformed(number, words):
    diag = error(DECL + BOX + f"(assert (<= Y_0 {number}))")
    assert diag.code == "V009" and words in diag.message
    assert (diag.span.line, diag.span.column) == (6, 17)


def test_numbers_at_the_edges_of_float64_are_read():
    for text in ("1.7976931348623157e308", "4.9e-324", "0e99999999999", "-0.0", ".5", "5."):
        parse_vnnlib(DECL + BOX + f"(assert (<= Y_0 {text}))", "f.vnnlib")


@pytest.mark.parametrize(
    "text,name",
    [
        ("(assert (<= Y_0 １))", "U+FF11 FULLWIDTH DIGIT ONE"),
        ("(assert (<= Y_0 ٣))", "U+0663 ARABIC-INDIC DIGIT THREE"),
        ("(assert (<= Y_0 1٣))", "U+0663 ARABIC-INDIC DIGIT THREE"),
        ("(assert (<= Y_٠ 1))", "U+0660 ARABIC-INDIC DIGIT ZERO"),
        ("(assert (<=\u200bY_0 1))", "U+200B ZERO WIDTH SPACE"),
        ("(assert (<= Y_0\u00a01))", "U+00A0 NO-BREAK SPACE"),
        ("(assert (≤ Y_0 1))", "U+2264 LESS-THAN OR EQUAL TO"),
        ("(assert (<= Y_0 1))\x00", "U+0000 a control character"),
        ("(assert (<= Y_0 1\x1b))", "U+001B a control character"),
    ],
)
def test_odd_characters_are_named_by_code_point(text, name):
    diag = error(DECL + BOX + text)
    assert diag.code == "V008" and diag.message == f"unexpected character {name}"
    assert diag.span.line == 6
    col = next(i for i, ch in enumerate(text) if ord(ch) > 126 or ord(ch) < 32) + 1
    assert diag.span.column == col


def test_odd_characters_in_comments_and_strings_are_fine():
    text = (
        "; ≤ ✓ \u200b \x00\n" + DECL + BOX + '(set-info :source "a ( \u00e9 "" b")\n'
        "(set-info :note |x ) y|)\n(assert (<= Y_0 1)) ; １"
    )
    assert parse_vnnlib(text, "f.vnnlib")[0].doc == "≤ ✓ \u200b \x00"


@pytest.mark.parametrize(
    "text,code",
    [
        ("", "V005"),
        ("   \n\t", "V005"),
        ("(", "V001"),
        (")", "V001"),
        ("()", "V001"),
        ("(())", "V001"),
        ("(assert", "V001"),
        ("x", "V001"),
        ('(set-info "abc', "V001"),
        ("(set-info |abc", "V001"),
        ("(declare-const X_0)", "V001"),
        ("(declare-const X_0 (_ BitVec 8))", "V001"),
        ("(declare-const X_0 Int)", "V004"),
        ("(declare-const X_01 Real)", "V003"),
        ("(declare-const X_1234567890 Real)", "V003"),
        ("(declare-const |X_0| Real)", "V003"),
        (DECL + "(assert 1)", "V001"),
        (DECL + "(assert ())", "V001"),
        (DECL + "(assert X_0)", "V001"),
        (DECL + "(assert (<= X_0))", "V001"),
        (DECL + "(assert (and))", "V001"),
        (DECL + "(assert (<= (/ Y_0 0) 1))", "V004"),
        (DECL + BOX + "(assert (<= (* 1e300 1e300 Y_0) 1))", "V009"),
        (DECL + "(assert (<= X_0 (* 1e300 1e300)))(assert (>= X_0 0))(assert (<= Y_0 0))", "V009"),
        (DECL + BOX + "(assert (distinct Y_0 Y_1))", "V004"),
        (DECL + "(check-sat)", "V007"),
        (DECL + "(assert (<= X_0 1))(assert (<= Y_0 0))", "V006"),
    ],
)
def test_malformed_files_are_clean_errors(text, code):
    assert error(text).code == code


def lint(data: bytes, capsys) -> tuple[int, str]:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "fuzz.vnnlib"
        path.write_bytes(data)
        capsys.readouterr()
        code = int(main(["lint", str(path)]))
    return code, capsys.readouterr().err


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\x00",
        b"\xff\xfe\x00(",
        b"(assert \xe9)",
        "(assert (<= Y_0 １))".encode(),
        b"(" * 10_000,
        b")" * 10,
        b"1e999",
        (DECL + BOX + "(assert (<= Y_0 1e999))").encode(),
    ],
)
def test_lint_of_odd_bytes_is_a_clean_error(data, capsys):
    code, err = lint(data, capsys)
    assert code == 3 and "Traceback" not in err and "error[" in err


def test_a_byte_order_mark_is_skipped(capsys):
    text = DECL + BOX + "(assert (<= Y_0 1))"
    assert lint(b"\xef\xbb\xbf" + text.encode(), capsys)[0] == 0
    (problem,) = parse_vnnlib("\ufeff" + text, "f.vnnlib")
    with pytest.raises(SpecError, match="U\\+FEFF"):
        parse_vnnlib(text + "\ufeff", "f.vnnlib")
    assert problem.n_inputs == 1


TOKENS = [
    "assert",
    "declare-const",
    "and",
    "or",
    "not",
    "<=",
    ">=",
    "<",
    ">",
    "=",
    "+",
    "-",
    "*",
    "/",
    "X_0",
    "X_1",
    "Y_0",
    "Y_1",
    "X_7",
    "Real",
    "Int",
    "true",
    "false",
    "0",
    "1",
    "-0.5",
    "2.5e-3",
    "1e999",
    "1e-999",
    "nan",
    "inf",
    "check-sat",
    "set-info",
    ":k",
    "|q (x)|",
    '"s"',
    "１",
    "\u200b",
    "\x00",
    ";c\n",
    "((",
    "))",
    "0.1",
    "1e308",
]
SEXP = st.recursive(st.sampled_from(TOKENS), lambda kids: st.lists(kids, max_size=5), max_leaves=25)


def _applied(heads, kids, max_size):
    return st.tuples(st.sampled_from(heads), st.lists(kids, max_size=max_size)).map(
        lambda t: [t[0], *t[1]]
    )


# mostly well-formed asserts over X_0, X_1, Y_0, Y_1, so that lowering is reached too
TERM = st.recursive(
    st.sampled_from(
        [
            "X_0",
            "X_1",
            "Y_0",
            "Y_1",
            "0",
            "1",
            "-0.5",
            "0.1",
            "2.5e-3",
            "1e308",
            "1e999",
            "nan",
            "Z",
        ]
    ),
    lambda kids: _applied(["+", "-", "*", "/"], kids, 3),
    max_leaves=6,
)
COMPARISON = _applied(["<=", ">=", "<", ">", "=", "distinct"], TERM, 3)
FORMULA = st.recursive(
    st.one_of(COMPARISON, st.sampled_from(["true", "false"])),
    lambda kids: _applied(["and", "or", "not"], kids, 4),
    max_leaves=12,
)
BOUNDS = st.lists(
    st.sampled_from(
        [
            "(assert (>= X_0 0))",
            "(assert (<= X_0 1))",
            "(assert (> X_0 0.5))",
            "(assert (< X_0 0.5))",
            "(assert (= X_1 0.1))",
            "(assert (<= X_1 1e-3))",
            "(assert (>= X_1 -1))",
        ]
    ),
    max_size=5,
)
FORM = st.one_of(FORMULA.map(lambda f: ["assert", f]), FORMULA.map(lambda f: ["assert", f]), SEXP)


def render(sexp) -> str:
    return "(" + " ".join(render(k) for k in sexp) + ")" if isinstance(sexp, list) else sexp


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    forms=st.lists(FORM, max_size=4),
    bounds=BOUNDS,
    declare=st.sampled_from([True, True, True, False]),
    noise=st.one_of(st.just(b""), st.binary(max_size=4)),
)
def test_random_s_expressions_lint_cleanly(forms, bounds, declare, noise, capsys):
    text = (
        (DECL + "(declare-const X_1 Real)\n" if declare else "")
        + "".join(bounds)
        + "\n".join(render(f) for f in forms)
    )
    code, err = lint(text.encode("utf-8") + noise, capsys)
    assert code in (0, 3) and "Traceback" not in err
    assert code == 0 or "error[" in err


def test_every_v_code_is_documented_and_tested():
    import re as _re

    root = Path(__file__).resolve().parents[2]
    source = (root / "ivspec" / "lang" / "vnnlib.py").read_text()
    raised = set(_re.findall(r'"(V\d{3})"', source))
    table = set(
        _re.findall(r"^\| (V\d{3}) \|", (root / "docs" / "vnnlib.md").read_text(), _re.MULTILINE)
    )
    tests = "".join(p.read_text() for p in Path(__file__).parent.glob("test_*.py"))
    assert raised == table
    assert [code for code in sorted(raised) if f'"{code}"' not in tests] == []
