"""One test per grammar production: text -> the AST it must give."""

from __future__ import annotations

import pytest

from ivspec.errors import Span, SpecError
from ivspec.lang import ast
from ivspec.lang.parser import _parser, grammar_text, parse_ast, parse_expr

H = "inputs x[9] in [0, 1]\noutputs y[12]\n"


def R(name: str, index=None) -> ast.Ref:
    return ast.Ref(ast.Name((name,)), index)


def N(v) -> ast.Num:
    return ast.Num(v)


def post(text: str) -> ast.Expr:
    spec = parse_ast(H + "property p: x0 in [0, 1] => " + text + "\n")
    return spec.statements[-1].post


def pre(text: str) -> ast.Expr:
    return parse_ast(H + "property p: " + text + " => y0 > y1\n").statements[-1].pre


POST = [
    ("lt", "y0 < y1", ast.Compare((R("y0"), R("y1")), ("<",))),
    ("le", "y0 <= y1", ast.Compare((R("y0"), R("y1")), ("<=",))),
    ("le_unicode", "y0 ≤ y1", ast.Compare((R("y0"), R("y1")), ("<=",))),
    ("gt", "y0 > y1", ast.Compare((R("y0"), R("y1")), (">",))),
    ("ge", "y0 >= y1", ast.Compare((R("y0"), R("y1")), (">=",))),
    ("ge_unicode", "y0 ≥ y1", ast.Compare((R("y0"), R("y1")), (">=",))),
    ("eq", "argmax == y1", ast.Compare((ast.Decision("argmax"), R("y1")), ("==",))),
    ("ne", "argmax != y1", ast.Compare((ast.Decision("argmax"), R("y1")), ("!=",))),
    ("ne_unicode", "argmin ≠ y1", ast.Compare((ast.Decision("argmin"), R("y1")), ("!=",))),
    ("chain", "0 <= y0 < 1", ast.Compare((N(0), R("y0"), N(1)), ("<=", "<"))),
    ("member", "y0 in [0, 1]", ast.Member((R("y0"),), ast.ListExpr((N(0), N(1))))),
    ("member_unicode", "y0 ∈ [0, 1]", ast.Member((R("y0"),), ast.ListExpr((N(0), N(1))))),
    ("not_member", "y0 not in [0, 1]", ast.Member((R("y0"),), ast.ListExpr((N(0), N(1))), True)),
    ("not_member_unicode", "y0 ∉ [0, 1]", ast.Member((R("y0"),), ast.ListExpr((N(0), N(1))), True)),
    (
        "seq",
        "y0, y1..y2 in [0, 1]",
        ast.Member((R("y0"), ast.Range(R("y1"), R("y2"))), ast.ListExpr((N(0), N(1)))),
    ),
    (
        "and",
        "y0 > 0 and y1 > 0",
        ast.And((ast.Compare((R("y0"), N(0)), (">",)), ast.Compare((R("y1"), N(0)), (">",)))),
    ),
    (
        "and_unicode",
        "y0 > 0 ∧ y1 > 0",
        ast.And((ast.Compare((R("y0"), N(0)), (">",)), ast.Compare((R("y1"), N(0)), (">",)))),
    ),
    (
        "and_chain",
        "y0 > 0 and y1 > 0 and y2 > 0",
        ast.And(tuple(ast.Compare((R(f"y{i}"), N(0)), (">",)) for i in range(3))),
    ),
    (
        "or",
        "y0 > 0 or y1 > 0",
        ast.Or((ast.Compare((R("y0"), N(0)), (">",)), ast.Compare((R("y1"), N(0)), (">",)))),
    ),
    (
        "or_unicode",
        "y0 > 0 ∨ y1 > 0",
        ast.Or((ast.Compare((R("y0"), N(0)), (">",)), ast.Compare((R("y1"), N(0)), (">",)))),
    ),
    (
        "or_chain",
        "y0 > 0 or y1 > 0 ∨ y2 > 0",
        ast.Or(tuple(ast.Compare((R(f"y{i}"), N(0)), (">",)) for i in range(3))),
    ),
    ("not", "not y0 > 0", ast.Not(ast.Compare((R("y0"), N(0)), (">",)))),
    ("not_unicode", "¬(y0 > 0)", ast.Not(ast.Compare((R("y0"), N(0)), (">",)))),
    (
        "precedence",
        "y0 > 0 or y1 > 0 and not y2 > 0",
        ast.Or(
            (
                ast.Compare((R("y0"), N(0)), (">",)),
                ast.And(
                    (
                        ast.Compare((R("y1"), N(0)), (">",)),
                        ast.Not(ast.Compare((R("y2"), N(0)), (">",))),
                    )
                ),
            )
        ),
    ),
    (
        "paren",
        "(y0 > 0 or y1 > 0) and y2 > 0",
        ast.And(
            (
                ast.Or(
                    (ast.Compare((R("y0"), N(0)), (">",)), ast.Compare((R("y1"), N(0)), (">",)))
                ),
                ast.Compare((R("y2"), N(0)), (">",)),
            )
        ),
    ),
    (
        "paren_chain",
        "(y0 > 0 and y1 > 0) and y2 > 0",
        ast.And(
            (
                ast.And(
                    (ast.Compare((R("y0"), N(0)), (">",)), ast.Compare((R("y1"), N(0)), (">",)))
                ),
                ast.Compare((R("y2"), N(0)), (">",)),
            )
        ),
    ),
    (
        "add_sub",
        "y0 - y1 + 0.5 > 0",
        ast.Compare((ast.Sum((R("y0"), R("y1"), N(0.5)), ("-", "+")), N(0)), (">",)),
    ),
    (
        "paren_sum",
        "(y0 - y1) + y2 > 0",
        ast.Compare(
            (ast.Sum((ast.Sum((R("y0"), R("y1")), ("-",)), R("y2")), ("+",)), N(0)), (">",)
        ),
    ),
    (
        "mul_div",
        "2*y3/4 > 0",
        ast.Compare((ast.BinOp("/", ast.BinOp("*", N(2), R("y3")), N(4)), N(0)), (">",)),
    ),
    (
        "paren_arith",
        "2*(y3 - y4) > 0",
        ast.Compare((ast.BinOp("*", N(2), ast.Sum((R("y3"), R("y4")), ("-",))), N(0)), (">",)),
    ),
    ("neg_pos", "-y0 > +1", ast.Compare((ast.Neg(R("y0")), N(1)), (">",))),
    (
        "numbers",
        "y0 > 1.5e-3 + .5 + 2E2",
        ast.Compare((R("y0"), ast.Sum((N(0.0015), N(0.5), N(200.0)), ("+", "+"))), (">",)),
    ),
    (
        "list_any",
        "y0 < [y1..y11]",
        ast.Compare((R("y0"), ast.ListExpr((ast.Range(R("y1"), R("y11")),))), ("<",)),
    ),
    (
        "list_all",
        "[y1, y2] <= y0",
        ast.Compare((ast.ListExpr((R("y1"), R("y2"))), R("y0")), ("<=",)),
    ),
    (
        "except",
        "y0 < [y except y0, y1]",
        ast.Compare((R("y0"), ast.ListExpr((R("y"),), (R("y0"), R("y1")))), ("<",)),
    ),
    (
        "any",
        "any(y0, y1) > y2",
        ast.Compare((ast.Quant("any", (R("y0"), R("y1"))), R("y2")), (">",)),
    ),
    (
        "all",
        "all(y1..y3 except y2) < y0",
        ast.Compare(
            (ast.Quant("all", (ast.Range(R("y1"), R("y3")),), (R("y2"),)), R("y0")), ("<",)
        ),
    ),
    (
        "argmax_in",
        "argmax in [y1, y2]",
        ast.Member((ast.Decision("argmax"),), ast.ListExpr((R("y1"), R("y2")))),
    ),
    (
        "argmin_not_in",
        "argmin not in [y1]",
        ast.Member((ast.Decision("argmin"),), ast.ListExpr((R("y1"),)), True),
    ),
    (
        "argmax_of",
        "argmax(y0..y3) == y1",
        ast.Compare((ast.Decision("argmax", (ast.Range(R("y0"), R("y3")),)), R("y1")), ("==",)),
    ),
    ("index", "y[3] > y[{1}]", ast.Compare((R("y", N(3)), R("y", ast.Brace(N(1)))), (">",))),
    (
        "index_range",
        "y0 < [y[1..11]]",
        ast.Compare((R("y0"), ast.ListExpr((R("y", ast.Range(N(1), N(11))),))), ("<",)),
    ),
    ("whole_group", "y0 < [y]", ast.Compare((R("y0"), ast.ListExpr((R("y"),))), ("<",))),
]


@pytest.mark.parametrize(("text", "expected"), [c[1:] for c in POST], ids=[c[0] for c in POST])
def test_postcondition_productions(text, expected):
    assert post(text) == expected


def test_precondition_forms():
    assert pre("If x0 ∈ [1, 1] ∧ x1..x8 ∈ D") == ast.And(
        (
            ast.Member((R("x0"),), ast.ListExpr((N(1), N(1)))),
            ast.Member((ast.Range(R("x1"), R("x8")),), R("D")),
        )
    )
    assert pre("x0 == 1 and 0 <= x1 <= 1") == ast.And(
        (
            ast.Compare((R("x0"), N(1)), ("==",)),
            ast.Compare((N(0), R("x1"), N(1)), ("<=", "<=")),
        )
    )
    assert pre("x1, x2, x3 in D") == ast.Member((R("x1"), R("x2"), R("x3")), R("D"))


def test_if_keyword_is_kept():
    spec = parse_ast(H + "property p: If x0 in [0, 1] => y0 > y1\n"
                     "property q: if x0 in [0, 1] => y0 > y1\n"
                     "property r: x0 in [0, 1] ⇒ y0 > y1\n")  # fmt: skip
    assert [s.if_kw for s in spec.statements[2:]] == [True, True, False]


def test_declarations():
    spec = parse_ast(
        "inputs joint[6] in [-120, 120] -> [0, 1], speed\n"
        "outputs q[2] in D\nlet D = [0, 1]\nlet K = (1 + 2) * 3\n"
    )
    inputs, outputs, d, k = spec.statements
    assert inputs == ast.Inputs((
        ast.GroupDecl("joint", N(6), ast.ListExpr((ast.Neg(N(120)), N(120))),
                      ast.ListExpr((N(0), N(1)))),
        ast.GroupDecl("speed"),
    ))  # fmt: skip
    assert outputs == ast.Outputs((ast.GroupDecl("q", N(2), R("D")),))
    assert d == ast.Let("D", ast.ListExpr((N(0), N(1))))
    assert k == ast.Let("K", ast.BinOp("*", ast.Sum((N(1), N(2)), ("+",)), N(3)))


def test_property_with_doc_and_family_templates():
    spec = parse_ast(
        H + "for j in 0..5:\n  for k in 0..1:\n"
        '    property theta_{j}L_{k} "joint {j}, {{k}} \\"q\\"": '
        "x{j} in [1, 1] and x[{2*j+1}] in [0, 1] => y{2j} < [y except y{2*j}]\n"
    )
    fam = spec.statements[-1]
    assert isinstance(fam, ast.Family) and fam.var == "j"
    assert fam.domain == ast.Range(N(0), N(5))
    inner = fam.body
    assert isinstance(inner, ast.Family) and inner.var == "k"
    prop = inner.body
    j = R("j")
    assert prop.name == ast.Name(("theta_", j, "L_", R("k")))
    assert prop.doc == ast.Doc(("joint ", j, ', {k} "q"'))
    two_j = ast.BinOp("*", N(2), j)
    assert prop.pre == ast.And(
        (
            ast.Member((ast.Ref(ast.Name(("x", j))),), ast.ListExpr((N(1), N(1)))),
            ast.Member(
                (R("x", ast.Brace(ast.Sum((two_j, N(1)), ("+",)))),), ast.ListExpr((N(0), N(1)))
            ),
        )
    )
    assert prop.post == ast.Compare(
        (ast.Ref(ast.Name(("y", two_j))),
         ast.ListExpr((R("y"),), (ast.Ref(ast.Name(("y", two_j))),))), ("<",))  # fmt: skip


def test_comments_are_collected_and_ignored():
    spec = parse_ast("# head\ninputs x[2] in [0, 1]  # tail\noutputs y[2]\n# end")
    assert [c.text for c in spec.comments] == [" head", " tail", " end"]
    assert spec.comments[1].span == Span("<string>", 2, 24, 2, 29)
    assert len(spec.statements) == 2


def test_spans_point_at_the_source():
    spec = parse_ast(H + "property p:\n    x0 in [0, 1] => y10 > y1\n")
    prop = spec.statements[-1]
    assert prop.span.line == 3 and prop.span.end_line == 4
    left = prop.post.operands[0]
    assert left.span == Span("<string>", 4, 21, 4, 23)


def test_spans_are_ignored_by_equality():
    a = parse_ast(H + "property p: x0 in [0, 1] => y0 > y1\n")
    b = parse_ast(H + "\n\nproperty   p :\n x0 in [0,1]\n=>y0>y1")
    assert a.statements == b.statements
    assert a.statements[-1].span != b.statements[-1].span


def test_keywords_are_reserved_but_left_right_are_names():
    spec = parse_ast("inputs left, right\noutputs index, inside\n")
    assert [g.name for g in spec.statements[0].groups] == ["left", "right"]
    with pytest.raises(SpecError) as info:
        parse_ast("inputs any[2]\n")
    assert info.value.diagnostics[0].code == "E104"


def test_parse_expr_and_the_cached_parser():
    assert parse_expr("1 + 2*x") == ast.Sum((N(1), ast.BinOp("*", N(2), R("x"))), ("+",))
    assert _parser() is _parser()
    assert grammar_text().startswith("// ivspec property language, version 1")


def test_empty_file_parses():
    assert parse_ast("") == ast.SpecFile(())
    assert parse_ast("# only a comment\n").statements == ()
