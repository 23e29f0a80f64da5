"""Decisions of networks that end in Softmax or LogSoftmax, bounded on their logits.

The sign bounds (``ivspec.engine.heads``) against onnxruntime's own outputs of the whole
model on dense samples of random boxes, both methods, their linear functions too; exact
ties between two logits are never decided; whole checks: an argmax property VERIFIED is
never violated by 10^6 points, a VIOLATED one replays, a property on the probabilities
is refused.
"""

from __future__ import annotations

import numpy as np
import pytest
from onnx import helper, numpy_helper

import ivspec
from ivspec.engine.bounds import Bounder
from ivspec.errors import ModelError
from ivspec.network import load_network
from tests.engine import test_bounds as tb

HEADS = ("Softmax", "LogSoftmax")


def _model(head: str, seed: int, act: str = "Tanh", tie: bool = False, n_in=3, n_out=4, low=0.0):
    """x -> MatMul, Add, act -> MatMul, Add -> head; ``low`` is added to the last logit."""
    rng = np.random.default_rng(seed)
    w1 = rng.normal(0, 1.5, (n_in, 16)).astype(np.float32)
    b1 = rng.normal(0, 0.3, 16).astype(np.float32)
    w2 = rng.normal(0, 1.5, (16, n_out)).astype(np.float32)
    b2 = np.zeros(n_out, dtype=np.float32)
    b2[-1] = low
    if tie:  # outputs 0 and 1 are the same logit: onnxruntime's outputs tie exactly
        w2[:, 1] = w2[:, 0]
    nodes = [
        helper.make_node("MatMul", ["x", "W1"], ["h"]),
        helper.make_node("Add", ["h", "B1"], ["hb"]),
        helper.make_node(act, ["hb"], ["a"]),
        helper.make_node("MatMul", ["a", "W2"], ["zw"]),
        helper.make_node("Add", ["zw", "B2"], ["z"]),
        helper.make_node(head, ["z"], ["y"], axis=-1),
    ]
    named = (("W1", w1), ("B1", b1), ("W2", w2), ("B2", b2))
    inits = [numpy_helper.from_array(v, k) for k, v in named]
    graph = helper.make_graph(
        nodes,
        "g",
        [helper.make_tensor_value_info("x", 1, ["b", n_in])],
        [helper.make_tensor_value_info("y", 1, ["b", n_out])],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 7
    return load_network(model.SerializeToString())


def _atoms(n: int):
    """Every comparison y_j - y_k, and some scaled ones (2 (y_j - y_k))."""
    rows = []
    for j in range(n):
        for k in range(n):
            if j != k:
                row = np.zeros(n)
                row[j], row[k] = 1.0, -1.0
                rows.append(row * (2.0 if (j + k) % 3 == 0 else 1.0))
    return np.array(rows), np.zeros(len(rows))


@pytest.mark.parametrize("head", HEADS)
@pytest.mark.parametrize("act", ["Tanh", "Relu"])
@pytest.mark.parametrize("seed", range(3))
def test_sign_bounds_hold_for_onnxruntimes_outputs(head, act, seed):
    net = _model(head, seed, act)
    coeffs, consts = _atoms(net.n_outputs)
    rng = np.random.default_rng(100 + seed)
    lo, hi = tb._boxes(rng, net.n_inputs, 32, np.float32)
    x = tb._samples(rng, lo, hi, 200)
    values = tb._onnx_atoms(net, coeffs, consts, x)  # on onnxruntime's outputs of the model
    decided = 0
    for method in ("interval", "symbolic"):
        res = Bounder(net, coeffs, consts, method).bound(lo, hi, linear=True)
        pos, neg = res.lower >= 0.0, res.upper <= 0.0
        assert not np.any(pos & neg)
        assert np.all(values[np.broadcast_to(pos[:, None, :], values.shape)] > 0)
        assert np.all(values[np.broadcast_to(neg[:, None, :], values.shape)] < 0)
        decided += int(pos.sum() + neg.sum())
        # the sign functions: where one says so at a point, the atom is so there
        fn = res.linear
        low = np.einsum("bsn,bmn->bsm", x, fn.lower_coef) + fn.lower_const[:, None, :]
        up = np.einsum("bsn,bmn->bsm", x, fn.upper_coef) + fn.upper_const[:, None, :]
        slack = 1e-12 * (1 + np.abs(low) + np.abs(up))
        assert np.all(values[low > slack] > 0) and np.all(values[up < -slack] < 0)
    assert decided > 0.5 * 2 * values.shape[0] * values.shape[2]  # not vacuous


@pytest.mark.parametrize("head", HEADS)
def test_tied_logits_are_never_decided(head):
    """Outputs 0 and 1 have the same logit, so onnxruntime's outputs tie exactly: neither
    ``y0 > y1`` nor ``y0 < y1`` may be proven anywhere, however small the box."""
    net = _model(head, 7, tie=True)
    coeffs = np.array([[1.0, -1.0, 0, 0], [-1.0, 1.0, 0, 0], [1.0, 0, -1.0, 0]])
    rng = np.random.default_rng(3)
    x = rng.uniform(-2, 2, (64, net.n_inputs)).astype(np.float32).astype(np.float64)
    y = net.run_onnx(x)
    assert np.array_equal(y[:, 0], y[:, 1])
    for method in ("interval", "symbolic"):
        res = Bounder(net, coeffs, np.zeros(3), method).bound(x, x)
        assert np.all(res.lower[:, :2] < 0) and np.all(res.upper[:, :2] > 0)
        decided = (res.lower[:, 2] > 0) | (res.upper[:, 2] < 0)
        assert decided.mean() > 0.9  # a point box decides the others


SPEC = """
inputs x[3] in [-1, 1]
outputs y[4]
property never: x0 in [-1, 1] and x1 in [-1, 1] and x2 in [-1, 1] => argmax != y{never}
property sometimes: x0 in [-1, 1] and x1 in [-1, 1] and x2 in [-1, 1] => argmax != y{sometimes}
"""


@pytest.mark.parametrize("head", HEADS)
def test_decisions_verified_hold_and_violations_replay(head):
    """Action 3's logit is pushed down (by 12, against logits of a few units): "never
    chosen" is VERIFIED, and 10^6 points through onnxruntime never choose it."""
    net = _model(head, 11, n_out=4, low=-12.0)
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 1, (1_000_000, 3)).astype(np.float32).astype(np.float64)
    counts = np.bincount(np.argmax(net.run_onnx(x), axis=1), minlength=4)
    sometimes = int(np.argmax(counts))
    report = ivspec.check(
        net, ivspec.parse_spec(SPEC.format(never=3, sometimes=sometimes)), timeout=30
    )
    p_never, p_sometimes = report.properties
    assert p_never.verdict is ivspec.Verdict.VERIFIED and counts[3] == 0
    assert p_sometimes.verdict is ivspec.Verdict.VIOLATED and p_sometimes.counterexamples
    for cex in p_sometimes.counterexamples:
        out = net.run_onnx(np.asarray(cex.input, dtype=np.float64)[None])[0]
        assert int(np.argmax(out)) == sometimes and np.array_equal(out, cex.output)


def test_a_property_on_the_probabilities_is_refused():
    net = _model("Softmax", 1)
    spec = "inputs x[3] in [-1, 1]\noutputs y[4]\nproperty p: x0 in [0, 1] => y0 >= 0.9\n"
    with pytest.raises(ModelError) as info:
        ivspec.check(net, ivspec.parse_spec(spec), timeout=5)
    (diag,) = info.value.diagnostics
    assert diag.code == "M008" and "Softmax" in diag.message and "0.9" in diag.message
    with pytest.raises(ValueError, match="Softmax head"):
        Bounder(net, np.eye(4)[:1] - np.eye(4)[1:2], np.zeros(1)).bound_margin(
            np.zeros((1, 3)), np.ones((1, 3)), np.ones((1, 1))
        )
