"""Text -> :class:`~ivspec.spec.ast.SpecFile`: the lark parser and its error facade.

The grammar is ``grammar/ivspec.lark``; the parser is built once, lazily
(:func:`_parser`). Lark's exceptions become :class:`SpecError` diagnostics
(E103-E106) with the line, a caret and what was expected in words. After a
syntax error the parser skips to the next statement and goes on, so every
syntax error of a file is reported at once.
"""

from __future__ import annotations

import functools
import importlib.resources
import re
from pathlib import Path

from lark import Lark, Token, Transformer, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from ivspec.errors import Diagnostic, Span, SpecError, in_source_order
from ivspec.spec import ast


def grammar_text() -> str:
    """The grammar: packaged in the wheel as ``ivspec/grammar``, else from the checkout."""
    packaged = importlib.resources.files("ivspec") / "grammar" / "ivspec.lark"
    if packaged.is_file():
        return packaged.read_text(encoding="utf-8")
    return (Path(__file__).resolve().parents[2] / "grammar" / "ivspec.lark").read_text(
        encoding="utf-8"
    )


@functools.lru_cache(maxsize=1)
def _parser() -> Lark:
    return Lark(
        grammar_text(),
        parser="lalr",
        strict=True,
        propagate_positions=True,
        lexer="basic",
        start=["start", "arith"],
    )


# ---- lark tree -> AST ---------------------------------------------------------

_PUNCT = {
    "LSQB", "RSQB", "LPAR", "RPAR", "LBRACE", "RBRACE", "COMMA", "COLON", "DOTDOT", "EQ",
    "ARROW", "IN", "ELEM", "NOT", "NOT_ELEM", "AND", "WEDGE", "OR", "VEE", "NEG_U", "IMPLIES",
    "IMPLIES_U", "PLUS", "MINUS", "STAR", "SLASH", "INPUTS", "OUTPUTS", "LET", "PROPERTY",
    "FOR", "ANY", "ALL", "EXCEPT",
}  # fmt: skip


def _kids(children: list) -> list:
    return [c for c in children if not (isinstance(c, Token) and c.type in _PUNCT)]


def _number(text: str) -> int | float:
    if re.fullmatch(r"\d+", text):
        return int(text)
    return float(text)


_ESCAPES = {'"': '"', "\\": "\\", "n": "\n", "t": "\t"}


@v_args(meta=True)
class _ToAst(Transformer):
    """Lark tree -> AST. ``line``/``col`` shift positions (for docstring templates)."""

    def __init__(self, file: str, line: int = 0, col: int = 0) -> None:
        super().__init__(visit_tokens=False)
        self.file = file
        self.line = line
        self.col = col

    def _span(self, meta) -> Span | None:
        if getattr(meta, "empty", True):
            return None
        return self._at(meta.line, meta.column, meta.end_line, meta.end_column - 1)

    def _tok(self, tok: Token) -> Span:
        return self._at(tok.line, tok.column, tok.end_line, tok.end_column - 1)

    def _at(self, line: int, col: int, end_line: int, end_col: int) -> Span:
        if self.line:  # a docstring template: one line, shifted
            return Span(self.file, self.line, self.col + col - 1, self.line, self.col + end_col - 1)
        return Span(self.file, line, col, end_line, end_col)

    # statements
    def start(self, meta, children):
        return ast.SpecFile(tuple(_kids(children)), span=self._span(meta))

    def inputs(self, meta, children):
        return ast.Inputs(tuple(_kids(children)), span=self._span(meta))

    def outputs(self, meta, children):
        return ast.Outputs(tuple(_kids(children)), span=self._span(meta))

    def group(self, meta, children):
        name, *rest = _kids(children)
        parts = {tree[0]: tree[1] for tree in rest}
        return ast.GroupDecl(
            str(name), parts.get("size"), parts.get("domain"), parts.get("scaling"),
            span=self._span(meta),
        )

    def size(self, meta, children):
        return ("size", _kids(children)[0])

    def domain(self, meta, children):
        return ("domain", _kids(children)[0])

    def scaling(self, meta, children):
        return ("scaling", _kids(children)[0])

    def let(self, meta, children):
        name, value = _kids(children)
        return ast.Let(str(name), value, span=self._span(meta))

    def property(self, meta, children):
        kids = _kids(children)
        name = kids.pop(0)
        doc = None
        if isinstance(kids[0], Token) and kids[0].type == "STRING":
            doc = self._doc(kids.pop(0))
        if_kw = False
        if isinstance(kids[0], tuple) and kids[0] == ("if",):
            kids.pop(0)
            if_kw = True
        pre, post = kids
        return ast.Property(name, pre, post, doc, if_kw, span=self._span(meta))

    def if_kw(self, meta, children):
        return ("if",)

    def family(self, meta, children):
        var, domain, body = _kids(children)
        return ast.Family(str(var), domain, body, span=self._span(meta))

    # formulas
    def or_(self, meta, children):
        left, right = _kids(children)
        return ast.Or(left, right, span=self._span(meta))

    def and_(self, meta, children):
        left, right = _kids(children)
        return ast.And(left, right, span=self._span(meta))

    def not_(self, meta, children):
        return ast.Not(_kids(children)[0], span=self._span(meta))

    def compare(self, meta, children):
        kids = _kids(children)
        return ast.Compare(tuple(kids[0::2]), tuple(kids[1::2]), span=self._span(meta))

    def member(self, meta, children):
        items, target = _kids(children)
        return ast.Member(items, target, False, span=self._span(meta))

    def not_member(self, meta, children):
        items, target = _kids(children)
        return ast.Member(items, target, True, span=self._span(meta))

    def seq(self, meta, children):
        return tuple(_kids(children))

    def lt(self, meta, children):
        return "<"

    def le(self, meta, children):
        return "<="

    def gt(self, meta, children):
        return ">"

    def ge(self, meta, children):
        return ">="

    def eq(self, meta, children):
        return "=="

    def ne(self, meta, children):
        return "!="

    # arithmetic
    def range(self, meta, children):
        lo, hi = _kids(children)
        return ast.Range(lo, hi, span=self._span(meta))

    def _bin(self, op, meta, children):
        left, right = _kids(children)
        return ast.BinOp(op, left, right, span=self._span(meta))

    def add(self, meta, children):
        return self._bin("+", meta, children)

    def sub(self, meta, children):
        return self._bin("-", meta, children)

    def mul(self, meta, children):
        return self._bin("*", meta, children)

    def div(self, meta, children):
        return self._bin("/", meta, children)

    def implicit_mul(self, meta, children):
        number, name = children
        left = ast.Num(_number(str(number)), span=self._tok(number))
        right = ast.Ref(ast.Name((str(name),), span=self._tok(name)), span=self._tok(name))
        return ast.BinOp("*", left, right, span=self._span(meta))

    def neg(self, meta, children):
        return ast.Neg(_kids(children)[0], span=self._span(meta))

    def pos(self, meta, children):
        return _kids(children)[0]

    def number(self, meta, children):
        return ast.Num(_number(str(children[0])), span=self._span(meta))

    def paren(self, meta, children):
        return _kids(children)[0]

    def list(self, meta, children):
        items, excepts = _kids(children)[0]
        return ast.ListExpr(items, excepts, span=self._span(meta))

    def any_(self, meta, children):
        items, excepts = _kids(children)[0]
        return ast.Quant("any", items, excepts, span=self._span(meta))

    def all_(self, meta, children):
        items, excepts = _kids(children)[0]
        return ast.Quant("all", items, excepts, span=self._span(meta))

    def argmax(self, meta, children):
        return self._decision("argmax", meta, children)

    def argmin(self, meta, children):
        return self._decision("argmin", meta, children)

    def _decision(self, kind, meta, children):
        kids = [c for c in _kids(children) if not isinstance(c, Token)]
        items, excepts = kids[0] if kids else ((), ())
        return ast.Decision(kind, items, excepts, span=self._span(meta))

    def brace(self, meta, children):
        return ast.Brace(_kids(children)[0], span=self._span(meta))

    def items(self, meta, children):
        kids = _kids(children)
        excepts: tuple = ()
        if kids and isinstance(kids[-1], tuple) and kids[-1][:1] == ("except",):
            excepts = kids.pop()[1]
        return (tuple(kids), excepts)

    def except_(self, meta, children):
        return ("except", tuple(_kids(children)))

    def ref(self, meta, children):
        kids = _kids(children)
        index = kids[1] if len(kids) > 1 else None
        return ast.Ref(kids[0], index, span=self._span(meta))

    def index(self, meta, children):
        return _kids(children)[0]

    def tname(self, meta, children):
        parts: list = []
        for kid in _kids(children):
            pieces = kid if isinstance(kid, list) else [kid]
            for piece in pieces:
                if isinstance(piece, Token):
                    if parts and isinstance(parts[-1], str):
                        parts[-1] += str(piece)
                    else:
                        parts.append(str(piece))
                else:
                    parts.append(piece)
        return ast.Name(tuple(parts), span=self._span(meta))

    def tpart(self, meta, children):
        return _kids(children)

    # docstrings
    def _doc(self, tok: Token) -> ast.Doc:
        raw = str(tok)[1:-1]
        parts: list = []
        text = ""
        i = 0
        while i < len(raw):
            ch = raw[i]
            if ch == "\\" and i + 1 < len(raw):
                text += _ESCAPES.get(raw[i + 1], raw[i : i + 2])
                i += 2
            elif ch in "{}" and raw[i : i + 2] in ("{{", "}}"):
                text += ch
                i += 2
            elif ch == "{":
                end = raw.find("}", i)
                if end < 0:
                    raise _DocError("unclosed '{' in a docstring", tok, i)
                if text:
                    parts.append(text)
                    text = ""
                parts.append(self._doc_expr(raw[i + 1 : end], tok, i + 1))
                i = end + 1
            elif ch == "}":
                raise _DocError("unmatched '}' in a docstring", tok, i)
            else:
                text += ch
                i += 1
        if text:
            parts.append(text)
        return ast.Doc(tuple(parts), span=self._tok(tok))

    def _doc_expr(self, source: str, tok: Token, offset: int) -> ast.Expr:
        col = tok.column + 1 + offset  # the column of source[0]
        try:
            tree = _parser().parse(source, start="arith")
        except UnexpectedInput as exc:
            raise _DocError(f"bad template '{{{source}}}' in a docstring", tok, offset - 1) from exc
        return _ToAst(self.file, tok.line, col).transform(tree)


class _DocError(Exception):
    def __init__(self, message: str, tok: Token, offset: int) -> None:
        super().__init__(message)
        self.message = message
        self.line = tok.line
        self.column = tok.column + 1 + offset


# ---- errors in words ----------------------------------------------------------

_WORDS = {
    "NAME": "a name", "NUMBER": "a number", "STRING": 'a docstring ("...")',
    "$END": "the end of the file", "LSQB": "'['", "RSQB": "']'", "LPAR": "'('", "RPAR": "')'",
    "LBRACE": "'{'", "RBRACE": "'}'", "COMMA": "','", "COLON": "':'", "DOTDOT": "'..'",
    "EQ": "'='", "EQEQ": "'=='", "ARROW": "'->'", "IMPLIES": "'=>'", "IMPLIES_U": "'⇒'",
    "LT": "'<'", "LE": "'<='", "GT": "'>'", "GE": "'>='", "NE": "'!='", "PLUS": "'+'",
    "MINUS": "'-'", "STAR": "'*'", "SLASH": "'/'", "IN": "'in'", "ELEM": "'∈'",
    "NOT_ELEM": "'∉'", "WEDGE": "'∧'", "VEE": "'∨'", "NEG_U": "'¬'", "LE_U": "'≤'",
    "GE_U": "'≥'", "NE_U": "'≠'", "IF": "'If'", "IF_LC": "'if'",
}  # fmt: skip
_EXPR_START = {"NAME", "NUMBER", "LPAR", "LSQB", "MINUS", "PLUS", "ANY", "ALL", "ARGMAX",
               "ARGMIN", "LBRACE"}  # fmt: skip
_ARITH_OPS = {"PLUS", "MINUS", "STAR", "SLASH"}
_COMPARE = {"LT", "LE", "GT", "GE", "EQEQ", "NE", "LE_U", "GE_U", "NE_U"}
_STATEMENT = {"INPUTS", "OUTPUTS", "LET", "PROPERTY", "FOR"}
_UNICODE_TWINS = {"IMPLIES_U", "ELEM", "NOT_ELEM", "WEDGE", "VEE", "NEG_U", "LE_U", "GE_U",
                  "NE_U", "IF_LC"}  # fmt: skip


def expected_in_words(names: set[str]) -> str:
    """``{'NAME', 'NUMBER', ...}`` -> ``"an expression or ']'"``, most useful first."""
    names = set(names) - _UNICODE_TWINS
    words: list[str] = []
    if {"NAME", "NUMBER"} <= names:
        names -= _EXPR_START
        words.append("an expression")
    if names >= _STATEMENT:
        names -= _STATEMENT
        words.append("a statement (inputs, outputs, let, property, for)")
    if names >= _COMPARE - _UNICODE_TWINS:
        names -= _COMPARE
        words.append("a comparison (<, <=, >, >=, ==, !=)")
    if names >= _ARITH_OPS:
        names -= _ARITH_OPS
        words.append("an operator (+, -, *, /)")
    for name in sorted(names, key=lambda n: (n == "$END", n)):
        words.append(_WORDS.get(name, f"'{name.lower()}'"))
    if not words:
        return "something else"
    if len(words) == 1:
        return words[0]
    return ", ".join(words[:-1]) + " or " + words[-1]


def _token_diagnostic(exc: UnexpectedToken, file: str, text: str) -> Diagnostic:
    tok = exc.token
    expected = set(exc.accepts or exc.expected)
    hint = "expected " + expected_in_words(expected)
    if tok.type == "$END":
        line, col = _end_before(text, len(text))
        return Diagnostic("E105", "unexpected end of file", Span.point(file, line, col), help=hint)
    if tok.type in _STATEMENT and _starts_line(text, tok.start_pos):
        line, col = _end_before(text, tok.start_pos)
        return Diagnostic(
            "E105", f"the statement ends early (before '{tok}' on line {tok.line})",
            Span.point(file, line, col), help=hint,
        )
    width = max(1, len(str(tok)))
    span = Span(file, tok.line, tok.column, tok.line, tok.column + width - 1)
    if tok.type == "EQ":
        hint = "use '==' to compare, or 'in [a, b]' for a bound; " + hint
    if tok.type == "NAME":
        message = f"unexpected name '{tok}'"
    elif tok.type == "NUMBER":
        message = f"unexpected number '{tok}'"
    elif tok.type == "STRING":
        message = "unexpected docstring"
    else:
        message = f"unexpected '{tok}'"
    return Diagnostic("E104", message, span, help=hint)


def _starts_line(text: str, pos: int) -> bool:
    return text[text.rfind("\n", 0, pos) + 1 : pos].strip() == ""


def _end_before(text: str, pos: int) -> tuple[int, int]:
    """Line and column just after the last character before ``pos`` outside comments."""
    lines = text[:pos].split("\n")
    for number in range(len(lines), 0, -1):
        stripped = re.sub(r"#[^\"]*$", "", lines[number - 1]).rstrip()
        if stripped:
            return number, len(stripped) + 1
    return 1, 1


_CONFUSABLE = {
    "&": "write 'and' (or '∧')", "|": "write 'or' (or '∨')", "!": "write 'not', or '!=' to compare",
    "'": 'docstrings use double quotes: "..."', "%": "ivspec has no '%' operator",
}  # fmt: skip


def _char_diagnostic(exc: UnexpectedCharacters, file: str) -> Diagnostic:
    span = Span.point(file, exc.line, exc.column)
    if exc.char == '"':
        return Diagnostic("E103", "unterminated docstring", span,
                          help='a docstring is "..." on one line')  # fmt: skip
    return Diagnostic("E103", f"unexpected character '{exc.char}'", span,
                      help=_CONFUSABLE.get(exc.char))  # fmt: skip


_STATEMENT_START = re.compile(r"(?m)^[ \t]*(inputs|outputs|let|property|for)\b")


def _skip_statement(text: str, pos: int) -> str | None:
    """``text`` with the statement around ``pos`` blanked (newlines kept), or None if stuck."""
    starts = [m.start(1) for m in _STATEMENT_START.finditer(text)]
    before = [s for s in starts if s <= pos]
    at_keyword = bool(before) and before[-1] == pos
    if at_keyword:  # the error is a statement keyword: blame the one before
        before.pop()
    begin = before[-1] if before else 0
    while before and text[:begin].rstrip().endswith(":") and len(before) > 1:
        before.pop()  # a family header belongs to the statement it heads
        begin = before[-1]
    after = [s for s in starts if s > pos]
    end = pos if at_keyword else (after[0] if after else len(text))
    if end <= begin:
        return None
    blanked = text[:begin] + re.sub(r"[^\n]", " ", text[begin:end]) + text[end:]
    return None if blanked == text else blanked


def parse_ast(text: str, file: str = "<string>") -> ast.SpecFile:
    """Parse ``.ivs`` text into a :class:`SpecFile`; syntax errors raise one SpecError."""
    diagnostics: list[Diagnostic] = []
    work = text
    tree = None
    for _ in range(200):
        try:
            tree = _parser().parse(work, start="start")
            break
        except UnexpectedToken as exc:
            diagnostics.append(_token_diagnostic(exc, file, work))
            pos = exc.token.start_pos if exc.token.type != "$END" else len(work)
        except UnexpectedCharacters as exc:
            diagnostics.append(_char_diagnostic(exc, file))
            pos = exc.pos_in_stream
        except UnexpectedInput as exc:  # pragma: no cover - other lark errors
            diagnostics.append(Diagnostic("E104", str(exc).splitlines()[0],
                                          Span.point(file, exc.line, exc.column)))  # fmt: skip
            break
        nxt = _skip_statement(work, pos or 0)
        if nxt is None:
            break
        work = nxt
    if not diagnostics:
        assert tree is not None
        try:
            spec = _ToAst(file).transform(tree)
        except Exception as exc:  # lark wraps errors raised inside the transformer
            inner = getattr(exc, "orig_exc", exc)
            if not isinstance(inner, _DocError):
                raise
            span = Span.point(file, inner.line, inner.column)
            raise SpecError(
                [Diagnostic("E106", inner.message, span, help="write {expression} with a family "
                            "variable; {{ and }} for literal braces")],  # fmt: skip
                {file: text},
            ) from None
        comments = []
        for t in _parser().lex(text, dont_ignore=True):
            if t.type == "COMMENT":
                span = Span(file, t.line, t.column, t.line, t.end_column - 1)
                comments.append(ast.Comment(str(t)[1:].rstrip(), span=span))
        return ast.SpecFile(spec.statements, tuple(comments), span=spec.span)
    diagnostics = in_source_order(diagnostics)
    raise SpecError(diagnostics, {file: text})


def parse_expr(text: str, file: str = "<string>") -> ast.Expr:
    """Parse one arithmetic expression (used by tests and the builder)."""
    try:
        tree = _parser().parse(text, start="arith")
    except UnexpectedToken as exc:
        raise SpecError([_token_diagnostic(exc, file, text)], {file: text}) from None
    except UnexpectedCharacters as exc:
        raise SpecError([_char_diagnostic(exc, file)], {file: text}) from None
    return _ToAst(file).transform(tree)
