"""Only ASCII digits are numbers; odd characters are named by code point; indices in words."""

from __future__ import annotations

import pytest

from ivspec.errors import SpecError
from ivspec.lang import parse_spec
from ivspec.lang.parser import describe_char

H = "inputs x[2] in [0, 1]\noutputs y[2]\n"


def _only(text: str):
    with pytest.raises(SpecError) as info:
        parse_spec(text)
    (d,) = info.value.diagnostics
    return d


@pytest.mark.parametrize("digit", ["１", "٣", "۳", "१", "𝟙"])  # fullwidth, Arabic-Indic, ...
@pytest.mark.parametrize("where", ["size", "bound", "post", "let"])
def test_non_ascii_digits_are_refused(digit, where):
    text = {
        "size": f"inputs x[{digit}] in [0, 1]\noutputs y[2]\n",
        "bound": H + f"property p: x0 in [0, {digit}] => y0 > y1\n",
        "post": H + f"property p: x0 in [0, 1] => y0 > {digit}\n",
        "let": H + f"let K = 2{digit}\n",
    }[where]
    d = _only(text)
    assert d.code == "E103" and f"U+{ord(digit):04X}" in d.message
    assert d.help == "numbers are written with the ASCII digits 0-9"


@pytest.mark.parametrize(("char", "name"), [
    ("\u200b", "U+200B (ZERO WIDTH SPACE)"),
    ("\ufeff", "U+FEFF (ZERO WIDTH NO-BREAK SPACE)"),
    ("\u00a0", "U+00A0 (NO-BREAK SPACE)"),
    ("\x00", "U+0000 (a control character)"),
    ("\u202e", "U+202E (RIGHT-TO-LEFT OVERRIDE)"),
    ("\u0301", "U+0301 (COMBINING ACUTE ACCENT)"),
])  # fmt: skip
def test_invisible_characters_are_named_by_code_point(char, name):
    d = _only(H + f"property p: x0 in [0, 1]{char} => y0 > y1\n")
    assert d.code == "E103" and d.message == f"unexpected character {name}"
    assert (d.span.line, d.span.column) == (3, 25)


def test_visible_characters_keep_their_short_form():
    assert describe_char("$") == "'$'"
    assert describe_char("é") == "'é' (U+00E9 LATIN SMALL LETTER E WITH ACUTE)"


@pytest.mark.parametrize(("index", "code", "message"), [
    ("123456789012345678901234567890", "E203",
     "unknown output index 1.2345678901234568e+29 of 'y' (outputs are y0..y1)"),
    ("1e300", "E203", "unknown output index 1e+300 of 'y' (outputs are y0..y1)"),
    ("7", "E203", "unknown output 'y7' (outputs are y0..y1)"),
    ("1.5", "E312", "an index must be an integer, not 1.5"),
])  # fmt: skip
def test_an_index_is_never_printed_as_a_float_element_name(index, code, message):
    d = _only(H + f"property p: x0 in [0, 1] => y[{index}] > 0\n")
    assert (d.code, d.message) == (code, message)
