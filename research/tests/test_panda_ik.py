"""The target rule's reference configuration and the local IK solver (research/panda_ik.py),
checked against the forward kinematics, a numpy re-implementation and the two postures."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.envs.panda import BatchedPandaReach
from ivspec.envs.panda.constants import N_ACTIVE, joint_limits_deg
from ivspec.envs.panda.ik import posture_configurations
from research.panda_ik import reference_configuration, solve_ik
from tests.envs.test_ik import _flange, _numpy_postures, _targets


def _numpy_reference(target: np.ndarray) -> np.ndarray:
    """The facing solution, or the mirrored one where the first misses by more than 2 mm
    and the mirrored one lands closer."""
    (q, miss), (q_mirror, miss_mirror) = _numpy_postures(target)
    use = (miss > 0.002) & (miss_mirror < miss)
    return np.where(use[:, None], q_mirror, q)


def test_reference_configurations_reach_the_environments_targets():
    target = _targets(300, seed=11)
    q, miss = reference_configuration(target)
    lo, hi = joint_limits_deg("paper")
    assert np.all((q >= np.array(lo) - 1e-9) & (q <= np.array(hi) + 1e-9))
    np.testing.assert_allclose(np.linalg.norm(_flange(q) - target, axis=1), miss, atol=1e-9)
    assert (miss <= 0.002).mean() >= 0.9
    assert (miss <= 0.05).mean() >= 0.99


def test_the_reference_depends_on_the_target_alone():
    target = _targets(8, seed=2)
    batch, _ = reference_configuration(target)
    one_by_one = np.concatenate([reference_configuration(t[None])[0] for t in target[::-1]])
    np.testing.assert_array_equal(batch, one_by_one[::-1])


def test_the_kernel_agrees_with_a_numpy_reimplementation():
    target = _targets(40, seed=7)
    q, _ = reference_configuration(target)
    np.testing.assert_allclose(q, _numpy_reference(target), atol=1e-6)


def test_one_target_and_bad_shapes():
    target = _targets(1, seed=4)
    one, _ = reference_configuration(target[0])
    np.testing.assert_array_equal(one, reference_configuration(target)[0])
    for bad in (np.zeros((3, 2)), np.zeros(6), np.zeros((2, 3, 1))):
        with pytest.raises(ValueError, match="shape"):
            reference_configuration(bad)


def test_local_solver_converges_from_a_nearby_seed_and_checks_shapes():
    rng = np.random.default_rng(8)
    drawn = np.zeros((16, 7))
    drawn[:, :N_ACTIVE] = rng.uniform(-100.0, 100.0, size=(16, N_ACTIVE))
    target = _flange(drawn)
    seed = drawn.copy()
    seed[:, :N_ACTIVE] += rng.uniform(-10.0, 10.0, size=(16, N_ACTIVE))
    q, miss = solve_ik(target, seed)
    assert np.all(miss < 1e-3)
    np.testing.assert_allclose(np.linalg.norm(_flange(q) - target, axis=1), miss, atol=1e-9)
    assert np.all(q[:, N_ACTIVE:] == 0.0) and np.all(np.abs(q) <= 120.0)
    with pytest.raises(ValueError, match="seeds must have shape"):
        solve_ik(target, seed[:, :N_ACTIVE])


def test_posture_solutions_are_the_two_the_reference_chooses_between():
    """reference_configuration takes the facing solution unless it misses by more than
    2 mm and the mirrored one lands closer: posture_configurations gives both."""
    env = BatchedPandaReach(200, seed=5)
    env.reset()
    targets = env.target_position
    q, miss = reference_configuration(targets)
    q_f, miss_f, q_m, miss_m = posture_configurations(targets)
    facing = (miss_f <= 0.002) | ~(miss_m < miss_f)
    np.testing.assert_array_equal(q, np.where(facing[:, None], q_f, q_m))
    np.testing.assert_array_equal(miss, np.where(facing, miss_f, miss_m))
    assert facing.any() and (~facing).any()
