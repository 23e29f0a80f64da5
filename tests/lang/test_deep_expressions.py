"""Long chains simply work; deep nesting is a clean E108 naming the limit, never a crash."""

from __future__ import annotations

import pytest

from ivspec.cli import main
from ivspec.errors import SpecError
from ivspec.lang import lower, parse_spec
from ivspec.lang.format import format_spec
from ivspec.lang.parser import MAX_NESTING, parse_ast

H = "inputs x[4] in [0, 1]\noutputs y[4]\n"
N = 2000  # thousands of terms: well within realistic sizes


def _prop(pre: str, post: str) -> str:
    return H + f"property p: {pre} => {post}\n"


CHAINS = {
    "sum": _prop("x0 in [0, 1]", " + ".join(f"{i % 7}*y{i % 4}" for i in range(N)) + " > 0"),
    "difference": _prop("x0 in [0, 1]", "y0 - " + " - ".join(f"y{i % 4}" for i in range(N))
                        + " < 1"),
    "and": _prop("x0 in [0, 1]", " and ".join(f"y{i % 4} > {-i}" for i in range(N))),
    "or": _prop("x0 in [0, 1]", " or ".join(f"y{i % 4} > {i}" for i in range(N))),
    "pre_and": _prop(" and ".join(f"x{i % 4} <= {1 + i}" for i in range(N)), "y0 > y1"),
    "pre_or": _prop(" or ".join(f"x0 in [0, {1 / (i + 1)}]" for i in range(2000)), "y0 > y1"),
    "let": H + "let K = " + " + ".join("1" for _ in range(N)) + "\n"
           "property p: x0 in [0, 1] => y0 < K\n",
}  # fmt: skip


@pytest.mark.parametrize("name", CHAINS)
def test_long_chains_check_lower_and_format(name):
    text = CHAINS[name]
    spec = parse_spec(text)
    (problem,) = lower(spec)
    assert problem.cases
    tree = parse_ast(text)
    assert parse_ast(format_spec(tree, text)) == tree


def test_a_long_sum_folds_to_one_atom():
    text = _prop("x0 in [0, 1]", " + ".join(["y1"] * N) + " - " + " - ".join(["y0"] * N) + " > 0")
    (case,) = lower(parse_spec(text))[0].cases
    assert case.coeffs.tolist() == [[-float(N), float(N), 0.0, 0.0]]


NESTED = {
    "parentheses": _prop("x0 in [0, 1]", "(" * 300 + "y0" + ")" * 300 + " > 0"),
    "nested_sums": _prop("x0 in [0, 1]", "y0 + (" * 300 + "y1" + ")" * 300 + " > 0"),
    "not": _prop("x0 in [0, 1]", "not " * 300 + "y0 > 0"),
    "signs": _prop("x0 in [0, 1]", "-" * 300 + "y0 > 0"),
    "products": _prop("x0 in [0, 1]", "*".join(["2"] * 300) + "*y0 > 0"),
    "lists": _prop("x0 in [0, 1]", "y0 < " + "[" * 300 + "y1" + "]" * 300),
    "pre": _prop("(" * 300 + "x0 in [0, 1]" + ")" * 300, "y0 > 0"),
    "let": H + "let K = " + "(" * 5000 + "1" + ")" * 5000 + "\n",
    "size": "inputs x[" + "(" * 300 + "2" + ")" * 300 + "]\n",
}  # fmt: skip


@pytest.mark.parametrize("name", NESTED)
def test_deep_nesting_is_a_clean_error_naming_the_limit(name):
    with pytest.raises(SpecError) as info:
        parse_spec(NESTED[name])
    (d,) = info.value.diagnostics
    assert d.code == "E108" and f"{MAX_NESTING} levels" in d.message
    assert d.span is not None and d.span.line >= 1
    assert "^" in info.value.render()


def test_deep_nesting_in_a_docstring_template_is_e106():
    text = H + 'property p "{' + "(" * 300 + "1" + ")" * 300 + '}": x0 in [0, 1] => y0 > 0\n'
    with pytest.raises(SpecError) as info:
        parse_spec(text)
    assert [d.code for d in info.value.diagnostics] == ["E106"]


def test_nesting_up_to_the_limit_works_everywhere():
    depth = MAX_NESTING // 2 - 5  # a parenthesised sum is two levels of the tree
    post = "y0 + (" * depth + "y1" + ")" * depth + " > 0 and " + "not " * 40 + "y2 > 0"
    text = _prop("x0 in [0, 1]", post)
    tree = parse_ast(text)
    assert parse_ast(format_spec(tree, text)) == tree
    lower(parse_spec(text))


@pytest.mark.parametrize("name", ["parentheses", "not"])
def test_the_cli_exits_3_without_a_traceback(name, tmp_path, capsys):
    path = tmp_path / "deep.ivs"
    path.write_text(NESTED[name], encoding="utf-8")
    assert main(["lint", str(path)]) == 3
    assert main(["fmt", str(path)]) == 3
    err = capsys.readouterr().err
    assert "error[E108]" in err and "Traceback" not in err
