"""``ivspec info MODEL``: argv, exit code, stdout and stderr."""

from __future__ import annotations

import json

import numpy as np

from ivspec.cli import ExitCode, main
from tests.network.graphs import model_bytes, node


def _model(tmp_path):
    w = np.arange(8, dtype=np.float32).reshape(2, 4) / 8
    nodes = [node("Gemm", ["x", "W", "B"], ["h"], transB=1), node("Relu", ["h"], ["y"])]
    path = tmp_path / "tiny.onnx"
    path.write_bytes(model_bytes(nodes, {"W": w, "B": np.ones(2)}, ["batch", 4], ["batch", 2]))
    return path


def test_info_text(tmp_path, capsys):
    path = _model(tmp_path)
    assert main(["info", str(path)]) == ExitCode.OK
    out, err = capsys.readouterr()
    lines = out.splitlines()
    assert lines[0] == f"model      {path}"
    assert lines[1].startswith("sha256     ") and len(lines[1].split()[1]) == 64
    assert lines[2:8] == [
        "opset      13",
        "precision  float32",
        "ops        Gemm, Relu",
        "input      'x' [?, 4]: 4 values",
        "output     'y' [?, 2]: 2 values",
        "layers     1 (4-2)",
    ]
    assert lines[8].split()[:5] == ["0", "4", "->", "2", "relu"]
    assert err == ""


def test_info_json(tmp_path, capsys):
    assert main(["info", str(_model(tmp_path)), "--json"]) == ExitCode.OK
    facts = json.loads(capsys.readouterr().out)
    assert facts["input"] == {"name": "x", "shape": [None, 4], "size": 4}
    assert facts["layers"][0]["relu"] is True and facts["precision"] == "float32"


def test_info_refused_model_exits_3(tmp_path, capsys):
    nodes = [node("Selu", ["x"], ["y"], name="t")]
    path = tmp_path / "selu.onnx"
    path.write_bytes(model_bytes(nodes, {}, ["batch", 4], ["batch", 4]))
    assert main(["info", str(path)]) == ExitCode.BAD_INPUT
    out, err = capsys.readouterr()
    assert out == ""
    assert "error[M002]" in err and "'Selu'" in err and "node 't'" in err
    assert "help: supported ops: Add," in err


def test_info_missing_file_exits_3(tmp_path, capsys):
    assert main(["info", str(tmp_path / "none.onnx")]) == ExitCode.BAD_INPUT
    assert "error[M001]: cannot read model" in capsys.readouterr().err
