"""Hypothesis strategies for the fuzzer: `.ivs` text from the grammar, mutated, deep, random bytes
and VNN-LIB s-expressions.

Every strategy draws ``bytes`` (what lands in the file), so that invalid UTF-8 can be tried too.
The valid specs are sized for the fuzz model (3 inputs, 2 outputs) most of the time; some declare
other sizes on purpose, to reach the size checks.
"""

from __future__ import annotations

import math
import re

from hypothesis import strategies as st

N_IN, N_OUT = 3, 2  # the fuzz model's sizes (tests/fuzz/harness.py builds it)

KEYWORDS = (
    "inputs",
    "outputs",
    "let",
    "property",
    "for",
    "in",
    "not",
    "and",
    "or",
    "any",
    "all",
    "argmax",
    "argmin",
    "except",
    "If",
    "if",
)
IN_NAMES = ("x", "pos", "vel", "joint", "a", "speed")
OUT_NAMES = ("y", "q", "act", "left", "right", "t")


# ---- pieces -------------------------------------------------------------------------------


def _number_text(value: float, style: int) -> str:
    """``value`` written as an integer, a decimal or in scientific notation."""
    if style == 0 and float(value).is_integer():
        return str(int(value))
    if style == 1:
        return f"{value:.6e}".replace("e+", "E+") if value else "0.0e0"
    return repr(float(value))


@st.composite
def number(draw, lo: float = -2.0, hi: float = 2.0) -> tuple[float, str]:
    """A number in [lo, hi] and its text (non-negative text; a minus sign in front if negative)."""
    value = draw(
        st.one_of(
            st.sampled_from(
                [v for v in (0.0, 0.25, 0.5, 1.0, -1.0, 0.1, 2.0, -0.5) if lo <= v <= hi] or [lo]
            ),
            _grid(lo, hi),
            st.floats(lo, hi, allow_nan=False, allow_infinity=False),
        )
    )
    return value, _number_text(value, draw(st.integers(0, 2)))


def _grid(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Numbers in [lo, hi] with at most three decimals."""
    a, b = math.ceil(lo * 1000), math.floor(hi * 1000)
    if a > b:
        return st.just(lo)
    return st.integers(a, b).map(lambda k: min(max(k / 1000, lo), hi))


def _sym(draw, ascii_text: str, unicode_text: str) -> str:
    return draw(st.sampled_from([ascii_text, ascii_text, unicode_text]))


@st.composite
def _groups(draw, names: tuple[str, ...], total: int, inputs: bool) -> list[dict]:
    """Groups whose sizes sum to ``total``: name, size, elements, domain and scaling text."""
    cuts = (
        sorted(draw(st.lists(st.integers(1, total - 1), max_size=2, unique=True)))
        if total > 1
        else []
    )
    sizes = [b - a for a, b in zip([0, *cuts], [*cuts, total], strict=True)]
    chosen = draw(
        st.lists(st.sampled_from(names), min_size=len(sizes), max_size=len(sizes), unique=True)
    )
    groups = []
    for name, size in zip(chosen, sizes, strict=True):
        scalar = size == 1 and draw(st.booleans())
        elements = (
            [name]
            if scalar
            else [draw(st.sampled_from([f"{name}{i}", f"{name}[{i}]"])) for i in range(size)]
        )
        lo, hi = sorted([draw(number(-2, 1))[0], draw(number(-1, 2))[0]])
        if hi - lo < 1e-3:
            hi = lo + 1
        domain = None
        text = name if scalar else f"{name}[{size}]"
        has_domain = draw(st.integers(0, 9)) < (9 if inputs else 3)
        if has_domain:
            if size > 1 and draw(st.integers(0, 5)) == 0:  # one interval per element
                one = f"[{_fmt(lo)}, {_fmt(hi)}]"
                domain_text = "[" + ", ".join([one] * size) + "]"
            else:
                domain_text = f"[{_fmt(lo)}, {_fmt(hi)}]"
            domain = (lo, hi)
            text += f" {_sym(draw, 'in', '∈')} {domain_text}"
            if draw(st.integers(0, 3)) == 0:
                text += draw(st.sampled_from([" -> [0, 1]", " -> [-1, 1]", " -> [0, 2]"]))
        groups.append(
            {
                "name": name,
                "size": size,
                "elements": elements,
                "domain": domain,
                "text": text,
                "scalar": scalar,
            }
        )
    return groups


def _fmt(value: float) -> str:
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


def _interval(draw, lo: float, hi: float) -> tuple[float, float]:
    a = draw(st.one_of(_grid(lo, hi), st.floats(lo, hi, allow_nan=False)))
    b = draw(st.one_of(_grid(lo, hi), st.floats(lo, hi, allow_nan=False)))
    return (a, b) if a <= b else (b, a)


# ---- the precondition ----------------------------------------------------------------------


@st.composite
def _pre_atom(draw, groups: list[dict], consts: dict) -> str:
    group = draw(st.sampled_from(groups))
    lo, hi = group["domain"] or (-1.0, 1.0)
    k = draw(st.integers(0, group["size"] - 1))
    element = group["elements"][k]
    kind = draw(st.integers(0, 10))
    a, b = _interval(draw, lo, hi)
    box = f"[{_fmt(a)}, {_fmt(b)}]"
    intervals = [c for c, v in consts.items() if isinstance(v, tuple)]
    if intervals and draw(st.integers(0, 4)) == 0:
        box = draw(st.sampled_from(intervals))
    is_in = _sym(draw, "in", "∈")
    if kind == 0:
        return f"{element} == {_fmt(a)}"
    if kind == 1:
        return f"{element} {_sym(draw, '<=', '≤')} {_fmt(a)}"
    if kind == 2:
        return f"{element} {_sym(draw, '>=', '≥')} {_fmt(a)}"
    if kind == 3:
        return f"{_fmt(a)} <= {element} <= {_fmt(b)}"
    if kind == 4 and not group["scalar"]:  # a whole group
        return f"{group['name']} {is_in} {box}"
    if kind == 5 and group["size"] > 1:  # a range
        i, j = sorted(draw(st.lists(st.integers(0, group["size"] - 1), min_size=2, max_size=2)))
        name = group["name"]
        span = draw(st.sampled_from([f"{name}{i}..{name}{j}", f"{name}[{i}..{j}]"]))
        return f"{span} {is_in} {box}"
    if kind == 6:  # a bare comma list
        others = [e for g in groups for e in g["elements"]]
        picks = draw(st.lists(st.sampled_from(others), min_size=1, max_size=3, unique=True))
        # each in the tightest common domain, so that the box stays inside every one
        common = [g["domain"] or (-1.0, 1.0) for g in groups if set(g["elements"]) & set(picks)]
        clo, chi = max(c[0] for c in common), min(c[1] for c in common)
        if clo <= chi:
            a, b = _interval(draw, clo, chi)
            return f"{', '.join(picks)} {is_in} [{_fmt(a)}, {_fmt(b)}]"
    if kind == 8:  # a hole: not in
        return f"{element} {_sym(draw, 'not in', '∉')} {box}"
    if kind == 7:  # constants in the bounds
        numbers = [c for c, v in consts.items() if not isinstance(v, tuple)]
        if numbers:
            c = draw(st.sampled_from(numbers))
            return f"{element} {draw(st.sampled_from(['<=', '>=']))} {c}"
    return f"{element} {is_in} {box}"


@st.composite
def precondition(draw, groups: list[dict], consts: dict) -> str:
    """A union of boxes: atoms joined by ``and``, ``or`` and parentheses."""

    def conj() -> str:
        atoms = draw(st.lists(_pre_atom(groups, consts), min_size=1, max_size=3))
        text = f" {_sym(draw, 'and', '∧')} ".join(atoms)
        return f"({text})" if draw(st.booleans()) else text

    boxes = [conj() for _ in range(draw(st.integers(1, 3)))]
    text = f" {_sym(draw, 'or', '∨')} ".join(boxes)
    if draw(st.integers(0, 5)) == 0:
        text = f"{_sym(draw, 'If', 'if')} {text}"
    return text


# ---- the postcondition ---------------------------------------------------------------------


@st.composite
def _sum(draw, outs: list[str]) -> str:
    """A linear sum of terms: ``y0``, ``2*y1``, ``y0/2``, ``0.5*(y0 - y1)``, constants."""
    terms = []
    for i in range(draw(st.integers(1, 4))):
        y, z = draw(st.sampled_from(outs)), draw(st.sampled_from(outs))
        c = draw(number(0.1, 4))[1]
        implicit = [f"{c}{y}"] if "[" not in y else []  # `2y0` (NUMBER NAME), not `2y[0]`
        term = draw(
            st.sampled_from(
                [
                    y,
                    f"{c}*{y}",
                    f"{y}/{c}",
                    f"{c}*({y} - {z})",
                    c,
                    f"-{y}",
                    f"({y} + {z})",
                    f"{c} * -{y}",
                    *implicit,
                ]
            )
        )
        sign = "" if i == 0 else draw(st.sampled_from([" + ", " - "]))
        terms.append(sign + term)
    return "".join(terms)


def _out_list(draw, outs: list[str], out_groups: list[dict]) -> str:
    items = draw(st.lists(st.sampled_from(outs), min_size=1, max_size=3, unique=True))
    text = ", ".join(items)
    groups = [g for g in out_groups if not g["scalar"] and g["size"] > 1]
    if groups and draw(st.integers(0, 3)) == 0:
        g = draw(st.sampled_from(groups))
        text = f"{g['name']} except {g['elements'][0]}"
    return text


@st.composite
def _post_atom(draw, out_groups: list[dict]) -> str:
    outs = [e for g in out_groups for e in g["elements"]]
    lt = draw(st.sampled_from(["<", "<=", ">", ">=", "≤", "≥"]))
    kind = draw(st.integers(0, 9))
    y0 = draw(st.sampled_from(outs))
    rest = [o for o in outs if o != y0] or outs
    lst = _out_list(draw, rest, out_groups)
    if kind <= 2:
        return f"{draw(_sum(outs))} {lt} {draw(_sum(outs))}"
    if kind == 3:
        a, b = sorted([draw(number(-5, 5))[0], draw(number(-5, 5))[0]])
        return f"{y0} {_sym(draw, 'in', '∈')} [{_fmt(a)}, {_fmt(b)}]"
    if kind == 4:
        return f"{y0} {draw(st.sampled_from(['<', '<=']))} [{lst}]"
    if kind == 5:
        return f"[{lst}] {draw(st.sampled_from(['<', '<=']))} {y0}"
    if kind == 6:
        q = draw(st.sampled_from(["any", "all"]))
        side = draw(st.sampled_from([y0, _fmt(draw(number(-5, 5))[0])]))
        return draw(st.sampled_from([f"{q}({lst}) {lt} {side}", f"{side} {lt} {q}({lst})"]))
    if kind == 7:
        d = draw(st.sampled_from(["argmax", "argmin"]))
        return draw(
            st.sampled_from(
                [
                    f"{d} == {y0}",
                    f"{d} {_sym(draw, '!=', '≠')} {y0}",
                    f"{d} in [{lst}]",
                    f"{d} not in [{lst}]",
                    f"{d} ∉ [{lst}]",
                    f"{d}({y0}, {lst}) == {y0}",
                    f"{d}({lst}, {y0}) != {y0}",
                ]
            )
        )
    return f"{y0} {lt} {_fmt(draw(number(-5, 5))[0])}"


@st.composite
def postcondition(draw, out_groups: list[dict], depth: int = 2) -> str:
    """A boolean formula over output atoms: ``and``, ``or``, ``not``, parentheses."""
    if depth == 0 or draw(st.integers(0, 2)) == 0:
        return draw(_post_atom(out_groups))
    kind = draw(st.integers(0, 3))
    a = draw(postcondition(out_groups, depth - 1))
    if kind == 0:
        return f"{_sym(draw, 'not', '¬')} ({a})"
    b = draw(postcondition(out_groups, depth - 1))
    op = _sym(draw, "and", "∧") if kind == 1 else _sym(draw, "or", "∨")
    wrap = draw(st.booleans())
    return f"({a} {op} {b})" if wrap else f"{a} {op} {b}"


# ---- whole specs ---------------------------------------------------------------------------


@st.composite
def _lets(draw) -> tuple[list[str], dict]:
    lines, consts = [], {}
    for i in range(draw(st.integers(0, 3))):
        name = f"C{i}"
        kind = draw(st.integers(0, 3))
        if kind == 0:
            a, b = sorted([draw(number(0, 1))[0], draw(number(0, 1))[0]])
            lines.append(f"let {name} = [{_fmt(a)}, {_fmt(b)}]")
            consts[name] = (a, b)
        elif kind == 3 and any(not isinstance(v, tuple) for v in consts.values()):
            other = draw(st.sampled_from([c for c in consts if not isinstance(consts[c], tuple)]))
            lines.append(f"let {name} = [{other} - 0.25, {other} + 0.25]")
            consts[name] = (consts[other] - 0.25, consts[other] + 0.25)
        elif kind == 1 and consts:
            other = draw(
                st.sampled_from([c for c in consts if not isinstance(consts[c], tuple)] or ["1"])
            )
            lines.append(f"let {name} = ({other} + 1) / 4 - 2 * 0.125")
            consts[name] = 0.0
        else:
            value, text = draw(number(0, 1))
            lines.append(f"let {name} = {text}")
            consts[name] = value
    return lines, consts


@st.composite
def _family(draw, groups: list[dict], out_groups: list[dict]) -> str:
    """``for j in 0..k:`` over inputs and outputs of one group each, with ``{j}`` templates."""
    g = draw(st.sampled_from([g for g in groups if not g["scalar"]] or groups))
    o = draw(st.sampled_from([h for h in out_groups if not h["scalar"]] or out_groups))
    fits = min(g["size"], o["size"]) - 1
    k = fits + 1 if draw(st.integers(0, 7)) == 7 else draw(st.integers(0, max(fits, 0)))
    lo, hi = g["domain"] or (-1.0, 1.0)
    gn, on = g["name"], o["name"]
    x = draw(st.sampled_from([f"{gn}{{j}}", f"{gn}[{{j}}]"])) if not g["scalar"] else gn
    y = draw(st.sampled_from([f"{on}{{j}}", f"{on}[{{j}}]"])) if not o["scalar"] else on
    other = f"{on}{{{o['size']} - 1 - j}}" if not o["scalar"] else on
    post = draw(
        st.sampled_from(
            [
                f"{y} < [{other}]",
                f"{y} >= {other} - 1",
                f"argmax != {y}",
                f"{y} <= {_fmt(draw(number(0, 3))[0])}",
            ]
        )
    )
    pre = draw(
        st.sampled_from(
            [
                f"{x} in [{_fmt(lo)}, {_fmt(hi)}]",
                f"{x} <= {_fmt(lo)} + (j + 1) * {_fmt((hi - lo) / (k + 2))}",
            ]
        )
    )
    body = f'property fam_{{j}} "family member {{j}} of {{{k} + 1}}":\n        {pre} => {post}'
    if draw(st.integers(0, 4)) == 0:
        body = f"for i in 0..1:\n        {body.replace('fam_{j}', 'fam_{j}_{i}')}"
    return f"for j in 0..{k}:\n    {body}"


@st.composite
def valid_spec(draw) -> str:
    """A spec from the grammar, usually sized for the fuzz model and usually semantically valid."""
    n_in = draw(st.sampled_from([N_IN] * 16 + [1, 2, 4]))
    n_out = draw(st.sampled_from([N_OUT] * 16 + [1, 3]))
    groups = draw(_groups(IN_NAMES, n_in, True))
    out_groups = draw(_groups(OUT_NAMES, n_out, False))
    let_lines, consts = draw(_lets())
    decls = [
        f"inputs {', '.join(g['text'] for g in groups)}",
        f"outputs {', '.join(g['text'] for g in out_groups)}",
    ]
    if draw(st.booleans()):
        decls.reverse()
    lines = ["# generated by tests/fuzz/strategies.py", *decls, *let_lines, ""]
    names = set()
    for _ in range(draw(st.integers(1, 3))):
        name = draw(
            st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True).filter(
                lambda s: s not in KEYWORDS and not s.startswith("fam_")
            )
        )
        if name in names:
            continue
        names.add(name)
        doc = draw(st.sampled_from(["", ' "a docstring"', ' "ünïcödé ⇒ doc"']))
        pre = draw(precondition(groups, consts))
        post = draw(postcondition(out_groups))
        comment = draw(st.sampled_from(["", "  # a comment", ""]))
        lines.append(f"property {name}{doc}:{comment}\n    {pre} {_sym(draw, '=>', '⇒')} {post}")
    if draw(st.integers(0, 2)) == 0:
        lines.append(draw(_family(groups, out_groups)))
    return "\n".join(lines) + "\n"


# ---- mutations -----------------------------------------------------------------------------

_TOKEN = re.compile(
    r"\s+|#[^\n]*|\"[^\"\n]*\"|[A-Za-z_][A-Za-z0-9_]*"
    r"|\d+(?:\.\d+)?(?:[eE][+-]?\d+)?|\.\.|=>|->|<=|>=|==|!=|.",
    re.S,
)
GRAMMAR_TOKENS = (
    *KEYWORDS,
    "∈",
    "∉",
    "∧",
    "∨",
    "¬",
    "⇒",
    "≤",
    "≥",
    "≠",
    "=>",
    "->",
    "<=",
    ">=",
    "<",
    ">",
    "==",
    "!=",
    "=",
    "+",
    "-",
    "*",
    "/",
    "(",
    ")",
    "[",
    "]",
    "{",
    "}",
    ",",
    ":",
    "..",
    "x0",
    "y0",
    "y1",
    "0",
    "1",
    "1e308",
    "1e400",
    "-0",
    "0.5",
    '"doc"',
    "#",
    "\n",
    "x[3]",
    "x999",
    "{j}",
    "j",
)
WEIRD_CHARS = (
    "\u200b",
    "\u200d",
    "\ufeff",
    "\u0301",
    "\u0000",
    "\u202e",
    "\u2028",
    "\u00a0",
    "\u3000",
    "１",
    "０",
    "．",
    "٣",
    "߃",
    "²",
    "½",
    "ℌ",
    "𝟙",
    "Ⅻ",
    "ｘ",
    "ｙ",
    "—",
    "−",
    "\r",
    "\t",
    "\x0b",
    "\x0c",
    "\x7f",
    "😀",
    "\U0010ffff",
    "\ufffd",
    "é",
    "ǅ",
    "ß",
    "İ",
    "K",
)
BAD_BYTES = (
    b"\xff",
    b"\xfe",
    b"\xc0\x80",
    b"\xed\xa0\x80",
    b"\xed\xbf\xbf",
    b"\xf4\x90\x80\x80",
    b"\x80",
    b"\xe2\x88",
    b"\xef\xbb\xbf",
    b"\x00",
    b"\xff\xfe",
)


@st.composite
def mutated(draw, base: st.SearchStrategy[str]) -> bytes:
    """``base`` text with 1-6 token or character mutations, sometimes invalid bytes too."""
    text = draw(base)
    tokens = _TOKEN.findall(text) or [""]
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.integers(0, 7))
        i = draw(st.integers(0, len(tokens) - 1))
        if op == 0 and len(tokens) > 1:
            del tokens[i]
        elif op == 1:
            tokens.insert(i, tokens[i])
        elif op == 2:
            j = draw(st.integers(0, len(tokens) - 1))
            tokens[i], tokens[j] = tokens[j], tokens[i]
        elif op == 3:
            tokens[i] = draw(st.sampled_from(GRAMMAR_TOKENS))
        elif op == 4:
            tokens.insert(i, draw(st.sampled_from(GRAMMAR_TOKENS)) + " ")
        elif op == 5:
            at = draw(st.integers(0, len(tokens[i])))
            tokens[i] = tokens[i][:at] + draw(st.sampled_from(WEIRD_CHARS)) + tokens[i][at:]
        elif op == 6:  # replace ASCII digits by look-alikes
            tokens[i] = tokens[i].translate(
                str.maketrans(
                    "0123456789",
                    draw(
                        st.sampled_from(
                            ["０１２３４５６７８９", "٠١٢٣٤٥٦٧٨٩", "߀߁߂߃߄߅߆߇߈߉", "𝟎𝟏𝟐𝟑𝟒𝟓𝟔𝟕𝟖𝟗"]
                        )
                    ),
                )
            )
        else:
            tokens[i] = tokens[i] * draw(st.integers(2, 40))
    out = "".join(tokens)
    if draw(st.integers(0, 5)) == 0:
        out = out[: draw(st.integers(0, len(out)))]
    data = out.encode("utf-8", "surrogatepass")
    if draw(st.integers(0, 5)) == 0:
        at = draw(st.integers(0, len(data)))
        data = data[:at] + draw(st.sampled_from(BAD_BYTES)) + data[at:]
    return data


# ---- deep nesting and long inputs ------------------------------------------------------------

HEADER = "inputs x[3] in [0, 1]\noutputs y[2]\n"
DEPTH = st.one_of(
    st.integers(50, 300),
    st.integers(300, 3000),
    st.integers(90, 110),
    st.sampled_from([999, 1000, 3000]),
)


@st.composite
def deep_spec(draw) -> str:
    """Specs with one very deep or very long construct (depth or length 50-3000)."""
    n = draw(DEPTH)
    kind = draw(st.integers(0, 13))
    pre = "x0 <= 0.5"
    if kind == 0:  # parentheses around the postcondition
        return HEADER + f"property p: {pre} => {'(' * n}y0 < y1{')' * n}\n"
    if kind == 1:  # parentheses around the precondition
        return HEADER + f"property p: {'(' * n}{pre}{')' * n} => y0 < y1\n"
    if kind == 2:  # a long run of not
        word = draw(st.sampled_from(["not ", "¬", "not(", "¬ "]))
        close = ")" * n if word.endswith("(") else ""
        return HEADER + f"property p: {pre} => {word * n}y0 < y1{close}\n"
    if kind == 3:  # a long sum
        term = draw(st.sampled_from(["y0", "0.5*y1", "(y0 - y1)", "1"]))
        return HEADER + f"property p: {pre} => {' + '.join([term] * n)} > y1\n"
    if kind == 4:  # a long and-chain in the postcondition
        return HEADER + f"property p: {pre} => {' and '.join(['y0 < y1'] * n)}\n"
    if kind == 5:  # a long and/or chain in the precondition
        op = draw(st.sampled_from([" and ", " or "]))
        return HEADER + f"property p: {op.join(['x0 <= 0.5'] * n)} => y0 < y1\n"
    if kind == 6:  # nested lists
        return HEADER + f"property p: {pre} => y0 < {'[' * n}y1{']' * n}\n"
    if kind == 7:  # unary minus chain
        sign = draw(st.sampled_from(["-", "+", "- ", "-+"]))
        return HEADER + f"property p: {pre} => {sign * n}y0 < y1\n"
    if kind == 8:  # nested families
        head = "".join(f"for j{i} in 0..0:\n" for i in range(n))
        return HEADER + head + "property p: x0 <= 0.5 => y0 < y1\n"
    if kind == 9:  # constant arithmetic, deep
        return HEADER + f"let c = {'(' * n}1{' + 1)' * n}\nproperty p: x0 <= c => y0 < y1\n"
    if kind == 10:  # a chain of lets, doubling (overflows past 1024 steps)
        lets = "let c0 = 2\n" + "".join(f"let c{i + 1} = c{i} * c{i}\n" for i in range(n))
        return HEADER + lets + f"property p: x0 <= c{n} => y0 < y1\n"
    if kind == 11:  # nested braces in a template
        return HEADER + (
            f"for j in 0..1:\n  property p_{{j}}: x0 <= 0.5 => y{'{' * n}j{'}' * n} < y1\n"
        )
    if kind == 12:  # many properties or a long name / doc
        props = "".join(f"property p{i}: x0 <= 0.5 => y0 < y1\n" for i in range(n))
        long_name = f"property {'p' * n * 10}: {pre} => y0 < y1\n"
        long_doc = f'property p "{"d" * n * 30}": {pre} => y0 < y1\n'
        return HEADER + draw(st.sampled_from([props, long_name, long_doc]))
    # mixed nesting of parentheses, not and and/or
    inner = "y0 < y1"
    for i in range(n):
        inner = (
            draw(
                st.sampled_from(
                    [
                        f"({inner})",
                        f"not {inner}",
                        f"({inner} or y1 > y0)",
                        f"(y0 >= -9 and {inner})",
                    ]
                )
            )
            if i < 40
            else f"({inner})"
        )
    return HEADER + f"property p: {pre} => {inner}\n"


@st.composite
def edge_spec(draw) -> str:
    """Hand-picked edge values: huge or tiny numbers, sizes, ranges, indices and templates."""
    big = draw(
        st.sampled_from(
            [
                "1e308",
                "1e309",
                "1e-400",
                "-1e308",
                "17976931348623157" + "0" * 292,
                "9" * 400,
                "0." + "0" * 400 + "1",
                "1e99999999999",
                "123456789" * 5,
            ]
        )
    )
    size = draw(
        st.sampled_from(
            ["0", "1", "3", "1000001", "99999999999999999999", "2.5", "-1", "1e3", "3.0", "10**3"]
        )
    )
    kind = draw(st.integers(0, 10))
    if kind in (9, 10):  # limits that multiply: many family members, each with many boxes
        members = draw(st.sampled_from([10, 100, 1000, 10000, 100000]))
        ors = " and ".join(["(x0 <= 0.1 or x0 >= 0.2)"] * draw(st.integers(1, 12)))
        if kind == 10:  # the same through nested families
            side = int(members**0.5)
            return HEADER + (
                f"for i in 0..{side - 1}:\n for j in 0..{side - 1}:\n"
                f"  property p_{{i}}_{{j}}: {ors} => y0 < y1\n"
            )
        return HEADER + f"for j in 0..{members - 1}:\n  property p_{{j}}: {ors} => y0 < y1\n"
    if kind == 0:
        return f"inputs x[{size}] in [0, 1]\noutputs y[2]\nproperty p: x0 <= 0.5 => y0 < y1\n"
    if kind == 1:
        return HEADER + f"property p: x0 <= {big} => y0 < y1\n"
    if kind == 2:
        return HEADER + f"property p: x0 <= 0.5 => {big}*y0 < y1 + {big}\n"
    if kind == 3:
        return f"inputs x[3] in [-{big}, {big}]\noutputs y[2]\nproperty p: x0 <= 0.5 => y0 < y1\n"
    if kind == 4:
        return (
            f"inputs x[3] in [0, 1] -> [0, {big}]\noutputs y[2] in [0, 1] -> [{big}, 1]\n"
            "property p: x0 <= 0.5 => y0 < y1\n"
        )
    if kind == 5:
        hi = draw(st.sampled_from(["2", "100000", "100001", "10000000", big, "-1", "1.5"]))
        return HEADER + f"for j in 0..{hi}:\n  property p_{{j}}: x0 <= 0.5 => y0 < y1\n"
    if kind == 6:
        idx = draw(st.sampled_from(["3", "-1", "99999999999999999999", "1.5", big, "{j}", "2..0"]))
        return HEADER + f"property p: x[{idx}] <= 0.5 => y0 < y[{idx}]\n"
    if kind == 7:
        expr = draw(
            st.sampled_from(
                [
                    "j / 0",
                    "j * 1e308 * 10",
                    "2 ** j",
                    "j - 5",
                    "j / 2",
                    "1e308 * 1e308",
                    "-j",
                    "j..j",
                    "[j]",
                ]
            )
        )
        return HEADER + f"for j in 0..1:\n  property p_{{{expr}}}: x0 <= 0.5 => y{{{expr}}} < y1\n"
    pre = draw(
        st.sampled_from(
            [
                "x0 in [0.5, 0.5]",
                "x0 in [1, 0]",
                "x0 == 2",
                "x0 <= -1",
                "x0 in [-0, 0]",
                "x0 in [0, 1e-320]",
                "x0 >= 1 and x0 <= 0",
                "x0 < 0.5",
                "x0 != 0.5",
                "0.5 >= x0 >= 0.1",
                "x0 in [nan, 1]",
            ]
        )
    )
    return HEADER + f"property p: {pre} => y0 < y1\n"


# ---- VNN-LIB ---------------------------------------------------------------------------------


def _vnn_num(draw, lo: float = -2, hi: float = 2) -> str:
    value = draw(number(lo, hi))[0]
    return draw(st.sampled_from([repr(value), f"{value:.3e}", _fmt(value)]))


@st.composite
def _vnn_term(draw, n_out: int, depth: int = 2) -> str:
    y = f"Y_{draw(st.integers(0, n_out - 1))}"
    if depth == 0 or draw(st.booleans()):
        return draw(st.sampled_from([y, y, _vnn_num(draw)]))
    kind = draw(st.integers(0, 3))
    a = draw(_vnn_term(n_out, depth - 1))
    if kind == 0:
        return f"(+ {a} {draw(_vnn_term(n_out, depth - 1))})"
    if kind == 1:
        return f"(- {a} {draw(_vnn_term(n_out, depth - 1))})"
    if kind == 2:
        return f"(* {_vnn_num(draw, 0.1, 3)} {a})"
    return f"(/ {a} {_vnn_num(draw, 0.1, 3)})"


@st.composite
def _vnn_out(draw, n_out: int, depth: int = 2) -> str:
    if depth == 0 or draw(st.integers(0, 2)) == 0:
        op = draw(st.sampled_from(["<=", ">=", "<", ">"]))
        kind = draw(st.integers(0, 9))
        if kind == 9:
            return draw(st.sampled_from(["true", "false"]))
        if kind == 8:  # chained
            return (
                f"({op} {draw(_vnn_term(n_out))} {draw(_vnn_term(n_out))} {draw(_vnn_term(n_out))})"
            )
        return f"({op} {draw(_vnn_term(n_out))} {draw(_vnn_term(n_out))})"
    op = draw(st.sampled_from(["and", "or", "not"]))
    if op == "not":
        return f"(not {draw(_vnn_out(n_out, depth - 1))})"
    parts = [draw(_vnn_out(n_out, depth - 1)) for _ in range(draw(st.integers(1, 3)))]
    return f"({op} {' '.join(parts)})"


@st.composite
def valid_vnnlib(draw) -> str:
    """A VNN-LIB property: declarations, input bounds (plain or as an ``or`` of boxes), outputs."""
    n_in = draw(st.sampled_from([N_IN] * 12 + [2, 4]))
    n_out = draw(st.sampled_from([N_OUT] * 12 + [1, 3]))
    lines = ["; generated by tests/fuzz/strategies.py"]
    lines += [f"(declare-const X_{i} Real)" for i in range(n_in)]
    lines += [f"(declare-const Y_{j} Real)" for j in range(n_out)]

    def bounds() -> list[str]:
        out = []
        for i in range(n_in):
            a, b = sorted([draw(number(-1, 1))[0], draw(number(-1, 1))[0]])
            form = draw(st.integers(0, 5))
            if form == 0:  # a pin
                out.append(f"(= X_{i} {_fmt(a)})")
            elif form == 1:  # a chain, written backwards
                out.append(f"(>= {_fmt(b)} X_{i} {_fmt(a)})")
            else:
                out.append(f"({draw(st.sampled_from(['>=', '>']))} X_{i} {_fmt(a)})")
                out.append(f"(<= X_{i} {_fmt(b)})")
            if draw(st.integers(0, 9)) == 0:
                out.append("; a comment (with parentheses) ((\n")
        return out

    if draw(st.booleans()):
        lines += [b if b.startswith(";") else f"(assert {b})" for b in bounds()]
        lines.append(f"(assert {draw(_vnn_out(n_out))})")
    else:
        boxes = [
            f"(and {' '.join(bounds())} {draw(_vnn_out(n_out))})"
            for _ in range(draw(st.integers(1, 3)))
        ]
        lines.append(f"(assert (or {' '.join(boxes)}))")
    if draw(st.integers(0, 3)) == 0:
        lines.append("(check-sat)")
    return "\n".join(lines) + "\n"


VNN_HEADER = (
    "(declare-const X_0 Real)\n(declare-const X_1 Real)\n(declare-const X_2 Real)\n"
    "(declare-const Y_0 Real)\n(declare-const Y_1 Real)\n"
    "(assert (>= X_0 0))\n(assert (<= X_0 1))\n"
    "(assert (>= X_1 0))\n(assert (<= X_1 1))\n"
    "(assert (>= X_2 0))\n(assert (<= X_2 1))\n"
)


@st.composite
def deep_vnnlib(draw) -> str:
    """VNN-LIB with one deep or long construct (depth or length 50-3000)."""
    n = draw(DEPTH)
    kind = draw(st.integers(0, 7))
    if kind == 0:
        return VNN_HEADER + f"(assert {'(and ' * n}(<= Y_0 Y_1){')' * n})\n"
    if kind == 1:
        return VNN_HEADER + f"(assert {'(not ' * n}(<= Y_0 Y_1){')' * n})\n"
    if kind == 2:
        return VNN_HEADER + f"(assert (<= {'(+ Y_0 ' * n}Y_1{')' * n} 0))\n"
    if kind == 3:
        return VNN_HEADER + f"(assert (<= {'(- ' * n}Y_0{')' * n} Y_1))\n"
    if kind == 4:  # a conjunction of or-s: the expansion into terms is exponential
        ors = " ".join(f"(or (<= X_{i % 3} 0.5) (>= X_{i % 3} 0.25))" for i in range(min(n, 200)))
        return VNN_HEADER + f"(assert (and {ors} (<= Y_0 Y_1)))\n"
    if kind == 5:
        return VNN_HEADER + f"(assert {'(' * n}<= Y_0 Y_1{')' * n})\n"
    if kind == 6:
        return VNN_HEADER + "".join("(assert (<= Y_0 Y_1))\n" for _ in range(n))
    return "".join(f"(declare-const X_{i} Real)\n" for i in range(n)) + "(declare-const Y_0 Real)\n"


# ---- the strategies the tests draw from -------------------------------------------------------


def _utf8(s: st.SearchStrategy[str]) -> st.SearchStrategy[bytes]:
    return s.map(lambda t: t.encode("utf-8"))


IVS_VALID = _utf8(valid_spec())
IVS_MUTATED = mutated(st.one_of(valid_spec(), edge_spec()))
IVS_DEEP = st.one_of(_utf8(deep_spec()), mutated(deep_spec()))
IVS_EDGE = _utf8(edge_spec())
RANDOM_BYTES = st.one_of(
    st.binary(max_size=2000),
    st.text(max_size=500).map(lambda t: t.encode("utf-8", "surrogatepass")),
    st.lists(st.sampled_from(list(GRAMMAR_TOKENS) + list(WEIRD_CHARS)), max_size=80).map(
        lambda ts: " ".join(ts).encode("utf-8")
    ),
    st.sampled_from(["utf-16", "utf-32", "utf-8-sig", "latin-1"]).flatmap(
        lambda enc: valid_spec().map(lambda t: t.replace("∈", "in").encode(enc, "replace"))
    ),
)
VNN_VALID = _utf8(valid_vnnlib())
VNN_MUTATED = mutated(valid_vnnlib())
VNN_DEEP = st.one_of(_utf8(deep_vnnlib()), mutated(deep_vnnlib()))

# name -> (strategy, file suffix); the tests and bench/fuzz.py draw from these
ALL = {
    "ivs_valid": (IVS_VALID, ".ivs"),
    "ivs_mutated": (IVS_MUTATED, ".ivs"),
    "ivs_deep": (IVS_DEEP, ".ivs"),
    "ivs_edge": (IVS_EDGE, ".ivs"),
    "random_bytes": (RANDOM_BYTES, ".ivs"),
    "vnnlib_valid": (VNN_VALID, ".vnnlib"),
    "vnnlib_mutated": (VNN_MUTATED, ".vnnlib"),
    "vnnlib_deep": (VNN_DEEP, ".vnnlib"),
    "random_bytes_vnnlib": (RANDOM_BYTES, ".vnnlib"),
}
