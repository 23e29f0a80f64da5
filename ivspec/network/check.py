"""A loaded network against onnxruntime: the propagated rounding bound and the load-time check."""

from __future__ import annotations

import numpy as np

from ivspec.floats import FLOAT32_UNIT, FLOAT64_UNIT, gamma
from ivspec.network.network import SOFTMAX_ABS, Network, declared_input, softmax_error

CHECK_SAMPLES = 8
"""Random inputs (uniform in [-1, 1], plus the origin) replayed at load time."""
_GROW = 1.0 + 2.0**-30
"""Per layer, covers the float64 rounding of this bound's own evaluation (generously)."""


def error_bound(network: Network, x: np.ndarray) -> np.ndarray:
    """(B, n_out) bound on ``|network.run_onnx(x) - network.forward(x)|``.

    ``x`` must be representable in the model's precision (it is what
    onnxruntime is fed). Two gaps are tracked against the exact real network:
    onnxruntime's (``AffineLayer.err_*``, and ``Activation.output_error`` for its
    activations) and ``forward``'s own float64 rounding (``Activation.forward_error``);
    both grow through later layers by ``|W|`` and each activation's Lipschitz constant.
    """
    a = np.atleast_2d(np.asarray(x, dtype=np.float64))
    d_ort = np.zeros_like(a)  # |onnxruntime - exact|
    d_fwd = np.zeros_like(a)  # |forward - exact|
    with np.errstate(over="ignore", invalid="ignore"):  # an infinite bound is sound
        return _error_bound(network, a, d_ort, d_fwd)


def _error_bound(network: Network, a, d_ort, d_fwd) -> np.ndarray:
    for layer in network.layers:
        w_abs = np.abs(layer.weight)
        a_abs = np.abs(a)
        g64 = gamma(layer.n_in + 2, FLOAT64_UNIT)
        fwd = d_fwd @ w_abs.T + g64 * (a_abs @ w_abs.T + np.abs(layer.bias))
        mag = a_abs + d_fwd + d_ort  # bounds |onnxruntime's input to this layer|
        ort = (
            d_ort @ w_abs.T
            + layer.err_rel * (mag @ layer.err_weight.T + layer.err_bias)
            + layer.err_abs
        )
        d_fwd, d_ort = fwd * _GROW, ort * _GROW
        z = a @ layer.weight.T + layer.bias
        a = layer.activation(z)
        if layer.activation.kind not in ("identity", "relu"):  # ReLU: 1-Lipschitz, exact
            d_fwd, d_ort = _through(layer, z, a, d_fwd, d_ort, network.dtype)
    if network.head is not None:
        return head_bound(network.head, a, (d_ort + d_fwd) * _GROW)
    return (d_ort + d_fwd) * _GROW


def head_bound(head: str, y: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(B, n) bound on ``|onnxruntime's head of its logits - float64 head of y|`` when
    onnxruntime's logits are within ``d`` of ``y`` (for the load-time check; the engine
    never bounds the probabilities). A row moved by at most ``D`` changes each softmax
    output by a factor ``e^(+-2D)`` and each log-softmax one by ``2D``; onnxruntime's own
    rounding of ``t = y - max`` adds ``u |t|`` to that, its Softmax ``softmax_error(n)``, and its
    LogSoftmax ``u |t - L|`` and the error of ``L = log sum`` (``softmax_error`` again)."""
    from ivspec.network.network import apply_head

    u = FLOAT32_UNIT
    rho = softmax_error(y.shape[1])
    shift = d.max(axis=1, keepdims=True)
    spread = (y.max(axis=1, keepdims=True) - y.min(axis=1, keepdims=True)) + 2 * shift
    out = apply_head(head, y)
    if head == "Softmax":
        grow = np.expm1(2.0 * (shift + u * spread))
        bound = out * (grow * (1.0 + rho) + rho) + 2.0 * SOFTMAX_ABS
    else:
        top = np.log(y.shape[1]) + 1.0
        bound = 2.0 * shift + u * (2.0 * spread + top) + rho * top
    return (bound + 1e-13 * (1.0 + np.abs(out))) * _GROW


def _through(layer, z, a, d_fwd, d_ort, dtype):
    """(d_fwd, d_ort) past an activation ``g``: ``|g64(z) - g(exact)| <= L d_fwd + its
    float64 error``, and onnxruntime's ``|onnx_g(z') - g(exact)| <= L d_ort + onnx_g's
    error`` on the interval where ``z'`` (onnxruntime's pre-activation) lies."""
    act = layer.activation
    lip = act.lipschitz
    reach = d_fwd + d_ort  # |z' - z| <= |z' - exact| + |exact - z|
    ort_err = act.output_error(z - reach, z + reach, dtype)
    fwd = (lip * d_fwd + act.forward_error(z, a)) * _GROW
    ort = (lip * d_ort + ort_err) * _GROW
    return fwd, ort


def check_against_onnxruntime(
    network: Network,
    label: str,
    boundaries: tuple[str, ...] = (),
    samples: int = CHECK_SAMPLES,
    seed: int = 0,
) -> float:
    """Replay random inputs in onnxruntime; raise unless the network built agrees.

    ``boundaries`` names the ONNX tensors between layers (the network input,
    then each layer's output). When given, every layer is checked on
    onnxruntime's own intermediate values against its rounding contract, which
    is tight; the final outputs of the original model are always checked
    against :func:`error_bound`. Returns the largest ratio difference / bound
    seen (<= 1 when it passes).
    """
    from ivspec.errors import Diagnostic, ModelError

    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, size=(samples, network.n_inputs))
    x = np.vstack([np.zeros((1, network.n_inputs)), x]).astype(network.dtype).astype(np.float64)
    try:
        y_ort = network.run_onnx(x)
        inner = _run_with_outputs(network, x, boundaries) if boundaries else None
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own types
        batch = network.input_shape[0] if network.input_shape else None
        hint = (
            " (the input declares a symbolic batch dimension: does the model accept "
            "several rows at once?)"
            if batch is None
            else ""
        )
        raise ModelError(
            Diagnostic("M004", f"{label}: onnxruntime cannot run the model{hint}: {exc}".strip())
        ) from None
    if y_ort.shape != (x.shape[0], network.n_outputs):
        raise ModelError(
            Diagnostic(
                "M004",
                f"{label}: onnxruntime returns {y_ort.size // max(1, x.shape[0])} values per "
                f"input, the network built has {network.n_outputs} outputs",
            )
        )
    with np.errstate(over="ignore", invalid="ignore"):  # _compare refuses what overflows
        mine_out = network.forward(x)  # through the head, if any
    worst = 0.0
    if inner is not None:  # layer by layer first: a failure names its layer
        for k, layer in enumerate(network.layers):
            a, z = inner[k], inner[k + 1]
            if a.shape[1] != layer.n_in or z.shape[1] != layer.n_out:
                raise ModelError(
                    Diagnostic(
                        "M004",
                        f"{label}: layer {k} of the network built does not match the "
                        f"model's tensors '{boundaries[k]}' -> '{boundaries[k + 1]}'",
                    )
                )
            with np.errstate(over="ignore", invalid="ignore"):  # checked by _compare
                mine = a @ layer.weight.T + layer.bias
                a_abs = np.abs(a)
                own = gamma(layer.n_in + 2, FLOAT64_UNIT) * (
                    a_abs @ np.abs(layer.weight).T + np.abs(layer.bias)
                )
                bound = (
                    layer.err_rel * (a_abs @ layer.err_weight.T + layer.err_bias)
                    + layer.err_abs
                    + own
                ) * _GROW
                act = layer.activation
                if act.kind not in ("identity", "relu"):  # see _through
                    z_mine, mine = mine, act(mine)
                    ort_err = act.output_error(z_mine - bound, z_mine + bound, network.dtype)
                    bound = (
                        act.lipschitz * bound + ort_err + act.forward_error(z_mine, mine)
                    ) * _GROW
            if layer.relu:
                mine = np.maximum(mine, 0.0)
            ratio = _compare(mine, z, bound, label, f"layer {k} ('{boundaries[k + 1]}')")
            worst = max(worst, ratio)
    return max(worst, _compare(mine_out, y_ort, error_bound(network, x), label, "the output"))


def _compare(
    mine: np.ndarray, theirs: np.ndarray, bound: np.ndarray, label: str, what: str
) -> float:
    from ivspec.network.onnx_loader import ModelMismatchError, ModelOverflowError

    overflow = ~(np.isfinite(theirs) & np.isfinite(mine))
    if np.any(overflow):
        i = np.unravel_index(np.argmax(overflow), overflow.shape)
        who = "onnxruntime" if not np.isfinite(theirs[i]) else "the exact network"
        raise ModelOverflowError(
            f"{label}: {who} overflows on {what}, element {i[1]}, for a sample input in "
            f"[-1, 1] (onnxruntime gives {theirs[i]:.3g}, the network built {mine[i]:.3g})"
        )
    with np.errstate(over="ignore", invalid="ignore"):
        diff = np.abs(theirs - mine)
    allowed = bound * (1.0 + 2.0**-10) + 2.0**-1000
    bad = ~(diff <= allowed)  # catches NaN too
    if np.any(bad):
        i = np.unravel_index(
            np.argmax(np.where(bad, np.nan_to_num(diff, nan=np.inf), -1.0)), diff.shape
        )
        raise ModelMismatchError(
            f"{label}: the network built disagrees with onnxruntime by {diff[i]:.3g} on "
            f"{what}, element {i[1]} (the rounding bound allows {bound[i]:.3g})",
            difference=float(diff[i]),
            bound=float(bound[i]),
        )
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(bound > 0, diff / bound, np.where(diff > 0, np.inf, 0.0))
    return float(np.max(ratio)) if ratio.size else 0.0


def _run_with_outputs(network: Network, x: np.ndarray, names: tuple[str, ...]) -> list:
    """onnxruntime on the model with ``names`` exposed as outputs: one (B, -1) array per name."""
    import onnx
    import onnxruntime as ort
    from onnx import helper

    model = onnx.load_model_from_string(network.onnx_bytes)
    elem = 1 if network.dtype == np.float32 else 11
    present = {o.name for o in model.graph.output}
    for name in names:
        if name not in present and name != network.input_name:
            model.graph.output.append(helper.make_tensor_value_info(name, elem, None))
            present.add(name)
    wanted = [n for n in names if n != network.input_name]
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.log_severity_level = 3
    session = ort.InferenceSession(
        model.SerializeToString(), options, providers=["CPUExecutionProvider"]
    )
    x_in = x.astype(network.dtype).astype(declared_input(session))
    batch = network.input_shape[0]
    rest = [d or 1 for d in network.input_shape[1:]]
    if batch is None or batch <= 0:
        feeds = [x_in.reshape((x.shape[0], *rest))]
    else:
        feeds = [row.reshape(tuple(d or 1 for d in network.input_shape)) for row in x_in]
    per_feed = [session.run(wanted, {network.input_name: f}) for f in feeds]
    rows = x.shape[0]
    out = []
    for name in names:
        if name == network.input_name:
            out.append(x)
            continue
        j = wanted.index(name)
        parts = [np.asarray(p[j], dtype=np.float64) for p in per_feed]
        out.append(np.concatenate([p.reshape(-1) for p in parts]).reshape(rows, -1))
    return out
