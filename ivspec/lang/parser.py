"""Text -> :class:`~ivspec.lang.ast.SpecFile`: the lark parser and its error facade.

The grammar is ``grammar/ivspec.lark``; the parser is built once, lazily
(:func:`_parser`). Lark's exceptions become :class:`SpecError` diagnostics
(E103-E106) with the line, a caret and what was expected in words. After a
syntax error the parser skips to the next statement and goes on, so every
syntax error of a file is reported at once.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.resources
import re
import unicodedata
from pathlib import Path

from lark import Lark, Token, Transformer, Tree, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from ivspec.errors import Diagnostic, Span, SpecError, in_source_order
from ivspec.lang import ast


def grammar_text() -> str:
    """The grammar: packaged in the wheel as ``ivspec/grammar``, else from the checkout."""
    packaged = importlib.resources.files("ivspec") / "grammar" / "ivspec.lark"
    if packaged.is_file():
        return packaged.read_text(encoding="utf-8")
    return (Path(__file__).resolve().parents[2] / "grammar" / "ivspec.lark").read_text(
        encoding="utf-8"
    )


MAX_NESTING = 100
"""The deepest an expression may nest (E108): each parenthesis, ``not``, sign, list, product or
comparison around another counts one level. Chains (``a + b + c``, ``p and q and r``) are one
level however long, so a sum of thousands of terms is fine; walkers recurse over the rest."""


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


def share_domains(groups: list[ast.GroupDecl]) -> tuple[ast.GroupDecl, ...]:
    """A domain (and scaling) written after a group also belongs to every group before it
    in the list that has none of its own: ``left, stay, right in [0, 1000] -> [0, 1]``
    scales all three, as ``x1, x2 in D`` bounds both in a precondition."""
    out = []
    shared = None  # the (domain, scale) of the nearest later group that has a domain
    for g in reversed(groups):
        if g.domain is not None:
            shared = (g.domain, g.scale)
        elif g.scale is None and shared is not None:
            g = dataclasses.replace(g, domain=shared[0], scale=shared[1])
        else:
            shared = None  # a scaling without a domain (E315) ends the run
        out.append(g)
    return tuple(reversed(out))


def _number(text: str) -> int | float:
    if re.fullmatch(r"[0-9]+", text):
        return int(text)
    return float(text)


_ESCAPES = {'"': '"', "\\": "\\", "n": "\n", "t": "\t"}


@v_args(meta=True)
class _ToAst(Transformer):
    """Lark tree -> AST. ``line_offset`` shifts lines (a statement parsed on its own);
    ``line``/``col`` put a docstring template, parsed apart, on its line."""

    def __init__(self, file: str, line: int = 0, col: int = 0, line_offset: int = 0) -> None:
        super().__init__(visit_tokens=False)
        self.file = file
        self.line = line
        self.col = col
        self.line_offset = line_offset

    def _span(self, meta) -> Span | None:
        if getattr(meta, "empty", True):
            return None
        return self._at(meta.line, meta.column, meta.end_line, meta.end_column - 1)

    def _tok(self, tok: Token) -> Span:
        return self._at(tok.line, tok.column, tok.end_line, tok.end_column - 1)

    def _at(self, line: int, col: int, end_line: int, end_col: int) -> Span:
        if self.line:  # a docstring template: one line, shifted
            return Span(self.file, self.line, self.col + col - 1, self.line, self.col + end_col - 1)
        k = self.line_offset
        return Span(self.file, line + k, col, end_line + k, end_col)

    # statements
    def start(self, meta, children):
        return ast.SpecFile(tuple(_kids(children)), span=self._span(meta))

    def inputs(self, meta, children):
        return ast.Inputs(share_domains(_kids(children)), span=self._span(meta))

    def outputs(self, meta, children):
        return ast.Outputs(share_domains(_kids(children)), span=self._span(meta))

    def group(self, meta, children):
        name, *rest = _kids(children)
        parts = {tree[0]: tree[1] for tree in rest}
        return ast.GroupDecl(
            str(name),
            parts.get("size"),
            parts.get("domain"),
            parts.get("scaling"),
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
        return ast.Or(tuple(_kids(children)), span=self._span(meta))

    def and_(self, meta, children):
        return ast.And(tuple(_kids(children)), span=self._span(meta))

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

    def sum(self, meta, children):
        terms = tuple(c for c in children if not isinstance(c, Token))
        ops = tuple(str(c) for c in children if isinstance(c, Token))
        return ast.Sum(terms, ops, span=self._span(meta))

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
        """Literal text and ``{expr}`` parts, in one pass over the docstring (linear)."""
        raw = str(tok)[1:-1]
        parts: list = []
        text: list[str] = []  # the literal run being read, joined once it ends
        for m in _DOC_PIECE.finditer(raw):
            piece = m.group()
            if piece[0] == "\\":
                text.append(_ESCAPES.get(piece[1:], piece))
            elif piece in ("{{", "}}"):
                text.append(piece[0])
            elif piece == "{":
                raise _DocError("unclosed '{' in a docstring", tok, m.start(), self.line_offset)
            elif piece == "}":
                raise _DocError("unmatched '}' in a docstring", tok, m.start(), self.line_offset)
            elif piece[0] == "{":
                if text:
                    parts.append("".join(text))
                    text = []
                parts.append(self._doc_expr(piece[1:-1], tok, m.start() + 1))
            else:
                text.append(piece)
        if text:
            parts.append("".join(text))
        return ast.Doc(tuple(parts), span=self._tok(tok))

    def _doc_expr(self, source: str, tok: Token, offset: int) -> ast.Expr:
        col = tok.column + 1 + offset  # the column of source[0]
        k = self.line_offset
        try:
            tree = _parser().parse(source, start="arith")
        except UnexpectedInput as exc:
            raise _DocError(f"bad template '{{{source}}}' in a docstring", tok, offset - 1,
                            k) from exc  # fmt: skip
        if _too_deep(tree, self.file) is not None:
            raise _DocError(f"the template nests more than {MAX_NESTING} levels deep", tok,
                            offset, k)  # fmt: skip
        return _ToAst(self.file, tok.line + k, col).transform(tree)


def _too_deep(tree: Tree, file: str) -> Diagnostic | None:
    """E108 at the first node nested deeper than MAX_NESTING below its statement, else None.

    Walks with an explicit stack, so any depth of input is measured without recursion."""
    stack = [(child, 0) for child in reversed(tree.children) if isinstance(child, Tree)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_NESTING:
            meta = node.meta
            span = (
                None if getattr(meta, "empty", True) else Span.point(file, meta.line, meta.column)
            )
            return Diagnostic("E108", f"the expression nests more than {MAX_NESTING} levels deep",
                              span, help="each parenthesis, 'not', sign, list, product or "
                              "comparison inside another counts a level; name parts with "
                              "'let' or split the property")  # fmt: skip
        stack.extend((c, depth + 1) for c in node.children if isinstance(c, Tree))
    return None


# A docstring's pieces: an escape, a doubled brace, a template, a lone brace, plain text.
_DOC_PIECE = re.compile(r"\\.?|\{\{|\}\}|\{[^{}]*\}|[{}]|[^\\{}]+", re.DOTALL)


class _DocError(Exception):
    def __init__(self, message: str, tok: Token, offset: int, line_offset: int = 0) -> None:
        super().__init__(message)
        self.message = message
        self.line = tok.line + line_offset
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
            "E105",
            f"the statement ends early (before '{tok}' on line {tok.line})",
            Span.point(file, line, col),
            help=hint,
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
    return Diagnostic("E103", f"unexpected character {describe_char(exc.char)}", span,
                      help=_char_help(exc.char))  # fmt: skip


def describe_char(ch: str) -> str:
    """``'%'`` for a visible ASCII character; with its code point and name otherwise, so an
    invisible one can be found: ``U+200B (ZERO WIDTH SPACE)``, ``'１' (U+FF11 FULLWIDTH
    DIGIT ONE)``."""
    if " " < ch < "\x7f":
        return f"'{ch}'"
    name = unicodedata.name(ch, "")
    if not name:
        name = "a control character" if unicodedata.category(ch)[0] == "C" else "unnamed"
    code = f"U+{ord(ch):04X}"
    if ch.isprintable() and not ch.isspace() and unicodedata.category(ch) not in ("Cf", "Mn"):
        return f"'{ch}' ({code} {name})"
    return f"{code} ({name})"


def _char_help(ch: str) -> str | None:
    if ch in _CONFUSABLE:
        return _CONFUSABLE[ch]
    if ch.isdigit() or unicodedata.category(ch) == "Nd":
        return "numbers are written with the ASCII digits 0-9"
    if ch.isspace() or unicodedata.category(ch) in ("Cf", "Cc"):
        return "an invisible character: delete it (blanks are spaces, tabs and newlines)"
    return None


_STATEMENT_START = re.compile(r"(?m)^[ \t]*(inputs|outputs|let|property|for)\b")
# A docstring (unrolled, so a long one costs no regex backtracking stack) or a comment.
_COMMENT_OR_STRING = re.compile(r'"[^"\\\n]*(?:\\.[^"\\\n]*)*"|#[^\n]*')


def _statements(text: str) -> list[tuple[int, str]]:
    """``text`` cut before every statement keyword that opens a line, as (line offset, text)
    pairs; a family header keeps the statement it heads. A keyword opening a line always
    starts a statement (keywords are reserved, docstrings are one line), so each piece parses
    on its own: in time and memory linear in the file, and an error stays in its statement."""
    starts = [m.start() for m in _STATEMENT_START.finditer(text)]  # line starts
    if not starts or starts[0]:
        starts.insert(0, 0)  # what comes before the first statement: comments, or an error
    pieces: list[tuple[int, str]] = []
    line = 0
    heads_next = False  # the piece before was a family header
    for k, begin in enumerate(starts):
        chunk = text[begin : starts[k + 1] if k + 1 < len(starts) else len(text)]
        if heads_next:
            offset, head = pieces.pop()
            pieces.append((offset, head + chunk))
        else:
            pieces.append((line, chunk))
        m = _STATEMENT_START.match(chunk)
        heads_next = m is not None and m.group(1) == "for"
        line += chunk.count("\n")
    return pieces


def _shift(d: Diagnostic, lines: int) -> Diagnostic:
    if d.span is None or not lines:
        return d
    span = dataclasses.replace(d.span, line=d.span.line + lines, end_line=d.span.end_line + lines)
    return dataclasses.replace(d, span=span)


def _comments(chunk: str, file: str, offset: int) -> list[ast.Comment]:
    """The ``#`` comments of a statement's text (a ``#`` inside a docstring is not one)."""
    out = []
    line, pos = offset + 1, 0
    for m in _COMMENT_OR_STRING.finditer(chunk):
        if m.group()[0] != "#":
            continue
        line += chunk.count("\n", pos, m.start())
        pos = m.start()
        col = m.start() - (chunk.rfind("\n", 0, m.start()) + 1) + 1
        span = Span(file, line, col, line, col + len(m.group()) - 1)
        out.append(ast.Comment(m.group()[1:].rstrip(), span=span))
    return out


def _parse_statement(chunk: str, file: str, offset: int, after: tuple[str, int] | None):
    """One statement's text -> its AST statements, or a Diagnostic (positions in the file).
    ``after``: the keyword and line of the statement that follows, if one does."""
    try:
        tree = _parser().parse(chunk, start="start")
    except UnexpectedToken as exc:
        if exc.token.type == "$END" and after is not None:  # cut short by the next statement
            line, col = _end_before(chunk, len(chunk))
            return _shift(Diagnostic(
                "E105", f"the statement ends early (before '{after[0]}' on line {after[1]})",
                Span.point(file, line, col),
                help="expected " + expected_in_words(set(exc.accepts or exc.expected)),
            ), offset)  # fmt: skip
        return _shift(_token_diagnostic(exc, file, chunk), offset)
    except UnexpectedCharacters as exc:
        return _shift(_char_diagnostic(exc, file), offset)
    except UnexpectedInput as exc:  # pragma: no cover - other lark errors
        return _shift(Diagnostic("E104", str(exc).splitlines()[0],
                                 Span.point(file, exc.line, exc.column)), offset)  # fmt: skip
    deep = _too_deep(tree, file)
    if deep is not None:
        return _shift(deep, offset)
    try:
        return _ToAst(file, line_offset=offset).transform(tree).statements
    except Exception as exc:  # lark wraps errors raised inside the transformer
        inner = getattr(exc, "orig_exc", exc)
        if not isinstance(inner, _DocError):
            raise
        return Diagnostic("E106", inner.message, Span.point(file, inner.line, inner.column),
                          help="write {expression} with a family variable; {{ and }} for "
                          "literal braces")  # fmt: skip


def parse_ast(text: str, file: str = "<string>") -> ast.SpecFile:
    """Parse ``.ivs`` text into a :class:`SpecFile`; syntax errors raise one SpecError.

    Statements are parsed one at a time (:func:`_statements`), so every syntax error of
    the file is reported at once, and the work is linear in the file's size."""
    diagnostics: list[Diagnostic] = []
    statements: list[ast.Statement] = []
    comments: list[ast.Comment] = []
    pieces = _statements(text)
    for k, (offset, chunk) in enumerate(pieces):
        after = None
        if k + 1 < len(pieces):
            following = _STATEMENT_START.match(pieces[k + 1][1])
            after = (following.group(1), pieces[k + 1][0] + 1) if following else None
        parsed = _parse_statement(chunk, file, offset, after)
        if isinstance(parsed, Diagnostic):
            diagnostics.append(parsed)
        elif not diagnostics:  # after an error only errors are kept
            statements.extend(parsed)
            comments.extend(_comments(chunk, file, offset))
    if diagnostics:
        raise SpecError(in_source_order(diagnostics), {file: text})
    span = None
    if statements:
        first, last = statements[0].span, statements[-1].span
        span = Span(file, first.line, first.column, last.end_line, last.end_column)
    return ast.SpecFile(tuple(statements), tuple(comments), span=span)


def parse_expr(text: str, file: str = "<string>") -> ast.Expr:
    """Parse one arithmetic expression (used by tests and the builder)."""
    try:
        tree = _parser().parse(text, start="arith")
    except UnexpectedToken as exc:
        raise SpecError([_token_diagnostic(exc, file, text)], {file: text}) from None
    except UnexpectedCharacters as exc:
        raise SpecError([_char_diagnostic(exc, file)], {file: text}) from None
    deep = _too_deep(tree, file)
    if deep is not None:
        raise SpecError([deep], {file: text})
    return _ToAst(file).transform(tree)
