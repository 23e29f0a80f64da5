"""Every ```ivs example in docs/language.md, and every shipped spec, is tested."""

from __future__ import annotations

import pytest

from ivspec.errors import SpecError
from ivspec.lang import open_spec, parse_spec
from ivspec.lang.format import format_spec
from ivspec.lang.parser import parse_ast
from tests.lang.helpers import REPO, doc_examples

EXAMPLES = doc_examples()


def test_the_docs_have_examples_of_each_kind():
    kinds = {next(iter(attrs), "clean") for _, attrs, _ in EXAMPLES}
    assert kinds == {"clean", "error", "warning"}
    assert len(EXAMPLES) >= 20


@pytest.mark.parametrize(("attrs", "text"), [e[1:] for e in EXAMPLES], ids=[e[0] for e in EXAMPLES])
def test_doc_example(attrs, text):
    if "error" in attrs:
        with pytest.raises(SpecError) as info:
            parse_spec(text)
        first = info.value.diagnostics[0]
        assert (first.code, first.span.line) == (attrs["error"], int(attrs["line"]))
        return
    spec = parse_spec(text)
    found = [(w.code, w.span.line) for w in spec.warnings]
    if "warning" in attrs:
        assert found == [(attrs["warning"], int(attrs["line"]))]
    else:
        assert found == []
        assert spec.properties
    canonical = format_spec(parse_ast(text), text)
    assert parse_ast(canonical) == parse_ast(text)


@pytest.mark.parametrize("path", sorted((REPO / "specs").glob("*.ivs")), ids=lambda p: p.name)
def test_shipped_specs_lint_clean_and_are_canonical(path):
    spec = open_spec(path)
    assert spec.warnings == ()
    text = path.read_text(encoding="utf-8")
    assert format_spec(parse_ast(text, str(path)), text) == text
