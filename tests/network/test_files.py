"""What load_network refuses before reading: anything but a regular file, and huge files."""

from __future__ import annotations

import os

import numpy as np
import pytest

from ivspec.errors import ModelError
from ivspec.network import load_network
from ivspec.network.onnx_loader import ModelTooLargeError
from tests.network.graphs import model_bytes, node


def _code(err: ModelError) -> str:
    return err.diagnostics[0].code


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_fifo_is_refused_without_blocking(tmp_path, deadline):
    fifo = tmp_path / "model.onnx"
    os.mkfifo(fifo)
    with pytest.raises(ModelError) as info:
        load_network(fifo)
    assert _code(info.value) == "M001" and "FIFO" in str(info.value)


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_device_is_refused(deadline):
    with pytest.raises(ModelError) as info:
        load_network("/dev/zero")
    assert _code(info.value) == "M001" and "a device" in str(info.value)


def test_folder_is_refused(tmp_path):
    with pytest.raises(ModelError) as info:
        load_network(tmp_path)
    assert _code(info.value) == "M001" and "folder" in str(info.value)


def test_missing_file_is_m001(tmp_path):
    with pytest.raises(ModelError) as info:
        load_network(tmp_path / "none.onnx")
    assert _code(info.value) == "M001" and "no such file" in str(info.value)


def test_file_over_the_size_cap_is_m006_before_reading(tmp_path):
    data = model_bytes(
        [node("MatMul", ["x", "W"], ["y"])], {"W": np.ones((3, 2))}, ["batch", 3], ["batch", 2]
    )
    path = tmp_path / "m.onnx"
    path.write_bytes(data)
    with pytest.raises(ModelTooLargeError) as info:
        load_network(path, max_bytes=len(data) - 1)
    err = info.value
    assert _code(err) == "M006" and err.needed == len(data) and err.limit == len(data) - 1
    assert f"{len(data):,} bytes" in str(err)
    with pytest.raises(ModelTooLargeError):
        load_network(data, max_bytes=len(data) - 1)
    assert load_network(path, max_bytes=len(data)).n_inputs == 3


def test_load_seconds_is_recorded(tmp_path):
    data = model_bytes(
        [node("MatMul", ["x", "W"], ["y"])], {"W": np.ones((3, 2))}, ["batch", 3], ["batch", 2]
    )
    network = load_network(data)
    assert network.load_seconds is not None and 0 < network.load_seconds < 60
