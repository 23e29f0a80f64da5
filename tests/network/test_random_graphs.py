"""Random chains of supported ops load, pass the load-time check and match onnxruntime."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.network import load_network
from ivspec.network.check import check_against_onnxruntime
from tests.network.graphs import model_bytes, node


@pytest.mark.parametrize("seed", range(16))
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_random_chain(seed, dtype):
    rng = np.random.default_rng(1000 + seed)
    n_in = int(rng.integers(2, 7))
    opset, inits, nodes, n_out = _chain(seed, n_in)
    data = model_bytes(nodes, inits, ["batch", n_in], ["batch", n_out], opset=opset, dtype=dtype)
    net = load_network(data)
    assert (net.n_inputs, net.n_outputs) == (n_in, n_out)
    x = rng.uniform(-3, 3, (64, n_in)).astype(dtype).astype(np.float64)
    y_ort, y = net.run_onnx(x), net.forward(x)
    scale = 1e-3 if np.dtype(dtype) == np.float32 else 1e-10
    assert np.all(np.abs(y_ort - y) <= scale * (1 + np.abs(y)))
    assert check_against_onnxruntime(net, "random", samples=32, seed=seed) <= 1.0


def _chain(seed: int, n_in: int):
    rng = np.random.default_rng(seed)
    opset = int(rng.choice([8, 11, 13, 17, 21]))
    width = n_in
    nodes, inits = [], {}
    cur = "x"
    k = 0
    for _ in range(int(rng.integers(3, 10))):
        k += 1
        out = f"t{k}"
        kind = str(rng.choice(["elementwise", "matmul", "gemm", "bn", "relu", "shape", "id"]))
        if kind == "elementwise":
            op = str(rng.choice(["Add", "Sub", "Mul", "Div"]))
            c = rng.uniform(0.5, 2.0, width) * rng.choice([-1, 1], width)
            if rng.random() < 0.3:
                c = np.array(float(c[0]))
            inits[f"c{k}"] = c
            args = (
                [f"c{k}", cur]
                if op in ("Add", "Mul", "Sub") and rng.random() < 0.3
                else [cur, f"c{k}"]
            )
            nodes.append(node(op, args, [out]))
        elif kind == "matmul":
            new = int(rng.integers(2, 7))
            inits[f"w{k}"] = rng.normal(size=(width, new))
            nodes.append(node("MatMul", [cur, f"w{k}"], [out]))
            width = new
        elif kind == "gemm":
            new = int(rng.integers(2, 7))
            trans_b = int(rng.integers(2))
            w = rng.normal(size=(width, new))
            inits[f"w{k}"] = w.T if trans_b else w
            inits[f"b{k}"] = rng.normal(size=new)
            nodes.append(
                node(
                    "Gemm",
                    [cur, f"w{k}", f"b{k}"],
                    [out],
                    transB=trans_b,
                    alpha=float(rng.choice([1.0, 0.5, -2.0])),
                    beta=float(rng.choice([1.0, 3.0])),
                )
            )
            width = new
        elif kind == "bn":
            for name, value in (
                ("s", rng.uniform(0.5, 2, width)),
                ("o", rng.normal(size=width)),
                ("m", rng.normal(size=width)),
                ("v", rng.uniform(0.1, 2, width)),
            ):
                inits[f"{name}{k}"] = value
            nodes.append(
                node(
                    "BatchNormalization",
                    [cur] + [f"{n}{k}" for n in "somv"],
                    [out],
                    epsilon=float(rng.choice([1e-5, 1e-3])),
                )
            )
        elif kind == "relu":
            nodes.append(node("Relu", [cur], [out]))
        elif kind == "shape":
            if opset < 13:
                nodes.append(node("Unsqueeze", [cur], [f"u{k}"], axes=[2]))
                nodes.append(node("Squeeze", [f"u{k}"], [out], axes=[2]))
            else:
                inits[f"ax{k}"] = np.array([2], dtype=np.int64)
                nodes.append(node("Unsqueeze", [cur, f"ax{k}"], [f"u{k}"]))
                nodes.append(node("Squeeze", [f"u{k}", f"ax{k}"], [f"q{k}"]))
                nodes.append(node("Flatten", [f"q{k}"], [out], axis=1))
        else:
            nodes.append(node(str(rng.choice(["Identity", "Dropout"])), [cur], [out]))
        cur = out
    nodes.append(node("Identity", [cur], ["y"]))
    return opset, inits, nodes, width
