"""fmt and the parser agree: parse(fmt(t)) == t for random trees, and fmt is idempotent."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ivspec.lang import ast
from ivspec.lang.format import format_spec
from ivspec.lang.parser import parse_ast, share_domains

_PIECE = st.text("abcxyz_", min_size=1, max_size=3).map(lambda s: s.replace("__", "_a"))
_TAIL = st.text("abcxyz_019", min_size=0, max_size=2)
NAMES = st.builds(lambda a, b: a + b, _PIECE, _TAIL)
NUMS = st.one_of(
    st.integers(0, 10**6),
    st.floats(0, 1e9, allow_nan=False, allow_infinity=False),
).map(ast.Num)


def _merge(parts: list) -> tuple:
    out: list = []
    for p in parts:
        if isinstance(p, str) and out and isinstance(out[-1], str):
            out[-1] += p
        elif not (isinstance(p, str) and not p):
            out.append(p)
    return tuple(out)


def _names(arith) -> st.SearchStrategy[ast.Name]:
    rest = st.lists(st.one_of(arith, NAMES), max_size=3)
    return st.builds(lambda head, tail: ast.Name(_merge([head, *tail])), NAMES, rest)


def _plain_names() -> st.SearchStrategy[ast.Name]:
    return NAMES.map(lambda n: ast.Name((n,)))


def _trees(templates: bool):
    """Expressions (no top-level range) and range-or-expression items."""

    def extend(children):
        arith = children
        items = st.lists(st.one_of(arith, st.builds(ast.Range, arith, arith)), min_size=1,
                         max_size=3).map(tuple)  # fmt: skip
        excepts = st.one_of(st.just(()), items)
        index = st.one_of(st.none(), arith, st.builds(ast.Range, arith, arith))
        name = _names(arith) if templates else _plain_names()
        return st.one_of(
            st.builds(ast.Ref, name, index),
            st.builds(ast.BinOp, st.sampled_from("*/"), arith, arith),
            st.builds(
                lambda terms, ops: ast.Sum(tuple(terms), tuple(ops[: len(terms) - 1])),
                st.lists(arith, min_size=2, max_size=4),
                st.lists(st.sampled_from("+-"), min_size=3, max_size=3),
            ),
            st.builds(ast.Neg, arith),
            *([st.builds(ast.Brace, arith)] if templates else []),
            st.builds(ast.ListExpr, items, excepts),
            st.builds(ast.Quant, st.sampled_from(["any", "all"]), items, excepts),
            st.builds(
                ast.Decision, st.sampled_from(["argmax", "argmin"]), st.one_of(st.just(()), items)
            ),  # fmt: skip
            st.builds(
                ast.Compare,
                st.lists(arith, min_size=2, max_size=2).map(tuple),
                st.sampled_from(["<", "<=", ">", ">=", "==", "!="]).map(lambda o: (o,)),
            ),
            st.builds(
                lambda a, b, c, o1, o2: ast.Compare((a, b, c), (o1, o2)),
                arith,
                arith,
                arith,
                st.sampled_from(["<", "<="]),
                st.sampled_from([">", ">="]),
            ),
            st.builds(ast.Member, items, arith, st.booleans()),
            st.builds(ast.And, st.lists(arith, min_size=2, max_size=3).map(tuple)),
            st.builds(ast.Or, st.lists(arith, min_size=2, max_size=3).map(tuple)),
            st.builds(ast.Not, arith),
        )

    leaves = st.one_of(NUMS, _plain_names().map(ast.Ref), st.builds(ast.Decision,
                       st.sampled_from(["argmax", "argmin"])))  # fmt: skip
    return st.recursive(leaves, extend, max_leaves=8)


EXPRS = _trees(templates=True)
DOC_EXPRS = _trees(templates=False)
DOC_TEXT = st.text(st.sampled_from(list('ab {}"\\\n\tz.')), min_size=1, max_size=6)
DOCS = st.lists(st.one_of(DOC_TEXT, DOC_EXPRS), min_size=1, max_size=3).map(
    lambda parts: ast.Doc(_merge(parts))
)
GROUPS = st.builds(
    ast.GroupDecl, NAMES, st.one_of(st.none(), EXPRS), st.one_of(st.none(), EXPRS),
    st.one_of(st.none(), EXPRS),
)  # fmt: skip
PROPERTIES = st.builds(
    ast.Property, _names(EXPRS), EXPRS, EXPRS, st.one_of(st.none(), DOCS), st.booleans()
)
FAMILIES = st.recursive(
    PROPERTIES,
    lambda body: st.builds(ast.Family, NAMES, st.builds(ast.Range, EXPRS, EXPRS), body),
    max_leaves=3,
)
# A trailing domain belongs to the groups before it that have none: the tree the parser makes.
DECLARED = st.lists(GROUPS, min_size=1, max_size=3).map(share_domains)
STATEMENTS = st.one_of(
    st.builds(ast.Inputs, DECLARED),
    st.builds(ast.Outputs, DECLARED),
    st.builds(ast.Let, NAMES, EXPRS),
    FAMILIES,
)
FILES = st.lists(STATEMENTS, max_size=4).map(lambda s: ast.SpecFile(tuple(s)))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(FILES)
def test_parse_of_fmt_is_the_tree(tree):
    text = format_spec(tree)
    parsed = parse_ast(text)
    assert parsed == tree, text
    assert format_spec(parsed, text) == text


COMMENTED = st.lists(
    st.tuples(STATEMENTS, st.sampled_from(["", "  # trailing", "\n# own line", "\n\n"])),
    max_size=4,
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(COMMENTED)
def test_fmt_is_idempotent_with_comments(items):
    text = "".join(format_spec(ast.SpecFile((s,))).rstrip("\n") + extra + "\n"
                   for s, extra in items)  # fmt: skip
    first = format_spec(parse_ast(text), text)
    assert parse_ast(first) == parse_ast(text)
    assert format_spec(parse_ast(first), first) == first
    assert first.count("#") == text.count("#")  # every comment kept (docs hold no #)
