"""The models DRL libraries export load, with the glue exporters put around an MLP.

SB3's DQN ``q_net`` and PPO actor, a CleanRL ``nn.Sequential`` Q-network and a
Keras-style Dense chain, each built the way the library builds it (no download),
and the glue ops one by one (``Cast``, ``Shape``/``Gather``/``Concat``/``Slice``/
``ConstantOfShape`` chains computing a reshape target). Every load also runs the
loader's own check against onnxruntime; the tests compare again on fresh inputs.
"""

from __future__ import annotations

import importlib
import io
import os

import numpy as np
import pytest
from onnx import TensorProto, numpy_helper

import ivspec
from ivspec.network import UnsupportedModelError, load_network
from ivspec.network.check import error_bound
from tests.network.graphs import const_node, keras_dense, model_bytes, node, view_batch_nodes

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")

RNG = np.random.default_rng(7)
W = RNG.normal(0, 0.5, (4, 3))
B = RNG.normal(0, 0.1, 3)


def _need(module: str):
    """``module``, skipping where it is not installed; under CI (``CI`` set) its absence
    fails instead, since ``make test`` installs every optional test dependency."""
    if os.environ.get("CI"):
        return importlib.import_module(module)
    return pytest.importorskip(module)


def refused(data: bytes) -> UnsupportedModelError:
    with pytest.raises(UnsupportedModelError) as info:
        load_network(data)
    assert [d.code for d in info.value.diagnostics] == ["M002"]
    return info.value


def assert_matches(net, n_in: int, scale: float = 2.0) -> np.ndarray:
    """forward() against onnxruntime on fresh inputs, within the propagated rounding bound."""
    x = np.random.default_rng(3).uniform(-scale, scale, (64, n_in))
    x = x.astype(net.dtype).astype(np.float64)
    diff = np.abs(net.run_onnx(x) - net.forward(x))
    assert np.all(diff <= error_bound(net, x) * (1 + 2**-10))
    return x


# --- Cast -----------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_cast_to_the_same_type_is_the_identity(dtype):
    to = TensorProto.FLOAT if dtype == np.float32 else TensorProto.DOUBLE
    nodes = [node("Cast", ["x"], ["c"], to=to), node("Gemm", ["c", "W", "B"], ["y"])]
    net = load_network(
        model_bytes(nodes, {"W": W, "B": B}, ["batch", 4], ["batch", 3], dtype=dtype)
    )
    assert len(net.layers) == 1 and net.dtype == dtype
    np.testing.assert_array_equal(net.layers[0].weight, W.astype(dtype).T)
    assert_matches(net, 4)


def test_float64_input_cast_to_a_float32_model():
    """SB3's ``obs.float()`` on a float64 observation: the input is rounded once, which is
    the rounding of what a float32 model is fed; the network is the float32 model."""
    nodes = [
        node("Flatten", ["x"], ["f"]),
        node("Cast", ["f"], ["c"], to=TensorProto.FLOAT),
        node("Gemm", ["c", "W", "B"], ["h"]),
        node("Relu", ["h"], ["y"]),
    ]
    data = model_bytes(nodes, {"W": W, "B": B}, ["batch", 4], ["batch", 3], elem=11)
    net = load_network(_retype(data, {}, out_elem=1))
    assert net.dtype == np.float32 and len(net.layers) == 1
    x = assert_matches(net, 4)
    # onnxruntime rounds a float64 value as numpy does: the network of the rounded input
    raw = x + 1e-9
    np.testing.assert_array_equal(net.run_onnx(raw), net.run_onnx(raw.astype(np.float32)))


def _retype(data: bytes, inits: dict, out_elem: int) -> bytes:
    """``data`` with the named initializers stored in another type and the output's type set."""
    import onnx
    from onnx import numpy_helper

    model = onnx.load_model_from_string(data)
    for t in model.graph.initializer:
        if t.name in inits:
            t.CopyFrom(
                numpy_helper.from_array(numpy_helper.to_array(t).astype(inits[t.name]), t.name)
            )
    model.graph.output[0].type.tensor_type.elem_type = out_elem
    onnx.checker.check_model(model)
    return model.SerializeToString()


def test_float64_arithmetic_before_the_cast_is_refused():
    nodes = [
        node("Mul", ["x", "two"], ["m"], name="scale"),
        node("Cast", ["m"], ["c"], to=TensorProto.FLOAT),
        node("Gemm", ["c", "W", "B"], ["y"]),
    ]
    data = model_bytes(
        nodes, {"two": np.full(4, 2.0), "W": W, "B": B}, ["batch", 4], ["batch", 3], elem=11
    )
    err = refused(_retype(data, {"two": np.float64}, out_elem=1))
    assert err.op == "Mul" and err.node == "scale"
    assert "float64" in str(err) and "one precision per network" in str(err)


def test_a_rounding_cast_elsewhere_is_refused_with_why():
    """float32 -> float64 -> float32 inside a float32 model: the widening is refused (ivspec
    models one precision per network), naming the cast and the one rounding it accepts."""
    nodes = [
        node("Gemm", ["x", "W", "B"], ["h"]),
        node("Cast", ["h"], ["d"], name="widen", to=TensorProto.DOUBLE),
        node("Cast", ["d"], ["y"], to=TensorProto.FLOAT),
    ]
    err = refused(model_bytes(nodes, {"W": W, "B": B}, ["batch", 4], ["batch", 3]))
    assert err.op == "Cast" and err.node == "widen"
    assert "DOUBLE" in str(err) and "float64 input cast to float32" in str(err)


def test_a_float64_model_cannot_round_to_float32():
    nodes = [
        node("Cast", ["x"], ["c"], name="narrow", to=TensorProto.FLOAT),
        node("Cast", ["c"], ["y"], to=TensorProto.DOUBLE),
    ]
    err = refused(model_bytes(nodes, {}, ["batch", 4], ["batch", 4], dtype=np.float64))
    assert err.node == "narrow" and "computes in float64" in str(err)


@pytest.mark.parametrize("to,name", [(TensorProto.INT64, "INT64"), (TensorProto.BOOL, "BOOL")])
def test_cast_of_the_input_to_an_integer_type_is_refused(to, name):
    nodes = [
        node("Cast", ["x"], ["i"], name="to_int", to=to),
        node("Cast", ["i"], ["y"], to=TensorProto.FLOAT),
    ]
    err = refused(model_bytes(nodes, {}, ["batch", 4], ["batch", 4]))
    assert err.op == "Cast" and err.node == "to_int"
    assert name in str(err) and "not affine" in str(err)


def test_cast_of_constants_is_folded():
    """A float64 weight cast to float32 is the rounded weight; integer shapes cast between
    integer types are kept."""
    nodes = [
        node("Cast", ["W64"], ["W"], to=TensorProto.FLOAT),
        node("Cast", ["shape64"], ["shape32"], to=TensorProto.INT32),
        node("Cast", ["shape32"], ["shape"], to=TensorProto.INT64),
        node("Reshape", ["x", "shape"], ["r"]),
        node("MatMul", ["r", "W"], ["y"]),
    ]
    data = model_bytes(
        nodes,
        {"W64": W, "shape64": np.array([-1, 4], dtype=np.int64)},
        ["batch", 4],
        ["batch", 3],
    )
    data = _retype(data, {"W64": np.float64}, out_elem=1)
    net = load_network(data)
    np.testing.assert_array_equal(net.layers[0].weight, W.astype(np.float32).T)
    assert_matches(net, 4)


# --- constant shape computations --------------------------------------------------------------


@pytest.mark.parametrize("opset", [9, 13, 17])
@pytest.mark.parametrize("batch", ["batch", 1])
def test_view_by_the_batch_size(opset, batch):
    """torch's ``x.view(x.size(0), -1)``: Shape -> Gather -> Unsqueeze -> Concat -> Reshape,
    on the input and again after a layer (the batch axis followed through Gemm and Relu)."""
    nodes = [
        *view_batch_nodes("x", "v", opset),
        node("Gemm", ["v", "W", "B"], ["h"]),
        node("Relu", ["h"], ["a"]),
        *view_batch_nodes("a", "v2", opset, prefix="again"),
        node("MatMul", ["v2", "W2"], ["y"]),
    ]
    w2 = RNG.normal(0, 0.5, (3, 2))
    data = model_bytes(nodes, {"W": W, "B": B, "W2": w2}, [batch, 2, 2], [batch, 2], opset=opset)
    net = load_network(data)
    assert len(net.layers) == 2 and net.n_inputs == 4
    assert {"Shape", "Gather", "Concat"} <= set(net.ops)
    assert_matches(net, 4)


def test_keras_flatten_by_shape_slice_concat():
    """tf2onnx's Flatten: Slice(Shape(x), 0, 1) ++ [-1] as the target, on a [N, 1, 4]
    input through a MatMul that keeps the stacking axis."""
    nodes = [
        node("MatMul", ["x", "W"], ["h"]),  # [N, 1, 3]
        node("Shape", ["h"], ["s"]),
        const_node("starts", np.array([0], dtype=np.int64)),
        const_node("ends", np.array([1], dtype=np.int64)),
        node("Slice", ["s", "starts", "ends"], ["n"]),
        const_node("rest", np.array([-1], dtype=np.int64)),
        node("Concat", ["n", "rest"], ["target"], axis=0),
        node("Reshape", ["h", "target"], ["r"]),
        node("Add", ["r", "B"], ["y"]),
    ]
    net = load_network(model_bytes(nodes, {"W": W, "B": B}, ["unk__6", 1, 4], ["unk__6", 3]))
    assert len(net.layers) == 1 and "Slice" in net.ops
    assert_matches(net, 4)


def test_constant_of_shape_and_gather_on_constants():
    nodes = [
        const_node("dims", np.array([1, 3], dtype=np.int64)),
        node("ConstantOfShape", ["dims"], ["zeros"]),
        const_node("pick", np.array([2, 0, 1], dtype=np.int64)),
        node("Gather", ["Wt", "pick"], ["Wp"], axis=1),
        node("MatMul", ["x", "Wp"], ["h"]),
        node("Add", ["h", "zeros"], ["y"]),
    ]
    net = load_network(model_bytes(nodes, {"Wt": W}, ["batch", 4], ["batch", 3]))
    np.testing.assert_array_equal(net.layers[0].weight, W.astype(np.float32)[:, [2, 0, 1]].T)
    assert_matches(net, 4)


@pytest.mark.parametrize("op", ["Gather", "Slice", "Concat"])
def test_shape_ops_on_the_input_are_refused(op):
    if op == "Gather":
        nodes = [
            const_node("i", np.array([0, 1], dtype=np.int64)),
            node(op, ["x", "i"], ["y"], name="pick", axis=1),
        ]
    elif op == "Slice":
        nodes = [
            const_node("s", np.array([0], dtype=np.int64)),
            const_node("e", np.array([2], dtype=np.int64)),
            const_node("a", np.array([1], dtype=np.int64)),
            node(op, ["x", "s", "e", "a"], ["y"], name="pick"),
        ]
    else:
        nodes = [node(op, ["x", "x"], ["y"], name="pick", axis=1)]
    err = refused(model_bytes(nodes, {}, ["batch", 4], ["batch", None]))
    assert err.op == op and err.node == "pick" and "depends on the network input" in str(err)


def test_constant_of_a_batch_dependent_shape_is_refused():
    nodes = [
        node("Shape", ["x"], ["s"]),
        node("ConstantOfShape", ["s"], ["z"], name="zeros"),
        node("Add", ["x", "z"], ["y"]),
    ]
    err = refused(model_bytes(nodes, {}, ["batch", 4], ["batch", 4]))
    assert err.node == "zeros" and "depends on the batch size" in str(err)


def test_shape_after_the_batch_is_merged_is_refused():
    """Flatten(axis=0) merges the batch rows: the Shape after it is not known for every batch
    size, so it is not folded."""
    nodes = [
        node("Flatten", ["x"], ["f"], axis=0),
        node("Shape", ["f"], ["s"], name="shape_of_merged"),
        node("Reshape", ["f", "s"], ["y"]),
    ]
    err = refused(model_bytes(nodes, {}, ["batch", 4], [1, None]))
    assert err.node == "shape_of_merged" and "does not track" in str(err)


def test_the_batch_size_where_rows_do_not_stay_whole_is_refused():
    """A target ``[4, N]`` from a Shape mixes the batch rows of an ``[N, 4]`` input."""
    nodes = [
        node("Shape", ["x"], ["s"]),
        const_node("zero", np.array([0], dtype=np.int64)),
        node("Gather", ["s", "zero"], ["n"], axis=0),
        const_node("four", np.array([4], dtype=np.int64)),
        node("Concat", ["four", "n"], ["target"], axis=0),
        node("Reshape", ["x", "target"], ["y"], name="mix"),
    ]
    err = refused(model_bytes(nodes, {}, ["batch", 4], [4, None]))
    assert err.node == "mix" and "do not stay whole" in str(err)


# --- other architectures stay refused ---------------------------------------------------------


def test_conv_is_refused_naming_the_op():
    nodes = [node("Conv", ["x", "K"], ["y"], name="conv1", kernel_shape=[3, 3])]
    k = RNG.normal(0, 0.1, (2, 1, 3, 3))
    err = refused(model_bytes(nodes, {"K": k}, ["batch", 1, 8, 8], ["batch", 2, 6, 6]))
    assert err.op == "Conv" and err.node == "conv1" and "'Conv'" in str(err)


def test_cleanrl_atari_q_network_is_refused_naming_conv():
    """CleanRL's Atari QNetwork (``x / 255.0`` into Conv2d layers), exported with torch."""
    torch = _need("torch")
    nn = torch.nn
    net = nn.Sequential(
        nn.Conv2d(4, 8, 8, stride=4), nn.ReLU(), nn.Flatten(), nn.Linear(8 * 15 * 15, 6)
    )

    class QNetwork(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.network = net

        def forward(self, x):
            return self.network(x / 255.0)

    err = refused(_export(torch, QNetwork().eval(), torch.zeros(1, 4, 64, 64), 17, True))
    assert err.op == "Conv" and "'Conv'" in str(err)


# --- the export paths -------------------------------------------------------------------------


def _export(torch, module, dummy, opset: int, dynamic: bool) -> bytes:
    """``torch.onnx.export`` as SB3's "Exporting models" page shows (the TorchScript
    exporter; its dynamo exporter needs onnxscript)."""
    buffer = io.BytesIO()
    axes = {"dynamic_axes": {"input": {0: "batch"}}} if dynamic else {}
    torch.onnx.export(
        module, dummy, buffer, opset_version=opset, input_names=["input"], dynamo=False, **axes
    )
    return buffer.getvalue()


def _graph_ops(data: bytes) -> list[str]:
    import onnx

    return [n.op_type for n in onnx.load_model_from_string(data).graph.node]


SPEC = """
inputs x[4] in [-1, 1]
outputs y[2]
property bounded: x0 in [-0.5, 0.5] => y0 - y1 < 1000 and y0 - y1 > -1000
property huge: x0 in [-0.5, 0.5] => y0 > 1000
"""


def _check_runs(net) -> None:
    """ivspec.check decides a trivially true and a trivially false property; the
    counterexample replays in onnxruntime on the original file."""
    report = ivspec.check(net, ivspec.parse_spec(SPEC), timeout=20)
    bounded, huge = report.properties
    assert bounded.verdict is ivspec.Verdict.VERIFIED
    assert huge.verdict is ivspec.Verdict.VIOLATED and huge.counterexamples
    for cex in huge.counterexamples:
        y = net.run_onnx(np.asarray(cex.input, dtype=np.float64)[None])[0]
        assert not y[0] > 1000 and np.array_equal(y, cex.output)


@pytest.fixture(scope="module")
def cartpole():
    gym = _need("gymnasium")
    env = gym.make("CartPole-v1")
    yield env
    env.close()


@pytest.mark.parametrize("opset", [9, 17])
@pytest.mark.parametrize("dynamic", [False, True])
@pytest.mark.parametrize("obs_dtype", [np.float32, np.float64])
def test_sb3_dqn_q_net(cartpole, opset, dynamic, obs_dtype):
    """SB3's DQN: ``policy.q_net`` (its FlattenExtractor and the ``obs.float()`` Cast of
    SB3's preprocessing included) exported with torch.onnx.export after a few steps."""
    torch = _need("torch")
    sb3 = _need("stable_baselines3")
    gym = _need("gymnasium")
    env = (
        cartpole if obs_dtype == np.float32 else gym.wrappers.DtypeObservation(cartpole, obs_dtype)
    )
    model = sb3.DQN("MlpPolicy", env, learning_starts=0, batch_size=16, seed=0, device="cpu")
    model.learn(total_timesteps=48)
    q_net = model.policy.q_net.eval()
    dummy = torch.as_tensor(env.observation_space.sample()[None])
    data = _export(torch, q_net, dummy, opset, dynamic)
    ops = _graph_ops(data)
    assert ops[0] == "Cast" and "Flatten" in ops  # the glue around SB3's MLP
    net = load_network(data)
    assert net.dtype == np.float32 and (net.n_inputs, net.n_outputs) == (4, 2)
    assert [layer.relu for layer in net.layers] == [True, True, False]
    x = assert_matches(net, 4)
    with torch.no_grad():
        y_torch = q_net(torch.as_tensor(x, dtype=dummy.dtype)).double().numpy()
    np.testing.assert_allclose(net.forward(x), y_torch, rtol=1e-5, atol=1e-5)
    _check_runs(net)


def _ppo_actor(torch, policy, with_features: bool):
    """The OnnxablePolicy of SB3's export page, the actor only (``mlp_extractor`` +
    ``action_net``); ``with_features``: the policy's preprocessing and features extractor
    first, as ``policy.forward`` runs them."""

    class OnnxablePolicy(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.policy = policy

        def forward(self, observation):
            if with_features:
                observation = self.policy.extract_features(observation)
            action_hidden, _ = self.policy.mlp_extractor(observation)
            return self.policy.action_net(action_hidden)

    return OnnxablePolicy().eval()


@pytest.mark.parametrize("with_features", [False, True])
@pytest.mark.parametrize("dynamic", [False, True])
def test_sb3_ppo_actor_tanh_loads(cartpole, with_features, dynamic):
    """PPO's default MlpPolicy (Tanh): loads as Tanh layers, the glue before it folded;
    matches onnxruntime and torch, and check decides on it."""
    torch = _need("torch")
    sb3 = _need("stable_baselines3")
    model = sb3.PPO("MlpPolicy", cartpole, seed=0, device="cpu")
    actor = _ppo_actor(torch, model.policy, with_features)
    data = _export(torch, actor, torch.zeros(1, 4), 17, dynamic)
    ops = _graph_ops(data)
    first_tanh = ops.index("Tanh")
    if with_features:
        assert ops.index("Cast") < first_tanh and ops.index("Flatten") < first_tanh
    net = load_network(data)
    assert (net.n_inputs, net.n_outputs) == (4, 2)
    assert [layer.activation.kind for layer in net.layers] == ["tanh", "tanh", "identity"]
    x = assert_matches(net, 4)
    with torch.no_grad():
        y_torch = actor(torch.as_tensor(x, dtype=torch.float32)).double().numpy()
    np.testing.assert_allclose(net.forward(x), y_torch, rtol=1e-5, atol=1e-5)
    _check_runs(net)


@pytest.mark.parametrize("with_features", [False, True])
@pytest.mark.parametrize("dynamic", [False, True])
def test_sb3_ppo_actor_relu_loads(cartpole, with_features, dynamic):
    torch = _need("torch")
    sb3 = _need("stable_baselines3")
    model = sb3.PPO(
        "MlpPolicy", cartpole, seed=0, device="cpu", policy_kwargs=dict(activation_fn=torch.nn.ReLU)
    )
    actor = _ppo_actor(torch, model.policy, with_features)
    net = load_network(_export(torch, actor, torch.zeros(1, 4), 17, dynamic))
    assert (net.n_inputs, net.n_outputs) == (4, 2) and len(net.layers) == 3
    x = assert_matches(net, 4)
    with torch.no_grad():
        y_torch = actor(torch.as_tensor(x, dtype=torch.float32)).double().numpy()
    np.testing.assert_allclose(net.forward(x), y_torch, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("opset", [9, 13, 17])
def test_cleanrl_q_network(cartpole, opset):
    """CleanRL's dqn.py QNetwork: ``nn.Sequential`` of Linear/ReLU (120, 84)."""
    torch = _need("torch")
    nn = torch.nn
    obs, n_actions = cartpole.observation_space, cartpole.action_space.n

    class QNetwork(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.network = nn.Sequential(
                nn.Linear(int(np.array(obs.shape).prod()), 120),
                nn.ReLU(),
                nn.Linear(120, 84),
                nn.ReLU(),
                nn.Linear(84, n_actions),
            )

        def forward(self, x):
            return self.network(x)

    torch.manual_seed(1)
    q_network = QNetwork().eval()
    net = load_network(_export(torch, q_network, torch.zeros(1, 4), opset, opset != 13))
    assert [layer.n_out for layer in net.layers] == [120, 84, 2]
    x = assert_matches(net, 4)
    with torch.no_grad():
        y_torch = q_network(torch.as_tensor(x, dtype=torch.float32)).double().numpy()
    np.testing.assert_allclose(net.forward(x), y_torch, rtol=1e-5, atol=1e-5)
    _check_runs(net)


@pytest.mark.parametrize(
    "op, kind, act",
    [("Tanh", "tanh", np.tanh), ("Relu", "relu", lambda h: np.maximum(h, 0.0))],
)
def test_keras_dense_chain_loads(op, kind, act):
    nodes, inits = keras_dense([4, 16, 16, 2], op, src="input_1", dst="dense_2")
    data = model_bytes(
        nodes, inits, ["unk__6", 4], ["unk__6", 2], in_name="input_1", out_name="dense_2"
    )
    net = load_network(data)
    assert [layer.activation.kind for layer in net.layers] == [kind, kind, "identity"]
    x = assert_matches(net, 4)
    h = x
    for i in range(3):
        kernel = inits[f"sequential/dense_{i}/kernel"].astype(np.float32).astype(np.float64)
        bias = inits[f"sequential/dense_{i}/bias"].astype(np.float32).astype(np.float64)
        h = h @ kernel + bias
        h = act(h) if i < 2 else h
    np.testing.assert_allclose(net.forward(x), h, rtol=1e-12, atol=1e-12)
    _check_runs(net)


def test_tf2onnx_style_shape_chain():
    """Shape cast to int32 and back, Slice with a negative start and an INT64_MAX end,
    Reshape by ``[0, -1]`` (0 copies the batch dimension): the batch is followed through
    each, with a symbolic and with a fixed batch."""
    i64 = lambda *v: np.array(v, dtype=np.int64)  # noqa: E731
    nodes = [
        node("Shape", ["x"], ["s"]),
        node("Cast", ["s"], ["s32"], to=TensorProto.INT32),
        const_node("start", i64(-3)),
        const_node("end", i64(-2)),
        node("Slice", ["s32", "start", "end"], ["n32"]),
        node("Cast", ["n32"], ["n"], to=TensorProto.INT64),
        const_node("rest", i64(-1)),
        node("Concat", ["n", "rest"], ["target"], axis=0),
        node("Reshape", ["x", "target"], ["r"]),
        const_node("copy", i64(0, -1)),
        node("Reshape", ["r", "copy"], ["r2"]),
        node("Shape", ["r2"], ["s2"]),
        const_node("zero", i64(0)),
        const_node("huge", i64(2**63 - 1)),
        node("Slice", ["s2", "zero", "huge"], ["s3"]),
        node("Reshape", ["r2", "s3"], ["r3"]),
        node("MatMul", ["r3", "W"], ["y"]),
    ]
    for batch in ("N", 1):
        net = load_network(model_bytes(nodes, {"W": W}, [batch, 2, 2], [batch, 3]))
        assert len(net.layers) == 1
        assert_matches(net, 4)


def test_static_entries_of_a_shape_are_plain_integers():
    """``x.view(-1, x.size(1))`` and a ConstantOfShape of ``x.shape[1:]``: the entries
    picked are not the batch size, so they serve where only static integers may."""
    nodes = [
        node("Shape", ["x"], ["s"]),
        const_node("one", np.array(1, dtype=np.int64)),
        node("Gather", ["s", "one"], ["width"], axis=0),
        const_node("axes", np.array([0], dtype=np.int64)),
        node("Unsqueeze", ["width", "axes"], ["width1"]),
        const_node("minus", np.array([-1], dtype=np.int64)),
        node("Concat", ["minus", "width1"], ["target"], axis=0),
        node("Reshape", ["x", "target"], ["r"]),
        const_node("starts", np.array([1], dtype=np.int64)),
        const_node("ends", np.array([2], dtype=np.int64)),
        node("Slice", ["s", "starts", "ends"], ["tail"]),
        node(
            "ConstantOfShape",
            ["tail"],
            ["zeros"],
            value=numpy_helper.from_array(np.zeros(1, np.float32)),
        ),
        node("Add", ["r", "zeros"], ["a"]),
        node("MatMul", ["a", "W"], ["y"]),
    ]
    net = load_network(model_bytes(nodes, {"W": W}, ["batch", 4], ["batch", 3]))
    assert len(net.layers) == 1
    assert_matches(net, 4)
