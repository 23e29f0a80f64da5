"""bench/measure_curve.py at a tiny size: both loops run and give a curve of volumes."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from bench import measure_curve


@pytest.mark.parametrize("workers", [1, 2])
def test_both_loops_give_a_curve(workers):
    # with two workers, the two loops run side by side in processes of their own
    args = argparse.Namespace(
        models=["examples/panda/model_b.onnx"],
        spec=measure_curve.SPEC,
        properties="theta_4L",
        checkpoints=[0.3, 0.6],
        jobs=1,
        workers=workers,
    )
    table = measure_curve.run(args)
    assert set(table) == {(args.models[0], loop) for loop in measure_curve.LOOPS}
    for (_, loop), rows in table.items():
        assert rows.shape == (1, 2)
        assert np.all((rows >= 0) & (rows <= 1))
        if loop == "bisect":  # whole boxes only: what is proven safe stays proven
            assert np.all(np.diff(rows, axis=1) <= 0)
    assert "| model_b | `measure` | 1 |" in measure_curve.section(args, table, 1.0)
