"""Every diagnostic code: its rendered message, line:col, source line and caret."""

from __future__ import annotations

import pytest

from ivspec.errors import SpecError
from ivspec.lang import lower, open_spec, parse_spec

H = "inputs x[2] in [0, 1]\noutputs y[3]\n"

# (code, source, line, column, caret width, message)
CASES = [
    ("E103", H + "property p: x0 $ 1 => y0 > y1\n", 3, 16, 1, "unexpected character '$'"),
    ("E104", H + "property p: x0 = 1 => y0 > y1\n", 3, 16, 1, "unexpected '='"),
    ("E105", H + "property p: x0 in [0, 1] =>\n", 3, 28, 1, "unexpected end of file"),
    (
        "E106",
        H + 'property p "a {j+}": x0 in [0, 1] => y0 > y1\n',
        3,
        15,
        1,
        "bad template '{j+}' in a docstring",
    ),
    (
        "E108",
        H + "property p: x0 in [0, 1] => " + "(" * 150 + "y0" + ")" * 150 + " > y1\n",
        3,
        128,
        1,
        "the expression nests more than 100 levels deep",
    ),
    ("E201", H + "property p: x0 in [0, 1] => y0 > yy1\n", 3, 34, 3, "unknown name 'yy1'"),
    ("E202", H + "let x = 3\n", 3, 1, 9, "'x' is already defined"),
    (
        "E203",
        H + "property p: x0 in [0, 1] => y3 > y1\n",
        3,
        29,
        2,
        "unknown output 'y3' (outputs are y0..y2)",
    ),
    (
        "E204",
        "inputs x[2] in [0, 1], x1 in [0, 1]\noutputs y[3]\n",
        1,
        24,
        12,
        "groups 'x' and 'x1' make 'x1' ambiguous",
    ),
    (
        "E205",
        H + "for j in 0..2:\n    property p{j}: x0 in [0, 1] => y{j + 1} > y0\n",
        4,
        36,
        8,
        "unknown output 'y3' when j = 2 (outputs are y0..y2)",
    ),
    (
        "E206",
        H + "property p: x0 in [0, 1] => y0 > y1\nproperty p: x0 in [0, 1] => y0 > y2\n",
        4,
        10,
        1,
        "property 'p' is defined twice",
    ),
    ("E301", H + "property p: x0 in [1, 0] => y0 > y1\n", 3, 19, 6, "the interval [1, 0] is empty"),
    (
        "E302",
        H + "let D = [0, 1]\nproperty p: x0 in D => y0 < D\n",
        4,
        29,
        1,
        "an interval where a number belongs",
    ),
    (
        "E303",
        H + "property p: x0 in 3 => y0 > y1\n",
        3,
        19,
        1,
        "expected an interval [a, b], found a number",
    ),
    (
        "E304",
        H + "property p: x0 in [0, 1] => y0 > [y1, y2]\n",
        3,
        29,
        13,
        "a bare list is only allowed as 'y0 < [L]' or '[L] < y0'",
    ),
    (
        "E305",
        H + "property p: y0 in [0, 1] => y1 > y2\n",
        3,
        13,
        2,
        "outputs cannot appear in the precondition",
    ),
    (
        "E306",
        H + "property p: x0 + x1 <= 1 => y1 > y2\n",
        3,
        13,
        7,
        "a precondition bounds elements one at a time",
    ),
    (
        "E307",
        H + "property p: x0 in [0, 1] => y0 == y1\n",
        3,
        29,
        8,
        "'==' between outputs has measure zero",
    ),
    (
        "E308",
        H + "property p: x0 in [0, 1] => y0*y1 > 0\n",
        3,
        29,
        5,
        "a product of two elements is not linear",
    ),
    (
        "E309",
        "inputs x[2]\noutputs y[3]\nproperty p: x0 in [0, 1] => y0 > y1\n",
        3,
        10,
        1,
        "x1 is unbounded in property 'p'",
    ),
    ("E310", H + "property p: x0 >= 2 => y0 > y1\n", 3, 10, 1, "property 'p' has no box left"),
    (
        "E312",
        "inputs x[2] in [0, 1]\noutputs y[0]\n",
        2,
        11,
        1,
        "a group size must be a positive integer, not 0",
    ),
    (
        "E313",
        H + "property p: x0 in [0, 1] => argmax < y1\n",
        3,
        29,
        11,
        "argmax is compared with one output: 'argmax == y3', 'argmax != y3'",
    ),
    (
        "E314",
        H + "property p: " + " and ".join(["(x0 <= 0.1 or x1 >= 0.9)"] * 13) + " => y0 > y1\n",
        3,
        13,
        372,
        "the precondition makes more than 4096 boxes",
    ),
    ("E315", "inputs x[2] -> [0, 1]\noutputs y[3]\n", 1, 16, 6, "'x' is scaled but has no domain"),
    (
        "E316",
        H + "property p: x0 in [0, 1] => 0 <= y0 >= 1\n",
        3,
        29,
        12,
        "a chained comparison must run one way, like 'a <= x <= b'",
    ),
    (
        "E317",
        H + "property p: x0 in [0, 1] => y0 < [y2..y1]\n",
        3,
        35,
        6,
        "the range runs backwards",
    ),
    ("E318", H + "let A = x0\n", 3, 9, 2, "'A' is not a constant"),
    (
        "E319",
        H + "property p: x0 in [0, 1] => y0\n",
        3,
        29,
        2,
        "expected a condition on outputs, like 'y0 < y1'",
    ),
    (
        "E320",
        H + "property p: x0 in [0, 1] => y0 < [y0 except y0]\n",
        3,
        34,
        14,
        "the list is empty",
    ),
    (
        "E321",
        "inputs x[5000000] in [0, 1]\noutputs y[3]\n",
        1,
        10,
        7,
        "the inputs would have 5,000,000 elements, more than the 1,000,000 allowed",
    ),
    (
        "E322",
        H + "property p: x0 <= 1e999 => y0 > y1\n",
        3,
        19,
        5,
        "the number is too large (it is not finite)",
    ),
    (
        "W301",
        H + "property p: x0 in [0.5, 2] => y0 > y1\n",
        3,
        13,
        14,
        "the bound on x0 reaches outside its domain [0, 1] and is clipped",
    ),
    (
        "W302",
        H + "property p: x0 <= 0.5 or x0 >= 2 => y0 > y1\n",
        3,
        13,
        20,
        "a box of property 'p' is empty and is dropped",
    ),
    (
        "W303",
        H + "for j in 3..1:\n    property p{j}: x0 in [0, 1] => y0 > y1\n",
        3,
        10,
        4,
        "the family over j in 3..1 makes no property",
    ),
    (
        "W304",
        H + "property p: x0 in [0, 1] => y0 < [y1 except y2]\n",
        3,
        45,
        2,
        "an excepted element is not in the list",
    ),
    (
        "W305",
        H + "property p: x0 in [0, 1] => y0 - y0 > 1\n",
        3,
        29,
        11,
        "the comparison is always false (its outputs cancel)",
    ),
]


def _diagnostics(source: str):
    try:
        spec = parse_spec(source)
    except SpecError as exc:
        return exc.diagnostics, exc.render()
    return spec.warnings, "\n".join(w.render(source) for w in spec.warnings)


@pytest.mark.parametrize(("code", "source", "line", "col", "width", "message"), CASES,
                         ids=[c[0] for c in CASES])  # fmt: skip
def test_code_is_rendered(code, source, line, col, width, message):
    diagnostics, rendered = _diagnostics(source)
    assert code in [d.code for d in diagnostics]
    severity = "warning" if code.startswith("W") else "error"
    src_line = source.splitlines()[line - 1]
    expected = "\n".join([
        f"<string>:{line}:{col}: {severity}[{code}]: {message}",
        f"  {line} | {src_line}",
        f"  {' ' * len(str(line))} | {' ' * (col - 1)}{'^' * width}",
    ])  # fmt: skip
    assert expected in rendered


def test_every_code_is_documented_and_tested():
    from tests.lang.helpers import DOCS

    text = DOCS.read_text(encoding="utf-8")
    documented = set(__import__("re").findall(r"^\| ([EW]\d{3}) \|", text, __import__("re").M))
    tested = {c[0] for c in CASES} | {"E101", "E102", "E311"}
    assert documented == tested


def test_errors_are_all_reported_at_once():
    source = H + "property p: x0 in [1, 0] => y9 > y1\nproperty q: x0 in [0, 1] => yy > y1\n"
    with pytest.raises(SpecError) as info:
        parse_spec(source)
    assert [(d.code, d.span.line) for d in info.value.diagnostics] == [
        ("E301", 3),
        ("E203", 3),
        ("E201", 4),
    ]


def test_syntax_errors_are_all_reported_at_once():
    source = H + (
        "property p: x0 = 1 => y0 > y1\nproperty q: x0 in [0, 1] => y0 >\nproperty r: x1 $\n"
    )
    with pytest.raises(SpecError) as info:
        parse_spec(source)
    assert [(d.code, d.span.line) for d in info.value.diagnostics] == [
        ("E104", 3),
        ("E105", 4),
        ("E103", 5),
    ]


def test_e101_missing_file(tmp_path):
    path = tmp_path / "nope.ivs"
    with pytest.raises(SpecError) as info:
        open_spec(path)
    assert info.value.render().startswith(f"{path}:1:1: error[E101]: no such file: {path}")
    with pytest.raises(SpecError) as info:  # a path given as a str, too
        open_spec(str(path))
    assert info.value.diagnostics[0].code == "E101"


def test_e102_not_utf8(tmp_path):
    path = tmp_path / "latin1.ivs"
    path.write_bytes(b"inputs x[2] in [0, 1]\n# caf\xe9\n")
    with pytest.raises(SpecError) as info:
        open_spec(path)
    assert info.value.render() == (
        f"{path}:2:6: error[E102]: {path} is not UTF-8 text (byte 0xe9)\n"
        "  help: save the file as UTF-8"
    )


def test_e311_sizes_do_not_match():
    spec = parse_spec(H)
    with pytest.raises(SpecError) as info:
        lower(spec, n_inputs=3)
    assert info.value.render() == (
        "<string>:1:8: error[E311]: the spec declares 2 inputs (x0..x1) but the network has 3\n"
        "  1 | inputs x[2] in [0, 1]\n"
        "    |        ^^^^^^^^^^^^^^\n"
        "  help: declare 3 inputs in the order the network takes them"
    )
    with pytest.raises(SpecError) as info:
        lower(spec, n_outputs=12)
    assert "declares 3 outputs (y0..y2) but the network has 12" in info.value.render()
    assert len(lower(spec, 2, 3)) == 0


def test_e311_for_a_problem_built_in_code():
    (problem,) = lower(parse_spec(H + "property p: x0 in [0, 1] => y0 < y1\n"))
    problem.check_fits(2, 3)
    with pytest.raises(SpecError) as info:
        problem.check_fits(2, 4)
    (d,) = info.value.diagnostics  # the one size check: the engine runs it on every Problem
    assert d.code == "E311" and d.span == problem.source
    assert d.message == "property 'p' declares 3 outputs (y0, y1, y2) but the network has 4"
