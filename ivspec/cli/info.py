"""``ivspec info MODEL``: what an ONNX model becomes — inputs, outputs, layers, ops, sha256."""

from __future__ import annotations

import argparse
import json

from ivspec.cli import ExitCode


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "info",
        help="describe an ONNX model as ivspec reads it",
        description="Load MODEL (checked against onnxruntime) and print its inputs, outputs, "
        "layers, ops, opset, precision and sha256.",
    )
    parser.add_argument("model", metavar="MODEL", help="an .onnx file")
    parser.add_argument("--json", action="store_true", help="print the same as JSON")
    parser.set_defaults(run=run)


def describe(network) -> dict:
    """The facts ``ivspec info`` prints, as plain data."""
    return {
        "model": network.source,
        "sha256": network.sha256,
        "opset": network.opset,
        "precision": str(network.dtype),
        "ops": list(network.ops),
        "input": {
            "name": network.input_name,
            "shape": list(network.input_shape),
            "size": network.n_inputs,
        },
        "output": {
            "name": network.output_name,
            "shape": list(network.output_shape),
            "size": network.n_outputs,
        },
        "layers": [
            {
                "in": layer.n_in,
                "out": layer.n_out,
                "relu": layer.relu,
                "activation": layer.activation.describe(),
                "err_rel": layer.err_rel,
            }
            for layer in network.layers
        ],
    }


def _shape(shape) -> str:
    return "[" + ", ".join("?" if d is None else str(d) for d in shape) + "]"


def run(args: argparse.Namespace) -> ExitCode:
    from ivspec.cli.common import check_model_path
    from ivspec.network import load_network

    check_model_path(args.model, missing=False)  # a folder, a pipe, a device: M001, unopened
    network = load_network(args.model)
    facts = describe(network)
    if args.json:
        print(json.dumps(facts, indent=2))
        return ExitCode.OK
    print(f"model      {network.source}")
    print(f"sha256     {network.sha256}")
    print(f"opset      {network.opset}")
    print(f"precision  {network.dtype}")
    print(f"ops        {', '.join(network.ops)}")
    print(
        f"input      {network.input_name!r} {_shape(network.input_shape)}: "
        f"{network.n_inputs} values"
    )
    print(
        f"output     {network.output_name!r} {_shape(network.output_shape)}: "
        f"{network.n_outputs} values"
    )
    sizes = [network.n_inputs] + [layer.n_out for layer in network.layers]
    print(f"layers     {len(network.layers)} ({'-'.join(map(str, sizes))})")
    for k, layer in enumerate(network.layers):
        act = "linear" if layer.activation.is_identity else layer.activation.describe()
        print(
            f"  {k:>3}  {layer.n_in:>5} -> {layer.n_out:<5} {act:<7} "
            f"rounding <= {layer.err_rel:.2e} relative"
        )
    return ExitCode.OK
