"""The canonical text of a spec (``ivspec fmt``), comments kept.

Layout: one declaration per line; each property as ``property NAME "doc":``
and its body on the next line, indented four spaces (a family adds four more);
a blank line around properties and families, and where the source had one.
Operators are written in ASCII with the fewest parentheses that keep the tree.
A comment inside a statement moves to just above it; one at the end of a
statement's last line stays there. ``format`` is idempotent and
``parse(format(s)) == parse(s)``.
"""

from __future__ import annotations

import bisect
import math

from ivspec.lang import ast

INDENT = "    "

# Binding strength: a child weaker than its slot needs parentheses.
_OR, _AND, _NOT, _PRED, _RANGE, _ADD, _MUL, _UNARY, _ATOM = range(1, 10)


def number(value: int | float) -> str:
    if isinstance(value, int):
        return str(value)
    if math.isinf(value):  # a literal past the float range (E322 when checked): keep it one
        return "1e999"
    return repr(float(value))


def expr(e: ast.Expr, slot: int = _OR) -> str:
    """``e`` as text, parenthesised if it binds more weakly than ``slot``."""
    text, strength = _expr(e)
    if strength < slot:
        return f"({text})"
    return text


def _items(items, excepts) -> str:
    text = ", ".join(expr(i, _RANGE) for i in items)
    if excepts:
        text += " except " + ", ".join(expr(i, _RANGE) for i in excepts)
    return text


def name(n: ast.Name) -> str:
    return "".join(p if isinstance(p, str) else "{" + expr(p, _ADD) + "}" for p in n.parts)


def _expr(e: ast.Expr) -> tuple[str, int]:
    # a chain nested in a chain of its kind came from parentheses: its slot keeps them
    if isinstance(e, ast.Or):
        return " or ".join(expr(p, _AND) for p in e.parts), _OR
    if isinstance(e, ast.And):
        return " and ".join(expr(p, _NOT) for p in e.parts), _AND
    if isinstance(e, ast.Not):
        return f"not {expr(e.operand, _NOT)}", _NOT
    if isinstance(e, ast.Compare):
        parts = [expr(e.operands[0], _ADD)]
        for op, operand in zip(e.ops, e.operands[1:], strict=True):
            parts += [op, expr(operand, _ADD)]
        return " ".join(parts), _PRED
    if isinstance(e, ast.Member):
        items = ", ".join(expr(i, _RANGE) for i in e.items)
        op = "not in" if e.negated else "in"
        return f"{items} {op} {expr(e.target, _ADD)}", _PRED
    if isinstance(e, ast.Range):
        return f"{expr(e.lo, _ADD)}..{expr(e.hi, _ADD)}", _RANGE
    if isinstance(e, ast.Sum):
        parts = [expr(e.terms[0], _MUL)]
        for op, term in zip(e.ops, e.terms[1:], strict=True):
            parts += [op, expr(term, _MUL)]
        return " ".join(parts), _ADD
    if isinstance(e, ast.BinOp):
        return f"{expr(e.left, _MUL)}{e.op}{expr(e.right, _UNARY)}", _MUL
    if isinstance(e, ast.Neg):
        return f"-{expr(e.operand, _UNARY)}", _UNARY
    if isinstance(e, ast.Num):
        return number(e.value), _ATOM
    if isinstance(e, ast.Ref):
        text = name(e.name)
        if e.index is not None:
            text += f"[{expr(e.index, _RANGE)}]"
        return text, _ATOM
    if isinstance(e, ast.Brace):
        return "{" + expr(e.expr, _ADD) + "}", _ATOM
    if isinstance(e, ast.ListExpr):
        return f"[{_items(e.items, e.excepts)}]", _ATOM
    if isinstance(e, ast.Quant):
        return f"{e.kind}({_items(e.items, e.excepts)})", _ATOM
    if isinstance(e, ast.Decision):
        if e.items:
            return f"{e.kind}({_items(e.items, e.excepts)})", _ATOM
        return e.kind, _ATOM
    raise TypeError(f"not an expression: {e!r}")


def doc(d: ast.Doc) -> str:
    out = []
    for part in d.parts:
        if isinstance(part, str):
            text = part.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
            out.append(text.replace("\t", "\\t").replace("{", "{{").replace("}", "}}"))
        else:
            out.append("{" + expr(part, _ADD) + "}")
    return '"' + "".join(out) + '"'


def group(g: ast.GroupDecl, *, domain: bool = True) -> str:
    text = g.name
    if g.size is not None:
        text += f"[{expr(g.size, _ADD)}]"
    if domain and g.domain is not None:
        text += f" in {expr(g.domain, _ADD)}"
    if domain and g.scale is not None:
        text += f" -> {expr(g.scale, _ADD)}"
    return text


def groups(gs: tuple[ast.GroupDecl, ...]) -> str:
    """``a, b in D`` for groups that share a domain: it is written once, after the last, which
    is how the parser reads it back (a trailing domain belongs to every group before it that
    has none)."""
    out = []
    for k, g in enumerate(gs):
        later = gs[k + 1] if k + 1 < len(gs) else None
        shared = g.domain is not None and later is not None and \
            (later.domain, later.scale) == (g.domain, g.scale)  # fmt: skip
        out.append(group(g, domain=not shared))
    return ", ".join(out)


def statement(s: ast.Statement, depth: int = 0) -> list[str]:
    pad = INDENT * depth
    if isinstance(s, ast.Inputs):
        return [pad + "inputs " + groups(s.groups)]
    if isinstance(s, ast.Outputs):
        return [pad + "outputs " + groups(s.groups)]
    if isinstance(s, ast.Let):
        return [f"{pad}let {s.name} = {expr(s.value, _ADD)}"]
    if isinstance(s, ast.Property):
        head = f"{pad}property {name(s.name)}"
        if s.doc is not None:
            head += " " + doc(s.doc)
        body = ("If " if s.if_kw else "") + f"{expr(s.pre)} => {expr(s.post)}"
        return [head + ":", pad + INDENT + body]
    if isinstance(s, ast.Family):
        head = f"{pad}for {s.var} in {expr(s.domain, _RANGE)}:"
        return [head, *statement(s.body, depth + 1)]
    raise TypeError(f"not a statement: {s!r}")


def _is_block(s) -> bool:
    return isinstance(s, (ast.Property, ast.Family))


def format_spec(spec: ast.SpecFile, source: str | None = None) -> str:
    """The canonical text of ``spec``; with its ``source``, comments and blank lines kept."""
    if source is None:
        chunks = [statement(s) for s in spec.statements]
        lines: list[str] = []
        for i, chunk in enumerate(chunks):
            if i and (_is_block(spec.statements[i]) or _is_block(spec.statements[i - 1])):
                lines.append("")
            lines += chunk
        return "\n".join(lines) + "\n" if lines else ""
    src_lines = source.splitlines()

    def blank_between(a: int, b: int) -> bool:
        return any(not src_lines[k - 1].strip() for k in range(a + 1, b) if k - 1 < len(src_lines))

    # (first line, last line, kind, lines) per item; comments attach to statements
    leading: dict[int, list[str]] = {}
    trailing: dict[int, str] = {}
    items: list[tuple[int, int, str, int]] = []  # first, last, kind, index
    for k, s in enumerate(spec.statements):
        items.append((s.span.line, s.span.end_line, "block" if _is_block(s) else "decl", k))
    starts = [s.span.line for s in spec.statements]  # in source order
    for c in spec.comments:
        owner = bisect.bisect_right(starts, c.span.line) - 1  # the last statement begun by now
        if owner >= 0 and spec.statements[owner].span.end_line < c.span.line:
            owner = None
        if owner is None or owner < 0:
            items.append((c.span.line, c.span.line, "comment", -1 - len(leading.get(-1, []))))
            leading.setdefault(-1, []).append("#" + c.text.rstrip())
            continue
        s = spec.statements[owner]
        if c.span.line == s.span.end_line and c.span.column > s.span.end_column:
            trailing[owner] = "#" + c.text.rstrip()
        else:
            leading.setdefault(owner, []).append("#" + c.text.rstrip())
    items.sort(key=lambda it: (it[0], it[2] != "comment"))
    standalone = leading.pop(-1, [])
    out: list[str] = []
    prev = None
    for first, last, kind, index in items:
        if prev is not None:
            p_first, p_last, p_kind, _ = prev
            if (
                blank_between(p_last, first)
                or p_kind == "block"
                or (kind == "block" and p_kind != "comment")
            ):
                out.append("")
        if kind == "comment":
            out.append(standalone[-1 - index])
        else:
            out += leading.get(index, [])
            chunk = statement(spec.statements[index])
            if index in trailing:
                chunk[-1] += "  " + trailing[index]
            out += chunk
        prev = (first, last, kind, index)
    return "\n".join(out) + "\n" if out else ""
