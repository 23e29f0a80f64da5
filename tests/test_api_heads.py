"""A property a Softmax/LogSoftmax head does not decide is refused (M008) before any
property runs: at the atom as written when the API lowers spec text, a file or a Spec,
at the property's source for problems built in code; decisions still run."""

from __future__ import annotations

import numpy as np
import pytest

import ivspec
from ivspec.engine import heads
from ivspec.errors import ModelError
from ivspec.problem import AtomRef, Case, Or, Problem, head_compares
from tests.engine.test_head_soundness import _model

HEADER = "inputs x[3] in [-1, 1]\noutputs y[4]\n"
DECISION = "property never: x0 in [-1, 1] => argmax != y3\n"
PROBABILITY = "property sure: x0 in [0, 1] => y0 < y1 or y0 >= 0.9\n"  # y0 >= 0.9: 4:43-51


@pytest.fixture
def no_engine(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("a property ran")

    monkeypatch.setattr("ivspec.api.verify", boom)


@pytest.mark.parametrize("head", ["Softmax", "LogSoftmax"])
def test_spec_text_is_refused_at_the_atom_before_any_property_runs(head, no_engine):
    net = _model(head, 1)
    with pytest.raises(ModelError) as info:
        ivspec.iter_check(net, ivspec.parse_spec(HEADER + DECISION + PROBABILITY, "p.ivs"))
    (diag,) = info.value.diagnostics
    assert diag.code == "M008" and head in diag.message and "'sure'" in diag.message
    assert "+1*y0 -0.9" in diag.message
    assert (diag.span.file, diag.span.line, diag.span.column) == ("p.ivs", 4, 43)
    assert (diag.span.end_line, diag.span.end_column) == (4, 51)  # y0 >= 0.9
    text = info.value.render()
    assert text.startswith("p.ivs:4:43: error[M008]")
    assert "  4 | property sure:" in text and "\n    | " + " " * 42 + "^" * 9 + "\n" in text


def test_a_spec_file_is_refused_at_the_atom(tmp_path, no_engine):
    path = tmp_path / "p.ivs"
    path.write_text(HEADER + DECISION + PROBABILITY)
    with pytest.raises(ModelError) as info:
        ivspec.check(_model("Softmax", 1), path)
    (diag,) = info.value.diagnostics
    assert (diag.span.file, diag.span.line, diag.span.column) == (str(path), 4, 43)
    assert info.value.sources[str(path)].startswith(HEADER)  # the caret's source


VNNLIB = """; the unsafe region
(declare-const X_0 Real)
(declare-const X_1 Real)
(declare-const X_2 Real)
(declare-const Y_0 Real)
(declare-const Y_1 Real)
(declare-const Y_2 Real)
(declare-const Y_3 Real)
(assert (>= X_0 0.0))
(assert (<= X_0 1.0))
(assert (>= X_1 0.0))
(assert (<= X_1 1.0))
(assert (>= X_2 0.0))
(assert (<= X_2 1.0))
(assert (or (>= Y_0 Y_1) (>= Y_0 0.9)))
"""


def test_a_vnnlib_file_is_refused_at_the_comparison(tmp_path, no_engine):
    path = tmp_path / "p.vnnlib"
    path.write_text(VNNLIB)
    with pytest.raises(ModelError) as info:
        ivspec.check(_model("Softmax", 1), path)
    (diag,) = info.value.diagnostics
    assert diag.code == "M008" and "0.9" in diag.message
    assert (diag.span.line, diag.span.column, diag.span.end_column) == (15, 26, 37)
    assert "(>= Y_0 0.9)" in info.value.render()


def test_the_same_vnnlib_decision_alone_runs(tmp_path):
    path = tmp_path / "p.vnnlib"
    path.write_text(VNNLIB.replace("(or (>= Y_0 Y_1) (>= Y_0 0.9))", "(>= Y_0 Y_1)"))
    (result,) = ivspec.check(_model("Softmax", 1), path, timeout=10).properties
    assert result.ran


def _comparison(n: int, j: int, k: int, const: float = 0.0) -> Case:
    row = np.zeros((1, n))
    row[0, j], row[0, k] = 1.0, -1.0
    return Case(np.zeros((1, 3)), np.ones((1, 3)), row, [const], [True], AtomRef(0))


def test_problems_built_in_code_are_refused_before_the_first_result(no_engine):
    """Before this check, the first problem ran and the second failed mid-run."""
    fine = Problem.unscaled("fine", [_comparison(4, 0, 1)])
    bad = Problem.unscaled("bad", [_comparison(4, 0, 1), _comparison(4, 2, 3, const=-0.5)])
    with pytest.raises(ModelError) as info:
        ivspec.iter_check(_model("Softmax", 1), [fine, bad])
    (diag,) = info.value.diagnostics
    assert diag.code == "M008" and "'bad'" in diag.message and "-0.5" in diag.message
    assert diag.span is None  # built in code: no source


def test_an_unselected_problem_is_not_checked(no_engine):
    """``properties=`` runs only the matching ones: an unselected refusal stops nothing."""
    bad = Problem.unscaled("bad", [_comparison(4, 2, 3, const=-0.5)])
    fine = Problem.unscaled("fine", [_comparison(4, 0, 1)])
    with pytest.raises(AssertionError, match="a property ran"):
        list(ivspec.iter_check(_model("Softmax", 1), [bad, fine], properties="fine"))


def test_decisions_on_a_head_model_still_run():
    net = _model("Softmax", 11, low=-12.0)  # output 3 is never chosen
    spec = HEADER + DECISION + "property order: x0 in [-1, 1] => y0 < [y1..y3] or y3 < y0\n"
    report = ivspec.check(net, ivspec.parse_spec(spec), timeout=30)
    never, order = report.properties
    assert never.verdict is ivspec.Verdict.VERIFIED
    assert order.ran and order.verdict is not None


def test_the_rule_is_the_bounders():
    """``compared`` is what ``HeadAtoms.of`` accepts: lam (y_j - y_k), lam > 0, no constant."""
    assert head_compares(np.array([0.0, 2.0, -2.0]), 0.0) == (1, 2)
    assert head_compares(np.array([-0.5, 0.0, 0.5]), 0.0) == (2, 0)
    for row, const in [
        ([1.0, -1.0, 0.0], 0.1),  # a constant
        ([1.0, -0.5, 0.0], 0.0),  # outputs scaled differently
        ([1.0, 0.0, 0.0], -0.9),  # a probability
        ([1.0, 1.0, -2.0], 0.0),  # a sum
        ([0.0, 0.0, 0.0], 1.0),  # a constant atom
    ]:
        assert head_compares(np.array(row), const) is None
        with pytest.raises(ModelError):
            heads.HeadAtoms.of("Softmax", 3, np.array([row]), np.array([const]))
    atoms = heads.HeadAtoms.of("Softmax", 3, np.array([[0.0, 2.0, -2.0]]), np.zeros(1))
    assert atoms.atoms.tolist() == [[1, 2]]


def test_too_many_outputs_is_refused_before_any_property_runs(no_engine):
    n = heads.MAX_OUTPUTS + 1
    problem = Problem.unscaled("p", [_comparison(n, 0, 1)])
    with pytest.raises(ModelError, match="at most 256"):
        heads.check_problems("Softmax", n, [problem])
    heads.check_problems(None, n, [Problem.unscaled("q", [_comparison(n, 0, 1, 1.0)])])


def test_an_or_of_decided_atoms_passes():
    case = Case(
        np.zeros((1, 3)),
        np.ones((1, 3)),
        np.array([[1.0, -1.0, 0, 0], [0, 0, -3.0, 3.0]]),
        np.zeros(2),
        [True, False],
        Or((AtomRef(0), AtomRef(1))),
    )
    heads.check_problems("LogSoftmax", 4, [Problem.unscaled("p", [case])])
