"""Forward kinematics against roboticstoolbox's vectors, and the numba kernel against numpy."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from ivspec.envs.panda.constants import FRANKA_Q_MAX_RAD, FRANKA_Q_MIN_RAD, PANDA_DH
from ivspec.envs.panda.kinematics import (
    forward_kinematics,
    forward_kinematics_numpy,
    frame_origins,
)
from tests.conftest import require_shared

ROT_COLUMNS = [f"fR{r}{c}" for r in (1, 2, 3) for c in (1, 2, 3)]


def _vectors() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    path = require_shared("panda", "fk_vectors.csv")
    with path.open() as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    q = np.array([[float(r[f"q{j}"]) for j in range(1, 8)] for r in rows])
    pos = np.array([[float(r[k]) for k in ("fx", "fy", "fz")] for r in rows])
    rot = np.array([[float(r[k]) for k in ROT_COLUMNS] for r in rows]).reshape(-1, 3, 3)
    return q, pos, rot


@pytest.mark.parametrize("fk", [forward_kinematics, forward_kinematics_numpy])
def test_flange_frame_matches_roboticstoolbox(fk):
    q, pos, rot = _vectors()
    assert len(q) == 100
    p, r = fk(q)
    np.testing.assert_allclose(p, pos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r, rot, rtol=0, atol=1e-9)


def test_kernel_equals_numpy_on_held_out_configurations():
    rng = np.random.default_rng(20261213)
    low, high = np.array(FRANKA_Q_MIN_RAD), np.array(FRANKA_Q_MAX_RAD)
    q = np.concatenate([low + (high - low) * rng.random((500, 7)), rng.uniform(-7, 7, (500, 7))])
    p, r = forward_kinematics(q)
    pn, rn = forward_kinematics_numpy(q)
    np.testing.assert_allclose(p, pn, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r, rn, rtol=0, atol=1e-12)
    # rotations are proper
    np.testing.assert_allclose(
        r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)


def test_known_pose_at_zero():
    # all joints at 0: x = a4 - a5 + a7 = 0.088, z = 0.333 + 0.316 + 0.384 - 0.107
    p, r = forward_kinematics(np.zeros(7))
    np.testing.assert_allclose(p, [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107], atol=1e-12)
    np.testing.assert_allclose(r, np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_batched_shapes_and_frame_origins():
    q = np.random.default_rng(1).uniform(-2, 2, (2, 3, 7))
    p, r = forward_kinematics(q)
    assert p.shape == (2, 3, 3) and r.shape == (2, 3, 3, 3)
    origins = frame_origins(q)
    assert origins.shape == (2, 3, len(PANDA_DH) + 1, 3)
    np.testing.assert_allclose(origins[..., -1, :], p, atol=1e-12)
    np.testing.assert_allclose(origins[..., 0, :], 0.0)


def test_rejects_wrong_shape():
    with pytest.raises(ValueError, match=r"\(\.\.\., 7\)"):
        forward_kinematics(np.zeros(6))
