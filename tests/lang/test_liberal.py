"""Specs written only from docs/language.md: valid ones lint clean, invalid ones fail on the
right line."""

from __future__ import annotations

import pytest

from ivspec.errors import SpecError
from ivspec.lang import lower, open_spec, parse_spec

H = "inputs x[3] in [0, 1]\noutputs y[4]\n"

VALID = {
    "paper": "inputs x[9]\noutputs y[12]\nlet D = [0, 1]\n"
             "property theta_0L: If x0 ∈ [1, 1] ∧ x1..x8 ∈ D ⇒ y0 < [y1..y11]\n",
    "bare_scalars": "inputs speed in [0, 10], angle in [-1, 1]\noutputs a, b, c\n"
                    "property p \"doc\": speed >= 5 and angle == 0 => a < [b, c]\n"
                    "property q: 0 <= speed <= 1 and angle in [-1, 1] => argmax != b\n",
    "brackets": H + "property p: x[0] in [0, 0.5] and x[1..2] in [0, 1] => y[0] > y[1]\n",
    "let_arith": "let W = 120 - 2\nlet LO = -W\nlet I = [LO / 120, 1e-3 * 2]\n"
                 "inputs x[2] in [-2, 2]\noutputs y[2]\nproperty p: x0 in I => y0 - y1 >= -0.5\n",
    "nested_family": "inputs x[6] in [0, 1]\noutputs y[12]\nfor i in 0..1:\n  for j in 0..2:\n"
                     "    property p_{i}_{j} \"i={i} j={j}\": x[{3*i+j}] in [1, 1] => "
                     "y{2*(3*i+j)} < [y except y{2*(3*i+j)}]\n",
    "or_pre": H + "property p: (x0 <= 0.1 or x0 >= 0.9) and x1 in [0, 1] => "
                 "not (y0 > y1) or y1 < 3\n",
    "comments": "# header\ninputs x[2] in [0, 1] # trailing\noutputs y[2]\n"
                "property p: # after colon\n   x0 in [0, 1]  # pre\n   => y0 > y1  # post\n",
    "unicode_ops": H + "property p: x0 ≤ 0.5 ∧ x1 ≥ 0.2 ⇒ y0 ≠ argmax ∨ ¬(y1 ≥ y2)\n",
    "any_all": H + "property p: x0 in [0, 1] => y0 > any(y1..y3) and all(y1, y2) < y3\n",
    "two_inputs_decls": "inputs joint[6] in [-120, 120] -> [0, 1]\ninputs target[3] in [0, 1]\n"
                        "outputs y[12]\nproperty p: joint0 in [120, 120] => y0 < [y1..y11]\n",
    "crlf": "inputs x[2] in [0, 1]\r\noutputs y[2]\r\nproperty p: x0 in [0, 1] => y0 > y1\r\n",
    "tabs": "inputs x[2] in [0, 1]\n\toutputs y[2]\nproperty p:\tx0 in [0, 1]\t=> y0 > y1\n",
    "whole_group_pre": "inputs joint[6], target[3] in [0, 1]\noutputs y[12]\n"
                       "property p: joint in [0, 1] and joint0 == 1 => y0 < [y1..y11]\n",
    "y2j": "inputs x[6] in [0, 1]\noutputs y[12]\nfor j in 0..5:\n"
           "    property theta_{j}L: x{j} in [1, 1] => y{2j} < [y except y{2j}]\n",
    "output_scaled": "inputs x[1] in [0, 1]\noutputs q[2] in [-10, 10] -> [0, 1]\n"
                     "property p: x0 in [0, 1] => q0 <= 5 and q1 >= -5\n",
    "reversed_bounds": H + "property p: 0.5 <= x0 and 1 >= x1 => 0 < y0\n",
    "chain_down": H + "property p: 1 >= x0 >= 0.5 => 1 > y0 > -1\n",
    "lowercase_if": H + "property p: if x0 in [0, 1] => y0 > y1\n",
    "left_right_names": "inputs left in [0, 1], right in [0, 1]\noutputs up, down\n"
                        "property p: left == 1 => up < down\n",
    "decl_after_use": "property p: x0 in D => y0 > y1\ninputs x[1] in D\noutputs y[2]\n"
                      "let D = [0, 1]\n",
}  # fmt: skip

INVALID = {
    "missing_arrow": (H + "property p: x0 in [0, 1] y0 > y1\n", 3),
    "missing_colon": (H + "property p x0 in [0, 1] => y0 > y1\n", 3),
    "bad_kw": (H + "proprety p: x0 in [0, 1] => y0 > y1\n", 3),
    "unclosed_paren": (H + "property p: (x0 in [0, 1] => y0 > y1\n", 3),
    "unclosed_list_multi": (
        H + "property p:\n  x0 in [0, 1] => y0 < [y1, y2\nproperty q: x0 in [0, 1] => y0 > y1\n",
        4,
    ),
    "scalar_index": (
        "inputs s in [0, 1]\noutputs y[2]\nproperty p: s[0] in [0, 1] => y0 > y1\n",
        3,
    ),
    "interval_number": (H + "property p: x0 in [0, 1] => y0 > [0, 1]\n", 3),
    "number_interval": (H + "property p: x0 in 0.5 => y0 > y1\n", 3),
    "out_in_pre": (H + "property p:\n x0 in [0, 1]\n and y0 > 1\n => y0 > y1\n", 5),
    "in_in_post": (H + "property p: x0 in [0, 1] =>\n  x1 > y1\n", 4),
    "dup_group": ("inputs x[3] in [0, 1]\ninputs x[2]\noutputs y[4]\n", 2),
    "dup_let": (H + "let D = 1\nlet D = 2\n", 4),
    "unknown_let": (H + "property p: x0 in E => y0 > y1\n", 3),
    "x_index_oob_pre": (H + "property p: x3 in [0, 1] => y0 > y1\n", 3),
    "family_oob": (H + "for j in 0..3:\n  property p{j}: x{j} in [0, 1] => y0 > y1\n", 4),
    "size_zero": ("inputs x[0]\noutputs y[2]\n", 1),
    "size_float": ("inputs x[1.5]\noutputs y[2]\n", 1),
    "empty_domain": ("inputs x[2] in [1, 0]\noutputs y[2]\n", 1),
    "eq_outputs": (H + "property p: x0 in [0, 1] =>\n   y0 != y1\n", 4),
    "bare_list_any": (H + "property p: x0 in [0, 1] => [y1, y2] > y0\n", 3),
    "unterminated_doc": (H + 'property p "doc: x0 in [0, 1] => y0 > y1\n', 3),
    "eof_family": (H + "for j in 0..3:\n", 3),
    "double_op": (H + "property p: x0 in [0, 1] => y0 >> y1\n", 3),
    "unknown_char": (H + "property p: x0 in [0, 1] => y0 > y1 @\n", 3),
    "empty_list": (H + "property p: x0 in [0, 1] => y0 < []\n", 3),
    "argmax_lt": (H + "property p: x0 in [0, 1] => argmax > 1\n", 3),
    "argmax_num": (H + "property p: x0 in [0, 1] => argmax == 1\n", 3),
    "nonlinear": (H + "property p: x0 in [0, 1] => y0 / y1 > 1\n", 3),
    "div0": (H + "let A = 1 / 0\n", 3),
    "neg_size": ("inputs x[-2]\n", 1),
    "unbounded": ("inputs x[3]\noutputs y[2]\nproperty p:\n  x0 in [0, 1] => y0 > y1\n", 3),
    "no_box": (H + "property p: x0 >= 2 and x0 <= 3 => y0 > y1\n", 3),
    "neg_eq_pre": (H + "property p: not x0 == 1 => y0 > y1\n", 3),
    "ne_pre": (H + "property p: x0 != 1 => y0 > y1\n", 3),
    "family_range_bad": (H + "for j in 5:\n property p: x0 in [0, 1] => y0 > y1\n", 3),
    "family_var_clash": (H + "for x in 0..1:\n property p{x}: x0 in [0, 1] => y0 > y1\n", 3),
    "template_unknown": (H + "property p{k}: x0 in [0, 1] => y0 > y1\n", 3),
    "docs_template_unknown": (H + 'property p "{k}": x0 in [0, 1] => y0 > y1\n', 3),
    "except_all": (H + "property p: x0 in [0, 1] => y0 < [y except y]\n", 3),
    "mixed_list": (H + "property p: x0 in [0, 1] => y0 < [y1, x1]\n", 3),
    "range_across": (
        "inputs x[2] in [0, 1]\noutputs a[2], b[2]\nproperty p: x0 in [0, 1] => a0 < [a1..b1]\n",
        3,
    ),
    "keyword_name": (H + "property for: x0 in [0, 1] => y0 > y1\n", 3),
    "output_range_in_cmp": (H + "property p: x0 in [0, 1] => y0..y2 > 1\n", 3),
    "let_interval_3": (H + "let D = [0, 1, 2]\n", 3),
    "single_eq": (H + "let D == 1\n", 3),
    "stray_close": (H + "property p: x0 in [0, 1]) => y0 > y1\n", 3),
    "const_compare": (H + "property p: x0 in [0, 1] => 1 > 0\n", 3),
    "pre_only_consts": (H + "property p: 1 < 2 => y0 > y1\n", 3),
    "whole_group_cmp": (H + "property p: x0 in [0, 1] => y > 1\n", 3),
    "chain_mixed": (H + "property p: 0 <= x0 >= 1 => y0 > y1\n", 3),
    "if_only": (H + "property p: If => y0 > y1\n", 3),
}


@pytest.mark.parametrize("source", VALID.values(), ids=VALID.keys())
def test_valid_specs_lint_clean(source):
    """Each is written as docs/language.md allows; none may warn."""
    spec = parse_spec(source)
    assert spec.warnings == ()
    assert len(lower(spec)) == len(spec.properties) >= 1


@pytest.mark.parametrize(("source", "line"), INVALID.values(), ids=INVALID.keys())
def test_invalid_specs_fail_on_their_line(source, line):
    with pytest.raises(SpecError) as info:
        lower(parse_spec(source))
    first = info.value.diagnostics[0]
    assert first.span is not None and first.span.line == line
    assert "Traceback" not in info.value.render()


def test_a_negative_template_index_names_the_family_value():
    source = H + "for j in 0..1:\n  property p{j}: x0 in [0, 1] => y{j - 1} > y3\n"
    with pytest.raises(SpecError) as info:
        parse_spec(source)
    (d,) = info.value.diagnostics
    assert (d.code, d.span.line) == ("E205", 4)
    assert d.message == "unknown output 'y-1' when j = 0 (outputs are y0..y3)"


def test_a_utf8_file_with_a_bom_reads(tmp_path):
    path = tmp_path / "bom.ivs"
    path.write_bytes(b"\xef\xbb\xbf" + (H + "property p: x0 in [0, 1] => y0 > y1\n").encode())
    assert [p.name for p in open_spec(path).properties] == ["p"]
