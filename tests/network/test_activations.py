"""The activations in the loader: each op loads as the activation it computes, with its
parameters, matches onnxruntime within the propagated bound, and what cannot be bounded
is refused; the float64 functions the bounds evaluate are as accurate as assumed."""

from __future__ import annotations

import warnings

import mpmath
import numpy as np
import pytest

from ivspec.network import UnsupportedModelError, load_network
from ivspec.network.check import error_bound
from ivspec.network.network import FUNCTION_REL, Activation, elu, sigmoid, softplus
from tests.network.graphs import model_bytes, node

RNG = np.random.default_rng(11)
W = RNG.normal(0, 1.0, (4, 5))
B = RNG.normal(0, 0.3, 5)
W2 = RNG.normal(0, 1.0, (5, 3))


def _dense(act_nodes, extra=None, opset=13, dtype=np.float32, tail=True):
    """``x @ W + B -> act -> @ W2`` (or ending at the activation)."""
    nodes = [node("MatMul", ["x", "W"], ["h"]), node("Add", ["h", "B"], ["z"]), *act_nodes]
    inits = {"W": W, "B": B, **(extra or {})}
    if tail:
        nodes.append(node("MatMul", ["a", "W2"], ["y"]))
        inits["W2"] = W2
        out = ["batch", 3]
    else:
        nodes[-1].output[0] = "y"
        out = ["batch", 5]
    return model_bytes(nodes, inits, ["batch", 4], out, opset=opset, dtype=dtype)


def _matches(net, scale: float = 3.0) -> None:
    x = np.random.default_rng(3).uniform(-scale, scale, (200, net.n_inputs))
    x = x.astype(net.dtype).astype(np.float64)
    diff = np.abs(net.run_onnx(x) - net.forward(x))
    assert np.all(diff <= error_bound(net, x) * (1 + 2**-10))


CASES = [
    ([node("Tanh", ["z"], ["a"])], {}, 13, Activation("tanh")),
    ([node("Sigmoid", ["z"], ["a"])], {}, 13, Activation("sigmoid")),
    ([node("LeakyRelu", ["z"], ["a"])], {}, 13, Activation("leaky_relu", alpha=np.float32(0.01))),
    ([node("LeakyRelu", ["z"], ["a"], alpha=3.0)], {}, 13, Activation("leaky_relu", alpha=3.0)),
    ([node("LeakyRelu", ["z"], ["a"], alpha=0.0)], {}, 13, Activation("relu")),
    (
        [node("Clip", ["z", "lo", "hi"], ["a"])],
        {"lo": np.float32(0), "hi": np.float32(6)},
        13,
        Activation("clip", low=0.0, high=6.0),
    ),
    ([node("Clip", ["z", "", "hi"], ["a"])], {"hi": np.float32(0.5)}, 13, None),
    ([node("Clip", ["z", "lo"], ["a"])], {"lo": np.float32(0)}, 13, Activation("relu")),
    ([node("Clip", ["z"], ["a"], min=-1.0, max=1.0)], {}, 9, Activation("clip", low=-1, high=1)),
    (
        [node("HardSigmoid", ["z"], ["a"])],
        {},
        13,
        Activation("hard_sigmoid", alpha=np.float32(0.2), beta=0.5),
    ),
    ([node("Softplus", ["z"], ["a"])], {}, 13, Activation("softplus")),
    ([node("Elu", ["z"], ["a"])], {}, 13, Activation("elu", alpha=1.0)),
    ([node("Elu", ["z"], ["a"], alpha=0.3)], {}, 13, Activation("elu", alpha=np.float32(0.3))),
    ([node("Elu", ["z"], ["a"], alpha=2.5)], {}, 13, Activation("elu", alpha=2.5)),
    ([node("Elu", ["z"], ["a"], alpha=0.0)], {}, 13, Activation("relu")),
]


@pytest.mark.parametrize("nodes, extra, opset, want", CASES)
def test_each_activation_loads_as_what_it_computes(nodes, extra, opset, want):
    net = load_network(_dense(nodes, extra, opset))
    first = net.layers[0].activation
    if want is None:  # Clip with no min
        want = Activation("clip", low=-np.inf, high=0.5)
    assert first == want and net.layers[-1].activation.is_identity
    assert len(net.layers) == 2
    _matches(net)


@pytest.mark.parametrize("op", ["Tanh", "Sigmoid", "LeakyRelu", "Clip"])
def test_float64_models(op):
    extra = {"lo": -1.0, "hi": 1.0} if op == "Clip" else {}
    inputs = ["z", "lo", "hi"] if op == "Clip" else ["z"]
    net = load_network(_dense([node(op, inputs, ["a"])], extra, opset=17, dtype=np.float64))
    assert net.dtype == np.float64 and not net.layers[0].activation.is_identity
    _matches(net)


def test_activations_that_compute_nothing_are_dropped():
    for nodes, extra in (
        ([node("LeakyRelu", ["z"], ["a"], alpha=1.0)], {}),
        ([node("Clip", ["z"], ["a"])], {}),
    ):
        net = load_network(_dense(nodes, extra))
        assert len(net.layers) == 1
        _matches(net)


def test_activation_chains_on_the_input_and_at_the_output():
    # tanh(x) first, tanh(tanh(.)) in the middle, a sigmoid at the output
    nodes = [
        node("Tanh", ["x"], ["t0"]),
        node("MatMul", ["t0", "W"], ["h"]),
        node("Tanh", ["h"], ["t1"]),
        node("Tanh", ["t1"], ["t2"]),
        node("MatMul", ["t2", "W2"], ["o"]),
        node("Sigmoid", ["o"], ["y"]),
    ]
    net = load_network(model_bytes(nodes, {"W": W, "W2": W2}, ["batch", 4], ["batch", 3]))
    kinds = [layer.activation.kind for layer in net.layers]
    assert kinds == ["tanh", "tanh", "tanh", "sigmoid"]
    _matches(net)


@pytest.mark.parametrize(
    "nodes, extra, why",
    [
        ([node("Clip", ["z", "lo", "hi"], ["a"])], {"lo": 1.0, "hi": -1.0}, "not an interval"),
        ([node("Clip", ["z", "z"], ["a"])], {}, "depends on the input"),
        ([node("Clip", ["z", "lo"], ["a"])], {"lo": np.zeros(2)}, "not a scalar"),
        ([node("HardSigmoid", ["z"], ["a"], alpha=-0.2)], {}, "not positive"),
        ([node("LeakyRelu", ["z"], ["a"], alpha=float("inf"))], {}, "not finite"),
        ([node("Elu", ["z"], ["a"], alpha=-0.5)], {}, "negative"),
        ([node("Elu", ["z"], ["a"], alpha=float("inf"))], {}, "not finite"),
    ],
)
def test_activation_parameters_that_cannot_be_bounded_are_refused(nodes, extra, why):
    with pytest.raises(UnsupportedModelError) as info:
        load_network(_dense(nodes, extra))
    assert why in str(info.value) and info.value.op == nodes[0].op_type


@pytest.mark.parametrize("op", ["Softplus", "Elu"])
def test_softplus_and_elu_in_float64_are_refused(op):
    """onnxruntime has no float64 kernel for them (it would refuse the model itself)."""
    with pytest.raises(UnsupportedModelError, match="no float64 kernel") as info:
        load_network(_dense([node(op, ["z"], ["a"])], opset=17, dtype=np.float64))
    assert info.value.op == op


def test_softplus_and_elu_rows_one_at_a_time():
    """A batch of one row of 5 neurons: the last of each call takes Eigen's libm path."""
    for op in ("Softplus", "Elu"):
        net = load_network(_dense([node(op, ["z"], ["a"])]))
        x = np.random.default_rng(4).uniform(-3, 3, (40, 4)).astype(np.float32)
        rows = np.concatenate([net.run_onnx(row[None].astype(np.float64)) for row in x])
        diff = np.abs(rows - net.forward(x.astype(np.float64)))
        assert np.all(diff <= error_bound(net, x.astype(np.float64)) * (1 + 2**-10))


def test_an_activation_of_a_constant_is_refused():
    nodes = [node("Tanh", ["c"], ["t"]), node("Add", ["x", "t"], ["y"])]
    with pytest.raises(UnsupportedModelError, match="constant"):
        load_network(model_bytes(nodes, {"c": np.ones(4)}, ["batch", 4], ["batch", 4]))


def test_an_unmeasured_onnxruntime_is_warned_about(monkeypatch):
    import ivspec.network.ort_error as ort_error

    asked = []
    monkeypatch.setattr(
        ort_error, "check_runtime", lambda ops: asked.append(ops) or "not measured here"
    )
    with pytest.warns(RuntimeWarning, match="not measured here"):
        load_network(_dense([node("Tanh", ["z"], ["a"])]))
    with pytest.warns(RuntimeWarning, match="not measured here"):
        load_network(_dense([node("Softplus", ["z"], ["a"])]))
    assert asked == [{"Tanh"}, {"Softplus"}]  # the ops asked about; libc for Softplus/Elu
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # ReLU models need no measurement
        load_network(_dense([node("Relu", ["z"], ["a"])]))


def test_the_float64_functions_are_as_accurate_as_assumed():
    """``FUNCTION_REL`` (2^-44) is what the bounds assume of numpy's float64 tanh, exp,
    expm1 and log1p (and of ``sigmoid``, ``softplus`` and ``elu`` through them): measured
    here against mpmath, with room to spare, on arrays (numpy's vector loops) and scalars
    (libm)."""
    mpmath.mp.prec = 120
    rng = np.random.default_rng(0)
    z = np.concatenate(
        [
            rng.uniform(-1, 1, 1500) * 10.0 ** rng.uniform(-300, 1.5, 1500),
            rng.uniform(-700, 700, 300),
            rng.uniform(-20, 20, 1500),
        ]
    )
    for name, f, exact in (
        ("tanh", np.tanh, mpmath.tanh),
        ("exp", np.exp, mpmath.exp),
        ("sigmoid", sigmoid, lambda x: 1 / (1 + mpmath.exp(-x))),
        ("expm1", np.expm1, mpmath.expm1),
        ("log1p", lambda v: np.log1p(np.abs(v)), lambda x: mpmath.log1p(abs(x))),
        ("softplus", softplus, lambda x: mpmath.log1p(mpmath.exp(x))),
        ("elu", lambda v: elu(v, 1.75), lambda x: x if x >= 0 else 1.75 * mpmath.expm1(x)),
    ):
        values = f(z)
        scalars = np.array([f(np.float64(v)) for v in z[::50]])
        for points, got in ((z, values), (z[::50], scalars)):
            worst = 0.0
            for zi, vi in zip(points, got, strict=True):
                e = exact(mpmath.mpf(float(zi)))
                if abs(e) > 1e-290:  # the absolute slack covers the rest
                    worst = max(worst, float(abs((mpmath.mpf(float(vi)) - e) / e)))
            limit = FUNCTION_REL * {"sigmoid": 4, "softplus": 3, "elu": 2}.get(name, 1) / 16
            assert worst <= limit, (name, worst)
